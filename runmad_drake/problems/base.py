"""Pieces shared by the problems: the :class:`Problem` record (with the hooks the study
workflow calls: ``data_guess``, ``warm_guess``, ``rebuild``, ``accept_random_start``, the
soft-start recipe), the effort terms, and the running problems' tracking weights."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from runmad_drake import layout
from runmad_drake.analysis.acceptance import is_running_gait
from runmad_drake.constants import MIN_ANGLE_VARIANCE, MIN_GRF_VARIANCE
from runmad_drake.transcription import bounds as bounds_mod
from runmad_drake.transcription.collocation import SCHEMES, Trajectory
from runmad_drake.transcription.constraints import check_band
from runmad_drake.transcription.costs import add_power_sum_cost, add_regularization_cost

#: Iteration limit of a soft first stage (``JobSettings.soft_start_weight``) for a
#: problem that does not set its own (``Problem.soft_start_max_iter``).
DEFAULT_SOFT_START_MAX_ITER = 1500
#: IPOPT barrier update of a soft first stage for a problem that does not set its own
#: (``Problem.soft_start_mu_strategy``): IPOPT's default.
DEFAULT_SOFT_START_MU_STRATEGY = "monotone"
#: Random starts a running problem's random-start job tries (``Problem.random_attempts``):
#: the next seed when a start is not an accepted running gait. About 4 in 10 random starts
#: of the half cycle are not (``benchmarks/results/symmetry_n50.md``): 4 seeds, two rounds
#: of two parallel starts on two cores, leave about 1 run in 40 without one.
RUNNING_RANDOM_ATTEMPTS = 4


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
        warm_guess: ``(problem, result, base) ↦ z0``: this problem's start from a previous
            result (curved running re-places the path on its circle), or ``None``: the
            result resampled by phase
            (:func:`~runmad_drake.transcription.initial_guess.guess_from_trajectory`).
        periodic: whether the last node repeats the first (shifted): a straight cycle;
            a curved cycle ends rotated (``Result.periodic``).
        half_cycle: a :class:`~runmad_drake.transcription.symmetry.HalfCycle` when the
            trajectory is the first half of a mirror-symmetric cycle (the result is that
            cycle unfolded), or ``None``.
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
    warm_guess: object | None = None
    periodic: bool = True
    half_cycle: object | None = None

    @property
    def n_intervals(self) -> int:
        """``N`` of the cycle (twice the trajectory's for a half cycle; 0 when static)."""
        return self.traj.n_intervals * (2 if self.half_cycle is not None else 1)

    @property
    def prog(self):
        """The Drake ``MathematicalProgram``."""
        return self.traj.prog

    def path_description(self) -> dict:
        """What a result records of this problem's path beyond its speed (curved running:
        ``{"radius": r}`` [m]); empty for a straight path."""
        return {}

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


#: Objective weights of the running problems' settings, each a number >= 0.
OBJECTIVE_WEIGHTS = (
    "muscle_effort_weight",
    "torque_effort_weight",
    "regularization_weight",
    "tracking_weight",
    "grf_to_angle_ratio",
)


#: Peak memory of a running solve, estimated as ``BASE + PER_INTERVAL · N`` [MiB]: measured
#: 276 / 328 / 430 MiB at N = 25 / 50 / 100 from the data guess, 419–461 MiB at N = 50 from
#: random guesses (benchmarks/results/scaling.md, solve_times_n50.md); twice the measured
#: slope covers the factor's growth in a random start's exact stage.
MEMORY_BASE_MIB = 250.0
MEMORY_PER_INTERVAL_MIB = 4.0


def available_memory_mib() -> float | None:
    """The memory the kernel can give a new process now [MiB] (``MemAvailable`` of
    ``/proc/meminfo``), or None where that is unknown."""
    try:
        for line in open("/proc/meminfo"):
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def check_problem_size(n_intervals: int) -> None:
    """Refuse an ``n_intervals`` whose estimated peak memory
    (:data:`MEMORY_BASE_MIB` + :data:`MEMORY_PER_INTERVAL_MIB` · N) exceeds the memory
    available now, before anything is built; raises ``ValueError`` naming ``n_intervals``
    with the estimate."""
    need = MEMORY_BASE_MIB + MEMORY_PER_INTERVAL_MIB * n_intervals
    have = available_memory_mib()
    if have is not None and need > have:
        raise ValueError(
            f"n_intervals = {n_intervals} needs about {need / 1024:.1f} GiB of memory "
            f"({MEMORY_BASE_MIB:.0f} MiB + {MEMORY_PER_INTERVAL_MIB:.0f} MiB per interval), "
            f"but {have / 1024:.1f} GiB are available"
        )


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def check_running_settings(settings) -> None:
    """The checks both running problems' settings share; raises ``ValueError`` naming the
    field: ``n_intervals`` an integer >= 2 that fits in memory (:func:`check_problem_size`),
    the :data:`OBJECTIVE_WEIGHTS` finite and >= 0, ``speed`` None or a pair ``(v_x, v_z)``
    of finite m/s, ``scheme`` a collocation scheme, ``tracked_angles`` None or a sequence
    of DOF names, ``duration_bounds`` None or finite ``0 < lo <= hi`` [s], the impulse
    bands valid (:func:`~runmad_drake.transcription.constraints.check_band`)."""
    n = settings.n_intervals
    if not _is_number(n) or int(n) != n or n < 2:
        raise ValueError(f"n_intervals must be an integer >= 2, got {n!r}")
    check_problem_size(int(n))
    for name in OBJECTIVE_WEIGHTS:
        v = getattr(settings, name)
        if not (_is_number(v) and math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    speed = settings.speed
    if speed is not None:
        ok = isinstance(speed, tuple | list) and len(speed) == 2
        if not (ok and all(_is_number(v) and math.isfinite(v) for v in speed)):
            raise ValueError(
                f"speed must be None or a pair (v_x, v_z) of finite m/s, got {speed!r}"
            )
    if settings.scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {SCHEMES}, got {settings.scheme!r}")
    angles = getattr(settings, "tracked_angles", None)
    if angles is not None and (
        isinstance(angles, str) or not all(isinstance(a, str) for a in angles)
    ):
        raise ValueError(f"tracked_angles must be None or a sequence of DOF names, got {angles!r}")
    bounds = settings.duration_bounds
    if bounds is not None:
        ok = isinstance(bounds, tuple | list) and len(bounds) == 2
        if not (ok and all(_is_number(v) and math.isfinite(v) for v in bounds)):
            raise ValueError(f"duration_bounds must be two finite numbers [s], got {bounds!r}")
        if not 0 < bounds[0] <= bounds[1]:
            raise ValueError(f"duration_bounds must satisfy 0 < lo <= hi [s], got {bounds!r}")
    check_band("vertical_impulse_band", settings.vertical_impulse_band)
    check_band("foot_impulse_band", settings.foot_impulse_band)


def running_problem(cls, name: str, traj, dynamics, bounds, costs, settings, speed, data, **hooks):
    """A running problem of class ``cls`` (:class:`Problem` or a subclass) with what both
    running problems share: the settings' ``solver_defaults``, and up to
    :data:`RUNNING_RANDOM_ATTEMPTS` random starts, accepted when the cycle is a running gait
    (:func:`~runmad_drake.analysis.acceptance.is_running_gait`); ``hooks``: further fields."""
    return cls(
        name, traj, dynamics, bounds, costs, settings, dict(settings.solver_defaults), speed, data,
        random_attempts=RUNNING_RANDOM_ATTEMPTS, accept_random_start=is_running_gait, **hooks,
    )  # fmt: skip


def muscle_effort_coefficients(model) -> np.ndarray:
    """Volume weights ``F_ISO · l_CE,opt`` normalised to sum 1, shape ``(92,)``."""
    w = np.asarray(model.muscles["volume_weight_Fmax_x_lopt_Nm"], dtype=float)
    return w / w.sum()


def tracking_weights(n_angles: int, n_grf: int, ratio: float = 5.0) -> tuple[float, float]:
    """``(w_ang, w_grf)`` splitting the tracking weight by variable count (toolbox)."""
    total = ratio * n_grf + n_angles
    return n_angles / total, ratio * n_grf / total


def add_effort_terms(model, traj, settings, speed_norm: float) -> dict:
    """Muscle effort, torque effort and regularisation over the first ``N`` nodes."""
    N = traj.n_intervals
    out = {
        "muscle_effort": add_power_sum_cost(
            traj.prog,
            traj.u[:N, layout.E],
            muscle_effort_coefficients(model),
            3.0,
            settings.muscle_effort_weight,
            normaliser=speed_norm**3,
            description="muscle_effort",
        ),
        "torque_effort": add_power_sum_cost(
            traj.prog,
            traj.u[:N, layout.M],
            np.full(layout.N_ARM_TORQUES, 1.0 / layout.N_ARM_TORQUES),
            2.0,
            settings.torque_effort_weight,
            description="torque_effort",
        ),
    }
    if settings.regularization_weight > 0:
        out["regularization"] = add_regularization_cost(traj, settings.regularization_weight)
    return out


def tracked_data(data, n: int):
    """``data`` resampled to the ``n`` distinct nodes of a cycle with the toolbox's
    variance floors (:data:`MIN_ANGLE_VARIANCE`, :data:`MIN_GRF_VARIANCE`)."""
    rs = data.resample(n).with_min_variance("angle", MIN_ANGLE_VARIANCE)
    return rs.with_min_variance("GRF", MIN_GRF_VARIANCE)


def data_angle_names(model, data) -> list[str]:
    """The tracked angles: every DOF except the pelvis translations, in DOF order."""
    skip = {"pelvis_tx", "pelvis_ty", "pelvis_tz"}
    return [n for n in model.dof_names if n not in skip]
