"""Knee translation functions: the tibia origin in the femur joint frame vs knee angle.

The runMaD knee (OpenSim CustomJoint ``knee_r``/``knee_l``) rotates the tibia about the
femur z axis by the knee angle θ [rad] and translates it by ``(f_x(θ), f_y(θ), 0)`` [m]
along the femur-frame x and y axes. Two interchangeable representations:

* :class:`SimmSpline` – OpenSim's ``SimmSpline`` exactly (the cubic spline with the
  SIMM/Forsythe–Malcolm–Moler end conditions: third derivatives at the ends from divided
  differences over the first/last four knots; linear extrapolation with the end slope
  outside the knots, where the second derivative is 0). Used by OpenSim; default here.
* :class:`Polynomial` – the toolbox's degree-4 least-squares fit to the same knots
  (gait3d_pelvis213.c), coefficients highest power first.

Both evaluate value, first and second derivative, vectorised over θ (any shape).
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray


class SimmSpline:
    """OpenSim ``SimmSpline`` through knots ``x`` (n,) [rad] and values ``y`` (n,) [m].

    Coefficients follow OpenSim's ``SimmSpline::calcCoefficients`` (n ≥ 4 here); on
    interval k, ``f = y_k + d(b_k + d(c_k + d·d_k))`` with ``d = θ − x_k``.
    """

    def __init__(self, x: Sequence[float], y: Sequence[float]) -> None:
        self.x = np.asarray(x, dtype=float)
        self.y = np.asarray(y, dtype=float)
        n = self.x.size
        if n < 4:
            raise ValueError("SimmSpline needs at least 4 knots here")
        xs, ys = self.x, self.y
        b = np.zeros(n)
        c = np.zeros(n)
        d = np.zeros(n)
        nm1, nm2 = n - 1, n - 2
        d[0] = xs[1] - xs[0]
        c[1] = (ys[1] - ys[0]) / d[0]
        for i in range(1, nm1):
            d[i] = xs[i + 1] - xs[i]
            b[i] = 2.0 * (d[i - 1] + d[i])
            c[i + 1] = (ys[i + 1] - ys[i]) / d[i]
            c[i] = c[i + 1] - c[i]
        b[0] = -d[0]
        b[nm1] = -d[nm2]
        c[0] = 0.0
        c[nm1] = 0.0
        d31 = xs[3] - xs[1]
        d20 = xs[2] - xs[0]
        d1 = xs[nm1] - xs[n - 3]
        d2 = xs[nm2] - xs[n - 4]
        d30 = xs[3] - xs[0]
        d3 = xs[nm1] - xs[n - 4]
        c[0] = c[2] / d31 - c[1] / d20
        c[nm1] = c[nm2] / d1 - c[n - 3] / d2
        c[0] = c[0] * d[0] * d[0] / d30
        c[nm1] = -c[nm1] * d[nm2] * d[nm2] / d3
        for i in range(1, n):
            t = d[i - 1] / b[i - 1]
            b[i] -= t * d[i - 1]
            c[i] -= t * c[i - 1]
        c[nm1] /= b[nm1]
        for j in range(nm1):
            i = nm2 - j
            c[i] = (c[i] - d[i] * c[i + 1]) / b[i]
        b[nm1] = (ys[nm1] - ys[nm2]) / d[nm2] + d[nm2] * (c[nm2] + 2.0 * c[nm1])
        for i in range(nm1):
            b[i] = (ys[i + 1] - ys[i]) / d[i] - d[i] * (c[i + 1] + 2.0 * c[i])
            d[i] = (c[i + 1] - c[i]) / d[i]
            c[i] *= 3.0
        c[nm1] *= 3.0
        d[nm1] = d[nm2]
        self.b, self.c, self.d = b, c, d
        self._xl, self._yl = xs.tolist(), ys.tolist()
        self._bl, self._cl, self._dl = b.tolist(), c.tolist(), d.tolist()

    def evaluate(
        self, theta: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(f, f', f'') at θ (any shape) [m, m/rad, m/rad²], with one interval search."""
        th = np.asarray(theta, dtype=float)
        if th.ndim == 0:
            return tuple(np.asarray(v) for v in self._evaluate_scalar(float(th)))
        xs = self.x
        k = np.clip(np.searchsorted(xs, th, side="right") - 1, 0, xs.size - 2)
        lo = th < xs[0]
        hi = th > xs[-1]
        ins = ~(lo | hi)
        dx = th - xs[k]
        bk, ck, dk = self.b[k], self.c[k], self.d[k]
        f = self.y[k] + dx * (bk + dx * (ck + dx * dk))
        d1 = bk + dx * (2.0 * ck + 3.0 * dx * dk)
        d2 = (2.0 * ck + 6.0 * dx * dk) * ins
        if not ins.all():
            f = np.where(lo, self.y[0] + (th - xs[0]) * self.b[0], f)
            f = np.where(hi, self.y[-1] + (th - xs[-1]) * self.b[-1], f)
            d1 = np.where(lo, self.b[0], np.where(hi, self.b[-1], d1))
        return f, d1, d2

    def _evaluate_scalar(self, t: float) -> tuple[float, float, float]:
        """Fast pure-Python (f, f', f'') for one float θ (same formulas)."""
        xs = self._xl
        if t < xs[0]:
            return self._yl[0] + (t - xs[0]) * self._bl[0], self._bl[0], 0.0
        if t > xs[-1]:
            return self._yl[-1] + (t - xs[-1]) * self._bl[-1], self._bl[-1], 0.0
        k = min(max(bisect.bisect_right(xs, t) - 1, 0), len(xs) - 2)
        dx = t - xs[k]
        b, c, d = self._bl[k], self._cl[k], self._dl[k]
        return (
            self._yl[k] + dx * (b + dx * (c + dx * d)),
            b + dx * (2.0 * c + 3.0 * dx * d),
            2.0 * c + 6.0 * dx * d,
        )

    def __call__(self, theta: ArrayLike, deriv: int = 0) -> NDArray[np.float64]:
        """Value (deriv=0) [m], first (1) [m/rad] or second (2) [m/rad²] derivative at θ."""
        th = np.asarray(theta, dtype=float)
        xs = self.x
        k = np.clip(np.searchsorted(xs, th, side="right") - 1, 0, xs.size - 2)
        dx = th - xs[k]
        yk, bk, ck, dk = self.y[k], self.b[k], self.c[k], self.d[k]
        if deriv == 0:
            inside = yk + dx * (bk + dx * (ck + dx * dk))
            lo = self.y[0] + (th - xs[0]) * self.b[0]
            hi = self.y[-1] + (th - xs[-1]) * self.b[-1]
        elif deriv == 1:
            inside = bk + dx * (2.0 * ck + 3.0 * dx * dk)
            lo = np.full_like(th, self.b[0])
            hi = np.full_like(th, self.b[-1])
        elif deriv == 2:
            inside = 2.0 * ck + 6.0 * dx * dk
            lo = np.zeros_like(th)
            hi = np.zeros_like(th)
        else:
            raise ValueError("deriv must be 0, 1 or 2")
        return np.where(th < xs[0], lo, np.where(th > xs[-1], hi, inside))


