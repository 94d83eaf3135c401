"""Random starts solved side by side on a Dask cluster (:mod:`.cluster`).

Which local optimum a random start reaches is chaotic, and each start costs minutes on one
core; K starts on K cores cost the wall time of one. :func:`solve_parallel_starts` solves
the seeds ``seed, seed + 1, …`` K at a time, each start exactly as the sequential
multi-start solves it (:func:`runmad_drake.pipeline.solve_problem` with one attempt), and
judges each by the problem's acceptance (``Problem.accept_random_start``: the running
verdict, standing on flat feet):

* policy ``"first"``: the first start that converges to an accepted solution is kept and
  the others are stopped at once (their worker processes are restarted: a solve cannot be
  interrupted inside a process, and no process is left behind);
* policy ``"best"``: every start of the round runs to its end; the accepted one with the
  lowest objective is kept.

If none of a round is accepted the next K seeds follow, up to ``attempts`` seeds in all;
then the kept start is chosen as the sequential multi-start chooses
(:func:`~runmad_drake.pipeline.choose_attempt`). The kept result is the one its seed gives
alone; ``result.problem["random_start"]`` records every start (seed, status, iterations,
wall time, objective, why it was rejected).
"""

from __future__ import annotations

import hashlib
import logging
import pickle
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from runmad_drake.constants import START_POLICIES
from runmad_drake.pipeline import JobSettings, choose_attempt, solve_problem
from runmad_drake.pipeline.multistart import judge_start
from runmad_drake.study.cluster import require_single_thread, stop_tasks

log = logging.getLogger(__name__)

#: ``solve_parallel_starts``' policies.
POLICIES = START_POLICIES
#: The problems a :class:`ProblemSpec` builds.
KINDS = ("standing", "running", "curved")


@dataclass(frozen=True)
class ProblemSpec:
    """What a worker needs to build a problem (the problem itself, a Drake program, is not
    sent between processes): its kind, settings, tracking data and the model's knee.

    Attributes:
        kind: ``"standing"``, ``"running"`` or ``"curved"``.
        settings: ``StandingSettings`` / ``RunningSettings`` / ``CurvedSettings`` or None
            (the defaults).
        data: the tracking data (running problems) or None (curved: the bundled data).
        knee: ``load_runmad``'s knee option.
    """

    kind: str
    settings: Any = None
    data: Any = None
    knee: str = "spline"

    def build(self):
        """The :class:`~runmad_drake.problems.base.Problem` (built once per process)."""
        if self.kind not in KINDS:
            raise ValueError(f"ProblemSpec.kind must be one of {KINDS}, got {self.kind!r}")
        key = hashlib.sha256(pickle.dumps(self)).hexdigest()
        if _BUILT.get("key") != key:
            _BUILT.clear()
            _BUILT.update(key=key, problem=self._build())
        return _BUILT["problem"]

    def _build(self):
        from runmad_drake.dynamics import RunmadDynamics
        from runmad_drake.model import load_runmad
        from runmad_drake.problems import build_curved, build_running, build_standing

        model = load_runmad(self.knee)
        dyn = RunmadDynamics(model)
        if self.kind == "standing":
            return build_standing(model, dyn, self.settings)
        if self.kind == "running":
            return build_running(model, dyn, self.data, self.settings)
        return build_curved(model, dyn, self.data, self.settings)


#: The last problem this process built (a worker solves several starts of one problem).
_BUILT: dict[str, Any] = {}


def start_settings(settings: JobSettings, seed: int) -> JobSettings:
    """One start of a multi-start: exactly as the sequential multi-start solves it."""
    return replace(
        settings, seed=int(seed), restart_when_stalled=False, random_attempts=1, progress=False
    )


