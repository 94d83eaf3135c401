"""Curved running: the paper's third problem, tracking measured curved running, any circle.

The problem is the straight-running composition (:mod:`runmad_drake.problems.running`:
trajectory, Table S2 running bounds, effort terms, tracking) with the **curve constraint**
(:mod:`runmad_drake.transcription.curve`) in place of the straight periodicity and,
optionally, the **clearance constraints** (:mod:`runmad_drake.transcription.clearance`).

Frames and the heading
----------------------
World: x forward, y up, z right. The circle of radius ``r`` is centred at the origin;
the pelvis starts at ``(tx, tz) = (−r, 0)``. A **left** turn (counter-clockwise seen from
above, pelvis_rotation increasing by θ per cycle) therefore starts heading +z with
pelvis_rotation ≈ −π/2; a right turn starts heading −z (pelvis_rotation ≈ +π/2). The
*heading* ``ψ`` of the runner at a node is the tangent of the circle at the pelvis
position (:func:`~runmad_drake.transcription.curve.circle_heading`, a smooth function of
``tx, tz``); for ``r = ∞`` it is the constant direction of the speed vector,
``ψ = atan2(−v_z, v_x)``. The *heading frame* is the world frame rotated by ``R_y(ψ)``:
its x axis is the direction of travel, z the runner's right.

What is tracked (both modes)
----------------------------
* the 29 joint angles and pelvis obliquity/tilt as in straight running;
* **pelvis_rotation relative to the heading**: simulated ``q_rot − ψ(tx, tz)`` against
  the data's pelvis_rotation relative to *its* heading ``ψ_data(φ) = ψ_chord +
  Δ_rot (φ − ½)`` (``ψ_chord`` the direction of the data's pelvis displacement over the
  cycle, ``Δ_rot`` the data's pelvis_rotation drift per cycle, 0 for straight data;
  ``φ`` the phase). This removes the lab-frame orientation of the data and the turn
  itself and keeps the pelvis yaw oscillation relative to the direction of travel;
* **GRFs in the heading frame**: simulated ``R_y(−ψ) F`` per foot against the data's
  GRFs rotated by ``R_y(−ψ_data)`` (for the straight data this is a 0.1° rotation).

Mode ``"predict"`` (the paper's third problem) tracks the **straight** running data on
the circle. A steady turn needs a net inward force ``m v² / r``: the straight data's
lateral GRF averages ~0, so by default (``grf_centripetal=True``) the tracked lateral GRF
target is the straight one plus ``−s · F_y · v² / (g r)`` (``s = +1`` left: towards the
centre), i.e. the measured resultant tilted by the steady-turn lean angle
``atan(v² / (g r))``; its cycle mean is exactly ``m v² / r``. Set it ``False`` for the
paper's plain straight tracking. Mode ``"track"`` tracks the measured **curved** data
(a left turn; no centripetal correction: the data contain it). The measured curved data
turn by Δ_rot = 1.02 rad per cycle in pelvis_rotation but θ = 0.56 rad on the data's
circle: tracking relative to each one's own heading absorbs that inconsistency.

Any circle: ``radius`` in [2, 50] m or ``inf`` (straight, with the straight
periodicity), ``turn`` left/right, ``speed`` given.

Defaults (the toolbox curved example): speed (2.705, 0.388) m/s, duration 0.733 s
(fixed) and radius 3.734 m from the measured curved data, muscle effort 10000, torque
effort 10, regularisation 0.01, tracking 1, clearance constraints on with 1 cm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from runmad_drake import constants, layout
from runmad_drake.analysis.clearance import min_leg_distance
from runmad_drake.problems.base import (
    Problem,
    add_effort_terms,
    check_running_settings,
    data_angle_names,
    running_problem,
    tracked_data,
    tracking_weights,
)
from runmad_drake.solvers import add_sparse_cost
from runmad_drake.solvers.options import IPOPT_MUMPS_PERMUTING_SCALING
from runmad_drake.transcription import bounds as bounds_mod
from runmad_drake.transcription import clearance as clearance_mod
from runmad_drake.transcription import curve as curve_mod
from runmad_drake.transcription.collocation import build_trajectory
from runmad_drake.transcription.constraints import add_impulse_bands
from runmad_drake.transcription.costs import TrackingCost
from runmad_drake.transcription.initial_guess import (
    guess_from_coordinates,
    periodic_backward_euler_rates,
)

MODES = ("predict", "track")
#: Typical radii of the any-circle study [m] (not a limit: r > chord / 2 is the only bound).
RADIUS_RANGE = (2.0, 50.0)
I_ROT, I_TX, I_TZ = layout.I_ROT, layout.I_TX, layout.I_TZ


#: Soft first stage of a cold start of curved running (``JobSettings`` "auto"): penalty
#: weight [1 / BW²] and softened rows; with the joint rows alone the stage stalls far from
#: running (docs/performance.md, "Levers tried").
SOFT_START_WEIGHT = 10.0
SOFT_START_ROWS = "all"
#: Its iteration limit: 800 left a start the exact stage did not recover from.
SOFT_START_MAX_ITER = 1100
#: Its N as a fraction of the problem's: half the soft stage's time, the same kind of
#: optimum (straight running keeps its own N: a worse basin at N / 2).
SOFT_START_NODE_FRACTION = 0.5
#: MUMPS's maximum-weight matching (``SolverOptions.mumps_permuting_scaling``, MUMPS
#: ``ICNTL(6)``) for the exact problem: off; its factor has 4.63 instead of 6.39 million
#: entries at N = 50 (docs/performance.md). Applies to every start of curved running.
MUMPS_PERMUTING_SCALING = 0
#: The soft stage keeps IPOPT's matching (without it there, it did not reach running), and
#: IPOPT's monotone barrier update (with the adaptive one the exact stage stalled).
SOFT_START_SOLVER_OPTIONS = {"mumps_permuting_scaling": IPOPT_MUMPS_PERMUTING_SCALING}


@dataclass
class CurvedSettings:
    """Settings of the curved-running problem (validated by :meth:`validate`).

    Attributes:
        mode: ``"predict"`` (track straight data on the circle) or ``"track"`` (track the
            measured curved data).
        radius: circle radius [m] (> 0 and > chord / 2, typically 2–50) or ``math.inf``;
            ``None`` = the measured curved data's (3.734 m).
        turn: ``"left"`` or ``"right"`` (``"track"`` needs ``"left"``, the data's turn).
        speed: ``(v_x, v_z)`` [m/s]; only the norm enters on a circle (chord = ‖v‖ T);
            ``None`` = the curved data's (2.705, 0.388).
        n_intervals: ``N`` (≥ 2).
        duration: ``"data"`` = fixed to the curved data's 0.733 s; a number = fixed [s];
            ``None`` = free within ``duration_bounds``.
        duration_bounds: [s] for a free duration; ``None`` = (0.2, min(2, 0.95 · 2r/‖v‖)).
        scheme: collocation scheme.
        muscle_effort_weight, torque_effort_weight, regularization_weight,
        tracking_weight, grf_to_angle_ratio: objective weights (toolbox curved example).
        track_grf: track the GRFs.
        grf_centripetal: predict mode: add the steady-turn inward force to the tracked
            lateral GRF (see module docstring).
        clearance: add the clearance (no-interpenetration) constraints.
        clearance_m: minimum surface distance of the spheres [m] (≥ 0, ≤ 0.1).
        position_margin: the pelvis tx/tz bounds are the bounding box of the arc plus
            this margin [m].
        vertical_impulse_band: ``(lower, upper)`` [BW] for the cycle's mean vertical GRF
            (:func:`~runmad_drake.transcription.constraints.add_vertical_impulse_band`), or
            ``None`` (no such constraint, as in the paper).
        foot_impulse_band: ``(lower, upper)`` [BW] for each foot's mean vertical GRF, or
            ``None``.
    """

    mode: str = "predict"
    radius: float | None = None
    turn: str = "left"
    speed: tuple[float, float] | None = None
    n_intervals: int = 50
    duration: float | str | None = "data"
    duration_bounds: tuple[float, float] | None = None
    scheme: str = "backward_euler"
    muscle_effort_weight: float = 10000.0
    torque_effort_weight: float = 10.0
    regularization_weight: float = 0.01
    tracking_weight: float = 1.0
    grf_to_angle_ratio: float = 5.0
    track_grf: bool = True
    grf_centripetal: bool = True
    clearance: bool = True
    clearance_m: float = clearance_mod.DEFAULT_CLEARANCE
    position_margin: float = 1.0
    vertical_impulse_band: tuple[float, float] | None = None
    foot_impulse_band: tuple[float, float] | None = None
    solver_defaults: dict = field(
        default_factory=lambda: {
            "tol": 5e-4,
            "constr_viol_tol": 1e-3,
            "max_iter": 5000,
            "mumps_permuting_scaling": MUMPS_PERMUTING_SCALING,
        }
    )

    def validate(self) -> None:
        """Raise ``ValueError`` naming the field and its allowed range."""
        check_running_settings(self)
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.turn not in curve_mod.TURNS:
            raise ValueError(f"turn must be one of {curve_mod.TURNS}, got {self.turn!r}")
        if self.mode == "track" and self.turn != "left":
            raise ValueError("turn must be 'left' in mode 'track' (the measured data turn left)")
        if self.radius is not None:
            r = self.radius
            if not (isinstance(r, int | float) and r > 0):
                raise ValueError(f"radius must be a number > 0 m (or inf), got {r!r}")
            # the geometric bound r > chord / 2 is checked by build_curved
        if self.speed is not None:
            sp = tuple(self.speed)
            if len(sp) != 2 or not all(math.isfinite(v) for v in sp):
                raise ValueError(f"speed must be a pair (v_x, v_z) of finite m/s, got {sp!r}")
            if not 0.5 <= math.hypot(*sp) <= 10.0:
                raise ValueError(f"speed norm must be in [0.5, 10] m/s, got {math.hypot(*sp):g}")
        d = self.duration
        if isinstance(d, str):
            if d != "data":
                raise ValueError(f"duration must be 'data', a number of s or None, got {d!r}")
        elif d is not None and not (isinstance(d, int | float) and 0.05 <= d <= 10.0):
            raise ValueError(f"duration must be in [0.05, 10] s, got {d!r}")
        if self.duration_bounds is not None:
            lo, hi = self.duration_bounds
            if not 0 < lo <= hi:
                raise ValueError(
                    f"duration_bounds must satisfy 0 < lo <= hi s, got {self.duration_bounds}"
                )
        if not (math.isfinite(self.clearance_m) and 0 <= self.clearance_m <= 0.1):
            raise ValueError(f"clearance_m must be in [0, 0.1] m, got {self.clearance_m}")
        if not (math.isfinite(self.position_margin) and 0 < self.position_margin <= 10):
            raise ValueError(f"position_margin must be in (0, 10] m, got {self.position_margin}")


@dataclass
class CurvedProblem(Problem):
    """A :class:`~runmad_drake.problems.base.Problem` plus the curve pieces.

    Attributes:
        curve: the :class:`~runmad_drake.transcription.curve.CurveConstraint`.
        clearance: the clearance constraints, or ``None``.
        heading: ``heading(tx, tz) -> (ψ, ∂ψ/∂tx, ∂ψ/∂tz)`` of the simulation [rad].
        nominal_duration: the duration used for the nominal θ and bounds [s].
    """

    curve: curve_mod.CurveConstraint | None = None
    clearance: clearance_mod.ClearanceConstraints | None = None
    heading: object = None
    nominal_duration: float = 0.0

    @property
    def radius(self) -> float:
        """Circle radius [m] (``inf`` = straight)."""
        return self.curve.radius

    def path_description(self) -> dict:
        """``{"radius": r}`` [m] for a finite circle about the origin, else empty."""
        return {"radius": float(self.radius)} if math.isfinite(self.radius) else {}

    def theta(self, duration: float | None = None) -> float:
        """Signed cycle angle θ [rad] at ``duration`` (default: nominal) [s]."""
        return self.curve.theta(self.nominal_duration if duration is None else duration)


def _resolve(settings: CurvedSettings, curved_data) -> tuple[float, tuple[float, float], object]:
    """Radius [m], speed (v_x, v_z) [m/s] and the duration setting."""
    radius = settings.radius
    if radius is None:
        if curved_data is None or curved_data.circular_segment is None:
            raise ValueError("give CurvedSettings.radius (no curved data with a circle)")
        radius = float(curved_data.circular_segment.radius)
    speed = settings.speed
    if speed is None:
        if curved_data is None or curved_data.speed is None:
            raise ValueError("give CurvedSettings.speed (no curved data with a speed)")
        speed = (float(curved_data.speed[0]), float(curved_data.speed[2]))
    duration = settings.duration
    if duration == "data":
        if curved_data is None:
            raise ValueError("give CurvedSettings.duration (no curved data)")
        duration = float(curved_data.duration)
    return float(radius), (float(speed[0]), float(speed[1])), duration


def data_heading(data, n: int) -> np.ndarray:
    """Heading ``ψ_data`` [rad] of tracking ``data`` at phases ``j / n``, j = 0..n−1.

    ``ψ_chord + Δ_rot (φ − ½)``: the direction of the pelvis displacement over the cycle
    (from the data's pelvis_tx/tz cycle shifts, else its speed) plus the data's
    pelvis_rotation drift per cycle, linear in the phase ``φ``.
    """
    dx = data.cycle_shifts.get("pelvis_tx")
    dz = data.cycle_shifts.get("pelvis_tz")
    if dx is None or dz is None:
        if data.speed is None:
            raise ValueError("tracking data need pelvis_tx/tz cycle shifts or a speed")
        dx, dz = float(data.speed[0]), float(data.speed[2])
    psi_chord = math.atan2(-dz, dx)
    drift = float(data.cycle_shifts.get("pelvis_rotation", 0.0))
    phase = np.arange(n) / n
    return psi_chord + drift * (phase - 0.5)


def _rotate_grf(F: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """World GRFs ``(n, 6)`` → heading frame ``R_y(−ψ) F`` per foot, ψ (n,)."""
    c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
    out = F.copy()
    for o in (0, 3):
        out[:, o] = c[:, 0] * F[:, o] - s[:, 0] * F[:, o + 2]
        out[:, o + 2] = s[:, 0] * F[:, o] + c[:, 0] * F[:, o + 2]
    return out


def tracking_targets(
    model, data, settings: CurvedSettings, n: int, speed_norm: float, radius: float, turn: str
):
    """Targets of the curved tracking terms at the ``n`` distinct nodes.

    Returns ``(angle_names, ang_mean (n, 30), ang_var, grf_mean (n, 6), grf_var)``; the
    pelvis_rotation column is relative to the data heading, the GRFs are in the data
    heading frame [BW] (plus the centripetal correction in predict mode).
    """
    names = data_angle_names(model, data)
    rs = tracked_data(data, n)
    psi_d = data_heading(data, n)
    ang = rs.angles(names)
    mean = ang.mean.copy()
    mean[:, names.index("pelvis_rotation")] -= psi_d
    grf = rs.grf()
    gm = _rotate_grf(grf.mean, psi_d)
    if settings.mode == "predict" and settings.grf_centripetal and math.isfinite(radius):
        k = curve_mod.turn_sign(turn) * speed_norm**2 / (constants.GRAVITY * radius)
        gm[:, 2] -= k * gm[:, 1]
        gm[:, 5] -= k * gm[:, 4]
    return names, mean, ang.var, gm, grf.var


def _heading_function(radius: float, turn: str, speed, theta_nom: float):
    if math.isinf(radius):
        psi0 = math.atan2(-speed[1], speed[0])

        def heading(tx, tz):
            tx = np.asarray(tx, float)
            return np.full(tx.shape, psi0), np.zeros(tx.shape), np.zeros(tx.shape)

    else:

        def heading(tx, tz):
            return curve_mod.circle_heading(tx, tz, turn, theta_nom / 2.0)

    return heading


def build_curved(model, dynamics, data, settings: CurvedSettings | None = None, curved_data=None):
    """Transcribe curved running.

    Args:
        model: the loaded model.
        dynamics: :class:`~runmad_drake.dynamics.residual.RunmadDynamics`.
        data: the tracking data: the straight data for ``"predict"``, the curved data for
            ``"track"`` (``None``: the bundled set for the mode).
        settings: :class:`CurvedSettings`.
        curved_data: the measured curved data supplying the default radius, speed and
            duration (``None``: the bundled curved set).

    Returns:
        A :class:`CurvedProblem`.
    """
    from runmad_drake.data.tracking import load_bundled

    settings = settings or CurvedSettings()
    settings.validate()
    if curved_data is None:
        curved_data = load_bundled("curved")
    if data is None:
        data = load_bundled("straight" if settings.mode == "predict" else "curved")
    radius, speed, duration = _resolve(settings, curved_data)
    speed_norm = math.hypot(*speed)
    N = int(settings.n_intervals)
    if duration is None:
        if settings.duration_bounds is not None:
            dbounds = tuple(float(v) for v in settings.duration_bounds)
        else:
            hi = 2.0 if math.isinf(radius) else min(2.0, 0.95 * 2 * radius / speed_norm)
            dbounds = (min(0.2, hi), hi)
        nominal_T = float(np.clip(curved_data.duration, *dbounds))
    else:
        dbounds = (0.2, 2.0)
        nominal_T = float(duration)
    curve_mod.check_radius(radius, speed_norm * (nominal_T if duration is not None else dbounds[1]))
    turn = settings.turn
    theta_nom = curve_mod.chord_angle(radius, speed_norm * nominal_T, turn)

    traj = build_trajectory(
        dynamics,
        N,
        scheme=settings.scheme,
        duration=duration,
        duration_bounds=dbounds,
    )
    prog = traj.prog
    nb = bounds_mod.node_bounds(model.dofs.records, "running").copy()
    heading = _heading_function(radius, turn, speed, theta_nom)
    # pelvis_rotation: the heading range over the cycle ± 90°; tx, tz: the arc's box.
    if math.isinf(radius):
        psi0 = float(heading(0.0, 0.0)[0])
        lo_rot, hi_rot = psi0 - math.pi / 2, psi0 + math.pi / 2
        ends = np.array([[0.0, 0.0], [speed[0] * dbounds[1], speed[1] * dbounds[1]]])
    else:
        th_max = curve_mod.chord_angle(
            radius, speed_norm * (nominal_T if duration is not None else dbounds[1]), turn
        )
        psi0 = -curve_mod.turn_sign(turn) * math.pi / 2
        lo_rot = min(psi0, psi0 + th_max) - math.pi / 2
        hi_rot = max(psi0, psi0 + th_max) + math.pi / 2
        a = np.linspace(0.0, th_max, 64)
        ends = np.column_stack([-radius * np.cos(a), radius * np.sin(a)])
    nb.x_lower[I_ROT], nb.x_upper[I_ROT] = lo_rot, hi_rot
    m_ = settings.position_margin
    nb.x_lower[I_TX], nb.x_upper[I_TX] = ends[:, 0].min() - m_, ends[:, 0].max() + m_
    nb.x_lower[I_TZ], nb.x_upper[I_TZ] = ends[:, 1].min() - m_, ends[:, 1].max() + m_
    bounds_mod.add_node_bounds(prog, traj.x, traj.u, nb)

    cc = curve_mod.add_curve_constraint(traj, radius, speed, turn)
    add_impulse_bands(traj, dynamics, settings.vertical_impulse_band, settings.foot_impulse_band)
    costs = add_effort_terms(model, traj, settings, speed_norm)
    costs.update(
        _add_tracking(model, dynamics, traj, data, settings, heading, speed_norm, radius, turn)
    )
    clr = None
    if settings.clearance:
        clr = clearance_mod.add_clearance_constraints(traj, model, settings.clearance_m)
    return running_problem(
        CurvedProblem, f"curved_{settings.mode}", traj, dynamics, nb, costs, settings, speed,
        data,
        data_guess=data_guess,
        curve=cc,
        clearance=clr,
        heading=heading,
        nominal_duration=nominal_T,
        rebuild=lambda n: build_curved(
            model, dynamics, data, replace(settings, n_intervals=n), curved_data
        ),
        soft_start_weight=SOFT_START_WEIGHT,
        soft_start_rows=SOFT_START_ROWS,
        soft_start_max_iter=SOFT_START_MAX_ITER,
        soft_start_node_fraction=SOFT_START_NODE_FRACTION,
        soft_start_solver_options=dict(SOFT_START_SOLVER_OPTIONS),
        # resample by phase and re-place the pelvis on this circle
        warm_guess=lambda problem, result, base: guess_from_result(problem, result, base=base),
        periodic=False,  # the cycle ends rotated by θ, not shifted
    )  # fmt: skip


def _add_tracking(model, dynamics, traj, data, settings, heading, speed_norm, radius, turn) -> dict:
    """Heading-relative angle tracking and heading-frame GRF tracking (module docstring)."""
    N = traj.n_intervals
    names, am, av, gm, gv = tracking_targets(model, data, settings, N, speed_norm, radius, turn)
    idx = np.array([model.dof_names.index(n) for n in names])
    j_rot = names.index("pelvis_rotation")
    n_grf = 6 if settings.track_grf else 0
    w_ang, w_grf = tracking_weights(len(names), n_grf, settings.grf_to_angle_ratio)
    nq = layout.N_DOF
    base = np.zeros((idx.size, nq))
    base[np.arange(idx.size), idx] = 1.0

    def angle_signal(q, derivatives=True):
        y = q[idx].copy()
        psi, dtx, dtz = heading(q[I_TX], q[I_TZ])
        y[j_rot] -= float(psi)
        if not derivatives:
            return y, None
        dy = base.copy()
        dy[j_rot, I_TX] -= float(dtx)
        dy[j_rot, I_TZ] -= float(dtz)
        return y, dy

    def grf_signal(z, derivatives=True):
        psi, dtx, dtz = heading(z[I_TX], z[I_TZ])
        psi = float(psi)
        if not derivatives:
            F = dynamics.grf(z[:nq], z[nq:])
            return _rotate_grf(F[None], np.array([psi]))[0], None
        F, dF = dynamics.grf_and_jacobian(z[:nq], z[nq:])
        y = _rotate_grf(F[None], np.array([psi]))[0]
        c, s = math.cos(psi), math.sin(psi)
        dpsi = np.zeros(2 * nq)
        dpsi[I_TX], dpsi[I_TZ] = float(dtx), float(dtz)
        dy = dF.copy()
        for o in (0, 3):
            fx, fz = F[o], F[o + 2]
            dy[o] = c * dF[o] - s * dF[o + 2] + (-s * fx - c * fz) * dpsi
            dy[o + 2] = s * dF[o] + c * dF[o + 2] + (c * fx - s * fz) * dpsi
        return y, dy

    out = {"track_angles": [], "track_grf": []}
    wa = settings.tracking_weight * w_ang / N
    for k in range(N):
        ev = TrackingCost(angle_signal, nq, am[k], av[k], wa)
        out["track_angles"].append(
            add_sparse_cost(traj.prog, ev, traj.x[k, layout.Q], f"track_angles[{k}]")
        )
    if n_grf:
        wg = settings.tracking_weight * w_grf / N
        for k in range(N):
            ev = TrackingCost(grf_signal, 2 * nq, gm[k], gv[k], wg)
            zv = np.concatenate([traj.x[k, layout.Q], traj.x[k, layout.QDOT]])
            out["track_grf"].append(add_sparse_cost(traj.prog, ev, zv, f"track_grf[{k}]"))
    else:
        del out["track_grf"]
    return out


# ------------------------------------------------------------------------ initial guess
def data_guess(problem: CurvedProblem, excitation: float = 0.05) -> np.ndarray:
    """Initial guess from the tracked data placed on the circle.

    Joint angles from the data resampled to the nodes; pelvis ``(tx, tz)`` on the circle
    at the polar angle ``θ k / N`` (straight: ``v t``), ``ty`` from the data;
    pelvis_rotation = simulated heading + the data's heading-relative rotation; rates by
    periodic finite differences; ``s = 1``, ``a = e = excitation``, arm controls 0;
    ``T`` the nominal duration. Shape ``(num_vars,)``.
    """
    traj = problem.traj
    model = problem.dynamics.model
    N = traj.n_intervals
    T = problem.nominal_duration
    th = problem.theta(T)
    data = problem.data
    rs = data.resample(N, include_end=True)
    q = np.zeros((N + 1, layout.N_DOF))
    for j, n in enumerate(model.dof_names):
        t = "translation" if n in ("pelvis_tx", "pelvis_ty", "pelvis_tz") else "angle"
        q[:, j] = rs[(t, n)].mean
    psi_d = np.append(
        data_heading(data, N),
        data_heading(data, N)[0] + float(data.cycle_shifts.get("pelvis_rotation", 0.0)),
    )
    place_on_path(problem, q, q[:, I_ROT] - psi_d, th, T)
    return guess_from_coordinates(traj, q, T, excitation)


def place_on_path(
    problem: CurvedProblem, q: np.ndarray, relative_rotation: np.ndarray, theta: float, T: float
) -> None:
    """Put the pelvis of ``q`` ``(N + 1, 33)`` [rad, m] (in place) on the problem's path:
    ``(tx, tz)`` [m] on the circle at the polar angle ``θ k / N`` (straight: ``v t`` with
    ``t = T k / N``) and pelvis_rotation = the path's heading + ``relative_rotation``
    ``(N + 1,)`` [rad]. ``theta``: the cycle angle θ [rad]; ``T``: the duration [s]."""
    n = q.shape[0]
    phase = np.arange(n) / (n - 1)
    if math.isinf(problem.radius):
        v = np.asarray(problem.speed)
        q[:, I_TX] = v[0] * T * phase
        q[:, I_TZ] = v[1] * T * phase
    else:
        a = theta * phase
        q[:, I_TX] = -problem.radius * np.cos(a)
        q[:, I_TZ] = problem.radius * np.sin(a)
    psi = problem.heading(q[:, I_TX], q[:, I_TZ])[0]
    q[:, I_ROT] = psi + relative_rotation


def _result_circle(result) -> tuple[float | None, str]:
    """``(radius [m] or None for straight, turn)`` of a saved running result."""
    radius = result.problem.get("radius")
    turn = (result.problem.get("settings") or {}).get("turn", "left")
    if radius is None or not math.isfinite(float(radius)):
        return None, turn
    return float(radius), turn


def _result_heading(result) -> np.ndarray:
    """Heading of a result's path per node [rad] (a pelvis_rotation angle, ``ψ = 0`` along
    +x): the tangent of its circle for a curved result (radius and turn in
    ``result.problem``, centre at the origin), else the direction of its displacement
    over the cycle (constant); zeros for a single node."""
    x = np.asarray(result.x, float)
    tx, tz = x[:, I_TX], x[:, I_TZ]
    radius, turn = _result_circle(result)
    if radius is not None and x.shape[0] > 1:
        mid = float(np.arctan2(tz[x.shape[0] // 2], -tx[x.shape[0] // 2]))
        return np.asarray(curve_mod.circle_heading(tx, tz, turn, mid)[0], float)
    if x.shape[0] < 2:
        return np.zeros(x.shape[0])
    return np.full(x.shape[0], math.atan2(-(tz[-1] - tz[0]), tx[-1] - tx[0]))


def _path_coordinates(result) -> tuple[np.ndarray, np.ndarray]:
    """A result's pelvis path as (progress along the cycle ``u`` (n,) from 0 to 1, lateral
    offset to the runner's right ``d`` (n,) [m]) relative to its nominal path: the polar
    angle / cycle angle and the radial offset (outward = right for a left turn) on a
    circle, the forward fraction and ``tz`` for straight running; zeros for one node."""
    x = np.asarray(result.x, float)
    n = x.shape[0]
    if n < 2:
        return np.zeros(n), np.zeros(n)
    tx, tz = x[:, I_TX], x[:, I_TZ]
    radius, turn = _result_circle(result)
    if radius is not None:
        alpha = np.unwrap(np.arctan2(tz, -tx))
        u = (alpha - alpha[0]) / (alpha[-1] - alpha[0])
        return u, curve_mod.turn_sign(turn) * (np.hypot(tx, tz) - radius)
    u = (tx - tx[0]) / (tx[-1] - tx[0])
    return u, tz - tz[0] - (tz[-1] - tz[0]) * u


def guess_from_result(problem: CurvedProblem, result, base: np.ndarray | None = None) -> np.ndarray:
    """Warm start from a previous running result (straight or curved, any N, radius, speed).

    The result's states and controls are resampled by cycle phase onto this problem's
    ``N + 1`` nodes. Its pelvis path is mapped onto this problem's path, keeping the
    progress along the cycle and the lateral sway: a point at cycle progress ``u`` and
    ``d`` to the runner's right of the result's nominal path (its circle, or its straight
    line) goes to polar angle ``θ u`` and radius ``r + d`` (left turn; ``r − d`` right
    turn) on this circle (straight: ``v T u`` forward, ``d`` to the right). The pelvis
    rotation keeps its offset from the path heading. All rates are then the backward-Euler
    differences of the coordinates at this problem's nominal duration ``T`` (also the
    duration guess), with node 0's from the periodicity / curve constraint, so that the
    kinematic rows, the periodicity and the curve constraint hold from the start; a result
    of this same problem comes back unchanged. Used for curved-from-straight warm starts
    (the paper's third problem), chains over radii, and standing starts.

    Returns:
        ``(num_vars,)``.
    """
    from runmad_drake.transcription.initial_guess import guess_from_trajectory, resample_nodes

    traj = problem.traj
    N = traj.n_intervals
    T = problem.nominal_duration
    th = problem.theta(T)
    x = resample_nodes(np.asarray(result.x, float), N + 1)
    u = resample_nodes(np.asarray(result.u, float), N + 1)
    q = x[:, layout.Q].copy()
    rel = q[:, I_ROT] - resample_nodes(_result_heading(result)[:, None], N + 1)[:, 0]
    prog_u, right = (resample_nodes(c[:, None], N + 1)[:, 0] for c in _path_coordinates(result))
    if result.n_nodes < 2:
        prog_u = np.arange(N + 1) / N
    if math.isinf(problem.radius):
        v = np.asarray(problem.speed)
        q[:, I_TX] = v[0] * T * prog_u
        q[:, I_TZ] = v[1] * T * prog_u + right
    else:
        sign = curve_mod.turn_sign(problem.settings.turn)
        rho = problem.radius + sign * right
        q[:, I_TX] = -rho * np.cos(th * prog_u)
        q[:, I_TZ] = rho * np.sin(th * prog_u)
    psi = problem.heading(q[:, I_TX], q[:, I_TZ])[0]
    q[:, I_ROT] = psi + rel
    x[:, layout.Q] = q
    x[:, layout.QDOT] = path_rates(problem, q, T)
    return guess_from_trajectory(traj, x, u, duration=T, base=base)


def path_rates(problem: CurvedProblem, q: np.ndarray, T: float) -> np.ndarray:
    """Backward-Euler rates of the coordinates ``q`` ``(N + 1, 33)`` [rad, m] at the
    duration ``T`` [s]: ``q̇_k = (q_k − q_{k−1}) / (T / N)`` for ``k ≥ 1``, so that the
    kinematic rows hold, and node 0's from the periodicity / curve constraint (node ``N``'s
    rates, the pelvis's ``(ṫx, ṫz)`` rotated back by the cycle angle ``θ(T)`` on a
    circle). Returns ``(N + 1, 33)`` [rad/s, m/s]."""
    qd = periodic_backward_euler_rates(q, T)
    pd = qd[-1, [I_TX, I_TZ]]
    if not math.isinf(problem.radius):
        pd = curve_mod.rotation_xz(problem.theta(T)).T @ pd
    qd[0, [I_TX, I_TZ]] = pd
    return qd


# ------------------------------------------------------------------------ evaluation
def curve_report(problem: CurvedProblem, z: np.ndarray) -> dict:
    """Geometry and physics of a solution ``z`` (num_vars,).

    Returns a dict with: ``duration`` [s]; ``theta`` expected [rad]; ``rotation``
    measured (position, velocity, pelvis_rotation) [rad] and ``rotation_error`` (max abs
    difference to θ) [rad]; ``circle`` fit of the pelvis (tx, tz) over the N + 1 nodes
    (``centre`` [m], ``radius`` [m], ``radius_error`` relative); ``min_leg_distance``
    [m] and ``min_clearance_g`` (min over nodes and sphere pairs of ``g`` [m²]);
    ``inward_impulse`` ∫ F_inward dt [N s] against ``centripetal_impulse`` m v²/r T;
    ``mean_pelvis_obliquity`` and ``mean_lumbar_bending`` [rad].
    """
    traj = problem.traj
    model = problem.dynamics.model
    X = z[traj.var_index(traj.x)]
    T = traj.duration_value(z)
    th = problem.theta(T) if math.isfinite(problem.radius) else 0.0
    rot = curve_mod.end_to_start_rotation(X[0], X[-1])
    out: dict = {"duration": T, "theta": th, "rotation": rot}
    out["rotation_error"] = (
        max(abs(v - th) for v in rot.values()) if math.isfinite(problem.radius) else float("nan")
    )
    tx, tz = X[:, I_TX], X[:, I_TZ]
    if math.isfinite(problem.radius):
        cx, cz, r = curve_mod.fit_circle(tx, tz)
        # the periodic continuation: the cycle rotated by j θ, for one full revolution
        n_rep = max(1, math.ceil(2 * math.pi / abs(th)))
        pts = np.column_stack([tx[:-1], tz[:-1]])
        rep = np.vstack([pts @ curve_mod.rotation_xz(j * th).T for j in range(n_rep)])
        fx, fz, fr = curve_mod.fit_circle(rep[:, 0], rep[:, 1])
        out["circle"] = {
            "centre": (fx, fz),
            "centre_distance": math.hypot(fx, fz),
            "radius": fr,
            "radius_error": fr / problem.radius - 1.0,
            "one_cycle_fit": {"centre": (cx, cz), "radius": r},
            "radial_deviation_max": float(np.abs(np.hypot(tx, tz) - problem.radius).max()),
        }
    leg = min_leg_distance(model, X[:, layout.Q])
    out["min_leg_distance"] = leg["min"]
    out["min_leg_pair"] = leg["pair"]
    if problem.clearance is not None:
        ev = problem.clearance.evaluator
        out["min_clearance_g"] = float(
            min(ev.value(X[k, layout.Q]).min() for k in problem.clearance.nodes)
        )
    N = traj.n_intervals
    h = T / N
    imp = 0.0
    for k in range(1, N + 1):  # backward Euler quadrature
        F = problem.dynamics.grf_and_jacobian(X[k, layout.Q], X[k, layout.QDOT])[0]
        F = (F[:3] + F[3:]) * constants.BODY_WEIGHT
        p = np.array([tx[k], tz[k]])
        if math.isfinite(problem.radius):
            inward = -p / np.linalg.norm(p)
        else:
            inward = np.zeros(2)
        imp += h * float(F[0] * inward[0] + F[2] * inward[1])
    out["inward_impulse"] = imp
    if math.isfinite(problem.radius):
        v = math.hypot(*problem.speed)
        out["centripetal_impulse"] = model.total_mass * v * v / problem.radius * T
    out["mean_pelvis_obliquity"] = float(X[:N, model.dof_names.index("pelvis_obliquity")].mean())
    out["mean_lumbar_bending"] = float(X[:N, model.dof_names.index("lumbar_bending")].mean())
    return out