class Polynomial:
    """Polynomial ``Σ c_i θ^(N−i)`` with coefficients highest power first (numpy.polyval)."""

    def __init__(self, coefs_highest_first: Sequence[float]) -> None:
        self.coefs = np.asarray(coefs_highest_first, dtype=float)
        self.d1 = np.polyder(self.coefs, 1)
        self.d2 = np.polyder(self.coefs, 2)

    def evaluate(
        self, theta: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(f, f', f'') at θ (any shape) [m, m/rad, m/rad²]."""
        return self(theta, 0), self(theta, 1), self(theta, 2)

    def __call__(self, theta: ArrayLike, deriv: int = 0) -> NDArray[np.float64]:
        """Value (deriv=0) [m], first (1) [m/rad] or second (2) [m/rad²] derivative at θ."""
        th = np.asarray(theta, dtype=float)
        if deriv == 0:
            return np.polyval(self.coefs, th)
        if deriv == 1:
            return np.polyval(self.d1, th)
        if deriv == 2:
            return np.polyval(self.d2, th)
        raise ValueError("deriv must be 0, 1 or 2")


KneeFunction = SimmSpline | Polynomial


def knee_functions(knee_coupling: dict, side: str, kind: str = "spline") -> tuple:
    """The (f_x, f_y) translation functions of knee ``side`` ("r"/"l") from the sidecar's
    ``knee_coupling`` record; ``kind`` is ``"spline"`` (OpenSim) or ``"polynomial"`` (toolbox).

    Each returned callable maps θ [rad] to the tibia-origin offset along femur x / y [m],
    *including* the constant ``location_in_parent`` component of that axis.
    """
    rec = knee_coupling[f"knee_{side}"]
    out = []
    for axis in ("x", "y"):
        a = rec[axis]
        if kind == "spline":
            f = SimmSpline(a["spline_x"], np.asarray(a["spline_y"]) + a["offset_m"])
        elif kind == "polynomial":
            co = np.array(a["polyfit4_coefs_highest_first"], dtype=float)
            co[-1] += a["offset_m"]
            f = Polynomial(co)
        else:
            raise ValueError(f"knee must be 'spline' or 'polynomial', not {kind!r}")
        out.append(f)
    return tuple(out)
