"""OpenSim's inverse dynamics of an exported result, against our own joint moments.

OpenSim runs in its own process (:mod:`runmad_drake.osim_scripts`). The recipe that agrees
with the transcription: the exported model (massless tali as the plant), the exported
coordinate values and speeds, the scheme's backward-Euler accelerations
(``accelerations.sto``) and the four foot loads (calcn and toes per side). OpenSim's
``InverseDynamicsTool`` on ``kinematics.mot`` instead differentiates splines through the
coordinates: its accelerations are not the ones the optimizer's dynamics hold with, so its
pelvis residuals are large even for a dynamically exact result.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from runmad_drake import constants, osim_scripts
from runmad_drake.analysis.loads import joint_moments

#: The pelvis DOFs (toolbox order): three rotations [N·m], then three translations [N].
_PELVIS_MOMENTS, _PELVIS_FORCES = slice(0, 3), slice(3, 6)


def opensim_generalized_forces(
    folder: str | os.PathLike, model, *, tool: bool = False, cutoff_hz: float | None = None
) -> tuple[np.ndarray, str]:
    """OpenSim's generalized forces on an export folder, (rows, 33) [N·m, N] in the model's
    DOF order, and the ``.sto`` file it wrote.

    Args:
        folder: a folder written by :func:`~runmad_drake.pipeline.outputs.export_opensim`.
        model: the loaded model (its DOF names).
        tool: OpenSim's ``InverseDynamicsTool`` on ``kinematics.mot`` (its own spline
            derivatives) instead of the recipe; ``cutoff_hz`` its low-pass filter (None:
            unfiltered).
    """
    args = ["--folder", str(folder)]
    if tool:
        args.append("--tool")
        if cutoff_hz is not None:
            args += ["--cutoff", f"{cutoff_hz:g}"]
    out = osim_scripts.run("inverse_dynamics", args)
    names = out["coordinates"]
    cols = [names.index(n) for n in model.dof_names]
    return np.asarray(out["forces"], dtype=float)[:, cols], out["file"]


def opensim_inverse_dynamics(folder: str | os.PathLike, result, model) -> dict[str, Any]:
    """Run OpenSim's inverse dynamics on the export folder of ``result`` and compare.

    Writes ``folder/inverse_dynamics.sto`` (OpenSim's generalized forces, columns
    ``<coordinate>_moment`` [N·m] / ``_force`` [N]).

    Args:
        folder: a folder written by :func:`~runmad_drake.pipeline.outputs.export_opensim`.
        result: the result it was exported from.
        model: the loaded model.

    Returns:
        JSON-serialisable: ``file``; ``pelvis_force_percent_bw`` and ``pelvis_moment_Nm``
        (``rms``, ``max`` of the pelvis residuals, BW = ``constants.BODY_WEIGHT``);
        ``max_difference_Nm_per_kg`` (largest |OpenSim − ours| over the 27 joint
        coordinates, per kg of ``constants.BODY_MASS``) and ``worst_coordinate``; all over
        the nodes where the transcription's dynamics hold (1…n−1 of a trajectory: node 0
        only starts the first interval; the one row of a static pose).

    Raises:
        OpenSimUnavailable: opensim is not installed.
        RuntimeError: OpenSim failed.
    """
    tau, file = opensim_generalized_forces(folder, model)
    ours = joint_moments(model, result.x, result.u).total  # one row of a static pose: broadcast
    # node 0 only starts the first interval: the dynamics hold at nodes 1..n-1
    rows = slice(1, None) if result.n_nodes > 1 else slice(None)
    tau, ours = tau[rows], ours[rows]
    diff = np.abs(tau[:, 6:] - ours[:, 6:]).max(axis=0) / constants.BODY_MASS
    force = tau[:, _PELVIS_FORCES] / constants.BODY_WEIGHT * 100.0
    moment = tau[:, _PELVIS_MOMENTS]
    return {
        "file": file,
        "pelvis_force_percent_bw": _rms_max(force),
        "pelvis_moment_Nm": _rms_max(moment),
        "max_difference_Nm_per_kg": float(diff.max()),
        "worst_coordinate": model.dof_names[6 + int(diff.argmax())],
    }


def _rms_max(values: np.ndarray) -> dict[str, float]:
    """RMS over rows of the worst column, and the largest magnitude."""
    return {
        "rms": float(np.sqrt(np.mean(values**2, axis=0)).max()),
        "max": float(np.abs(values).max()),
    }
