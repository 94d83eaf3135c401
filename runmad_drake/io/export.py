"""Export a :class:`~runmad_drake.io.results.Result` as OpenSim files.

Files written into one folder (all atomic):

* ``kinematics.mot`` — the 33 coordinates (degrees for rotations, m for the pelvis
  translations), OpenSim coordinate names, ``inDegrees=yes``;
* ``states.sto`` — activations ``<muscle>/activation``, contraction states
  ``<muscle>/contraction_state`` [l_CE,opt], muscle (tendon) forces
  ``<muscle>/tendon_force`` [N] and the coordinate speeds ``<dof>/speed`` [rad/s, m/s];
* ``controls.sto`` — excitations ``<muscle>`` and arm torques ``<dof>_torque`` [N·m];
* ``grf.mot`` + ``external_loads.xml`` — ground reaction force, centre of pressure and
  free moment per foot in OpenSim's ExternalLoads layout [N, m, N·m].
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from runmad_drake import constants
from runmad_drake.dynamics import layout
from runmad_drake.dynamics import muscles as muscle_model
from runmad_drake.io.opensim_files import (
    ground_reaction_wrench,
    write_external_loads_xml,
    write_grf_mot,
    write_kinematics_mot,
    write_sto,
)

#: Names of the files :func:`export_opensim` writes.
EXPORT_FILES = ("kinematics.mot", "states.sto", "controls.sto", "grf.mot", "external_loads.xml")


def _time_axis(result) -> np.ndarray:
    """Strictly increasing time (a static result gets a 1-sample axis at t = 0)."""
    return np.asarray(result.time, dtype=float)


def contact_trajectory(dynamics, q: np.ndarray, qdot: np.ndarray):
    """Contact point positions ``(n, 16, 3)`` [m] and forces ``(n, 16, 3)`` [N] over nodes."""
    n = q.shape[0]
    pts = np.empty((n, dynamics.n_contacts, 3))
    forces = np.empty_like(pts)
    for k in range(n):
        ck = dynamics.contact_kinematics(q[k], qdot[k])
        pts[k] = ck.p
        forces[k] = dynamics.contact_forces(q[k], qdot[k])
    return pts, forces


def ground_reactions(dynamics, q: np.ndarray, qdot: np.ndarray) -> dict[str, np.ndarray]:
    """Per-foot force [N], centre of pressure [m] and free moment [N·m] over nodes, in
    OpenSim's ExternalLoads convention (CoP = 0 and the moment about the origin in swing,
    so every row is finite; :func:`runmad_drake.dynamics.analysis.ground_reactions` gives
    NaN CoPs in swing for analysis instead).

    Returns a dict with ``force_r, point_r, torque_r, force_l, point_l, torque_l``,
    each ``(n, 3)``, plus ``grf_bw`` ``(n, 6)`` (right then left force in BW).
    """
    pts, forces = contact_trajectory(dynamics, q, qdot)
    out = {}
    for side, idx in (("r", dynamics.right_points), ("l", dynamics.left_points)):
        f, p, m = ground_reaction_wrench(pts[:, idx], forces[:, idx])
        out[f"force_{side}"], out[f"point_{side}"], out[f"torque_{side}"] = f, p, m
    out["grf_bw"] = np.hstack([out["force_r"], out["force_l"]]) / constants.BODY_WEIGHT
    return out


def export_opensim(result, model, dynamics, out_dir: str | os.PathLike) -> list[Path]:
    """Write the OpenSim files of ``result`` into ``out_dir`` (created if needed).

    Args:
        result: the solution.
        model: the loaded model (names, DOF units).
        dynamics: :class:`~runmad_drake.dynamics.residual.RunmadDynamics` (contact and
            muscle forces).
        out_dir: output folder.

    Returns:
        The written paths (see :data:`EXPORT_FILES`).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = _time_axis(result)
    q, qd = result.x[:, layout.Q], result.x[:, layout.QDOT]
    rot = np.array([u == "rad" for u in model.dofs.units])
    write_kinematics_mot(out / "kinematics.mot", t, q, model.dof_names, rot)

    params = dynamics.muscle_params
    lengths = dynamics.paths.lengths(q)
    force = muscle_model.tendon_force(lengths, result.x[:, layout.S], params)
    states: dict[str, np.ndarray] = {}
    for i, name in enumerate(model.muscle_names):
        states[f"{name}/activation"] = result.x[:, layout.A_OFFSET + i]
        states[f"{name}/contraction_state"] = result.x[:, layout.S_OFFSET + i]
        states[f"{name}/tendon_force"] = force[:, i]
    for j, name in enumerate(model.dof_names):
        states[f"{name}/speed"] = qd[:, j]
    write_sto(out / "states.sto", t, states, name="states")

    controls: dict[str, np.ndarray] = {}
    for i, name in enumerate(model.muscle_names):
        controls[name] = result.u[:, layout.E_OFFSET + i]
    arm_names = [model.dof_names[j] for j in dynamics.arms.dof_indices]
    for k, name in enumerate(arm_names):
        controls[f"{name}_torque"] = constants.ARM_TORQUE_SCALE * result.u[:, layout.M_OFFSET + k]
    write_sto(out / "controls.sto", t, controls, name="controls")

    gr = ground_reactions(dynamics, q, qd)
    write_grf_mot(
        out / "grf.mot",
        t,
        gr["force_r"],
        gr["point_r"],
        gr["torque_r"],
        gr["force_l"],
        gr["point_l"],
        gr["torque_l"],
    )
    write_external_loads_xml(out / "external_loads.xml", "grf.mot")
    return [out / f for f in EXPORT_FILES]
