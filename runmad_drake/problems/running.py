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
from runmad_drake.constants import SYMMETRIES
from runmad_drake.dynamics.mirror import mirror_map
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
from runmad_drake.transcription.constraints import add_impulse_bands, add_periodicity, check_band
from runmad_drake.transcription.initial_guess import (
    guess_from_coordinates,
    guess_from_static_pose,
    guess_from_trajectory,
)
from runmad_drake.transcription.symmetry import (
    HalfCycle,
    add_mirror_periodicity,
    mirrored_table,
)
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


#: ``runmad run``'s bounds of a free cycle duration, as shares of the tracked data's cycle:
#: random starts of the half cycle that were rejected all ran two or more strides in one
#: "cycle" of 1.3–2.0 s (the paper's bounds are 0.2–2 s), every accepted one 0.72–0.78 s
#: (data 0.771 s; benchmarks/results/symmetry_n50.md); the acceptance allows ± 10 %.
RECOMMENDED_DURATION_SHARE = (0.75, 1.25)


def recommended_duration_bounds(data, bounds: tuple[float, float] = (0.2, 2.0)):
    """``RECOMMENDED_DURATION_SHARE`` of ``data``'s cycle duration [s] within ``bounds``
    (the paper's 0.2–2 s); ``bounds`` when the data have no duration."""
    T = getattr(data, "duration", None)
    if not T:
        return tuple(bounds)
    lo, hi = (float(np.clip(f * T, *bounds)) for f in RECOMMENDED_DURATION_SHARE)
    return (lo, hi)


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
        symmetry: ``"full"`` (the paper's problem: the whole cycle) or ``"half"``: a
            left–right symmetric cycle solved as its first half, ``N / 2`` intervals over
            ``T / 2`` ending in the mirrored start (:mod:`runmad_drake.transcription.symmetry`;
            ``n_intervals`` even, no lateral speed). Costs, tracking and bands are those of
            the whole cycle; the result is the whole cycle.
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
    symmetry: str = "full"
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
        if self.symmetry not in SYMMETRIES:
            raise ValueError(f"symmetry must be one of {SYMMETRIES}, got {self.symmetry!r}")
        if self.symmetry == "half":
            if int(self.n_intervals) % 2:
                raise ValueError(
                    f"n_intervals must be even for symmetry 'half' (N / 2 intervals over "
                    f"T / 2), got {self.n_intervals}"
                )
            if self.speed is not None and self.speed[1] != 0:
                raise ValueError(
                    "symmetry 'half' needs a speed along x (a mirror-symmetric cycle runs "
                    f"straight ahead), got speed {tuple(self.speed)}"
                )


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
    if settings.speed is None:
        if data.speed is None:
            raise ValueError("tracking data has no speed; give RunningSettings.speed")
        speed = (float(data.speed[0]), 0.0)
    else:
        speed = tuple(float(v) for v in settings.speed)
    speed_norm = float(np.hypot(*speed))
    if speed_norm <= 0:
        raise ValueError(f"speed must be nonzero, got {speed}")
    half = None
    if settings.symmetry == "half":
        half = HalfCycle(mirror_map(model), speed[0])
    share = 0.5 if half else 1.0  # of the cycle the trajectory spans
    lo, hi = settings.duration_bounds
    traj = build_trajectory(
        dynamics,
        N // 2 if half else N,
        scheme=settings.scheme,
        duration=None if settings.duration is None else share * settings.duration,
        duration_bounds=(share * lo, share * hi),
    )
    prog = traj.prog
    nb = bounds_mod.node_bounds(model.dofs.records, "running")
    bounds_mod.add_node_bounds(prog, traj.x, traj.u, nb)
    i_tx = model.dof_names.index("pelvis_tx")
    i_tz = model.dof_names.index("pelvis_tz")
    prog.AddBoundingBoxConstraint(0.0, 0.0, traj.x[0, [i_tx, i_tz]])
    if half:
        add_mirror_periodicity(traj, half)
        # over the whole cycle each foot's mean is half the total: a foot band is a band
        # of the total
        total = check_band("vertical_impulse_band", settings.vertical_impulse_band)
        foot = check_band("foot_impulse_band", settings.foot_impulse_band)
        if foot is not None:
            lo_f, hi_f = 2 * foot[0], 2 * foot[1]
            total = (lo_f, hi_f) if total is None else (max(total[0], lo_f), min(total[1], hi_f))
            if total[0] > total[1]:
                raise ValueError(
                    "vertical_impulse_band and foot_impulse_band leave no mean vertical GRF "
                    "of a symmetric cycle (each foot carries half the total)"
                )
        add_impulse_bands(traj, dynamics, total, None)
    else:
        add_periodicity(traj, {i_tx: speed[0], i_tz: speed[1]})
        add_impulse_bands(
            traj, dynamics, settings.vertical_impulse_band, settings.foot_impulse_band
        )

    costs = add_effort_terms(model, traj, settings, speed_norm)
    costs.update(add_running_tracking(model, dynamics, traj, data, settings, half))
    return running_problem(
        Problem, "running", traj, dynamics, nb, costs, settings, speed, data,
        data_guess=data_guess,
        rebuild=lambda n: build_running(model, dynamics, data, replace(settings, n_intervals=n)),
        soft_start_weight=SOFT_START_WEIGHT,
        soft_start_rows=SOFT_START_ROWS,
        soft_start_max_iter=SOFT_START_MAX_ITER,
        soft_start_mu_strategy=SOFT_START_MU_STRATEGY,
        half_cycle=half,
        warm_guess=half_cycle_warm_guess if half else None,
    )  # fmt: skip


def half_cycle_warm_guess(problem, result, base: np.ndarray) -> np.ndarray:
    """A half-cycle problem's start from a result: a standing pose repeated along the half
    (the pelvis advancing over ``T / 2``), or a whole cycle's first half
    (:meth:`~runmad_drake.transcription.symmetry.HalfCycle.fold`; a half-cycle result is
    stored whole, so both forms start each other). Shape ``(num_vars,)``."""
    traj = problem.traj
    if result.n_nodes == 1:
        return guess_from_static_pose(problem, result.x[0], result.u[0], base)
    x, u, tau = HalfCycle.fold(result.x, result.u, result.duration, traj.n_intervals)
    return guess_from_trajectory(traj, x, u, duration=tau, base=base)


def add_running_tracking(model, dynamics, traj, data, settings, half=None) -> dict:
    """Angle and GRF tracking of ``data`` resampled to the cycle's ``N`` distinct nodes;
    with a half cycle ``half`` (:class:`~runmad_drake.transcription.symmetry.HalfCycle`)
    the first ``N / 2`` against the trajectory's nodes and the second ``N / 2`` against
    their mirror images (each half weighted 1/2: the mean over the whole cycle)."""
    N = int(settings.n_intervals)
    names = list(settings.tracked_angles or data_angle_names(model, data))
    rs = tracked_data(data, N)
    n_grf = 6 if settings.track_grf else 0
    w_ang, w_grf = tracking_weights(len(names), n_grf, settings.grf_to_angle_ratio)
    n = traj.n_intervals
    idx = np.array([model.dof_names.index(name) for name in names], dtype=np.intp)
    out = {}
    if names:
        ang = rs.angles(names)
        w = settings.tracking_weight * w_ang
        out["track_angles"] = add_angle_tracking(traj, idx, ang.mean[:n], ang.var[:n], w * (n / N))
        if half:
            mm = half.mirror
            out["track_angles"] += add_angle_tracking(
                traj, mm.q_partner[idx], ang.mean[n:] * mm.q_sign[idx], ang.var[n:], w / 2,
                description="track_angles_mirrored",
            )  # fmt: skip
    if n_grf:
        grf = rs.grf()
        w = settings.tracking_weight * w_grf
        out["track_grf"] = add_grf_tracking(traj, dynamics, grf.mean[:n], grf.var[:n], w * (n / N))
        if half:
            partner, sign = half.mirror.grf_columns
            mean, var = mirrored_table(grf.mean[n:], grf.var[n:], partner, sign)
            out["track_grf"] += add_grf_tracking(
                traj, dynamics, mean, var, w / 2, description="track_grf_mirrored"
            )
    return out


def data_guess(problem, excitation: float = 0.05) -> np.ndarray:
    """Initial guess from the tracking data (the "from data" option).

    Joint angles and the pelvis height from the data resampled to the ``N + 1`` nodes, the
    pelvis advancing at the prescribed speed, rates by finite differences, ``s = 1``,
    ``a = e = excitation``, arm controls 0, ``T`` the data's duration; a half cycle takes
    the mean of the data's first half and its mirrored second half (a symmetric cycle).
    Shape ``(num_vars,)``.
    """
    traj = problem.traj
    model = problem.dynamics.model
    data = problem.data
    N = problem.n_intervals
    share = traj.n_intervals / N  # of the cycle the trajectory spans
    T = traj.fixed_duration / share if traj.fixed_duration else float(data.duration)
    rs = data.resample(N, include_end=True)
    names = model.dof_names
    q = np.zeros((N + 1, layout.N_DOF))
    for j, n in enumerate(names):
        kind = "translation" if n in ("pelvis_tx", "pelvis_ty", "pelvis_tz") else "angle"
        if (kind, n) in rs:
            q[:, j] = rs[(kind, n)].mean
    phase = np.arange(N + 1) / N
    vx, vz = problem.speed
    i_tx, i_tz = names.index("pelvis_tx"), names.index("pelvis_tz")
    if problem.half_cycle is not None:  # the data made symmetric: mean of each half and
        n = traj.n_intervals  # the other half mirrored, so x_n = M(x_0) holds at the start
        q[: n + 1] = 0.5 * (q[: n + 1] + problem.half_cycle.mirror.coordinates(q[n:]))
    q[:, i_tx] = vx * T * phase
    q[:, i_tz] = vz * T * phase
    return guess_from_coordinates(traj, q[: traj.n_nodes], share * T, excitation)
