"""Muscle path polynomials fitted to OpenSim over the range of motion of running.

The toolbox's polynomials (``path_toolbox`` in the sidecar) were fitted over ranges
(``fit_range_toolbox_rad``) that running leaves: the bundled straight-running data reach
24° hip adduction (fit range ±13°) and 20° lumbar bending (±8°), where the polynomials are
continued linearly and their moment arms differ from OpenSim's by up to 22.5 mm
(benchmarks/results/opensim_round_trip_n50.md). The converter
(:mod:`runmad_drake.model.convert`) therefore refits every muscle's length polynomial to
the OpenSim model over :func:`widened_fit_ranges`, with the toolbox's polynomial form and
evaluation rule (:class:`runmad_drake.dynamics.muscles.MusclePaths`):

* samples: a grid of :data:`GRID_STEPS` values per spanned coordinate over its range (all
  other coordinates at 0), OpenSim's muscle–tendon length and moment arms at each
  (:mod:`runmad_drake.osim_scripts.sample_paths`);
* form: ``L(q) = Σ_j c_j Π_k q_k^e_jk`` with total degree ≤ :data:`MAX_ORDER`;
* fit: least squares on the lengths and the moment arms ``−∂L/∂q`` together (both in m,
  equal weights), terms chosen by forward selection (each step adds the monomial that
  lowers the residual most) until :data:`MAX_TERMS` terms or until a term lowers the RMS
  residual by less than :data:`MIN_IMPROVEMENT`; coefficients rounded to
  :data:`COEFFICIENT_DIGITS` significant digits, so the converter's output does not follow
  the last bits of the machine's LAPACK.

Plain numpy; OpenSim runs in its own process.
"""

from __future__ import annotations

import csv
import gzip
import itertools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

#: Grid values per spanned coordinate (the toolbox: 6 over its narrower ranges).
GRID_STEPS = 7
#: Largest total degree of a term (the toolbox's order 4).
MAX_ORDER = 4
#: Most terms per muscle (the toolbox's 40).
MAX_TERMS = 40
#: A new term must lower the RMS residual by at least this fraction (the toolbox: 0.01).
MIN_IMPROVEMENT = 0.01
#: Significant digits kept of each coefficient.
COEFFICIENT_DIGITS = 12
#: Margin added beyond the data's mean ± 2 SD, and the rounding step of a range [deg].
RANGE_MARGIN_DEG = 5.0

#: The bundled measured running data (straight and curved) the ranges must cover.
TRACKING_FILES = ("running_3D.csv.gz", "curvedRunning_3D.csv.gz")


def data_angle_ranges(files: Sequence[Path]) -> dict[str, tuple[float, float]]:
    """The smallest and largest of mean ± 2 SD of every angle over the tracking tables
    ``files`` (the bundled ``type,name,unit,sample_index,mean,var`` CSVs) [rad]."""
    lo: dict[str, float] = {}
    hi: dict[str, float] = {}
    for path in files:
        with gzip.open(path, "rt") as f:
            for row in csv.DictReader(f):
                if row["type"] != "angle":
                    continue
                m, sd = float(row["mean"]), math.sqrt(float(row["var"]))
                name = row["name"]
                lo[name] = min(lo.get(name, math.inf), m - 2 * sd)
                hi[name] = max(hi.get(name, -math.inf), m + 2 * sd)
    return {n: (lo[n], hi[n]) for n in lo}


def widened_fit_ranges(
    toolbox: Mapping[str, Sequence[float] | None],
    data: Mapping[str, tuple[float, float]],
    symmetric: Sequence[str] = (),
) -> dict[str, list[float] | None]:
    """Fit ranges [rad] that hold the toolbox's and the data's: per coordinate with a
    toolbox range, the union of it and the data's mean ± 2 SD plus
    :data:`RANGE_MARGIN_DEG`, rounded outward to whole multiples of that margin; right and
    left get the same range (the union of both sides' data); a coordinate in ``symmetric``
    (one the mirror map negates onto itself: lumbar bending and rotation) gets a range
    symmetric about 0, so that a muscle's fit is the mirror image of its partner's (a
    half-cycle problem needs dynamics that commute with the mirror map).

    Args:
        toolbox: coordinate -> ``[lo, hi]`` [rad] or None (no muscle polynomial uses it).
        data: coordinate -> ``(lo, hi)`` [rad] from :func:`data_angle_ranges`.
    """

    def side_free(name: str) -> str:
        return name[:-2] if name.endswith(("_r", "_l")) else name

    merged: dict[str, tuple[float, float]] = {}
    for name, (a, b) in data.items():
        key = side_free(name)
        old = merged.get(key, (math.inf, -math.inf))
        merged[key] = (min(old[0], a), max(old[1], b))
    step = RANGE_MARGIN_DEG
    out: dict[str, list[float] | None] = {}
    for name, rng in toolbox.items():
        if rng is None:
            out[name] = None
            continue
        lo_deg, hi_deg = math.degrees(rng[0]), math.degrees(rng[1])
        if side_free(name) in merged:
            a, b = (math.degrees(v) for v in merged[side_free(name)])
            lo_deg = min(lo_deg, step * math.floor((a - step) / step))
            hi_deg = max(hi_deg, step * math.ceil((b + step) / step))
        if name in symmetric:
            lo_deg, hi_deg = -max(-lo_deg, hi_deg), max(-lo_deg, hi_deg)
        out[name] = [math.radians(lo_deg), math.radians(hi_deg)]
    return out


