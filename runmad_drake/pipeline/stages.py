"""The stages of one solve: coarse N, the soft first stage of a cold start, the exact
problem, a restart when it stalls; see :mod:`runmad_drake.pipeline` for the workflow."""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Any

from runmad_drake.io.results import Result
from runmad_drake.pipeline.multistart import solve_random_starts
from runmad_drake.pipeline.packaging import add_earlier_stage, package_result
from runmad_drake.pipeline.settings import (
    AUTO,
    DATA_START_IPOPT_OPTIONS,
    NAMED_INITS,
    RANDOM_INITS,
    RECIPE_OPTION_KEYS,
    WARM_START_IPOPT_OPTIONS,
    JobSettings,
    random_attempts,
    soft_stage_mu_strategy,
    soft_start_recipe,
)
from runmad_drake.solvers import SolverOptions, solve
from runmad_drake.solvers.monitor import stop_scope
from runmad_drake.transcription.initial_guess import (
    guess_from_static_pose,
    guess_from_trajectory,
    random_guess,
    random_start,
)
from runmad_drake.transcription.soft_dynamics import soften_multibody_rows

#: Stage headers for the person following a run (``runmad`` prints them).
log = logging.getLogger(__name__)


def _start_label(problem, settings: JobSettings, initial_result: Result | None) -> str:
    if initial_result is not None:
        return "a standing pose" if is_static_start(problem, initial_result) else "a result"
    return f"random, seed {settings.seed}" if settings.init in RANDOM_INITS else settings.init


def initial_guess(problem, settings: JobSettings, initial_result: Result | None = None):
    """Decision vector ``(num_vars,)`` to start from: the problem's random start
    (:func:`~runmad_drake.transcription.initial_guess.random_start`), its data guess, or a
    previous result: the problem's own ``warm_guess``, a static pose repeated along the
    cycle (:func:`~runmad_drake.transcription.initial_guess.guess_from_static_pose`), or the
    result resampled by phase."""
    traj = problem.traj
    z0 = random_guess(problem.prog, seed=settings.seed)
    if initial_result is None and settings.init == "data":
        if problem.data_guess is None:
            raise ValueError(f"init 'data' is not available for the {problem.name} problem")
        return problem.data_guess(problem)
    if initial_result is None:
        if settings.init not in RANDOM_INITS:
            raise ValueError(
                f"JobSettings.init must be one of {NAMED_INITS} or a saved "
                f"result (got {settings.init!r})"
            )
        return random_start(problem, settings.seed, ground_feet=settings.ground_feet)
    if problem.warm_guess is not None:
        return problem.warm_guess(problem, initial_result, base=z0)
    if is_static_start(problem, initial_result):
        return guess_from_static_pose(problem, initial_result.x[0], initial_result.u[0], base=z0)
    return guess_from_trajectory(
        traj,
        initial_result.x,
        initial_result.u,
        duration=initial_result.duration or None,
        base=z0,
    )


def is_static_start(problem, initial_result: Result | None) -> bool:
    """True when a one-node result (standing) starts a running trajectory."""
    return (
        initial_result is not None
        and initial_result.n_nodes == 1
        and problem.traj.n_nodes > 1
        and problem.speed is not None
    )


def solve_problem(
    problem,
    settings: JobSettings | None = None,
    initial_result: Result | None = None,
    knee: str = "spline",
) -> tuple[Result, Any]:
    """Solve ``problem`` (a :class:`~runmad_drake.problems.base.Problem`) as ``settings``
    say, from ``initial_result`` if given, and package the solution as a :class:`Result`
    (``knee``: the model's knee option, recorded in the result's model hash).

    Returns:
        ``(result, solve_result)``.
    """
    settings = settings or JobSettings()
    attempts = random_attempts(problem, settings)
    with stop_scope():  # a stop signal between two stages ends the study, keeping its iterate
        if attempts > 1 and initial_result is None and settings.init in RANDOM_INITS:
            return solve_random_starts(
                problem, settings, attempts, knee, lambda p, s: _solve_stages(p, s, None, knee)
            )
        return _solve_stages(problem, settings, initial_result, knee)


