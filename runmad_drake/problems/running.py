"""Straight running: the paper's second problem (toolbox ExampleScripts running3D.m).

``N`` intervals (``N + 1`` nodes, default 50), backward Euler, duration ``T`` free in
[0.2, 2] s (or fixed), speed fixed to the data's, full periodicity of states and controls
except the pelvis translations ``tx``, ``tz`` which advance by ``speed · T``, ``tx(0) =
tz(0) = 0``, paper Table S2 running bounds.

Objective (toolbox weights; every term is a mean over the ``N`` distinct nodes):

* muscle effort 1000 · Σ w_i e_i³ / ‖v‖³ (volume weights summing to 1),
* torque effort 1 · mean(m²),
* regularisation 0.01 · mean over intervals and variables of (Δz / h)²,
* tracking 1, split between angles and GRFs 1 : 5 by variable count:
  ``w_ang = N_ang / (5 N_grf + N_ang)``, ``w_grf = 5 N_grf / (5 N_grf + N_ang)``, each term
  the mean of (sim − mean)² / var. Tracked: the 30 angles except the pelvis translations
  and the 6 GRF components. Variances are floored as the toolbox's ``correctVariance``:
  (2°)² for angles, 0.0004 BW² for GRFs.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from runmad_drake.dynamics import layout
from runmad_drake.problems.base import (
    RUNNING_RANDOM_ATTEMPTS,
    Problem,
    is_running_gait,
    muscle_effort_coefficients,
)
from runmad_drake.transcription import bounds as bounds_mod
from runmad_drake.transcription.collocation import PIN_FIXED_DURATION, build_trajectory
from runmad_drake.transcription.costs import add_power_sum_cost, add_regularization_cost
from runmad_drake.transcription.initial_guess import guess_from_coordinates
from runmad_drake.transcription.tracking import (
    add_angle_tracking,
    add_grf_tracking,
    add_impulse_bands,
    add_periodicity,
    add_stance_bands,
    check_band,
    check_stance_band,
)

#: Variance floors of the toolbox's TrackingData.correctVariance.
MIN_ANGLE_VARIANCE = np.deg2rad(2.0) ** 2
MIN_GRF_VARIANCE = 0.0004


#: Soft first stage of a cold start of straight running (``JobSettings`` "auto"): penalty
#: weight [1 / BW²] and softened rows. Measured at N = 50 from a random guess (seed 0,
#: with the impulse bands, ``benchmarks/results/random_starts.md``, session 5): weight 10
#: converged to a gait with 80 % right-foot stance (objective 90.2), weight 100 to running
#: (objective 7.15, every check passed): the stronger penalty leaves the exact stage a
#: start with residual torques below 0.4 BW·m instead of 2.1.
SOFT_START_WEIGHT = 100.0
SOFT_START_ROWS = "joints"
#: Its iteration limit. Measured at N = 50 from random guesses with the bands, the
#: adaptive barrier and the exact stage from the pickled soft stage
#: (``benchmarks/results/random_starts.md``, sessions 10-11): stopped at 400 iterations,
#: seed 0 converged in 1400 iterations in all to 6.70 (800: 1678 to 6.57), seed 1 in 1977
#: to 12.81 (800: 2279 to 10.02), seed 4 in 1538 to 7.26 (800: 2389 to 7.10), all running
#: gaits; seeds 2, 3 and 5 fail either way (not running). Stopped at 500, seed 1 was
#: lost (objective 355). The stage's late iterations are its slowest (MUMPS's factor
#: grows by delayed pivots), so 400 saves more time than iterations.
SOFT_START_MAX_ITER = 400
#: IPOPT's barrier update in that stage (the exact stage keeps IPOPT's monotone default).
#: Measured at N = 50 from random guesses with the bands (session 8, the 800-iteration
#: soft stage of then, two solves side by side, ``random_starts.md``): seed 0 converged
#: in 1678 iterations, 726.5 s, to objective 6.57, where the monotone soft stage took 2173
#: iterations, 982.8 s, to 9.95; seed 1 in 2279 iterations, 873.1 s, to 10.02 (monotone:
#: 1782 iterations, 653.2 s, to 91.0, not a running gait: left stance 56 %). Both adaptive
#: runs passed every gait check. The adaptive stage costs more per iteration (0.33-0.44 s
#: against 0.21-0.22 s) but leaves the exact stage a far better start (soft objective 105
#: against 5272 for seed 0, 169 against 3970 for seed 1). Adaptive in both stages failed
#: (seed 0: the exact stage reached the 900 s stage limit at objective 1311). From the
#: standing result (session 11, 400 soft iterations) the adaptive soft stage led to a
#: running gait, objective 6.20 after 1510 iterations; the monotone one to a non-running
#: optimum (72.0). So a static start uses it too.
SOFT_START_MU_STRATEGY = "adaptive"


@dataclass
class RunningSettings:
    """Settings of the straight-running problem (defaults: toolbox running3D.m).

    Attributes:
        n_intervals: ``N`` (≥ 2).
        duration: fixed duration [s], or ``None`` for free within ``duration_bounds``.
        duration_bounds: [s].
        pin_duration: a fixed duration as a ``T`` variable pinned by ``T = duration``
            (the same problem, a different KKT ordering; see
            :func:`~runmad_drake.transcription.collocation.build_trajectory`).
        speed: ``(v_x, v_z)`` [m/s] of the pelvis, or ``None`` for the data's forward speed
            along x.
        scheme: ``"backward_euler"`` or ``"midpoint"``.
        muscle_effort_weight, torque_effort_weight, regularization_weight,
        tracking_weight: objective weights.
        grf_to_angle_ratio: relative weight of one GRF vs one angle variable (5).
        tracked_angles: DOF names to track (default: all but the pelvis translations).
        track_grf: whether to track the GRFs.
        vertical_impulse_band: ``(lower, upper)`` [BW] for the cycle's mean vertical GRF
            (:func:`~runmad_drake.transcription.tracking.add_vertical_impulse_band`), or
            ``None`` (default, the paper's problem) for no such constraint.
        foot_impulse_band: ``(lower, upper)`` [BW] for each foot's mean vertical GRF over
            the cycle (e.g. ``(0.4, 0.6)``: no one-legged hopping), or ``None`` (default).
        stance_band: ``(lower, upper)`` for each foot's smooth stance fraction (e.g.
            ``(0.2, 0.45)``, the gait checks' range;
            :func:`~runmad_drake.transcription.tracking.add_stance_band`), or ``None``
            (default).
    """

    n_intervals: int = 50
    duration: float | None = None
    duration_bounds: tuple[float, float] = (0.2, 2.0)
    pin_duration: bool = PIN_FIXED_DURATION
    speed: tuple[float, float] | None = None
    scheme: str = "backward_euler"
    muscle_effort_weight: float = 1000.0
    torque_effort_weight: float = 1.0
    regularization_weight: float = 0.01
    tracking_weight: float = 1.0
    grf_to_angle_ratio: float = 5.0
    tracked_angles: tuple[str, ...] | None = None
    track_grf: bool = True
    vertical_impulse_band: tuple[float, float] | None = None
    foot_impulse_band: tuple[float, float] | None = None
    stance_band: tuple[float, float] | None = None
    solver_defaults: dict = field(
        default_factory=lambda: {"tol": 5e-4, "constr_viol_tol": 1e-3, "max_iter": 5000}
    )

    def validate(self) -> None:
        """Raise ``ValueError`` naming the field for settings out of range."""
        if not isinstance(self.pin_duration, bool):
            raise ValueError(f"pin_duration must be True or False, got {self.pin_duration!r}")
        if int(self.n_intervals) != self.n_intervals or self.n_intervals < 2:
            raise ValueError(f"n_intervals must be an integer >= 2, got {self.n_intervals}")
        if self.duration is not None and not 0.05 <= self.duration <= 10.0:
            raise ValueError(f"duration must be in [0.05, 10] s, got {self.duration}")
        lo, hi = self.duration_bounds
        if not 0 < lo <= hi:
            raise ValueError(f"duration_bounds must satisfy 0 < lo <= hi, got {(lo, hi)}")
        check_band("vertical_impulse_band", self.vertical_impulse_band)
        check_band("foot_impulse_band", self.foot_impulse_band)
        check_stance_band(self.stance_band)
        for name in (
            "muscle_effort_weight",
            "torque_effort_weight",
            "regularization_weight",
            "tracking_weight",
            "grf_to_angle_ratio",
        ):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")


def tracking_weights(n_angles: int, n_grf: int, ratio: float = 5.0) -> tuple[float, float]:
    """``(w_ang, w_grf)`` splitting the tracking weight by variable count (toolbox)."""
    total = ratio * n_grf + n_angles
    return n_angles / total, ratio * n_grf / total


def build_running(model, dynamics, data, settings: RunningSettings | None = None) -> Problem:
    """Transcribe straight running tracking ``data``.

    Args:
        model: the loaded model.
        dynamics: :class:`~runmad_drake.dynamics.residual.RunmadDynamics`.
        data: :class:`~runmad_drake.data.tracking.TrackingData` of one gait cycle.
        settings: problem settings.
    """
    settings = settings or RunningSettings()
    settings.validate()
    N = int(settings.n_intervals)
    traj = build_trajectory(
        dynamics,
        N,
        scheme=settings.scheme,
        duration=settings.duration,
        duration_bounds=settings.duration_bounds,
        pin_duration=settings.pin_duration,
    )
    prog = traj.prog
    nb = bounds_mod.node_bounds(model.dofs.records, "running")
    bounds_mod.add_node_bounds(prog, traj.x, traj.u, nb)
    i_tx = model.dof_names.index("pelvis_tx")
    i_tz = model.dof_names.index("pelvis_tz")
    prog.AddBoundingBoxConstraint(0.0, 0.0, traj.x[0, [i_tx, i_tz]])
    if settings.speed is None:
        if data.speed is None:
            raise ValueError("tracking data has no speed; give RunningSettings.speed")
        speed = (float(data.speed[0]), 0.0)
    else:
        speed = tuple(float(v) for v in settings.speed)
    speed_norm = float(np.hypot(*speed))
    if speed_norm <= 0:
        raise ValueError(f"speed must be nonzero, got {speed}")
    add_periodicity(traj, {i_tx: speed[0], i_tz: speed[1]})
    add_impulse_bands(traj, dynamics, settings.vertical_impulse_band, settings.foot_impulse_band)
    add_stance_bands(traj, dynamics, settings.stance_band)

    costs = add_effort_terms(model, traj, settings, speed_norm)
    costs.update(add_running_tracking(model, dynamics, traj, data, settings))
    return Problem(
        "running",
        traj,
        dynamics,
        nb,
        costs,
        settings,
        dict(settings.solver_defaults),
        speed,
        data,
        data_guess,
        rebuild=lambda n: build_running(model, dynamics, data, replace(settings, n_intervals=n)),
        soft_start_weight=SOFT_START_WEIGHT,
        soft_start_rows=SOFT_START_ROWS,
        soft_start_max_iter=SOFT_START_MAX_ITER,
        soft_start_mu_strategy=SOFT_START_MU_STRATEGY,
        random_attempts=RUNNING_RANDOM_ATTEMPTS,
        accept_random_start=is_running_gait,
    )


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


def add_running_tracking(model, dynamics, traj, data, settings) -> dict:
    """Angle and GRF tracking of ``data`` resampled to the ``N`` distinct nodes."""
    N = traj.n_intervals
    names = list(settings.tracked_angles or data_angle_names(model, data))
    rs = data.resample(N).with_min_variance("angle", MIN_ANGLE_VARIANCE)
    rs = rs.with_min_variance("GRF", MIN_GRF_VARIANCE)
    n_grf = 6 if settings.track_grf else 0
    w_ang, w_grf = tracking_weights(len(names), n_grf, settings.grf_to_angle_ratio)
    out = {}
    if names:
        ang = rs.angles(names)
        out["track_angles"] = add_angle_tracking(
            traj,
            [model.dof_names.index(n) for n in names],
            ang.mean,
            ang.var,
            settings.tracking_weight * w_ang,
        )
    if n_grf:
        grf = rs.grf()
        out["track_grf"] = add_grf_tracking(
            traj, dynamics, grf.mean, grf.var, settings.tracking_weight * w_grf
        )
    return out


def data_angle_names(model, data) -> list[str]:
    """The tracked angles: every DOF except the pelvis translations, in DOF order."""
    skip = {"pelvis_tx", "pelvis_ty", "pelvis_tz"}
    return [n for n in model.dof_names if n not in skip]


def data_guess(problem, excitation: float = 0.05) -> np.ndarray:
    """Initial guess from the tracking data (the "from data" option).

    Joint angles and the pelvis height from the data resampled to the ``N + 1`` nodes, the
    pelvis advancing at the prescribed speed, rates by finite differences, ``s = 1``,
    ``a = e = excitation``, arm controls 0, ``T`` the data's duration. Shape
    ``(num_vars,)``.
    """
    traj = problem.traj
    model = problem.dynamics.model
    data = problem.data
    N = traj.n_intervals
    T = traj.fixed_duration or float(data.duration)
    rs = data.resample(N, include_end=True)
    names = model.dof_names
    q = np.zeros((N + 1, layout.N_DOF))
    for j, n in enumerate(names):
        kind = "translation" if n in ("pelvis_tx", "pelvis_ty", "pelvis_tz") else "angle"
        if (kind, n) in rs:
            q[:, j] = rs[(kind, n)].mean
    phase = np.arange(N + 1) / N
    vx, vz = problem.speed
    q[:, names.index("pelvis_tx")] = vx * T * phase
    q[:, names.index("pelvis_tz")] = vz * T * phase
    return guess_from_coordinates(traj, q, T, excitation)
