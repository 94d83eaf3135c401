"""Random multi-start: seed after seed until a start converges and the problem accepts it
(:attr:`~runmad_drake.problems.base.Problem.accept_random_start`)."""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from runmad_drake.io.results import Result
from runmad_drake.pipeline.packaging import add_earlier_stage, package_result
from runmad_drake.pipeline.settings import JobSettings

log = logging.getLogger(__name__)


def choose_attempt(outcomes: list[dict]) -> int:
    """Index of the attempt a multi-start keeps: the first accepted one; else the converged
    one with the lowest objective; else the one with the smallest constraint violation.
    ``outcomes``: per attempt ``{"success", "accepted", "objective",
    "constraint_violation"}``."""
    for i, o in enumerate(outcomes):
        if o["accepted"]:
            return i
    converged = [i for i, o in enumerate(outcomes) if o["success"]]
    if converged:
        return min(converged, key=lambda i: outcomes[i]["objective"])
    return min(range(len(outcomes)), key=lambda i: outcomes[i]["constraint_violation"])


def judge_start(problem, seed: int, result: Result, sr) -> dict:
    """One random start judged by the problem's acceptance
    (``Problem.accept_random_start``; running: the verdict), as both multi-starts record
    it: :func:`attempt_outcome` with ``rejected_because`` (None when accepted)."""
    ok = bool(sr.success)
    accept = getattr(problem, "accept_random_start", None)
    accepted = ok and (accept is None or bool(accept(problem, result)))
    why = None
    if not ok:
        why = f"did not converge ({sr.status})"
    elif not accepted and problem.speed is not None:  # a running problem: the failed checks
        from runmad_drake.analysis.acceptance import running_verdict

        dyn = problem.dynamics
        why = "; ".join(running_verdict(result, dyn.model, dyn, problem.data).failures)
    elif not accepted:
        why = "rejected by the problem's check (Problem.accept_random_start)"
    return {**attempt_outcome(seed, sr, accepted), "rejected_because": why}


def attempt_outcome(seed: int, sr, accepted: bool) -> dict:
    """What a multi-start records of one attempt (``summary.json``'s ``random_start``):
    seed, status, success, accepted, iterations, wall time [s], objective, violation."""
    return {
        "seed": int(seed),
        "status": str(sr.status),
        "success": bool(sr.success),
        "accepted": bool(accepted),
        "iterations": int(sr.iterations),
        "wall_time_s": float(sr.wall_time_s),
        "objective": float(sr.objective),
        "constraint_violation": float(sr.constraint_violation),
    }


def solve_random_starts(
    problem,
    settings: JobSettings,
    attempts: int,
    knee: str,
    solve_one: Callable[[Any, JobSettings], tuple[Result, Any]],
) -> tuple[Result, Any]:
    """A random start with up to ``attempts`` seeds (see ``JobSettings.random_attempts``):
    ``solve_one(problem, settings)`` solves one seed's start (all its stages) and returns
    ``(result, solve_result)``.

    Returns:
        ``(result, solve_result)`` of the kept attempt, with every attempt's iterations and
        time added and their outcomes in ``details["random_attempts"]``.
    """
    accept = getattr(problem, "accept_random_start", None)
    runs, outcomes = [], []
    for k in range(attempts):
        # random_attempts=1: the stages' own solves (soft, coarse) are single starts
        trial = replace(
            settings, seed=settings.seed + k, restart_when_stalled=False, random_attempts=1
        )
        result, sr = solve_one(problem, trial)
        runs.append(sr)
        outcomes.append(judge_start(problem, trial.seed, result, sr))
        if outcomes[-1]["accepted"] or sr.status == "interrupted":  # Ctrl-C ends it too
            break
        if k + 1 < attempts:
            log.info(
                "%s: random start from seed %d: %s, but %s; trying seed %d (start %d of %d)",
                problem.name, trial.seed, sr.status, outcomes[-1]["rejected_because"],
                trial.seed + 1, k + 2, attempts,
            )  # fmt: skip
    keep = choose_attempt(outcomes)
    if accept is not None and not any(o["accepted"] for o in outcomes):
        warnings.warn(
            f"{problem.name}: none of {len(outcomes)} random starts (seeds "
            f"{outcomes[0]['seed']}-{outcomes[-1]['seed']}) was accepted; keeping seed "
            f"{outcomes[keep]['seed']} ({outcomes[keep]['status']})",
            stacklevel=3,
        )
    sr = runs[keep]
    for i in reversed(range(len(runs))):
        if i != keep:
            add_earlier_stage(sr, runs[i])
    sr.details = {**(sr.details or {}), "random_attempts": outcomes, "seed": outcomes[keep]["seed"]}
    return package_result(problem, sr, knee=knee), sr