def solve_start(spec: ProblemSpec, settings: JobSettings, seed: int, knee: str = "spline"):
    """Solve the start ``seed`` of ``spec`` (runs on a worker).

    Returns:
        ``(result, outcome)``: the :class:`~runmad_drake.io.results.Result` and
        ``{"seed", "status", "success", "accepted", "iterations", "wall_time_s",
        "objective", "constraint_violation", "rejected_because"}``.
    """
    require_single_thread("a random start")  # the problem built is per process
    problem = spec.build()
    result, sr = solve_problem(problem, start_settings(settings, seed), knee=knee)
    return result, judge_start(problem, seed, result, sr)


def _stopped_outcome(seed: int, wall_time_s: float, accepted_seed: int) -> dict:
    """The record of a start not waited for because another was accepted first (stopped,
    its process restarted; or ended unread)."""
    return {
        "seed": int(seed), "status": "stopped", "success": False, "accepted": False,
        "iterations": None, "wall_time_s": float(wall_time_s), "objective": None,
        "constraint_violation": None,
        "rejected_because": f"stopped: seed {accepted_seed} was accepted first",
    }  # fmt: skip


def solve_parallel_starts(
    client,
    spec: ProblemSpec,
    settings: JobSettings,
    starts: int,
    attempts: int,
    policy: str = "first",
    knee: str = "spline",
    on_start_done: Callable[[dict], None] | None = None,
):
    """Solve up to ``attempts`` random starts (seeds ``settings.seed …``), ``starts`` at a
    time on ``client``'s cluster (see the module docstring).

    Args:
        client: a ``distributed.Client`` (:func:`~runmad_drake.study.cluster.open_client`).
        spec: the problem.
        settings: the job (``init`` random; its ``seed`` is the first seed).
        starts: starts at a time (>= 1).
        attempts: seeds in all (>= 1).
        policy: ``"first"`` or ``"best"``.
        on_start_done: called with each finished start's outcome (e.g. to print it).

    Returns:
        ``(result, outcomes)``: the kept result (with ``problem["random_start"]``: every
        finished start's outcome, then the starts stopped, status ``"stopped"``, wall time
        [s] until they were stopped) and every finished start's outcome in the order they
        finished.
    """
    from distributed import as_completed

    if policy not in POLICIES:
        raise ValueError(f"policy must be one of {POLICIES}, got {policy!r}")
    if starts < 1 or attempts < 1:
        raise ValueError(f"starts and attempts must be >= 1, got {starts}, {attempts}")
    seeds = [settings.seed + k for k in range(attempts)]
    settings = replace(settings, progress=False)  # a progress display stays in its process
    outcomes: list[dict] = []
    stopped: list[dict] = []  # the starts policy "first" stopped, for the record
    results: dict[int, Any] = {}
    for first in range(0, len(seeds), starts):
        round_seeds = seeds[first : first + starts]
        futures = [
            client.submit(solve_start, spec, settings, s, knee, key=f"start-{s}-{uuid.uuid4().hex}")
            for s in round_seeds
        ]
        t0 = t_stop = time.perf_counter()
        done = as_completed(futures)
        try:
            for future in done:
                result, outcome = future.result()
                outcomes.append(outcome)
                results[outcome["seed"]] = result
                if on_start_done is not None:
                    on_start_done(outcome)
                t_stop = time.perf_counter()
                if outcome["accepted"] and policy == "first":
                    break
        finally:
            busy = stop_tasks(client, futures)
            if busy:
                log.info("stopped the starts on %d worker(s)", len(busy))
        if any(o["accepted"] for o in outcomes):
            stopped += [_stopped_outcome(s, t_stop - t0, outcomes[-1]["seed"])
                        for s in round_seeds if s not in results]  # fmt: skip
            break
    accepted = [o for o in outcomes if o["accepted"]]
    if policy == "best" and accepted:
        keep = min(accepted, key=lambda o: o["objective"])
    else:
        keep = outcomes[choose_attempt(outcomes)]
    result = results[keep["seed"]]
    result.problem["random_start"] = {
        "seed": keep["seed"],
        "attempts": outcomes + stopped,
        "parallel_starts": int(starts),
        "policy": policy,
    }
    return result, outcomes