def _solve_stages(
    problem, settings: JobSettings, initial_result: Result | None, knee: str
) -> tuple[Result, Any]:
    """:func:`solve_problem` of one start: a coarse stage, a soft first stage, or the
    problem itself (with one restart when it stalls feasibly at ``max_iter``)."""
    coarse = settings.coarse_nodes
    if coarse is not None and problem.rebuild is not None and problem.n_intervals > coarse:
        rest = replace(settings, coarse_nodes=None)
        # the coarse problem's own soft stage runs at the coarse N unless a node count is
        # given (the problem's node fraction applies to the problem's own N only)
        nodes = None if settings.soft_start_nodes == AUTO else settings.soft_start_nodes
        coarse_settings = _first_stage(replace(rest, soft_start_nodes=nodes))
        return _two_stages(
            problem, problem.rebuild(int(coarse)), coarse_settings, rest, initial_result, knee,
            "coarse", {"n_intervals": int(coarse)},
        )  # fmt: skip
    recipe = soft_start_recipe(problem, settings)
    soft, rows = recipe.weight, recipe.rows
    far_start = (initial_result is None and settings.init in RANDOM_INITS) or is_static_start(
        problem, initial_result
    )
    if soft is not None and far_start and problem.rebuild is not None:
        n_soft = recipe.n_intervals
        relaxed = problem.rebuild(n_soft)
        soften_multibody_rows(relaxed, soft, rows)
        rest = replace(settings, soft_start_weight=None)
        # the stage's iteration limit is deliberate: no restart when it reaches it (measured
        # on curved running from a random guess: the restart spent 1500 more iterations and
        # left the soft solution worse, 44.1 -> 54)
        first = replace(
            _first_stage(rest),
            max_iter=recipe.max_iter,
            restart_when_stalled=False,
        )
        own = dict(getattr(problem, "soft_start_solver_options", None) or {})
        reserved = sorted(set(own) & RECIPE_OPTION_KEYS)
        if reserved:
            raise ValueError(
                f"Problem.soft_start_solver_options must not set {reserved}: the soft-start "
                "recipe sets them (soft_start_max_iter, soft_start_mu_strategy)"
            )
        if own:  # the problem's own soft-stage options; the job's options win
            first = replace(first, options={**own, **first.options})
        info = {"weight": float(soft), "rows": rows, "n_intervals": int(n_soft)}
        if settings.solver != "snopt":
            if own:  # the field values the stage runs with
                info["solver_options"] = {key: first.options[key] for key in own}
            mu = soft_stage_mu_strategy(settings, first.options, recipe)
            extra = {**(first.options.get("extra") or {}), "mu_strategy": mu}
            first = replace(first, options={**first.options, "extra": extra})
            info["mu_strategy"] = mu
        return _two_stages(
            problem, relaxed, first, rest, initial_result, knee, "soft_start", info
        )  # fmt: skip
    defaults = dict(problem.solver_defaults)
    if settings.max_iter is not None:
        defaults["max_iter"] = int(settings.max_iter)
    if settings.tol is not None:
        defaults["tol"] = float(settings.tol)
    if settings.warm_barrier and settings.solver != "snopt":
        if initial_result is not None and not is_static_start(problem, initial_result):
            defaults["extra"] = {**WARM_START_IPOPT_OPTIONS, **defaults.get("extra", {})}
        elif settings.init == "data":
            defaults["extra"] = {**DATA_START_IPOPT_OPTIONS, **defaults.get("extra", {})}
    user = dict(settings.options)
    if "extra" in user:
        user["extra"] = {**defaults.get("extra", {}), **user["extra"]}
    defaults.update(user)
    options = SolverOptions(**defaults)
    z0 = initial_guess(problem, settings, initial_result)
    progress = settings.progress if callable(settings.progress) else (settings.progress or None)
    N = problem.n_intervals
    log.info(
        "%s%s: start from %s, %s, at most %d iterations",
        problem.name, f", N = {N}" if N else "", _start_label(problem, settings, initial_result),
        settings.solver, options.max_iter,
    )  # fmt: skip
    sr = solve(problem.prog, settings.solver, initial_guess=z0, options=options, progress=progress)
    if (
        settings.restart_when_stalled
        and settings.solver != "snopt"
        and sr.status == "Maximum_Iterations_Exceeded"
        and sr.constraint_violation <= 10 * options.constr_viol_tol
    ):
        # Feasible but stalled (L-BFGS with a large barrier parameter): restart from the
        # last iterate with the warm-start barrier options.
        extra = {**options.extra, **WARM_START_IPOPT_OPTIONS}
        log.info("%s: stalled feasibly at the iteration limit; restarting from there", problem.name)
        sr2 = solve(
            problem.prog,
            settings.solver,
            initial_guess=sr.x,
            options=options.replace(extra=extra),
            progress=progress,
        )
        add_earlier_stage(sr2, sr)
        sr2.details = {**sr2.details, "restarts": 1, "first_status": sr.status}
        sr = sr2
    return package_result(problem, sr, knee=knee), sr


def _first_stage(settings: JobSettings) -> JobSettings:
    """Settings of a first stage (coarse N or soft dynamics): its solution only starts the
    next stage, so it also stops at IPOPT's *acceptable* level
    (``JobSettings.first_stage_options``)."""
    if not settings.first_stage_options or settings.solver == "snopt":
        return settings
    options = dict(settings.options)
    for key, value in settings.first_stage_options.items():
        if key == "extra":
            options["extra"] = {**value, **options.get("extra", {})}
        else:
            options.setdefault(key, value)
    return replace(settings, options=options)


def _two_stages(
    problem, first_problem, first_settings, settings, initial_result, knee, label, info
) -> tuple[Result, Any]:
    """Solve ``first_problem`` (same variables or another N), then ``problem`` warm-started
    from its solution; iterations, time and history are summed and the first stage is
    recorded under ``details[label]``."""
    what = {"soft_start": "soft dynamics", "coarse": "coarse N"}.get(label, label)
    described = ", ".join(f"{k} {v}" for k, v in info.items() if k != "solver_options")
    log.info("%s: first stage, %s (%s)", problem.name, what, described)
    _, sr1 = solve_problem(first_problem, first_settings, initial_result, knee)
    first = package_result(first_problem, sr1, knee=knee)
    if sr1.status == "interrupted":  # Ctrl-C: stop here with the first stage's iterate
        sr1.details = {**(sr1.details or {}), label: {**info, "status": sr1.status}}
        return first, sr1
    log.info("%s: the exact problem, from the first stage's solution", problem.name)
    result, sr = solve_problem(problem, settings, first, knee)
    sr.details = {
        **(sr.details or {}),
        label: {
            **info,
            "status": sr1.status,
            "iterations": int(sr1.iterations),
            "wall_time_s": float(sr1.wall_time_s),
            "objective": float(sr1.objective),
        },
    }
    add_earlier_stage(sr, sr1)
    return package_result(problem, sr, knee=knee), sr
