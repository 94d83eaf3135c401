"""Pieces shared by all problems: the :class:`Problem` record and effort weights."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from runmad_drake.transcription import bounds as bounds_mod
from runmad_drake.transcription.collocation import Trajectory

#: Iteration limit of a soft first stage (``JobSettings.soft_start_weight``) for a
#: problem that does not set its own (``Problem.soft_start_max_iter``).
DEFAULT_SOFT_START_MAX_ITER = 1500
#: IPOPT barrier update of a soft first stage for a problem that does not set its own
#: (``Problem.soft_start_mu_strategy``): IPOPT's default.
DEFAULT_SOFT_START_MU_STRATEGY = "monotone"
#: Random starts a running problem's random-start job tries (``Problem.random_attempts``):
#: the next seed when the first does not converge to a running gait. Measured from seeds
#: 0-5 / 0-3 (``benchmarks/results/seeds_session16.md``): 5 of 6 straight-running and 3 of
#: 4 curved-running starts pass the gait checks, and straight running's seed 0, the CLI's
#: default, hops on one leg; each attempt takes minutes at N = 50.
RUNNING_RANDOM_ATTEMPTS = 2


@dataclass
class Problem:
    """A transcribed problem: the program, its trajectory variables and cost bindings.

    Attributes:
        name: problem name.
        traj: the :class:`~runmad_drake.transcription.collocation.Trajectory`.
        dynamics: the implicit model.
        bounds: node bounds used.
        costs: ``{term name: [bindings]}`` (for the objective split).
        settings: the settings object.
        solver_defaults: solver options this problem is meant to be solved with.
        speed: prescribed pelvis speed ``(v_x, v_z)`` [m/s] (running problems).
        data: the tracking data (running problems).
        data_guess: ``problem ↦ z0`` initial guess from the tracking data, or ``None``.
        rebuild: ``n_intervals ↦`` the same problem at another number of intervals (for
            coarse-to-fine solves, see ``JobSettings.coarse_nodes``), or ``None``.
        soft_start_weight: the soft first stage's penalty weight [1 / BW²] this problem is
            meant to be cold-started with (``JobSettings.soft_start_weight = "auto"``).
        soft_start_rows: the multibody rows that stage softens, ``"joints"`` or ``"all"``
            (``JobSettings.soft_start_rows = "auto"``).
        soft_start_max_iter: that stage's iteration limit
            (``JobSettings.soft_start_max_iter = "auto"``).
        soft_start_node_fraction: that stage's N as a fraction of the problem's
            (``JobSettings.soft_start_nodes = "auto"``; rounded, at least 2).
        soft_start_mu_strategy: IPOPT's barrier update in that stage, ``"monotone"`` or
            ``"adaptive"`` (``JobSettings.soft_start_mu_strategy = "auto"``).
        soft_start_solver_options: :class:`~runmad_drake.solvers.SolverOptions` fields
            that stage uses instead of ``solver_defaults``' (a job's own
            ``JobSettings.options`` still win, and its ``first_stage_options`` in that
            stage); not ``max_iter``, ``mu_strategy`` or ``extra`` (the recipe's own
            fields set those); empty: the same as the problem's.
        random_attempts: random starts a random-start job tries, seed after seed, until
            one converges and is accepted (``JobSettings.random_attempts = "auto"``).
        accept_random_start: ``(problem, result) ↦ bool``: whether a converged random
            start is the kind of solution the problem is after (e.g. standing on flat
            feet, not on the toes); ``None`` accepts every converged solve.
    """

    name: str
    traj: Trajectory
    dynamics: object
    bounds: bounds_mod.NodeBounds
    costs: dict
    settings: object
    solver_defaults: dict
    speed: tuple[float, float] | None = None
    data: object | None = None
    data_guess: object | None = None
    rebuild: object | None = None
    soft_start_weight: float = 100.0
    soft_start_rows: str = "joints"
    soft_start_max_iter: int = DEFAULT_SOFT_START_MAX_ITER
    soft_start_node_fraction: float = 1.0
    soft_start_mu_strategy: str = DEFAULT_SOFT_START_MU_STRATEGY
    soft_start_solver_options: dict = field(default_factory=dict)
    random_attempts: int = 1
    accept_random_start: object | None = None

    @property
    def prog(self):
        """The Drake ``MathematicalProgram``."""
        return self.traj.prog

    def objective_terms(self, z: np.ndarray) -> dict[str, float]:
        """Value of each cost term at decision vector ``z``."""
        out = {}
        for name, bindings in self.costs.items():
            total = 0.0
            for b in bindings:
                idx = self.prog.FindDecisionVariableIndices(b.variables())
                total += float(b.evaluator().Eval(z[idx])[0])
            out[name] = total
        return out


def is_running_gait(problem: Problem, result) -> bool:
    """``Problem.accept_random_start`` of the running problems: True when the cycle
    ``result`` (a :class:`~runmad_drake.io.results.Result` of ``problem``) passes the
    running-gait checks of ``runmad run`` and the benchmark
    (:func:`runmad_drake.pipeline.running_check_failures` of its
    :func:`~runmad_drake.pipeline.physical_checks`: mean vertical GRF 1 BW ± 2 %, each
    foot on the ground 20-45 % of the cycle)."""
    from runmad_drake.pipeline import physical_checks, running_check_failures  # imports us

    dynamics = problem.dynamics
    return not running_check_failures(physical_checks(result, dynamics.model, dynamics))


def muscle_effort_coefficients(model) -> np.ndarray:
    """Volume weights ``F_ISO · l_CE,opt`` normalised to sum 1, shape ``(92,)``."""
    w = np.asarray(model.muscles["volume_weight_Fmax_x_lopt_Nm"], dtype=float)
    return w / w.sum()
