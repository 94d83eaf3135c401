"""Curve constraint: a periodic running cycle on a circle (toolbox curveConstraint_pelvis213).

Geometry (world frame: x forward, y up, z right; rotations about +y are right-handed,
i.e. counter-clockwise seen from above, and turn the x axis towards −z, the runner's
left):

* the circle of radius ``r`` [m] lies in the ground plane about the vertical axis
  through the origin; the pelvis starts at ``tx = −r``, ``tz = 0`` (paper Table S2
  caption);
* chord ``c = ‖v‖ · T`` [m] (``v`` the prescribed speed vector [m/s], only its norm enters,
  ``T`` the cycle duration [s]); the cycle turns the body by
  ``θ = s · 2 asin(c / (2 r))`` [rad] with ``s = +1`` for a **left** turn
  (counter-clockwise from above, pelvis_rotation increasing) and ``s = −1`` for a right
  turn;
* the last node is the first node rotated by ``R_y(θ)`` about the origin:
  ``(tx, tz)_N = R(θ) (tx, tz)_0``, ``(ṫx, ṫz)_N = R(θ) (ṫx, ṫz)_0`` with
  ``R(θ) = [[cos θ, sin θ], [−sin θ, cos θ]]`` acting on ``(x, z)``,
  ``pelvis_rotation_N = pelvis_rotation_0 + θ``; every other state and every control is
  equal (the joint angles are relative, so they do not rotate; ``pelvis_ty`` is vertical).

Because the circle is centred at the origin and the pelvis starts at ``(−r, 0)``, the
runner starts heading **+z** on a left turn (pelvis_rotation ≈ −π/2, centre on its left
at +x) and **−z** on a right turn (pelvis_rotation ≈ +π/2). The mean velocity over the
cycle is the chord ``(p_N − p_0) / T`` of length ``‖v‖``; the direction of the given
speed vector is not used on a circle. :func:`circle_heading` gives the tangent heading at
any pelvis position.

``r = ∞`` is the straight periodicity: ``(tx, tz)_N = (tx, tz)_0 + v T`` with the given
speed vector ``v = (v_x, v_z)``, everything else equal, the pelvis starts at (0, 0).

:class:`CurveEvaluator` holds the five rows that involve the rotation (``tx``, ``tz``,
``pelvis_rotation``, ``ṫx``, ``ṫz``) as a sparse evaluator with exact Jacobian including
``∂θ/∂T = s ‖v‖ / (r √(1 − a²))`` and ``∂θ/∂v_j = s T v_j / (‖v‖ r √(1 − a²))``,
``a = c / (2r)``; :func:`add_curve_constraint` adds it plus the linear equalities of the
other states and controls.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from runmad_drake import layout
from runmad_drake.solvers import add_sparse_constraint
from runmad_drake.transcription.constraints import add_periodicity

TURNS = ("left", "right")

#: DOF indices (toolbox order) of pelvis_rotation, pelvis_tx, pelvis_tz.
I_ROT, I_TX, I_TZ = layout.I_ROT, layout.I_TX, layout.I_TZ


def turn_sign(turn: str) -> int:
    """``+1`` for ``"left"`` (counter-clockwise from above), ``−1`` for ``"right"``."""
    if turn not in TURNS:
        raise ValueError(f"turn must be one of {TURNS}, got {turn!r}")
    return 1 if turn == "left" else -1


def chord_angle(radius: float, chord: float, turn: str = "left") -> float:
    """Signed angle ``θ = s · 2 asin(c / 2r)`` [rad] of a chord ``c`` [m] on radius ``r`` [m].

    Raises:
        ValueError: ``r`` not > ``c / 2`` (names the radius, the chord and the bound).
    """
    check_radius(radius, chord)
    if math.isinf(radius):
        return 0.0
    return turn_sign(turn) * 2.0 * math.asin(chord / (2.0 * radius))


def check_radius(radius: float, chord: float) -> None:
    """Raise ``ValueError`` unless ``radius`` [m] > ``chord / 2`` [m] (``inf`` allowed)."""
    if not (isinstance(radius, int | float) and radius > 0) or math.isnan(radius):
        raise ValueError(f"radius must be a number > 0 m (or inf), got {radius!r}")
    if not (math.isfinite(chord) and chord >= 0):
        raise ValueError(f"chord must be a finite number >= 0 m, got {chord!r}")
    if not radius > chord / 2.0:
        raise ValueError(
            f"radius {radius:g} m is too small for the chord {chord:g} m run in one cycle "
            f"(speed × duration): the radius must exceed chord / 2 = {chord / 2:g} m"
        )


def start_position(radius: float) -> tuple[float, float]:
    """Pelvis ``(tx, tz)`` [m] at node 0: ``(−r, 0)``, or ``(0, 0)`` for ``r = ∞``."""
    return (0.0, 0.0) if math.isinf(radius) else (-float(radius), 0.0)


def rotation_xz(theta: float) -> np.ndarray:
    """``R_y(θ)`` restricted to ``(x, z)``: ``[[cos θ, sin θ], [−sin θ, cos θ]]``."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, s], [-s, c]])


