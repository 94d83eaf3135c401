"""A staged solve's bookkeeping: folding stages into one
:class:`~runmad_drake.solvers.SolveResult` and packaging it as a
:class:`~runmad_drake.io.results.Result`."""

from __future__ import annotations

import math

import numpy as np

from runmad_drake import __version__
from runmad_drake.io.results import Result, SolverInfo
from runmad_drake.model.paths import model_hash

#: ``SolveResult.details`` entries that are totals over a solve (summed over stages).
_SUMMED_DETAILS = ("eval_time_s", "jacobian_time_s", "num_evaluations", "num_jacobian_evaluations")
#: ``details`` keys under which a two-stage solve (``pipeline.stages``) records its first stage.
_STAGE_LABELS = ("coarse", "soft_start")


def add_earlier_stage(sr, earlier) -> None:
    """Fold an earlier stage's solve into ``sr`` (in place): iterations, wall time, the
    iteration history, our evaluation counters/times and IPOPT's timing statistics are
    sums over both, so a staged solve reports the whole cost of getting its answer."""
    sr.iterations += earlier.iterations
    sr.wall_time_s += earlier.wall_time_s
    sr.history = list(earlier.history) + list(sr.history)
    details, before = dict(sr.details or {}), earlier.details or {}
    for key in _SUMMED_DETAILS:
        if key in details and key in before:
            details[key] = details[key] + before[key]
    for label in _STAGE_LABELS:  # records of stages before the earlier one
        if label in before and label not in details:
            details[label] = before[label]
    sr.details = details
    report, first = sr.ipopt_report, earlier.ipopt_report
    if report is not None and first is not None and report.timing and first.timing:
        keys = set(report.timing) | set(first.timing)
        report.timing = {k: report.timing.get(k, 0.0) + first.timing.get(k, 0.0) for k in keys}


def package_result(problem, sr, knee: str = "spline") -> Result:
    """A :class:`Result` from a problem and its :class:`~runmad_drake.solvers.SolveResult`."""
    traj = problem.traj
    z = sr.x
    x = z[traj.var_index(traj.x)]
    u = z[traj.var_index(traj.u)]
    T = traj.duration_value(z)
    if problem.half_cycle is not None:  # the whole cycle: every output sees a full cycle
        x, u, T = problem.half_cycle.unfold(x, u, T)
    n = x.shape[0]
    t = np.linspace(0.0, T, n) if n > 1 else np.zeros(1)
    hist = {}
    if sr.history:
        for key in ("objective", "inf_pr", "inf_du", "elapsed_s"):
            hist[key] = np.array([getattr(r, key) for r in sr.history], dtype=float)
    speed = problem.speed or (0.0, 0.0)
    info = SolverInfo(
        status=str(sr.status),
        success=bool(sr.success),
        iterations=int(sr.iterations),
        wall_time=float(sr.wall_time_s),
        constraint_violation=float(sr.constraint_violation),
        objective=float(sr.objective),
        objective_terms=problem.objective_terms(z),
        solver=str(sr.solver),
    )
    settings = problem.settings
    problem_dict = {"name": problem.name, "n_intervals": problem.n_intervals, "scheme": traj.scheme}
    problem_dict["settings"] = _jsonable_settings(settings)
    problem_dict["speed_xz"] = list(speed)
    attempts = (sr.details or {}).get("random_attempts")
    if attempts:  # a multi-start random start: which seed this is, and what the others did
        problem_dict["random_start"] = {"seed": sr.details["seed"], "attempts": attempts}
    problem_dict.update(problem.path_description())
    return Result(
        time=t,
        x=x,
        u=u,
        duration=T,
        speed=float(math.hypot(*speed)),
        problem=problem_dict,
        model_hash=model_hash(knee),
        solver=info,
        history=hist,
        periodic=n > 1 and problem.periodic,
        package_version=__version__,
    )


def _jsonable_settings(settings) -> dict:
    out = {}
    for k, v in vars(settings).items():
        if isinstance(v, int | float | str | bool) or v is None:
            out[k] = v
        elif isinstance(v, tuple | list):
            out[k] = list(v)
        elif isinstance(v, dict):
            out[k] = {str(a): b for a, b in v.items() if isinstance(b, int | float | str | bool)}
    return out
