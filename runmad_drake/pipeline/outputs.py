"""The output folder of one solve, and the OpenSim export of a result.

Output folder layout (stable; documented in the README):

====================  ======================================================
``result.npz``        the saved :class:`~runmad_drake.io.results.Result`
``kinematics.mot``    coordinates for OpenSim (degrees)
``states.sto``        activations, contraction states, muscle forces, speeds
``controls.sto``      excitations and arm torques
``grf.mot``           ground reaction forces per foot (ExternalLoads layout)
``external_loads.xml`` OpenSim ExternalLoads referencing ``grf.mot``
``summary.json``      status, iterations, wall time, objective terms, physical checks,
                      the verdict (``acceptance``: each check's value and bound) and
                      the sentences of the failed checks (``check_failures``)
``figures/``          PNG + PDF plots
``animation.html``    self-contained 3D animation (meshcat)
====================  ======================================================

OpenSim files (:func:`export_opensim`, all written atomically):

* ``kinematics.mot`` — the 33 coordinates (degrees for rotations, m for the pelvis
  translations), OpenSim coordinate names, ``inDegrees=yes``;
* ``states.sto`` — activations ``<muscle>/activation``, contraction states
  ``<muscle>/contraction_state`` [l_CE,opt], muscle (tendon) forces
  ``<muscle>/tendon_force`` [N] and the coordinate speeds ``<dof>/speed`` [rad/s, m/s];
* ``controls.sto`` — excitations ``<muscle>`` and arm torques ``<dof>_torque`` [N·m];
* ``grf.mot`` + ``external_loads.xml`` — ground reaction force, centre of pressure and
  free moment per foot in OpenSim's ExternalLoads layout [N, m, N·m]
  (:meth:`~runmad_drake.analysis.loads.GroundReactions.external_load`).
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
from runmad_drake.analysis.loads import ground_reactions, joint_moments
from runmad_drake.dynamics import muscles as muscle_model
from runmad_drake.io.atomic import atomic_write_text
from runmad_drake.io.folders import is_run_folder, publish_run, staging_folder, unusable_target
from runmad_drake.io.opensim_files import (
    write_external_loads_xml,
    write_grf_mot,
    write_kinematics_mot,
    write_sto,
)
from runmad_drake.io.results import Result
from runmad_drake.viz.clearance import worst_frame_figure
from runmad_drake.viz.comparison import comparison_figures
from runmad_drake.viz.plots import figures_for_result, save_figure

#: Names of the files :func:`export_opensim` writes.
EXPORT_FILES = ("kinematics.mot", "states.sto", "controls.sto", "grf.mot", "external_loads.xml")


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
    t = np.asarray(result.time, dtype=float)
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

    gr = ground_reactions(model, result.x)
    write_grf_mot(out / "grf.mot", t, *gr.external_load(0), *gr.external_load(1))
    write_external_loads_xml(out / "external_loads.xml", "grf.mot")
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
