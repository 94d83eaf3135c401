"""End-to-end jobs: build a problem, solve it, and write one output folder.

Output folder layout (stable; documented in the README):

====================  ======================================================
``result.npz``        the saved :class:`~runmad_drake.io.results.Result`
``kinematics.mot``    coordinates for OpenSim (degrees)
``states.sto``        activations, contraction states, muscle forces, speeds
``controls.sto``      excitations and arm torques
``grf.mot``           ground reaction forces per foot (ExternalLoads layout)
``external_loads.xml`` OpenSim ExternalLoads referencing ``grf.mot``
``summary.json``      status, iterations, wall time, objective terms, checks and the
                      running checks they fail (``check_failures``)
``figures/``          PNG + PDF plots
``animation.html``    self-contained 3D animation (meshcat)
====================  ======================================================
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from runmad_drake import __version__
from runmad_drake.constants import STANCE_THRESHOLD_BW
from runmad_drake.dynamics import layout
from runmad_drake.dynamics.analysis import contact_body_loads
from runmad_drake.io.atomic import atomic_write_text
from runmad_drake.io.results import Result, SolverInfo
from runmad_drake.model.paths import SDF_PATH, SIDECAR_PATH
from runmad_drake.problems.base import (
    DEFAULT_SOFT_START_MAX_ITER,
    DEFAULT_SOFT_START_MU_STRATEGY,
)
from runmad_drake.solvers import SolverOptions, solve
from runmad_drake.solvers.options import MU_STRATEGIES
from runmad_drake.transcription.initial_guess import guess_from_trajectory, random_guess


def model_hash(knee: str = "spline") -> str:
    """SHA-256 (first 16 hex digits) of the committed model files and the knee option."""
    h = hashlib.sha256()
    for p in (SDF_PATH, SIDECAR_PATH):
        h.update(Path(p).read_bytes())
    h.update(knee.encode())
    return h.hexdigest()[:16]


#: ``JobSettings.soft_start_weight`` / ``soft_start_rows`` / ``soft_start_max_iter`` /
#: ``soft_start_nodes`` / ``soft_start_mu_strategy`` / ``random_attempts`` value meaning
#: "the problem's own recipe" (``Problem.soft_start_*``, ``Problem.random_attempts``).
AUTO = "auto"


@dataclass
class JobSettings:
    """How to solve a problem.

    Attributes:
        solver: ``"ipopt-mumps"`` (default), ``"ipopt"`` or ``"snopt"``.
        init: ``"random"`` (every variable uniform within its bounds, independently per
            node: the paper's random initial guess), ``"random-smooth"`` (a random start
            with consistent kinematics, :func:`smooth_random_guess`; the same as
            ``"random"`` for a one-node problem), ``"data"`` (the problem's ``data_guess``:
            tracked data on the nodes) or a path to a saved result (``.npz``) to start
            from. Both random kinds are cold starts (soft first stage, multi-start).
        seed: random initial-guess seed.
        ground_feet: in a random guess, set each node's pelvis height so that its lowest
            contact point touches the ground (all other variables stay random). Without it,
            a random pelvis height puts the feet up to a metre into the ground, where the
            contact model's forces are thousands of body weights.
        max_iter: iteration limit (``None``: the problem's default).
        tol: IPOPT tolerance (``None``: the problem's default).
        progress: print one line per iteration.
        warm_barrier: when starting from a previous result, start IPOPT with a small
            barrier parameter and keep the start (``mu_init = 1e-4``,
            ``bound_push = bound_frac = 1e-6``, see :data:`WARM_START_IPOPT_OPTIONS`). With
            IPOPT's default ``mu_init = 0.1`` an interior-point solve first walks away from
            a good start; measured at N = 10 straight running: default 1500 iterations
            without convergence, warm barrier 302 iterations to Solve_Succeeded. Not for
            a standing result starting a running problem (that start is far from the
            solution; IPOPT's default barrier is used, see :func:`guess_from_static_pose`).
        restart_when_stalled: if IPOPT stops at ``max_iter`` at a feasible point, restart
            once from that iterate with the warm-start barrier options (measured at N = 10:
            a run stalled at objective 10.93 after 3000 iterations converged in 302 more).
        coarse_nodes: solve the problem at this many intervals first (from the requested
            start), then warm-start the full problem from that solution (phase-resampled;
            warm-start barrier options). Needs a problem with ``rebuild``; ignored when
            the problem has no more intervals than this.
        soft_start_weight: for a start far from any solution -- a *random* start, or a
            static (standing) result starting a running problem -- of a trajectory problem
            (one with ``rebuild``), first solve a copy whose multibody rows are a quadratic
            penalty of this weight [1 / BW²] instead of equalities
            (:func:`~runmad_drake.transcription.soft_dynamics.soften_multibody_rows`, at
            most ``soft_start_max_iter`` iterations), then the problem itself from that
            solution (warm-start barrier). ``"auto"`` (default): the problem's
            ``soft_start_weight`` (straight running 100, curved running 10); ``None``
            switches the stage off.
        soft_start_max_iter: iteration limit of that first stage (an integer >= 1, at
            most ``max_iter``); ``"auto"`` (default): the problem's ``soft_start_max_iter``
            (straight running 400, curved running 1100).
        soft_start_nodes: solve that first stage at this many intervals (an integer
            >= 2; the exact problem then starts from its solution, phase-resampled); None:
            at the problem's own N; ``"auto"`` (default): the problem's
            ``soft_start_node_fraction`` of its N (straight running 1, curved running
            1/2).
        soft_start_rows: ``"joints"`` (the 27 joint rows; the pelvis rows stay exact) or
            ``"all"`` (all 33 multibody rows) are softened; ``"auto"`` (default): the
            problem's ``soft_start_rows`` (straight running joints, curved running all).
        soft_start_mu_strategy: IPOPT's barrier update (``mu_strategy``) in that first
            stage, ``"monotone"`` or ``"adaptive"`` (it wins over a ``mu_strategy`` in
            ``options`` there); ``"auto"`` (default): a ``mu_strategy`` given in
            ``options`` or ``first_stage_options``, else the problem's
            ``soft_start_mu_strategy`` (straight running adaptive, curved running
            monotone), for random and static starts alike. The exact stage uses
            ``options``' (IPOPT's default: monotone). Not used by SNOPT.
        random_attempts: a random start (``init`` in :data:`RANDOM_INITS`, no initial
            result) tries
            the seeds ``seed, seed + 1, …`` up to this many times: it stops at the first
            solve that converges and that the problem accepts
            (``Problem.accept_random_start``, standing: both feet flat), else keeps the
            converged attempt with the lowest objective (else the one with the smallest
            constraint violation). Each attempt runs without ``restart_when_stalled`` (the
            next seed replaces the restart); the reported iterations and times are those
            of all attempts together, the seeds and outcomes are in
            ``details["random_attempts"]``. An integer >= 1 or ``"auto"`` (default): the
            problem's ``random_attempts`` (standing 8; straight and curved running 2,
            accepted when the cycle passes the running-gait checks,
            :func:`~runmad_drake.problems.base.is_running_gait`).
        processes: processes evaluating the dynamics' node passes (this one and
            ``processes - 1`` workers, see
            :meth:`~runmad_drake.dynamics.residual.RunmadDynamics.set_processes`); same
            result as serial. ``None``: :func:`processes_for` (1 on the default symbolic
            multibody path; :func:`default_processes` on the Drake AutoDiff path for
            problems with at least :data:`MIN_PARALLEL_NODES` nodes).
        first_stage_options: :class:`~runmad_drake.solvers.SolverOptions` fields for the
            first stages (coarse N, soft dynamics; default
            :data:`FIRST_STAGE_IPOPT_OPTIONS`); ``options`` given by the user win.
            Empty: first stages use the job's options.
        options: further :class:`~runmad_drake.solvers.SolverOptions` fields.
    """

    solver: str = "ipopt-mumps"
    init: str = "random"
    seed: int = 0
    max_iter: int | None = None
    tol: float | None = None
    progress: bool = True
    ground_feet: bool = True
    warm_barrier: bool = True
    restart_when_stalled: bool = True
    coarse_nodes: int | None = None
    soft_start_weight: float | str | None = AUTO
    soft_start_max_iter: int | str = AUTO
    soft_start_rows: str = AUTO
    soft_start_nodes: int | str | None = AUTO
    soft_start_mu_strategy: str = AUTO
    random_attempts: int | str = AUTO
    processes: int | None = None
    first_stage_options: dict[str, Any] = field(
        default_factory=lambda: copy.deepcopy(FIRST_STAGE_IPOPT_OPTIONS)
    )
    options: dict[str, Any] = field(default_factory=dict)


#: IPOPT settings of first stages (coarse N, soft dynamics): also stop at IPOPT's
#: *acceptable* level, set up as a stall detector -- for 25 iterations in a row the
#: objective changes by less than 1e-5 (relative), the constraint violation is below
#: 1e-3 and complementarity below IPOPT's default 1e-2; the overall scaled error is not
#: checked (``acceptable_tol = 100``), because with the limited-memory Hessian the dual
#: infeasibility stays at 1-20 in stalled phases. A first stage only starts the next one:
#: measured on straight running from a random guess at N = 25, the exact stage sat within
#: 0.5 % of its final objective for 2800 of its 3843 iterations.
FIRST_STAGE_IPOPT_OPTIONS: dict[str, Any] = {
    "acceptable_tol": 1e2,
    "acceptable_iter": 25,
    "acceptable_constr_viol_tol": 1e-3,
    "extra": {"acceptable_obj_change_tol": 1e-5},
}

#: ``JobSettings.init`` values of a random (cold) start.
RANDOM_INITS = ("random", "random-smooth")
#: ``JobSettings.init`` values that name a kind of start (anything else is a saved result).
NAMED_INITS = RANDOM_INITS + ("data",)

#: IPOPT options for a warm start from a previous result (see ``JobSettings.warm_barrier``).
WARM_START_IPOPT_OPTIONS = {"mu_init": 1e-4, "bound_push": 1e-6, "bound_frac": 1e-6}
#: IPOPT options for a start from the tracking data (``init="data"``): measured at N = 10
#: straight running, 822 iterations to Solve_Succeeded (objective 8.61) versus no
#: convergence in 3000 iterations with IPOPT's default ``mu_init = 0.1``.
DATA_START_IPOPT_OPTIONS = {"mu_init": 1e-3, "bound_push": 1e-6, "bound_frac": 1e-6}


def initial_guess(problem, settings: JobSettings, initial_result: Result | None = None):
    """Decision vector to start from: random within bounds, or a result resampled."""
    traj = problem.traj
    z0 = random_guess(problem.prog, seed=settings.seed)
    if traj.duration_pin is not None:
        # a pinned duration starts at its value, not at a random point of its bounds
        z0[traj.var_index(np.array([traj.duration]))] = traj.fixed_duration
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
        # neutral controls, as the toolbox does for its random initial guesses
        z0[traj.var_index(traj.u)] = 0.0
        if settings.init == "random-smooth" and traj.n_nodes > 1:
            smooth_random_guess(problem, z0, settings.seed, ground_feet=settings.ground_feet)
        elif settings.ground_feet:
            ground_random_guess(problem, z0)
        return z0
    if getattr(problem, "curve", None) is not None:
        # curved running: resample by phase and re-place the pelvis on this circle
        from runmad_drake.problems.curved import guess_from_result

        return guess_from_result(problem, initial_result, base=z0)
    if is_static_start(problem, initial_result):
        return guess_from_static_pose(problem, initial_result, base=z0)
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


def guess_from_static_pose(problem, initial_result: Result, base: np.ndarray) -> np.ndarray:
    """Running initial guess from a static pose (the standing result).

    Every node takes the pose, muscle states and controls of the static result, with the
    pelvis advancing at the prescribed speed (``tx, tz = v · t``, ``ṫx, ṫz = v``) so that
    the kinematic rows and the shifted periodicity hold from the start; the duration is the
    tracking data's (or the fixed one, or the middle of its bounds). Other variables keep
    ``base``.

    Returns:
        ``(num_vars,)``.
    """
    traj = problem.traj
    names = problem.dynamics.dof_names
    T = traj.fixed_duration
    if T is None:
        data_T = getattr(problem.data, "duration", None)
        lo, hi = problem.settings.duration_bounds
        T = float(np.clip(data_T, lo, hi)) if data_T else 0.5 * (lo + hi)
    n = traj.n_nodes
    phase = np.arange(n) / (n - 1)
    x = np.repeat(initial_result.x[:1], n, axis=0)
    u = np.repeat(initial_result.u[:1], n, axis=0)
    for name, v in zip(("pelvis_tx", "pelvis_tz"), problem.speed, strict=True):
        j = names.index(name)
        x[:, layout.Q_OFFSET + j] = v * T * phase
        x[:, layout.QDOT_OFFSET + j] = v
    return guess_from_trajectory(traj, x, u, duration=T, base=base)


def smooth_random_guess(
    problem, z: np.ndarray, seed: int, ground_feet: bool = True, harmonics: int | None = None
) -> None:
    """Make the states of a random guess ``z`` (in place) a random start with consistent
    kinematics (``JobSettings.init = "random-smooth"``; backward Euler only).

    * A free duration (not pinned) is drawn anew, uniform within its bounds and, for
      straight running, short enough that the pelvis stays within its position bounds
      (``v T`` ≤ the end node's bound); a fixed or pinned duration is kept.
    * Every state but the pelvis translations and rotation is a random smooth periodic
      signal within its bounds
      (:func:`~runmad_drake.transcription.initial_guess.smooth_periodic_signals`, generator
      seeded by ``(seed, 1)``), the coordinates' amplitudes capped so that their
      difference quotients stay within the velocity bounds.
    * The pelvis follows the problem's path at its speed (straight running: ``(tx, tz) =
      v t``, heading 0; curved running: on its circle,
      :func:`~runmad_drake.problems.curved.place_on_path`); its rotation is the path's
      heading plus such a signal within what the bounds leave.
    * With ``ground_feet`` each node's pelvis height puts its lowest contact point 1 mm
      into the ground (:func:`ground_random_guess`).
    * The velocities are the backward-Euler differences of the coordinates, node 0's from
      the periodicity. So the periodicity (or the curve constraint) and the kinematic rows
      hold, except where a rate had to be clipped to its bounds: the pelvis height's, set
      by the grounding, can be steeper than the signals.

    Controls keep their values in ``z``. A one-node problem is left unchanged.

    Args:
        problem: a running problem (``speed`` set) or any trajectory problem.
        z: ``(num_vars,)`` decision vector, edited in place.
        seed: the random start's seed.
        ground_feet: ground each node as :func:`ground_random_guess` does.
        harmonics: harmonics per signal (None: ``SMOOTH_HARMONICS``).

    Raises:
        ValueError: for a trajectory whose scheme is not ``"backward_euler"``.
    """
    from runmad_drake.transcription.initial_guess import (
        SMOOTH_HARMONICS,
        periodic_backward_euler_rates,
        smooth_periodic_signals,
        variable_bounds,
    )

    traj, dyn = problem.traj, problem.dynamics
    n = traj.n_nodes
    if n < 2:
        return
    if traj.scheme != "backward_euler":
        raise ValueError(
            f"init 'random-smooth' needs the backward_euler scheme (got {traj.scheme!r})"
        )
    harmonics = SMOOTH_HARMONICS if harmonics is None else harmonics
    lo, hi = variable_bounds(problem.prog)
    xi = traj.var_index(traj.x)
    x_lo, x_hi = lo[xi].max(axis=0), hi[xi].min(axis=0)
    rng = np.random.default_rng([seed, 1])
    names = dyn.dof_names
    i_rot, i_tx, i_tz = (names.index(c) for c in ("pelvis_rotation", "pelvis_tx", "pelvis_tz"))
    curved = getattr(problem, "curve", None) is not None
    speed = problem.speed or (0.0, 0.0)
    if traj.duration is not None and traj.duration_pin is None:
        i_T = problem.prog.FindDecisionVariableIndex(traj.duration)
        t_lo, t_hi = float(lo[i_T]), float(hi[i_T])
        if not curved:  # tx, tz start at 0 and end at v T
            for i, v in ((i_tx, speed[0]), (i_tz, speed[1])):
                end = xi[-1, layout.Q_OFFSET + i]
                if v > 0:
                    t_hi = min(t_hi, hi[end] / v)
                elif v < 0:
                    t_hi = min(t_hi, lo[end] / v)
        z[i_T] = t_lo + max(t_hi - t_lo, 0.0) * rng.random()
    T = traj.duration_value(z)
    h = T / traj.n_intervals
    rate_lo, rate_hi = x_lo[layout.QDOT], x_hi[layout.QDOT]
    max_step = np.full(layout.N_STATES, np.inf)
    max_step[layout.Q] = np.minimum(-rate_lo, rate_hi) * h
    x = smooth_periodic_signals(rng, x_lo, x_hi, n, harmonics, max_step=max_step)
    q = x[:, layout.Q]
    if curved:
        from runmad_drake.problems.curved import path_rates, place_on_path

        place_on_path(problem, q, np.zeros(n), problem.theta(T), T)
        heading = q[:, i_rot].copy()
    else:
        phase = np.arange(n) / (n - 1)
        q[:, i_tx] = speed[0] * T * phase
        q[:, i_tz] = speed[1] * T * phase
        heading = np.zeros(n)
    j_rot = layout.Q_OFFSET + i_rot
    rot_lo = float(np.max(x_lo[j_rot] - heading))
    rot_hi = float(np.min(x_hi[j_rot] - heading))
    if rot_lo > rot_hi:  # bounds narrower than the heading's sweep: the heading, clipped
        rot_lo = rot_hi = 0.0
    rot_step = max(max_step[j_rot] - float(np.abs(np.diff(heading)).max()), 0.0)
    relative = smooth_periodic_signals(
        rng, np.array([rot_lo]), np.array([rot_hi]), n, harmonics, max_step=rot_step
    )[:, 0]
    q[:, i_rot] = np.clip(heading + relative, x_lo[j_rot], x_hi[j_rot])
    xz = traj.var_index(traj.x[:, layout.Q])
    z[xz] = q
    if ground_feet:
        ground_random_guess(problem, z)
        q = z[xz]
    qd = path_rates(problem, q, T) if curved else periodic_backward_euler_rates(q, T)
    x[:, layout.Q] = q
    x[:, layout.QDOT] = np.clip(qd, rate_lo, rate_hi)
    z[xi] = x


def ground_random_guess(problem, z: np.ndarray, penetration: float = 1e-3) -> None:
    """Set each node's pelvis height in ``z`` (in place) so that the lowest contact point is
    ``penetration`` [m] below the ground, clipped to the pelvis-height bounds."""
    from runmad_drake.transcription.initial_guess import variable_bounds

    traj, dyn = problem.traj, problem.dynamics
    i_ty = dyn.dof_names.index("pelvis_ty")
    idx = traj.var_index(traj.x[:, layout.Q_OFFSET + i_ty])
    lo, hi = variable_bounds(problem.prog)
    xi = traj.var_index(traj.x)
    for k in range(traj.n_nodes):
        q = z[xi[k, layout.Q]].copy()
        q[i_ty] = 0.0
        lowest = dyn.contact_kinematics(q, np.zeros_like(q)).p[:, 1].min()
        z[idx[k]] = np.clip(-lowest - penetration, lo[idx[k]], hi[idx[k]])


#: Fewest nodes for which ``JobSettings.processes = None`` starts worker processes.
MIN_PARALLEL_NODES = 10


#: Fewest CPUs for which ``JobSettings.processes = None`` uses a worker process.
MIN_PARALLEL_CPUS = 4


def default_processes() -> int:
    """Processes for the dynamics evaluation when ``JobSettings.processes`` is None: 2 on
    a machine with at least :data:`MIN_PARALLEL_CPUS` CPUs, else 1.

    Measured on 2 CPUs (``profile_N50.md``, straight running N = 50): 0.41 s/iteration
    with 1 or 2 processes alike -- the second CPU is used either by OpenBLAS's threads in
    the MUMPS factorisation or by the worker, not both. With more CPUs both can run. More
    than 2 processes do not pay: the node passes are about a third of an iteration."""
    return 2 if (os.cpu_count() or 1) >= MIN_PARALLEL_CPUS else 1


def solve_problem(
    problem,
    settings: JobSettings | None = None,
    initial_result: Result | None = None,
    knee: str = "spline",
) -> tuple[Result, Any]:
    """Solve ``problem`` and package the solution as a :class:`Result`.

    Returns:
        ``(result, solve_result)``.
    """
    settings = settings or JobSettings()
    attempts = random_attempts(problem, settings)
    processes = processes_for(problem, settings)
    dynamics = problem.dynamics
    before = dynamics.processes
    dynamics.set_processes(processes)
    try:
        settings = replace(settings, processes=processes)
        if attempts > 1 and initial_result is None and settings.init in RANDOM_INITS:
            return _random_attempts(problem, settings, attempts, knee)
        return _solve_stages(problem, settings, initial_result, knee)
    finally:
        dynamics.set_processes(before)


def random_attempts(problem, settings: JobSettings) -> int:
    """``settings.random_attempts`` with ``"auto"`` resolved to the problem's
    ``random_attempts`` (1 if it has none).

    Raises:
        ValueError: naming the field, unless an integer >= 1 or ``"auto"``.
    """
    n = settings.random_attempts
    if n == AUTO:
        return int(getattr(problem, "random_attempts", 1))
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(
            f"JobSettings.random_attempts must be an integer >= 1 or 'auto' (got {n!r})"
        )
    return n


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


def _random_attempts(problem, settings: JobSettings, attempts: int, knee: str):
    """:func:`solve_problem` for a random start with several seeds (see
    ``JobSettings.random_attempts``)."""
    accept = getattr(problem, "accept_random_start", None)
    runs, outcomes = [], []
    for k in range(attempts):
        # random_attempts=1: the stages' own solves (soft, coarse) are single starts
        trial = replace(
            settings, seed=settings.seed + k, restart_when_stalled=False, random_attempts=1
        )
        result, sr = _solve_stages(problem, trial, None, knee)
        ok = bool(sr.success)
        accepted = ok and (accept is None or bool(accept(problem, result)))
        runs.append(sr)
        outcomes.append(
            {
                "seed": trial.seed,
                "status": str(sr.status),
                "success": ok,
                "accepted": accepted,
                "iterations": int(sr.iterations),
                "wall_time_s": float(sr.wall_time_s),
                "objective": float(sr.objective),
                "constraint_violation": float(sr.constraint_violation),
            }
        )
        if accepted or sr.status == "interrupted":  # Ctrl-C ends the multi-start too
            break
        if settings.progress and k + 1 < attempts:
            why = (
                "the problem's check rejected it (Problem.accept_random_start)"
                if ok
                else "it did not converge"
            )
            print(
                f"{problem.name}: random start from seed {trial.seed}: {sr.status}, but {why}; "
                f"trying seed {trial.seed + 1}",
                flush=True,
            )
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


def processes_for(problem, settings: JobSettings) -> int:
    """Processes that :func:`solve_problem` evaluates ``problem``'s dynamics with:
    ``settings.processes``, or if None :func:`default_processes` for problems with at
    least :data:`MIN_PARALLEL_NODES` nodes evaluated by the Drake AutoDiff path (else 1: a
    worker's ~0.5 s start-up costs more than it saves, and the default symbolic path
    evaluates 50 nodes in ≈ 10 ms, less than sending them to a worker); 1 for dynamics
    whose model cannot be loaded by a worker."""
    processes = settings.processes
    if processes is None:
        big = problem.traj.n_nodes >= MIN_PARALLEL_NODES
        slow = getattr(problem.dynamics, "multibody", "drake") == "drake"
        processes = default_processes() if big and slow else 1
    if int(processes) != processes or processes < 1:
        raise ValueError(f"JobSettings.processes must be an integer >= 1, got {processes}")
    if processes > 1:
        from runmad_drake.dynamics.parallel import worker_loadable

        if not worker_loadable(problem.dynamics.model):
            return 1
    return int(processes)


def _solve_stages(
    problem, settings: JobSettings, initial_result: Result | None, knee: str
) -> tuple[Result, Any]:
    """:func:`solve_problem` with the worker processes set up."""
    coarse = settings.coarse_nodes
    if coarse is not None and problem.rebuild is not None and problem.traj.n_intervals > coarse:
        if coarse < 2:
            raise ValueError(f"JobSettings.coarse_nodes must be >= 2, got {coarse}")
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
        from runmad_drake.transcription.soft_dynamics import soften_multibody_rows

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
        reserved = sorted(set(own) & _RECIPE_OPTION_KEYS)
        if reserved:
            raise ValueError(
                f"Problem.soft_start_solver_options must not set {reserved}: the soft-start "
                "recipe sets them (soft_start_max_iter, soft_start_mu_strategy)"
            )
        if own:  # the problem's own soft-stage options; the job's options win
            first = replace(first, options={**own, **first.options})
        info = {"weight": float(soft), "rows": rows, "n_intervals": int(n_soft)}
        if first.options.get("eliminate_velocities"):
            # The stage starts from the far guess: substituting its velocities would
            # replace them by difference quotients of its coordinates (of a random guess:
            # up to ~100 rad/s against bounds of 30). A design choice, not a measured gain
            # (random_starts.md, session 17): only the warm-started stage after it
            # substitutes.
            first = replace(first, options={**first.options, "eliminate_velocities": False})
            info["eliminate_velocities"] = False
        if settings.solver != "snopt":
            if own:  # the field values the stage runs with
                info["solver_options"] = {key: first.options[key] for key in own}
            mu = _soft_stage_mu_strategy(settings, first.options, recipe)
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
    progress = True if settings.progress else None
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


class SoftStartRecipe(NamedTuple):
    """The soft first stage of a cold start (:func:`soft_start_recipe`)."""

    #: penalty weight [1 / BW²], or None: no soft stage
    weight: float | None
    #: softened multibody rows, ``"joints"`` or ``"all"``
    rows: str
    #: iteration limit (the recipe's, at most the job's ``max_iter``)
    max_iter: int
    #: intervals N of the soft stage's problem
    n_intervals: int
    #: IPOPT ``mu_strategy`` of the soft stage, ``"monotone"`` or ``"adaptive"``
    mu_strategy: str = DEFAULT_SOFT_START_MU_STRATEGY


def soft_start_recipe(problem, settings: JobSettings) -> SoftStartRecipe:
    """The soft first stage for ``problem``: ``settings``' values, ``"auto"`` resolved to
    the problem's own (``Problem.soft_start_weight``, ``soft_start_rows``,
    ``soft_start_max_iter``, ``soft_start_node_fraction``, ``soft_start_mu_strategy``).

    Raises:
        ValueError: naming the field, for a weight that is not a number > 0, ``"auto"`` or
            None, rows other than ``"joints"``, ``"all"``, ``"auto"``, an iteration limit
            that is not an integer >= 1 or ``"auto"``, a node count that is not an
            integer >= 2, ``"auto"`` or None, or a barrier update other than
            ``"monotone"``, ``"adaptive"``, ``"auto"``.
    """
    weight, rows = settings.soft_start_weight, settings.soft_start_rows
    iterations = settings.soft_start_max_iter
    if iterations == AUTO:
        iterations = getattr(problem, "soft_start_max_iter", DEFAULT_SOFT_START_MAX_ITER)
    elif isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise ValueError(
            "JobSettings.soft_start_max_iter must be an integer >= 1 or 'auto' "
            f"(got {iterations!r})"
        )
    if settings.max_iter is not None:
        iterations = min(iterations, int(settings.max_iter))
    n_own = problem.traj.n_intervals
    nodes = settings.soft_start_nodes
    if nodes == AUTO:
        fraction = getattr(problem, "soft_start_node_fraction", 1.0)
        nodes = min(n_own, max(2, round(fraction * n_own)))
    elif nodes is None:
        nodes = n_own
    elif isinstance(nodes, bool) or not isinstance(nodes, int) or nodes < 2:
        raise ValueError(
            f"JobSettings.soft_start_nodes must be an integer >= 2, 'auto' or None (got {nodes!r})"
        )
    if weight == AUTO:
        weight = getattr(problem, "soft_start_weight", None)
    elif weight is not None:
        ok = isinstance(weight, int | float) and not isinstance(weight, bool)
        if not (ok and math.isfinite(weight) and weight > 0):
            raise ValueError(
                "JobSettings.soft_start_weight must be a number > 0 [1/BW²], 'auto' or None "
                f"(got {weight!r})"
            )
    if rows == AUTO:
        rows = getattr(problem, "soft_start_rows", "joints")
    if rows not in ("joints", "all"):
        raise ValueError(
            f"JobSettings.soft_start_rows must be 'joints', 'all' or 'auto' (got {rows!r})"
        )
    mu_strategy = settings.soft_start_mu_strategy
    if mu_strategy == AUTO:
        mu_strategy = getattr(problem, "soft_start_mu_strategy", DEFAULT_SOFT_START_MU_STRATEGY)
    if mu_strategy not in MU_STRATEGIES:
        raise ValueError(
            "JobSettings.soft_start_mu_strategy must be 'monotone', 'adaptive' or 'auto' "
            f"(got {mu_strategy!r})"
        )
    return SoftStartRecipe(
        None if weight is None else float(weight), rows, int(iterations), int(nodes), mu_strategy
    )


def _soft_stage_mu_strategy(settings: JobSettings, options: dict, recipe: SoftStartRecipe) -> str:
    """IPOPT ``mu_strategy`` of a soft first stage whose merged options are ``options``:
    an explicit ``JobSettings.soft_start_mu_strategy``; else one the user set (``options``'
    ``extra`` first, as IPOPT receives it, then the field); else the recipe's, for a random
    start and a start from a static result alike (measured on straight running from the
    standing result at N = 50, ``random_starts.md``, session 11: with the adaptive soft
    stage a running gait, objective 6.20; with the monotone one a non-running optimum)."""
    if settings.soft_start_mu_strategy != AUTO:
        return recipe.mu_strategy
    user = (options.get("extra") or {}).get("mu_strategy", options.get("mu_strategy"))
    if user is not None:
        return str(user)
    return recipe.mu_strategy


#: Option keys a problem's ``soft_start_solver_options`` may not set: the soft-start recipe
#: sets the stage's iteration limit and barrier update itself, and ``extra`` is the job's.
_RECIPE_OPTION_KEYS = frozenset({"max_iter", "mu_strategy", "extra"})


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
    _, sr1 = solve_problem(first_problem, first_settings, initial_result, knee)
    first = package_result(first_problem, sr1, knee=knee)
    if sr1.status == "interrupted":  # Ctrl-C: stop here with the first stage's iterate
        sr1.details = {**(sr1.details or {}), label: {**info, "status": sr1.status}}
        return first, sr1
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


#: ``SolveResult.details`` entries that are totals over a solve (summed over stages).
_SUMMED_DETAILS = ("eval_time_s", "jacobian_time_s", "num_evaluations", "num_jacobian_evaluations")
#: ``details`` keys under which :func:`_two_stages` records a first stage.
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
    n = traj.n_nodes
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
    problem_dict = {"name": problem.name, "n_intervals": traj.n_intervals, "scheme": traj.scheme}
    problem_dict["settings"] = _jsonable_settings(settings)
    problem_dict["speed_xz"] = list(speed)
    attempts = (sr.details or {}).get("random_attempts")
    if attempts:  # a multi-start random start: which seed this is, and what the others did
        problem_dict["random_start"] = {"seed": sr.details["seed"], "attempts": attempts}
    radius = getattr(problem, "radius", None)  # curved problems: circle about the origin
    if radius is not None and math.isfinite(radius):
        problem_dict["radius"] = float(radius)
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
        # a curved cycle ends rotated by θ, not shifted: not periodic in the Result's sense
        periodic=traj.n_intervals > 0 and not problem.name.startswith("curved"),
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


def physical_checks(result: Result, model, dynamics) -> dict[str, Any]:
    """Physics of a solution: GRF vs body weight, pelvis speed, stance phases, symmetry.

    Returns a JSON-serialisable dict (used in ``summary.json`` and by tests).
    """
    from runmad_drake.io.export import ground_reactions

    q, qd = result.x[:, layout.Q], result.x[:, layout.QDOT]
    gr = ground_reactions(dynamics, q, qd)
    out: dict[str, Any] = {}
    fy = gr["grf_bw"][:, [1, 4]]
    if result.n_nodes == 1:
        out["vertical_grf_bw"] = float(fy.sum())
        out["load_split_bw"] = contact_body_loads(dynamics, q[0], qd[0])
        names = model.dof_names
        pairs = [(n, n[:-2] + "_l") for n in names if n.endswith("_r")]
        out["max_left_right_difference_deg"] = float(
            max(abs(np.rad2deg(q[0, names.index(a)] - q[0, names.index(b)])) for a, b in pairs)
        )
        out["pelvis_height_m"] = float(q[0, names.index("pelvis_ty")])
        return out
    # running: mean vertical GRF over the cycle (the N distinct nodes), speed, stance
    N = result.n_nodes - 1
    out["mean_vertical_grf_bw"] = float(fy[:N].sum(axis=1).mean())
    i_tx = model.dof_names.index("pelvis_tx")
    i_tz = model.dof_names.index("pelvis_tz")
    dist = np.hypot(q[-1, i_tx] - q[0, i_tx], q[-1, i_tz] - q[0, i_tz])
    out["mean_pelvis_speed_m_s"] = float(dist / result.duration)
    stance = fy[:N] > STANCE_THRESHOLD_BW
    out["stance_fraction"] = {"r": float(stance[:, 0].mean()), "l": float(stance[:, 1].mean())}
    out["duration_s"] = float(result.duration)
    return out


#: Limits of :func:`running_check_failures`: mean vertical GRF 1 BW ± 2 % (the issue's
#: check at N = 50) and each foot's stance fraction (the issue's "roughly 25–40 %").
RUNNING_GRF_TOLERANCE_BW = 0.02
RUNNING_STANCE_RANGE = (0.2, 0.45)


def running_check_failures(checks: dict[str, Any]) -> list[str]:
    """Which running-gait checks a cycle's :func:`physical_checks` fail, as sentences
    (empty: a running gait; also empty for a static result, which has no such checks).

    Converged solutions of the transcribed problem can be something else than running
    (measured: floating at 0.19 BW, hopping on one leg, a foot on the ground 80 % of the
    cycle); IPOPT cannot tell, these checks do.
    """
    if "stance_fraction" not in checks:
        return []
    out = []
    grf = checks["mean_vertical_grf_bw"]
    if abs(grf - 1.0) > RUNNING_GRF_TOLERANCE_BW:
        out.append(
            f"mean vertical GRF {grf:.3f} BW is not within 1 ± {RUNNING_GRF_TOLERANCE_BW} BW"
        )
    lo, hi = RUNNING_STANCE_RANGE
    for foot, fraction in checks["stance_fraction"].items():
        if not lo <= fraction <= hi:
            out.append(
                f"stance of the {'right' if foot == 'r' else 'left'} foot {100 * fraction:.0f} %"
                f" of the cycle is not within {100 * lo:.0f}–{100 * hi:.0f} %"
            )
    return out


def tracking_quality(result: Result, model, dynamics, data) -> dict[str, Any]:
    """How well a running result tracks ``data``: per tracked angle the RMS difference to
    the measured mean [deg], per GRF component [% BW], and the fraction of samples within
    ±1 SD (angles and GRFs separately). Evaluated at the ``N`` distinct nodes against the
    data resampled to them (periodically). JSON-serialisable."""
    from runmad_drake.data.names import GRF_NAMES
    from runmad_drake.io.export import ground_reactions

    N = result.n_nodes - 1
    rs = data.resample(N)
    q, qd = result.x[:N, layout.Q], result.x[:N, layout.QDOT]
    out: dict[str, Any] = {"angles_rms_deg": {}, "grf_rms_percent_bw": {}}
    inside_a, inside_g = [], []
    for j, name in enumerate(model.dof_names):
        if ("angle", name) not in rs:
            continue
        v = rs[("angle", name)]
        err = q[:, j] - v.mean
        out["angles_rms_deg"][name] = float(np.rad2deg(np.sqrt(np.mean(err**2))))
        inside_a.append(np.abs(err) <= np.sqrt(v.var))
    grf = ground_reactions(dynamics, q, qd)["grf_bw"]
    for j, name in enumerate(GRF_NAMES):
        if ("GRF", name) not in rs:
            continue
        v = rs[("GRF", name)]
        err = grf[:, j] - v.mean
        out["grf_rms_percent_bw"][name] = float(100 * np.sqrt(np.mean(err**2)))
        inside_g.append(np.abs(err) <= np.sqrt(v.var))
    out["angles_within_1sd"] = float(np.mean(inside_a)) if inside_a else None
    out["grf_within_1sd"] = float(np.mean(inside_g)) if inside_g else None
    return out


def write_outputs(
    result: Result,
    model,
    dynamics,
    out_dir: str | Path,
    *,
    figures: bool = True,
    animation: bool = True,
    tracking=None,
    extra_summary: dict | None = None,
) -> Path:
    """Write the output folder of one solve (see the module docstring for the layout).

    The result is saved first (atomically; a failed solve never replaces a successful
    ``result.npz``: it goes to ``result.failed.npz``), then the exports.
    """
    from runmad_drake.io.export import export_opensim, ground_reactions

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    saved = result.save(out / "result.npz")
    export_opensim(result, model, dynamics, out)
    q = result.x[:, layout.Q]
    grf_bw = ground_reactions(dynamics, q, result.x[:, layout.QDOT])["grf_bw"]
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
    summary["check_failures"] = running_check_failures(summary["checks"])
    if "random_start" in result.problem:  # a multi-start: the seeds tried and their outcomes
        summary["random_start"] = result.problem["random_start"]
    if tracking is not None and result.n_nodes > 1 and result.problem.get("name") == "running":
        summary["tracking"] = tracking_quality(result, model, dynamics, tracking)
    moments = None
    comparison = None
    if result.n_nodes > 1:
        from runmad_drake.dynamics.analysis import joint_moments
        from runmad_drake.transcription.clearance import min_leg_distance

        moments = joint_moments(model, result.x, result.u).total
        legs = min_leg_distance(model, q[:-1])
        summary["min_leg_distance_m"] = {
            "min": legs["min"],
            "node": legs["node"],
            "pair": list(legs["pair"]),
        }
        if str(result.problem.get("name", "")).startswith("curved"):
            # the paper's Fig. S2: against the *measured curved* running (moments, pelvis)
            from runmad_drake.data.tracking import load_bundled
            from runmad_drake.dynamics.comparison import comparison_series, summarize_comparison

            measured = load_bundled("curved")
            series = comparison_series(result, model, measured, moments=moments)
            comparison = (series, measured, summarize_comparison(series))
            summary["measured_curved_comparison"] = comparison[2]
    if extra_summary:
        summary.update(extra_summary)
    if figures:
        from runmad_drake.viz.plots import figures_for_result, save_figure

        figs = figures_for_result(
            result,
            tracking=tracking,
            muscle_names=model.muscle_names,
            grf=grf_bw,
            moments=moments,
            circle=(result.problem["radius"], (0.0, 0.0)) if "radius" in result.problem else None,
        )
        if result.n_nodes > 1:
            from runmad_drake.viz.clearance import worst_frame_figure

            figs["leg_clearance_worst_frame"] = worst_frame_figure(model, result)
        if comparison is not None:
            from runmad_drake.viz.comparison import comparison_figures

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
        from runmad_drake.viz.meshcat_playback import export_html

        t, qa, gr = result.time, q, grf_bw
        if result.n_nodes == 1:  # a static pose: show it for one second
            t, qa, gr = np.array([0.0, 1.0]), np.repeat(q, 2, 0), np.repeat(gr, 2, 0)
        export_html(model, t, qa, out / "animation.html", grf=gr)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1, default=float) + "\n")
    return out