def circle_heading(
    tx: np.ndarray, tz: np.ndarray, turn: str = "left", mid_angle: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Heading of the circle tangent at pelvis positions, as a pelvis_rotation angle.

    The polar angle of ``p = (tx, tz)`` about the origin, measured like θ from the start
    direction ``(−1, 0)``, is ``α = atan2(tz, −tx)`` (evaluated relative to ``mid_angle``
    [rad] so that angles within ±π of it are continuous); the tangent heading is
    ``ψ = α − s π/2`` (left: ``ψ(0) = −π/2``, facing +z).

    Args:
        tx, tz: pelvis coordinates [m], any equal shapes (not at the origin).
        turn: ``"left"`` or ``"right"``.
        mid_angle: branch centre for α [rad] (e.g. θ/2).

    Returns:
        ``(ψ, ∂ψ/∂tx, ∂ψ/∂tz)`` [rad, rad/m, rad/m].
    """
    s = turn_sign(turn)
    tx = np.asarray(tx, dtype=float)
    tz = np.asarray(tz, dtype=float)
    X, Z = -tx, tz
    cm, sm = math.cos(mid_angle), math.sin(mid_angle)
    # rotate (X, Z) by -mid_angle in the (X, Z) polar sense
    Xr = cm * X + sm * Z
    Zr = -sm * X + cm * Z
    alpha = mid_angle + np.arctan2(Zr, Xr)
    rho2 = X * X + Z * Z
    d_tx = Z / rho2  # dα/dtx = -dα/dX = Z/ρ²
    d_tz = X / rho2  # dα/dtz = dα/dZ = X/ρ²
    return alpha - s * math.pi / 2.0, d_tx, d_tz


class CurveEvaluator:
    """The five rotated rows of the curve constraint (value 0 at a feasible point).

    Input ``z`` (in this order): ``[tx_0, tz_0, rot_0, ṫx_0, ṫz_0, tx_N, tz_N, rot_N, ṫx_N,
    ṫz_N]`` [m, m, rad, m/s, m/s], then ``T`` [s] if the duration is free, then
    ``(v_x, v_z)`` [m/s] if the speed is a variable.

    Output (5,): ``[p_N − R(θ) p_0 (2), rot_N − rot_0 − θ, ṗ_N − R(θ) ṗ_0 (2)]``; for
    ``r = ∞``: ``[p_N − p_0 − v T, rot_N − rot_0, ṗ_N − ṗ_0]``.

    Args:
        radius: circle radius [m] (``math.inf`` = straight).
        turn: ``"left"`` or ``"right"``.
        speed: ``(v_x, v_z)`` [m/s] if fixed, else ``None`` (speed inputs present).
        duration: fixed ``T`` [s], or ``None`` (``T`` input present).
        max_duration: largest ``T`` [s] the solver may try (``T`` an input: the upper
            bound of a free or pinned duration), used to check that
            ``r > ‖v‖ T_max / 2``; max_speed likewise for a free speed (norm).
    """

    num_outputs = 5

    def __init__(
        self,
        radius: float,
        turn: str = "left",
        speed: Sequence[float] | None = (1.0, 0.0),
        duration: float | None = None,
        max_duration: float | None = None,
        max_speed: float | None = None,
    ) -> None:
        self.sign = turn_sign(turn)
        self.turn = turn
        self.radius = float(radius)
        self.straight = math.isinf(self.radius)
        if duration is not None and not duration > 0:
            raise ValueError(f"duration must be > 0 s, got {duration}")
        self.duration = None if duration is None else float(duration)
        self.speed = None if speed is None else np.asarray(speed, dtype=float).reshape(2)
        if self.speed is not None and not np.linalg.norm(self.speed) > 0:
            raise ValueError(f"speed must be nonzero, got {tuple(self.speed)}")
        T_max = self.duration if self.duration is not None else max_duration
        v_max = float(np.linalg.norm(self.speed)) if self.speed is not None else max_speed
        if T_max is None or v_max is None:
            raise ValueError("give max_duration (free T) and max_speed (free speed)")
        check_radius(self.radius, v_max * T_max)
        n = 10
        self.off_T = None
        if self.duration is None:
            self.off_T = n
            n += 1
        self.off_v = None
        if self.speed is None:
            self.off_v = n
            n += 2
        self.num_inputs = n
        rows = [0, 0, 0, 1, 1, 1, 2, 2, 3, 3, 3, 4, 4, 4]
        cols = [0, 1, 5, 0, 1, 6, 2, 7, 3, 4, 8, 3, 4, 9]
        extra = [c for c in (self.off_T,) if c is not None]
        if self.off_v is not None:
            extra += [self.off_v, self.off_v + 1]
        for c in extra:
            if self.straight:
                # only the translations depend on T and v (shift v T)
                for r_ in (0, 1):
                    rows.append(r_)
                    cols.append(c)
            else:
                for r_ in range(5):
                    rows.append(r_)
                    cols.append(c)
        self.sparsity = (np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64))

    # ----------------------------------------------------------------------------- helpers
    def _T_v(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        T = float(z[self.off_T]) if self.off_T is not None else self.duration
        v = (
            np.asarray(z[self.off_v : self.off_v + 2], float)
            if self.off_v is not None
            else self.speed
        )
        return T, v

    def theta(self, z: np.ndarray) -> tuple[float, float, np.ndarray]:
        """``(θ, ∂θ/∂T, ∂θ/∂v (2,))`` at ``z`` [rad, rad/s, rad s/m]."""
        T, v = self._T_v(z)
        if self.straight:
            return 0.0, 0.0, np.zeros(2)
        vn = float(np.hypot(*v))
        a = vn * T / (2.0 * self.radius)
        if not a < 1.0:
            raise ValueError(
                f"radius {self.radius:g} m is too small for the chord {vn * T:g} m: "
                f"it must exceed chord / 2 = {vn * T / 2:g} m"
            )
        th = self.sign * 2.0 * math.asin(a)
        k = self.sign / (self.radius * math.sqrt(1.0 - a * a))
        return th, k * vn, k * T * v / vn

    def value(self, z: np.ndarray) -> np.ndarray:
        """Residual (5,) [m, m, rad, m/s, m/s]."""
        return self.value_and_jacobian(z)[0]

    def value_and_jacobian(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residual (5,) and Jacobian values in ``sparsity`` order."""
        z = np.asarray(z, dtype=float)
        p0, rot0, pd0 = z[[0, 1]], z[2], z[[3, 4]]
        pN, rotN, pdN = z[[5, 6]], z[7], z[[8, 9]]
        T, v = self._T_v(z)
        th, dth_dT, dth_dv = self.theta(z)
        R = rotation_xz(th)
        dR = np.array([[-math.sin(th), math.cos(th)], [-math.cos(th), -math.sin(th)]])
        if self.straight:
            f = np.concatenate([pN - p0 - v * T, [rotN - rot0], pdN - pd0])
        else:
            f = np.concatenate([pN - R @ p0, [rotN - rot0 - th], pdN - R @ pd0])
        # base entries: rows/cols as in __init__
        data = [
            -R[0, 0], -R[0, 1], 1.0,
            -R[1, 0], -R[1, 1], 1.0,
            -1.0, 1.0,
            -R[0, 0], -R[0, 1], 1.0,
            -R[1, 0], -R[1, 1], 1.0,
        ]  # fmt: skip
        # d f / d θ (5,)
        dth_rows = np.concatenate([-(dR @ p0), [-1.0], -(dR @ pd0)])
        derivs = []
        if self.off_T is not None:
            derivs.append(("T", dth_dT))
        if self.off_v is not None:
            derivs.append(("vx", dth_dv[0]))
            derivs.append(("vz", dth_dv[1]))
        for name, dth in derivs:
            if self.straight:
                if name == "T":
                    data += [-v[0], -v[1]]
                elif name == "vx":
                    data += [-T, 0.0]
                else:
                    data += [0.0, -T]
            else:
                data += list(dth_rows * dth)
        return f, np.asarray(data, dtype=float)


@dataclass
class CurveConstraint:
    """What :func:`add_curve_constraint` added.

    Attributes:
        evaluator: the :class:`CurveEvaluator`.
        binding: its constraint binding.
        radius [m], turn, speed (v_x, v_z) [m/s].
    """

    evaluator: CurveEvaluator
    binding: object
    radius: float
    turn: str
    speed: tuple[float, float]

    def theta(self, duration: float) -> float:
        """Signed cycle angle θ [rad] for a duration [s]."""
        return chord_angle(self.radius, float(np.hypot(*self.speed)) * duration, self.turn)


def curve_state_indices() -> list[int]:
    """State indices (of the 250) of the five rotated rows, in evaluator order."""
    q, qd = layout.Q_OFFSET, layout.QDOT_OFFSET
    return [q + I_TX, q + I_TZ, q + I_ROT, qd + I_TX, qd + I_TZ]


def add_curve_constraint(
    traj,
    radius: float,
    speed: Sequence[float],
    turn: str = "left",
    fix_start: bool = True,
) -> CurveConstraint:
    """Add the curve constraint (or, for ``radius = inf``, the straight periodicity).

    Args:
        traj: trajectory with ``N ≥ 1`` (``T`` free or fixed).
        radius: circle radius [m] (``math.inf`` = straight running).
        speed: ``(v_x, v_z)`` [m/s]; its norm sets the chord ``‖v‖ T``.
        turn: ``"left"`` or ``"right"``.
        fix_start: fix the pelvis at node 0 to :func:`start_position`.

    Raises:
        ValueError: radius not > ‖v‖ T_max / 2 (T_max the constant duration, or the
            upper bound of a free or pinned duration: a pinned one's is
            ``(1 + PIN_BOX)`` times its value).
    """
    if traj.n_intervals < 1:
        raise ValueError("the curve constraint needs a trajectory with at least one interval")
    speed = tuple(float(s) for s in speed)
    T_max = None
    if traj.duration is not None:  # free or pinned: the largest T within its bounds
        T_max = -np.inf
        for b in traj.prog.bounding_box_constraints():
            for k, var in enumerate(b.variables()):
                if var.get_id() == traj.duration.get_id():
                    T_max = max(T_max, float(b.evaluator().upper_bound()[k]))
        if not np.isfinite(T_max):
            raise ValueError("a free duration needs a finite upper bound for the curve constraint")
    ev = CurveEvaluator(radius, turn, speed, traj.constant_duration, max_duration=T_max)
    idx = curve_state_indices()
    parts = [traj.x[0, idx], traj.x[-1, idx]]
    if traj.duration is not None:
        parts.append(np.array([traj.duration]))
    b = add_sparse_constraint(traj.prog, ev, 0.0, 0.0, np.concatenate(parts), "curve")
    add_periodicity(traj, None, exclude_states=idx)
    if fix_start:
        tx0, tz0 = start_position(radius)
        traj.prog.AddBoundingBoxConstraint(
            np.array([tx0, tz0]), np.array([tx0, tz0]), traj.x[0, [I_TX, I_TZ]]
        )
    return CurveConstraint(ev, b, float(radius), turn, speed)


def end_to_start_rotation(x0: np.ndarray, xN: np.ndarray) -> dict[str, float]:
    """Measured rotation between the first and last node states (250,) each.

    Returns the angle [rad] that maps ``(tx, tz)_0`` to ``(tx, tz)_N`` (about the origin),
    the same for the pelvis velocity, and ``rot_N − rot_0``.
    """

    def ang(a, b):
        # R(θ) a = b with R = [[c, s], [-s, c]] → θ = atan2(a_z b_x − a_x b_z, a·b)
        return math.atan2(a[1] * b[0] - a[0] * b[1], a[0] * b[0] + a[1] * b[1])

    q, qd = layout.Q_OFFSET, layout.QDOT_OFFSET
    p0, pN = x0[[q + I_TX, q + I_TZ]], xN[[q + I_TX, q + I_TZ]]
    v0, vN = x0[[qd + I_TX, qd + I_TZ]], xN[[qd + I_TX, qd + I_TZ]]
    return {
        "position": ang(p0, pN),
        "velocity": ang(v0, vN),
        "pelvis_rotation": float(xN[q + I_ROT] - x0[q + I_ROT]),
    }


def fit_circle(tx: np.ndarray, tz: np.ndarray) -> tuple[float, float, float]:
    """Least-squares (Kåsa) circle through points: ``(centre_x, centre_z, radius)`` [m]."""
    tx, tz = np.asarray(tx, float), np.asarray(tz, float)
    A = np.column_stack([2 * tx, 2 * tz, np.ones_like(tx)])
    b = tx**2 + tz**2
    (cx, cz, k), *_ = np.linalg.lstsq(A, b, rcond=None)
    return float(cx), float(cz), float(math.sqrt(k + cx * cx + cz * cz))
