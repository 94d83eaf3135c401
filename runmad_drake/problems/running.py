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

from runmad_drake import layout
from runmad_drake.problems.base import (
    Problem,
    add_effort_terms,
    check_running_settings,
    data_angle_names,
    running_problem,
    tracked_data,
    tracking_weights,
)
from runmad_drake.transcription import bounds as bounds_mod
from runmad_drake.transcription.collocation import build_trajectory
from runmad_drake.transcription.constraints import add_impulse_bands, add_periodicity
from runmad_drake.transcription.initial_guess import guess_from_coordinates
from runmad_drake.transcription.tracking import add_angle_tracking, add_grf_tracking

#: Soft first stage of a cold start of straight running (``JobSettings`` "auto"): penalty
#: weight [1 / BW²] and softened rows; 100 on the joint rows ran where 10 left a foot on the
#: ground 80 % of the cycle (docs/performance.md, "Levers tried").
SOFT_START_WEIGHT = 100.0
SOFT_START_ROWS = "joints"
#: Its iteration limit: as many random starts pass as at 800, in fewer iterations (the
#: stage's late iterations are its slowest; docs/performance.md).
SOFT_START_MAX_ITER = 400
#: IPOPT's barrier update in that stage (the exact stage keeps IPOPT's monotone default):
#: adaptive leaves the exact stage a far better start, from random and standing starts
#: alike (docs/performance.md).
SOFT_START_MU_STRATEGY = "adaptive"


@dataclass
class RunningSettings:
    """Settings of the straight-running problem (defaults: toolbox running3D.m).

    Attributes:
        n_intervals: ``N`` (≥ 2).
        duration: fixed duration [s], or ``None`` for free within ``duration_bounds``.
        duration_bounds: [s].
        speed: ``(v_x, v_z)`` [m/s] of the pelvis, or ``None`` for the data's forward speed
            along x.
        scheme: ``"backward_euler"`` or ``"midpoint"``.
        muscle_effort_weight, torque_effort_weight, regularization_weight,
        tracking_weight: objective weights.
        grf_to_angle_ratio: relative weight of one GRF vs one angle variable (5).
        tracked_angles: DOF names to track (default: all but the pelvis translations).
        track_grf: whether to track the GRFs.
        vertical_impulse_band: ``(lower, upper)`` [BW] for the cycle's mean vertical GRF
            (:func:`~runmad_drake.transcription.constraints.add_vertical_impulse_band`), or
            ``None`` (default, the paper's problem) for no such constraint.
        foot_impulse_band: ``(lower, upper)`` [BW] for each foot's mean vertical GRF over
            the cycle (e.g. ``(0.4, 0.6)``: no one-legged hopping), or ``None`` (default).
    """

    n_intervals: int = 50
    duration: float | None = None
    duration_bounds: tuple[float, float] = (0.2, 2.0)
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
    solver_defaults: dict = field(
        default_factory=lambda: {"tol": 5e-4, "constr_viol_tol": 1e-3, "max_iter": 5000}
    )

    def validate(self) -> None:
        """Raise ``ValueError`` naming the field for settings out of range."""
        check_running_settings(self)
        if self.duration is not None and not 0.05 <= self.duration <= 10.0:
            raise ValueError(f"duration must be in [0.05, 10] s, got {self.duration}")
        lo, hi = self.duration_bounds
        if not 0 < lo <= hi:
            raise ValueError(f"duration_bounds must satisfy 0 < lo <= hi, got {(lo, hi)}")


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

    costs = add_effort_terms(model, traj, settings, speed_norm)
    costs.update(add_running_tracking(model, dynamics, traj, data, settings))
    return running_problem(
        Problem, "running", traj, dynamics, nb, costs, settings, speed, data,
        data_guess=data_guess,
        rebuild=lambda n: build_running(model, dynamics, data, replace(settings, n_intervals=n)),
        soft_start_weight=SOFT_START_WEIGHT,
        soft_start_rows=SOFT_START_ROWS,
        soft_start_max_iter=SOFT_START_MAX_ITER,
        soft_start_mu_strategy=SOFT_START_MU_STRATEGY,
    )  # fmt: skip


def add_running_tracking(model, dynamics, traj, data, settings) -> dict:
    """Angle and GRF tracking of ``data`` resampled to the ``N`` distinct nodes."""
    N = traj.n_intervals
    names = list(settings.tracked_angles or data_angle_names(model, data))
    rs = tracked_data(data, N)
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
