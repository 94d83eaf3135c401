"""The output folder of one solve, and the OpenSim export of a result.

Output folder layout (stable; documented in the README):

=====================  =====================================================
``result.npz``         the saved :class:`~runmad_drake.io.results.Result`
``model.osim``         the plant as an OpenSim model (``models/runmad.osim``)
``kinematics.mot``     coordinates for OpenSim (degrees)
``states.sto``         every OpenSim state of ``model.osim`` (SI, radians)
``accelerations.sto``  the scheme's generalized accelerations
``muscles.sto``        contraction states and muscle (tendon) forces
``controls.sto``       excitations and arm torques
``grf.mot``            ground loads per contact body and per foot
``external_loads.xml`` OpenSim ExternalLoads: the loads on calcn and toes per side
``summary.json``       status, iterations, wall time, objective terms, physical checks,
                       the verdict (``acceptance``: each check's value and bound) and
                       the sentences of the failed checks (``check_failures``)
``figures/``           PNG + PDF plots
``animation.html``     self-contained 3D animation (meshcat)
=====================  =====================================================

OpenSim files (:func:`export_opensim`, all written atomically; docs/opensim.md):

* ``model.osim`` — runMaD as the plant: massless tali, a ``CoordinateActuator``
  ``<dof>_torque`` per arm torque (optimal force 1 N·m);
* ``kinematics.mot`` — the 33 coordinates (degrees for rotations, m for the pelvis
  translations), OpenSim coordinate names, ``inDegrees=yes``;
* ``states.sto`` — ``/jointset/<joint>/<coordinate>/value`` and ``/speed`` of the 37
  coordinates (locked ones at 0), ``/forceset/<muscle>/activation`` and
  ``/fiber_length`` [m]: a ``StatesTrajectory`` as it is;
* ``accelerations.sto`` — the 33 coordinates' accelerations the transcription's dynamics
  hold with (:func:`~runmad_drake.analysis.loads.scheme_accelerations`);
* ``muscles.sto`` — ``<muscle>/contraction_state`` [l_CE,opt] and ``<muscle>/tendon_force`` [N];
* ``controls.sto`` — excitations ``<muscle>`` and arm torques ``<dof>_torque`` [N·m];
* ``grf.mot`` + ``external_loads.xml`` — force, point of application and torque of the
  ground loads on ``calcn_r``, ``toes_r``, ``calcn_l``, ``toes_l`` (applied by the XML) and
  per foot ``r``, ``l`` [N, m, N·m]
  (:meth:`~runmad_drake.analysis.loads.GroundReactions.segment_loads`,
  :meth:`~runmad_drake.analysis.loads.GroundReactions.foot_load`).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np

from runmad_drake import constants, layout
from runmad_drake.analysis.acceptance import running_verdict
from runmad_drake.analysis.checks import physical_checks, tracking_quality
from runmad_drake.analysis.clearance import min_leg_distance
from runmad_drake.analysis.comparison import comparison_series, summarize_comparison
from runmad_drake.analysis.loads import (
    ground_reactions,
    joint_moments,
    muscle_quantities,
    scheme_accelerations,
)
from runmad_drake.io.atomic import atomic_write_text, copy_atomic
from runmad_drake.io.folders import is_run_folder, publish_run, staging_folder, unusable_target
from runmad_drake.io.opensim_files import (
    write_external_loads_xml,
    write_grf_mot,
    write_kinematics_mot,
    write_sto,
)
from runmad_drake.io.results import Result
from runmad_drake.model.osim import opensim_state_names
from runmad_drake.model.paths import OPENSIM_MODEL_PATH
from runmad_drake.viz.clearance import worst_frame_figure
from runmad_drake.viz.comparison import comparison_figures
from runmad_drake.viz.plots import figures_for_result, save_figure

#: Names of the files :func:`export_opensim` writes.
EXPORT_FILES = (
    "model.osim",
    "kinematics.mot",
    "states.sto",
    "accelerations.sto",
    "muscles.sto",
    "controls.sto",
    "grf.mot",
    "external_loads.xml",
)
#: A static pose is exported as this many equal rows, 0.1 s apart: OpenSim's tools fit
#: splines through a motion and need at least 6 rows.
STATIC_EXPORT_ROWS = 6


def export_opensim(result, model, dynamics, out_dir: str | os.PathLike) -> list[Path]:
    """Write the OpenSim files of ``result`` into ``out_dir`` (created if needed).

    Every file holds the same rows: the result's nodes, or for a static pose
    :data:`STATIC_EXPORT_ROWS` equal rows 0.1 s apart. Names are those of ``model.osim``
    (:data:`~runmad_drake.model.paths.OPENSIM_MODEL_PATH`, the model with OpenSim's knee
    spline, ``load_runmad()``'s default); SI units, except the rotations of
    ``kinematics.mot`` in degrees.

    Args:
        result: the solution.
        model: the loaded model (names, DOF units).
        dynamics: :class:`~runmad_drake.dynamics.residual.RunmadDynamics` (its arm
            actuators).
        out_dir: output folder.

    Returns:
        The written paths (see :data:`EXPORT_FILES`).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = np.asarray(result.time, dtype=float)
    x, u, qdd = result.x, result.u, scheme_accelerations(result)
    if result.n_nodes == 1:
        t = 0.1 * np.arange(STATIC_EXPORT_ROWS)
        x, u, qdd = (np.repeat(a, STATIC_EXPORT_ROWS, axis=0) for a in (x, u, qdd))
    q, qd = x[:, layout.Q], x[:, layout.QDOT]
    names = opensim_state_names(OPENSIM_MODEL_PATH)
    copy_atomic(OPENSIM_MODEL_PATH, out / "model.osim")
    rot = np.array([u_ == "rad" for u_ in model.dofs.units])
    write_kinematics_mot(out / "kinematics.mot", t, q, model.dof_names, rot)

    dof = {name: j for j, name in enumerate(model.dof_names)}
    muscle = {name: i for i, name in enumerate(model.muscle_names)}
    mq = muscle_quantities(model, x, time=t)  # lengths and forces; ṡ is not exported
    zero = np.zeros_like(t)
    states: dict[str, np.ndarray] = {}
    for coord, path in names.coordinates.items():  # locked coordinates stay at 0
        states[f"{path}/value"] = q[:, dof[coord]] if coord in dof else zero
        states[f"{path}/speed"] = qd[:, dof[coord]] if coord in dof else zero
    for name in names.muscles:
        states[f"/forceset/{name}/activation"] = x[:, layout.A_OFFSET + muscle[name]]
        states[f"/forceset/{name}/fiber_length"] = mq.l_ce[:, muscle[name]]
    write_sto(out / "states.sto", t, states, name="states")
    write_sto(out / "accelerations.sto", t,
              {name: qdd[:, j] for j, name in enumerate(model.dof_names)},
              name="accelerations")  # fmt: skip

    own: dict[str, np.ndarray] = {}
    for i, name in enumerate(model.muscle_names):
        own[f"{name}/contraction_state"] = x[:, layout.S_OFFSET + i]
        own[f"{name}/tendon_force"] = mq.force[:, i]
    write_sto(out / "muscles.sto", t, own, name="muscles")

    controls: dict[str, np.ndarray] = {}
    for i, name in enumerate(model.muscle_names):
        controls[name] = u[:, layout.E_OFFSET + i]
    for k, j in enumerate(dynamics.arms.dof_indices):
        name = constants.ARM_ACTUATOR_NAME.format(dof=model.dof_names[j])
        controls[name] = constants.ARM_TORQUE_SCALE * u[:, layout.M_OFFSET + k]
    write_sto(out / "controls.sto", t, controls, name="controls")

    gr = ground_reactions(model, x)
    segments = gr.segment_loads()
    write_grf_mot(out / "grf.mot", t, {**segments, "r": gr.foot_load(0), "l": gr.foot_load(1)})
    write_external_loads_xml(out / "external_loads.xml", "grf.mot", {b: b for b in segments})
    return [out / f for f in EXPORT_FILES]


def write_outputs(
    result: Result,
    model,
    dynamics,
    out_dir: str | Path,
    *,
    figures: bool = True,
    animation: bool = True,
    tracking=None,
    compare_with=None,
    extra_summary: dict | None = None,
) -> Path:
    """Write the output folder of one solve (see the module docstring for the layout).

    The whole folder is written aside and published in one rename
    (:mod:`runmad_drake.io.folders`): files of two runs never mix; an earlier run in
    ``out_dir`` moves to ``out_dir/previous/`` when this run converged, and an unconverged
    run beside an earlier converged one goes to ``<out_dir>.failed/`` instead.

    Args:
        result, model, dynamics: the solution, its model and dynamics.
        out_dir: the folder.
        figures, animation: write ``figures/`` and ``animation.html``.
        tracking: the :class:`~runmad_drake.data.tracking.TrackingData` the problem
            tracked (the verdict's comparisons, the figures' bands and, for a straight
            cycle, ``summary["tracking"]``), or None.
        compare_with: measured data to compare a cycle with as the paper's Fig. S2 does
            (joint moments and the pelvis path; e.g. ``load_bundled("curved")`` for a
            curved prediction): ``summary["measured_curved_comparison"]`` and its figures.
        extra_summary: further ``summary.json`` entries.

    Returns:
        The folder the run is in (``out_dir``, or ``<out_dir>.failed``).

    Raises:
        FileExistsError: ``out_dir`` is a non-empty folder that is not a run folder.
    """
    final = Path(out_dir)
    why = unusable_target(final)
    if why is not None:
        raise FileExistsError(f"{why}; not replaced")
    out = staging_folder(final)
    try:
        accepted = _write_run(result, model, dynamics, out, figures, animation, tracking,
                              compare_with, extra_summary)  # fmt: skip
    except BaseException as exc:  # an error or a second signal while writing: keep what is
        kept = _keep_incomplete(out, final)  # written (the result first), never mix it in
        exc.add_note(f"the files written so far are in {kept}/ (incomplete)")
        raise
    return publish_run(out, final, bool(result.solver.success) and accepted)


def _keep_incomplete(staging: Path, target: Path) -> Path:
    """Move a staging folder whose writing failed to ``<target>.incomplete`` (replacing an
    earlier incomplete run there; anything else there is left alone and the staging folder
    is kept under its own name)."""
    kept = target.with_name(target.name + ".incomplete")
    if kept.is_dir() and not kept.is_symlink() and (is_run_folder(kept) or not any(kept.iterdir())):
        shutil.rmtree(kept)
    if kept.exists() or kept.is_symlink():
        return staging
    staging.rename(kept)
    return kept


def _write_run(
    result, model, dynamics, out: Path, figures, animation, tracking, compare_with, extra_summary
) -> bool:
    """The files of :func:`write_outputs` in the (staging) folder ``out``; returns whether
    a running cycle is an accepted gait (True for a static pose)."""
    saved = result.save(out / "result.npz")
    export_opensim(result, model, dynamics, out)
    q = result.x[:, layout.Q]
    grf_bw = ground_reactions(model, result.x).grf_bw
    summary = {
        "problem": result.problem.get("name"),
        "status": result.solver.status,
        "success": result.solver.success,
        "iterations": result.solver.iterations,
        "wall_time_s": result.solver.wall_time,
        "objective": result.solver.objective,
        "objective_terms": result.solver.objective_terms,
        "constraint_violation": result.solver.constraint_violation,
        "result_file": saved.name,
        "checks": physical_checks(result, model, dynamics),
        "package_version": result.package_version,
        "model_hash": result.model_hash,
    }
    verdict = running_verdict(result, model, dynamics, tracking)
    if result.n_nodes > 1:  # a running cycle: is it an accepted running gait?
        summary["acceptance"] = verdict.to_json()
    summary["check_failures"] = verdict.failures
    if "random_start" in result.problem:  # a multi-start: the seeds tried and their outcomes
        summary["random_start"] = result.problem["random_start"]
    if tracking is not None and result.n_nodes > 1 and "radius" not in result.problem:
        # a straight cycle tracks the data in the world frame (on a circle: heading-relative)
        summary["tracking"] = tracking_quality(result, model, dynamics, tracking)
    moments = None
    comparison = None
    if result.n_nodes > 1:
        moments = joint_moments(model, result.x, result.u).total
        legs = min_leg_distance(model, q[:-1])
        summary["min_leg_distance_m"] = {
            "min": legs["min"],
            "node": legs["node"],
            "pair": list(legs["pair"]),
        }
        if compare_with is not None:  # the paper's Fig. S2 (moments, pelvis path)
            series = comparison_series(result, model, compare_with, moments=moments)
            comparison = (series, compare_with, summarize_comparison(series))
            summary["measured_curved_comparison"] = comparison[2]
    if extra_summary:
        summary.update(extra_summary)
    if figures:
        figs = figures_for_result(
            result,
            tracking=tracking,
            muscle_names=model.muscle_names,
            grf=grf_bw,
            moments=moments,
            circle=(result.problem["radius"], (0.0, 0.0)) if "radius" in result.problem else None,
        )
        if result.n_nodes > 1:
            figs["leg_clearance_worst_frame"] = worst_frame_figure(model, result)
        if comparison is not None:
            figs.update(
                comparison_figures(
                    comparison[0],
                    comparison[1],
                    comparison[2],
                    circle=(result.problem["radius"], (0.0, 0.0))
                    if "radius" in result.problem
                    else None,
                )
            )
        (out / "figures").mkdir(exist_ok=True)
        for name, fig in figs.items():
            save_figure(fig, out / "figures" / name)
    if animation:
        from runmad_drake.viz.meshcat_playback import export_html  # pydrake geometry: on use

        t, qa, gr = result.time, q, grf_bw
        if result.n_nodes == 1:  # a static pose: show it for one second
            t, qa, gr = np.array([0.0, 1.0]), np.repeat(q, 2, 0), np.repeat(gr, 2, 0)
        export_html(model, t, qa, out / "animation.html", grf=gr)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1, default=float) + "\n")
    return verdict.accepted