def grid(ranges: Sequence[Sequence[float]], steps: int = GRID_STEPS) -> np.ndarray:
    """All combinations of ``steps`` equally spaced values per range, (steps^n, n) [rad]."""
    axes = [np.linspace(a, b, steps) for a, b in ranges]
    return np.array(list(itertools.product(*axes)), dtype=float).reshape(-1, len(ranges))


def monomials(n: int, order: int = MAX_ORDER) -> list[tuple[int, ...]]:
    """Exponent tuples of the monomials in ``n`` variables with total degree ≤ ``order``,
    constant first, then by degree."""
    terms = [e for e in itertools.product(range(order + 1), repeat=n) if sum(e) <= order]
    return sorted(terms, key=lambda e: (sum(e), tuple(-x for x in e)))


def _basis(q: np.ndarray, exps: Sequence[tuple[int, ...]]) -> tuple[np.ndarray, np.ndarray]:
    """Values (P, T) and derivatives (P, n, T) of the monomials at the poses q (P, n)."""
    E = np.array(exps, dtype=int)  # (T, n)
    P, n = q.shape
    pw = np.stack([q**p for p in range(MAX_ORDER + 1)], axis=0)  # (order+1, P, n)
    factors = pw[E.T[:, None, :], np.arange(P)[None, :, None], np.arange(n)[:, None, None]]
    # factors[k, p, t] = q[p, k] ** E[t, k]
    value = np.prod(factors, axis=0)  # (P, T)
    deriv = np.empty((P, n, len(exps)))
    for k in range(n):
        e = E[:, k]
        dk = np.where(e > 0, e * pw[np.maximum(e - 1, 0), :, k].T, 0.0)  # (P, T)
        others = np.prod(np.delete(factors, k, axis=0), axis=0) if n > 1 else 1.0
        deriv[:, k, :] = dk * others
    return value, deriv


def fit_path(
    q: np.ndarray, lengths: np.ndarray, moment_arms: np.ndarray
) -> tuple[list[list[int]], list[float], dict[str, float]]:
    """Fit one muscle's length polynomial to sampled lengths and moment arms.

    Args:
        q: (P, n) poses of the spanned coordinates [rad].
        lengths: (P,) muscle–tendon lengths [m].
        moment_arms: (P, n) moment arms about the spanned coordinates [m] (= −∂L/∂q).

    Returns:
        ``(exponents (T × n), coefficients [m] (T), fit)`` with ``fit`` the RMS errors of
        the lengths and the moment arms on the samples [m].
    """
    cands = monomials(q.shape[1])
    value, deriv = _basis(q, cands)
    # rows: the lengths, then every moment arm (-dL/dq)
    A = np.vstack([value, -deriv.transpose(1, 0, 2).reshape(-1, len(cands))])
    y = np.concatenate([lengths, moment_arms.T.reshape(-1)])
    # forward selection: with the chosen columns' orthonormal basis Qb, a candidate a
    # lowers the squared residual by (r·a⊥)² / |a⊥|², a⊥ = a − Qb Qbᵀ a
    scale = np.linalg.norm(A, axis=0)
    An = A / scale
    chosen = [0]  # the constant
    Qb = An[:, :1] / np.linalg.norm(An[:, 0])
    r = y - Qb @ (Qb.T @ y)
    rms = float(np.sqrt(np.mean(r**2)))
    while len(chosen) < min(MAX_TERMS, len(cands)):
        perp = An - Qb @ (Qb.T @ An)
        norm2 = np.einsum("ij,ij->j", perp, perp)
        gain = np.where(norm2 > 1e-20, (r @ perp) ** 2 / np.maximum(norm2, 1e-300), -1.0)
        gain[chosen] = -1.0
        t = int(np.argmax(gain))
        if gain[t] <= 0:
            break
        new_r = r - perp[:, t] * (r @ perp[:, t]) / norm2[t]
        new_rms = float(np.sqrt(np.mean(new_r**2)))
        if new_rms > rms * (1.0 - MIN_IMPROVEMENT):
            break
        chosen.append(t)
        Qb = np.column_stack([Qb, perp[:, t] / np.sqrt(norm2[t])])
        r, rms = new_r, new_rms
    coef, *_ = np.linalg.lstsq(A[:, chosen], y, rcond=None)
    order = np.argsort(chosen)
    exps = [list(cands[chosen[i]]) for i in order]
    coefs = [float(f"{coef[i]:.{COEFFICIENT_DIGITS}g}") for i in order]
    fitted = np.array(coefs)
    cols = [chosen[i] for i in order]
    L_err = value[:, cols] @ fitted - lengths
    arm_err = -np.einsum("pnt,t->pn", deriv[:, :, cols], fitted) - moment_arms
    return (
        exps,
        coefs,
        {
            "length_rms_m": float(np.sqrt(np.mean(L_err**2))),
            "moment_arm_rms_m": float(np.sqrt(np.mean(arm_err**2))),
        },
    )
