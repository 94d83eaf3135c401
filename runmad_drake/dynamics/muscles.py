"""Muscles of the runMaD model: path lengths, Hill-type contraction dynamics, activation.

Everything here is pure, vectorised numpy. Every function accepts float arrays *and* numpy
object arrays of :class:`pydrake.autodiffutils.AutoDiffXd` (all formulas use ``np.where``,
``np.sqrt``, ``np.exp`` and arithmetic, and branch on values only), and the ``*_derivatives``
functions return exact, hand-derived partial derivatives for the fast float path.

Shapes: per-muscle inputs are ``(92,)`` for one node or ``(n, 92)`` for ``n`` nodes (any
shape broadcastable against the per-muscle parameter arrays of length 92 on the last
axis). Coordinates ``q`` are ``(33,)`` or ``(n, 33)`` in toolbox DOF order.

Normalisation (as in the toolbox's gait3d_pelvis213.c ``MuscleDynamics``): CE lengths are
divided by l_CE,opt, CE velocities are in l_CE,opt/s, and the forces of the contraction
residual are in units of F_max (= F_ISO). The muscle-tendon length ``l_mtu`` is in metres.

Sources: Nitschke et al. 2020 (Sci Rep 10:17655) supplement S2-S12; BioMAC-Sim-Toolbox
(Apache-2.0) gait3d_pelvis213.c ``MusclePaths``, ``Initialize`` and ``MuscleDynamics``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from runmad_drake.constants import (
    CE_DAMPING,
    ELASTIC_LINEAR_STIFFNESS,
    PENNATION_EPSILON,
    VMAX_ACTIVATION_C0,
    VMAX_ACTIVATION_C1,
)

__all__ = [
    "MuscleParameters",
    "MusclePaths",
    "activation_rate",
    "activation_residual",
    "activation_residual_derivatives",
    "ce_force",
    "ce_power",
    "contraction_residual",
    "contraction_residual_derivatives",
    "contraction_velocity",
    "fiber_length_and_pennation",
    "force_velocity",
    "pee_force",
    "tendon_force",
    "tendon_force_derivatives",
]

#: Highest power of a coordinate in the path polynomials.
_MAX_POWER = 4
#: Maximal number of DOFs spanned by one muscle.
_MAX_DOFS_PER_MUSCLE = 4

# Column names of ``muscles.csv`` (and of the sidecar ``muscles`` records) -> field names.
_RECORD_COLUMNS = {
    "fmax": "Fmax_N",
    "lopt": "lopt_m",
    "lslack": "lslack_m",
    "pennation_at_lopt": "pennation_at_lopt_rad",
    "width": "width_rel_lopt",
    "gmax": "gmax_ecc_force_rel_Fmax",
    "vmax": "vmax_lopt_per_s",
    "hill_a": "HillA",
    "c3": "c3_ecc_continuity_lopt_per_s",
    "pee_slack": "PEEslack_rel_lopt",
    "kpee": "kPEE_Fmax_per_lopt2",
    "ksee": "kSEE_Fmax_per_m2",
    "tact": "tact_s",
    "tdeact": "tdeact_s",
}


def _is_object(*arrays: Any) -> bool:
    return any(np.asarray(x).dtype == object for x in arrays)


def _less(x: Any, y: float = 0.0) -> np.ndarray:
    """Elementwise ``value(x) < y`` as a bool array (works for AutoDiffXd object arrays)."""
    return np.asarray(np.asarray(x) < y, dtype=bool)


def _values(x: Any) -> np.ndarray:
    """Float values of a float or AutoDiffXd object array."""
    x = np.asarray(x)
    if x.dtype != object:
        return x.astype(float)
    return np.vectorize(lambda v: v.value() if hasattr(v, "value") else float(v), otypes=[float])(x)


def readonly(x: Any, dtype: type = float) -> np.ndarray:
    """A read-only copy of ``x`` as an array of ``dtype`` (the parameter tables of the
    force elements are shared and must not change)."""
    arr = np.array(x, dtype=dtype)
    arr.setflags(write=False)
    return arr


def _segments(owner: np.ndarray, n_out: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Segment plan for summing rows sorted by ``owner`` into ``n_out`` outputs."""
    present, starts = np.unique(owner, return_index=True)
    return starts.astype(np.intp), present.astype(np.intp), n_out


def _segment_sum(x: np.ndarray, seg: tuple[np.ndarray, np.ndarray, int]) -> np.ndarray:
    """Sum rows of x (sorted by owner) per owner; owners without rows get 0. (n_out, ...)."""
    starts, present, n_out = seg
    if starts.size == 0:
        return np.zeros((n_out,) + x.shape[1:], dtype=x.dtype)
    s = np.add.reduceat(x, starts, axis=0)
    if present.size == n_out:
        return s
    out = np.zeros((n_out,) + x.shape[1:], dtype=x.dtype)
    out[present] = s
    return out


# ------------------------------------------------------------------------------------------
# Parameters
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MuscleParameters:
    """Per-muscle Hill-model parameters (read-only float arrays of length 92, toolbox order).

    Attributes:
        names: muscle names.
        fmax: maximal isometric force F_max = F_ISO [N].
        lopt: optimal CE length l_CE,opt [m].
        lslack: SEE (tendon) slack length [m].
        pennation_at_lopt: pennation angle at l_CE,opt [rad].
        width: width of the Gaussian force-length curve w [l_CE,opt] (= sqrt(kactive)).
        gmax: maximal eccentric force [F_max].
        vmax: maximal shortening velocity [l_CE,opt/s].
        hill_a: Hill curvature constant A [-].
        c3: eccentric continuity constant c3 = vmax A (gmax - 1)/(A + 1) [l_CE,opt/s].
        pee_slack: PEE slack length [l_CE,opt].
        kpee: quadratic PEE stiffness [F_max/l_CE,opt^2].
        ksee: quadratic SEE stiffness [F_max/m^2].
        tact, tdeact: activation and deactivation time constants [s].

    Derived (not constructor arguments):
        pennated: bool mask, pennation_at_lopt >= ``PENNATION_EPSILON``.
        thickness: sin(pennation_at_lopt) for pennated muscles, else 0 [l_CE,opt].
        k1_pee: linear PEE stiffness, 1 N/m expressed in F_max/l_CE,opt (= lopt/fmax).
        k1_see: linear SEE stiffness, 1 N/m expressed in F_max/m (= 1/fmax).
    """

    names: tuple[str, ...]
    fmax: np.ndarray
    lopt: np.ndarray
    lslack: np.ndarray
    pennation_at_lopt: np.ndarray
    width: np.ndarray
    gmax: np.ndarray
    vmax: np.ndarray
    hill_a: np.ndarray
    c3: np.ndarray
    pee_slack: np.ndarray
    kpee: np.ndarray
    ksee: np.ndarray
    tact: np.ndarray
    tdeact: np.ndarray
    pennated: np.ndarray = field(init=False, repr=False)
    thickness: np.ndarray = field(init=False, repr=False)
    k1_pee: np.ndarray = field(init=False, repr=False)
    k1_see: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in _RECORD_COLUMNS:
            object.__setattr__(self, name, readonly(getattr(self, name)))
        n = len(self.names)
        for name in _RECORD_COLUMNS:
            if getattr(self, name).shape != (n,):
                raise ValueError(f"MuscleParameters.{name} must have shape ({n},)")
        pennated = self.pennation_at_lopt >= PENNATION_EPSILON
        object.__setattr__(self, "pennated", readonly(pennated, bool))
        object.__setattr__(
            self, "thickness", readonly(np.where(pennated, np.sin(self.pennation_at_lopt), 0.0))
        )
        object.__setattr__(
            self, "k1_pee", readonly(ELASTIC_LINEAR_STIFFNESS * self.lopt / self.fmax)
        )
        object.__setattr__(self, "k1_see", readonly(ELASTIC_LINEAR_STIFFNESS / self.fmax))

    @property
    def n_muscles(self) -> int:
        """Number of muscles."""
        return len(self.names)

    @classmethod
    def from_records(cls, records: Sequence[Mapping[str, Any]]) -> MuscleParameters:
        """Build from muscle records (the sidecar's ``muscles`` list, toolbox order).

        Args:
            records: one dict per muscle whose keys are the column names of
                ``muscles.csv`` (``name``, ``Fmax_N``, ``lopt_m``, ...; numbers as numbers).
                Extra keys (``path``, ``dof_names``, ...) are ignored.
        """
        kwargs = {
            name: [float(rec[col]) for rec in records] for name, col in _RECORD_COLUMNS.items()
        }
        return cls(names=tuple(str(rec["name"]) for rec in records), **kwargs)


# ------------------------------------------------------------------------------------------
# Muscle paths
# ------------------------------------------------------------------------------------------


class MusclePaths:
    """Muscle-tendon lengths l_MTU(q) from polynomials in the toolbox's form (the model's are
    fitted to OpenSim, :mod:`runmad_drake.model.muscle_fit`), with exact Jacobians.

    ``L_i(q) = sum_j c_ij prod_k P(q_{d_ik}, e_ijk)`` with ``P(q, 0) = 1``, ``P(q, 1) = q``
    and, for powers p = 2..4, ``P = q^p`` inside the DOF's fit range ``[qmin, qmax)`` and its
    tangent line at the nearest bound outside (``qmin^(p-1) (p q - (p-1) qmin)`` below,
    ``qmax^(p-1) (p q - (p-1) qmax)`` at or above), exactly as gait3d_pelvis213.c
    ``MusclePaths()``. q is not clamped. Moment arms are ``-dL/dq``.

    Evaluation is vectorised over muscles, polynomial terms and poses with precomputed
    index arrays (a power table P(q_d, p) per DOF and power, gathered per term; each term
    keeps only its non-constant factors), and also runs on AutoDiffXd object arrays. The
    Jacobian's sparsity pattern (:attr:`sparsity`) lists every (muscle, spanned DOF) pair
    and does not depend on q.

    Args:
        dof_names: the 33 DOF names in toolbox order (columns of q).
        records: muscle records (toolbox order), each with ``name`` and
            ``path = {"dof_names": [...], "exponents": [[...], ...], "coefficients_m": [...]}``.
        fit_range_rad: per DOF name, ``[qmin, qmax]`` [rad], or ``None`` / ``[None, None]``
            when the DOF has no fit range (then the raw powers are used; no muscle spans such
            a DOF with a power >= 2 in the runMaD model).
    """

    def __init__(
        self,
        dof_names: Sequence[str],
        records: Sequence[Mapping[str, Any]],
        fit_range_rad: Mapping[str, Sequence[float | None] | None],
    ) -> None:
        self.dof_names: tuple[str, ...] = tuple(dof_names)
        self.muscle_names: tuple[str, ...] = tuple(str(r["name"]) for r in records)
        n_dof = len(self.dof_names)
        dof_index = {name: i for i, name in enumerate(self.dof_names)}

        lo = np.full(n_dof, -np.inf)
        hi = np.full(n_dof, np.inf)
        for name, rng in fit_range_rad.items():
            if name not in dof_index or rng is None:
                continue
            a, b = rng
            if a is None or b is None or not np.isfinite(a) or not np.isfinite(b):
                continue
            lo[dof_index[name]], hi[dof_index[name]] = float(a), float(b)
        self.fit_lower = readonly(lo)
        self.fit_upper = readonly(hi)
        # Each term c * prod_k P(q_dk, e_k) keeps only its non-trivial factors (e_k >= 1),
        # padded to K factors with the constant row ONE of the power table.
        n_rows = n_dof * (_MAX_POWER + 1)
        self._one_row = n_rows  # row index of the constant 1 (its derivative row is 0)
        coef, term_muscle, factors = [], [], []
        rows, cols = [], []
        pair_term, pair_slot, pair_entry = [], [], []
        for i, rec in enumerate(records):
            path = rec["path"]
            dofs = [dof_index[d] for d in path["dof_names"]]
            if len(dofs) > _MAX_DOFS_PER_MUSCLE:
                raise ValueError(f"muscle {rec['name']} spans more than 4 DOFs")
            if len(set(dofs)) != len(dofs):
                raise ValueError(f"muscle {rec['name']} lists a DOF twice")
            entry = {d: len(rows) + k for k, d in enumerate(dofs)}
            rows.extend([i] * len(dofs))
            cols.extend(dofs)
            for exps, c in zip(path["exponents"], path["coefficients_m"], strict=True):
                exps = [int(e) for e in exps]
                if len(exps) != len(dofs) or min(exps, default=0) < 0 or max(exps) > _MAX_POWER:
                    raise ValueError(f"bad exponents for muscle {rec['name']}")
                t = len(coef)
                coef.append(float(c))
                term_muscle.append(i)
                fac = []
                for d, e in zip(dofs, exps, strict=True):
                    if e >= 1:
                        pair_term.append(t)
                        pair_slot.append(len(fac))
                        pair_entry.append(entry[d])
                        fac.append(d * (_MAX_POWER + 1) + e)
                factors.append(fac)
        n_terms = len(coef)
        K = max(1, max((len(f) for f in factors), default=1))
        fac_idx = np.full((K, n_terms), self._one_row, dtype=np.intp)
        for t, fac in enumerate(factors):
            fac_idx[: len(fac), t] = fac
        self._K = K
        self._coef = np.array(coef)[:, None]  # (T, 1)
        self._fac_idx = fac_idx  # (K, T) rows of the power table
        term_muscle = np.array(term_muscle, dtype=np.intp)
        self._term_muscle = term_muscle
        self._term_segments = _segments(term_muscle, len(records))
        order = np.argsort(np.array(pair_entry, dtype=np.intp), kind="stable")
        pair_term = np.array(pair_term, dtype=np.intp)[order]
        pair_slot = np.array(pair_slot, dtype=np.intp)[order]
        self._pair_coef = self._coef[pair_term]  # (Np, 1)
        self._pair_drow = fac_idx[pair_slot, pair_term]  # rows of the derivative table
        # rows of the power table of the other K-1 factors of each pair's term
        others = np.array([[k2 for k2 in range(K) if k2 != k] for k in range(K)], dtype=np.intp)
        self._pair_erows = fac_idx[others[pair_slot].T, pair_term[None, :]]  # (K-1, Np)
        self._pair_segments = _segments(np.array(pair_entry, dtype=np.intp)[order], len(rows))
        #: Row (muscle) indices of the Jacobian's nonzeros (nnz,).
        self.jacobian_rows = readonly(rows, np.intp)
        #: Column (DOF) indices of the Jacobian's nonzeros (nnz,).
        self.jacobian_cols = readonly(cols, np.intp)
        self.n_muscles = len(self.muscle_names)
        self.n_dof = n_dof

    @property
    def sparsity(self) -> tuple[np.ndarray, np.ndarray]:
        """Fixed pattern ``(rows, cols)`` of dL/dq (92 x 33); data order of the sparse data."""
        return self.jacobian_rows, self.jacobian_cols

    @property
    def nnz(self) -> int:
        """Number of structural nonzeros of dL/dq."""
        return int(self.jacobian_rows.size)

    # --- internals ---------------------------------------------------------------------

    def _powers(self, qt: np.ndarray, derivative: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """Power tables P(q, p), dP/dq (p = 0..4), shape (n_dof * 5 + 1, n).

        Row ``dof * 5 + p``; the last row is the constant 1 (derivative 0). With qb = q
        clamped to the fit range, P(q, p) = qb^(p-1) (p q - (p-1) qb) for p >= 2: this is
        q^p inside the range and the tangent line at the nearest bound outside, and
        dP/dq = p qb^(p-1). ``qt`` is q transposed, shape (n_dof, n).
        """
        lo, hi = self.fit_lower[:, None], self.fit_upper[:, None]
        if qt.dtype == object:
            qb = np.where(_less(qt, lo), lo, np.where(_less(qt, hi), qt, hi))
        else:
            qb = np.clip(qt, lo, hi)
        qb2 = qb * qb
        qb3 = qb2 * qb
        n = qt.shape[1]
        one = np.ones(qt.shape)
        pw = [
            one,
            qt,
            qb * (2.0 * qt - qb),
            qb2 * (3.0 * qt - 2.0 * qb),
            qb3 * (4.0 * qt - 3.0 * qb),
        ]
        P = np.concatenate([np.stack(pw, axis=1).reshape(-1, n), np.ones((1, n))])
        if not derivative:
            return P, None
        dpw = [np.zeros(qt.shape), one, 2.0 * qb, 3.0 * qb2, 4.0 * qb3]
        dP = np.concatenate([np.stack(dpw, axis=1).reshape(-1, n), np.zeros((1, n))])
        return P, dP

    def _prepare(self, q: Any) -> tuple[np.ndarray, bool]:
        q = np.asarray(q)
        if q.shape[-1] != self.n_dof:
            raise ValueError(f"q must have last dimension {self.n_dof}, got {q.shape}")
        single = q.ndim == 1
        q2 = q.reshape(1, -1) if single else q
        if q2.ndim != 2:
            raise ValueError("q must have shape (33,) or (n, 33)")
        return np.ascontiguousarray(q2.T), single

    def _terms(self, P: np.ndarray) -> np.ndarray:
        """Term values c * prod_k P[factor_k] (T, n)."""
        prod = P[self._fac_idx[0]]
        for k in range(1, self._K):
            prod = prod * P[self._fac_idx[k]]
        return self._coef * prod

    # --- public ------------------------------------------------------------------------

    def lengths(self, q: Any) -> np.ndarray:
        """Muscle-tendon lengths l_MTU [m].

        Args:
            q: coordinates, shape (33,) or (n, 33) [rad, m].

        Returns:
            (92,) or (n, 92) [m].
        """
        qt, single = self._prepare(q)
        P, _ = self._powers(qt, derivative=False)
        terms = self._terms(P)
        L = _segment_sum(terms, self._term_segments).T  # (n, 92)
        return L[0] if single else np.ascontiguousarray(L)

    def lengths_and_jacobian(
        self, q: Any, dense: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """Muscle-tendon lengths and their exact Jacobian dL/dq.

        Args:
            q: coordinates, shape (33,) or (n, 33).
            dense: also return the dense Jacobian (costs more than the rest for many poses).

        Returns:
            ``(L, J_dense, J_data)``: L (92,) or (n, 92) [m]; J_dense (92, 33) or
            (n, 92, 33) [m/rad] (``None`` if ``dense`` is False); J_data (nnz,) or (n, nnz),
            the values of dL/dq at :attr:`sparsity` (``J_dense[..., rows, cols] == J_data``;
            entries are present even when numerically 0).
        """
        qt, single = self._prepare(q)
        n = qt.shape[1]
        P, dP = self._powers(qt, derivative=True)
        terms = self._terms(P)
        L = np.ascontiguousarray(_segment_sum(terms, self._term_segments).T)  # (n, 92)
        # d term/d q_k = c * dP_k * (product of the other factors); no division
        vals = self._pair_coef * dP[self._pair_drow]  # (Np, n)
        for rows in self._pair_erows:
            vals = vals * P[rows]
        data = np.ascontiguousarray(_segment_sum(vals, self._pair_segments).T)  # (n, nnz)
        J = None
        if dense:
            J = np.zeros((n, self.n_muscles, self.n_dof), dtype=data.dtype)
            J[:, self.jacobian_rows, self.jacobian_cols] = data
            if single:
                J = J[0]
        if single:
            return L[0], J, data[0]
        return L, J, data

    def moment_arms(self, q: Any) -> np.ndarray:
        """Moment arms -dL/dq [m], shape (92, 33) or (n, 92, 33)."""
        _, J, _ = self.lengths_and_jacobian(q, dense=True)
        return -J

    def weighted_hessian(self, q: Any, weights: Any) -> np.ndarray:
        """``Σ_i w_i ∂²L_i/∂q²``: the muscle-weighted Hessian of the path lengths.

        With tendon forces as weights this is the derivative of the muscle moments'
        geometric part, ``∂/∂q (Σ_i F_i ∂L_i/∂q)`` at fixed forces.

        The second derivative of a substituted power is ``p (p − 1) q^(p−2)`` inside the fit
        range and 0 outside (the tangent-line extrapolation is linear); terms are products
        of single-DOF factors, so mixed entries are products of first derivatives.

        Args:
            q: coordinates, shape (33,) or (n, 33) [rad].
            weights: per-muscle weights, shape (92,) or (n, 92) (e.g. forces [N]).

        Returns:
            (33, 33) or (n, 33, 33), symmetric [weight unit · m/rad²].
        """
        qt, single = self._prepare(q)
        n = qt.shape[1]
        w = np.asarray(weights, dtype=float).reshape(n, self.n_muscles)
        P, dP = self._powers(qt, derivative=True)
        lo, hi = self.fit_lower[:, None], self.fit_upper[:, None]
        inside = (qt >= lo) & (qt <= hi)
        d2 = [np.zeros(qt.shape), np.zeros(qt.shape)]
        d2 += [np.where(inside, p * (p - 1) * qt ** (p - 2), 0.0) for p in range(2, _MAX_POWER + 1)]
        d2P = np.concatenate([np.stack(d2, axis=1).reshape(-1, n), np.zeros((1, n))])
        fac = self._fac_idx  # (K, T)
        valid = fac != self._one_row
        dof = np.where(valid, fac // (_MAX_POWER + 1), 0)
        wt = self._coef * w.T[self._term_muscle]  # (T, n)
        nd = self.n_dof
        keys, vals = [], []
        for k in range(self._K):
            for m in range(self._K):
                ok = valid[k] & valid[m]
                if not np.any(ok):
                    continue
                prod = wt[ok]
                for j in range(self._K):
                    rows = fac[j, ok]
                    if j == k == m:
                        prod = prod * d2P[rows]
                    elif j in (k, m):
                        prod = prod * dP[rows]
                    else:
                        prod = prod * P[rows]
                keys.append(dof[k, ok] * nd + dof[m, ok])
                vals.append(prod)
        H = np.zeros(n * nd * nd)
        if keys:
            key = np.concatenate(keys)
            val = np.concatenate(vals, axis=0)  # (Ne, n)
            flat = (np.arange(n)[None, :] * nd * nd + key[:, None]).ravel()
            H = np.bincount(flat, weights=val.ravel(), minlength=n * nd * nd)
        H = H.reshape(n, nd, nd)
        return H[0] if single else H


# ------------------------------------------------------------------------------------------
# Hill-type muscle (gait3d_pelvis213.c MuscleDynamics)
# ------------------------------------------------------------------------------------------


def _fiber(s: Any, p: MuscleParameters) -> tuple[Any, Any, Any]:
    """l_CE, cos(phi), d cos(phi)/ds (d l_CE/ds = cos(phi))."""
    s = np.asarray(s)
    b = np.where(p.pennated, p.thickness, 1.0)  # 1.0: keeps the unused branch finite
    lce_p = np.sqrt(s * s + b * b)
    cos_p = s / lce_p
    lce = np.where(p.pennated, lce_p, s)
    cos = np.where(p.pennated, cos_p, 1.0)
    dcos = np.where(p.pennated, (b * b) / (lce_p * lce_p * lce_p), 0.0)
    return lce, cos, dcos


def fiber_length_and_pennation(s: Any, params: MuscleParameters) -> tuple[Any, Any]:
    """CE length and pennation from the contraction state (constant muscle thickness).

    For pennation_at_lopt < ``PENNATION_EPSILON``: l_CE = s, cos(phi) = 1. Otherwise, with
    b = sin(phi_opt) (l_CE sin(phi) = l_CE,opt sin(phi_opt)): l_CE = sqrt(s^2 + b^2),
    cos(phi) = s / l_CE.

    Args:
        s: contraction state s = l_CE cos(phi)/l_CE,opt, shape (..., 92) [-].
        params: muscle parameters.

    Returns:
        ``(l_ce, cos_phi)``: normalised CE length [l_CE,opt] and cos of the pennation angle.
    """
    lce, cos, _ = _fiber(s, params)
    return lce, cos


def force_velocity(v: Any, a: Any, params: MuscleParameters) -> tuple[Any, Any, Any]:
    """Force-velocity factor f_FV(v, a) and its partial derivatives.

    lambda = 0.5025 + 0.5341 a. Concentric (v < 0): f = (lambda vmax + v)/(lambda vmax - v/A);
    eccentric (v >= 0): c = lambda c3, f = (gmax v + c)/(v + c). Continuous with continuous
    slope (1 + 1/A)/(lambda vmax) at v = 0.

    Args:
        v: normalised CE velocity dl_CE/dt [l_CE,opt/s], shape (..., 92).
        a: activation [-], broadcastable to v.
        params: muscle parameters.

    Returns:
        ``(f_fv, df_dv, df_da)`` [-], [s/l_CE,opt], [-].
    """
    v = np.asarray(v)
    a = np.asarray(a)
    lam = VMAX_ACTIVATION_C0 + VMAX_ACTIVATION_C1 * a
    conc = _less(v, 0.0)
    vc = np.where(conc, v, 0.0)  # safe argument of each branch
    ve = np.where(conc, 0.0, v)
    A, vmax, gmax, c3 = params.hill_a, params.vmax, params.gmax, params.c3
    # concentric
    lv = lam * vmax
    dc = lv - vc / A
    fc = (lv + vc) / dc
    dfc_dv = lv * (1.0 + 1.0 / A) / (dc * dc)
    dfc_dlam = -vmax * vc * (1.0 + 1.0 / A) / (dc * dc)
    # eccentric
    c = lam * c3
    de = ve + c
    fe = (gmax * ve + c) / de
    dfe_dv = c * (gmax - 1.0) / (de * de)
    dfe_dlam = c3 * ve * (1.0 - gmax) / (de * de)
    f = np.where(conc, fc, fe)
    df_dv = np.where(conc, dfc_dv, dfe_dv)
    df_da = VMAX_ACTIVATION_C1 * np.where(conc, dfc_dlam, dfe_dlam)
    return f, df_dv, df_da


def _elastic(x: Any, k1: Any, k2: Any) -> tuple[Any, Any]:
    """F = k1 x + [x > 0] k2 x^2 and dF/dx."""
    xp = np.where(np.asarray(x) > 0, x, 0.0)
    return k1 * x + k2 * xp * xp, k1 + 2.0 * k2 * xp


def _see(l_mtu: Any, s: Any, p: MuscleParameters) -> tuple[Any, Any]:
    """SEE force [F_max] and its derivative wrt the SEE elongation [F_max/m]."""
    x = np.asarray(l_mtu) - np.asarray(s) * p.lopt - p.lslack
    return _elastic(x, p.k1_see, p.ksee)


def pee_force(s: Any, params: MuscleParameters) -> Any:
    """PEE force [N]: F_max (k1 x + [x > 0] kPEE x^2), x = l_CE - PEEslack [l_CE,opt].

    Acts along the fibre (parallel to the CE). k1 = 1 N/m (toolbox). Shape like ``s``.
    """
    lce, _, _ = _fiber(s, params)
    f3, _ = _elastic(lce - params.pee_slack, params.k1_pee, params.kpee)
    return params.fmax * f3


def ce_force(s: Any, sdot: Any, a: Any, params: MuscleParameters) -> Any:
    """Contractile-element force F_CE = F_max a f_FL(l_CE) f_FV(v_CE) [N], along the fibre.

    Args:
        s: contraction state [-], shape (..., 92).
        sdot: ds/dt [1/s].
        a: activation [-].
        params: muscle parameters.
    """
    lce, cos, _ = _fiber(s, params)
    f1 = np.exp(-(((lce - 1.0) / params.width) ** 2))
    f2, _, _ = force_velocity(np.asarray(sdot) * cos, a, params)
    return params.fmax * np.asarray(a) * f1 * f2


def ce_power(s: Any, sdot: Any, a: Any, params: MuscleParameters) -> Any:
    """Mechanical power delivered by the CE, -F_CE v_CE [W] (positive when shortening).

    v_CE = l_CE,opt sdot cos(phi) [m/s] is the fibre velocity. Shape like the inputs.
    """
    _, cos, _ = _fiber(s, params)
    v = np.asarray(sdot) * cos * params.lopt
    return -ce_force(s, sdot, a, params) * v


def tendon_force(l_mtu: Any, s: Any, params: MuscleParameters) -> Any:
    """SEE (tendon) force = muscle force [N].

    F = F_max F4 with x = l_mtu - s l_CE,opt - lslack [m] and F4 = x/F_max (1 N/m linear
    term) + [x > 0] kSEE x^2 [F_max].

    Args:
        l_mtu: muscle-tendon length [m], shape (..., 92).
        s: contraction state [-].
        params: muscle parameters.
    """
    f4, _ = _see(l_mtu, s, params)
    return params.fmax * f4


def tendon_force_derivatives(l_mtu: Any, s: Any, params: MuscleParameters) -> tuple[Any, Any, Any]:
    """Tendon force [N] and its partial derivatives wrt l_mtu [N/m] and s [N]."""
    f4, df4 = _see(l_mtu, s, params)
    dF_dl = params.fmax * df4
    return params.fmax * f4, dF_dl, -params.lopt * dF_dl


def contraction_residual_derivatives(
    l_mtu: Any, s: Any, sdot: Any, a: Any, params: MuscleParameters
) -> tuple[Any, Any, Any, Any, Any]:
    """Contraction-dynamics residual (S3) and its exact elementwise partial derivatives.

    Exactly the toolbox's gait3d_pelvis213.c ``MuscleDynamics`` (all in F_max units)::

        l_CE, cos(phi) from s (see fiber_length_and_pennation);  v = sdot cos(phi)
        F1 = exp(-((l_CE - 1)/w)^2)                               force-length
        F2 = f_FV(v, a)                                           see force_velocity
        F3 = k1 x + [x > 0] kPEE x^2,  x = l_CE - PEEslack        PEE, k1 = lopt/Fmax
        F4 = x/Fmax + [x > 0] kSEE x^2, x = l_mtu - s lopt - lslack [m]   SEE
        F5 = 0.001 sdot                                           CE damping
        f  = F4 - (a F1 F2 + F3) cos(phi) - F5

    Differences from a plain reading of the paper (we follow the C code; the
    constants are in ``runmad_drake.constants``): the PEE stretches with l_CE (it is
    parallel to the CE), not with s; the linear stiffness k1 of PEE and SEE is 1 N/m, not
    1 F_ISO per normalised length (which would let slack elements push with a sizeable
    fraction of F_ISO); the toolbox adds the CE damping F5.

    Args:
        l_mtu: muscle-tendon length [m], shape (..., 92).
        s: contraction state [-].
        sdot: ds/dt [1/s].
        a: activation [-].
        params: muscle parameters.

    Returns:
        ``(f, df_dl_mtu, df_ds, df_dsdot, df_da)`` with the broadcast input shape; f in
        [F_max], derivatives in [F_max/m], [F_max], [F_max s], [F_max].
    """
    s = np.asarray(s)
    sdot = np.asarray(sdot)
    a = np.asarray(a)
    p = params
    f4, df4 = _see(l_mtu, s, p)
    lce, cos, dcos = _fiber(s, p)
    v = sdot * cos
    dv_ds = sdot * dcos
    z = (lce - 1.0) / p.width
    f1 = np.exp(-z * z)
    df1 = -2.0 * z / p.width * f1
    f2, df2_dv, df2_da = force_velocity(v, a, p)
    f3, df3 = _elastic(lce - p.pee_slack, p.k1_pee, p.kpee)
    g = a * f1 * f2 + f3
    f = f4 - g * cos - CE_DAMPING * sdot
    # d l_CE / ds = cos(phi)
    dg_ds = a * (df1 * cos * f2 + f1 * df2_dv * dv_ds) + df3 * cos
    df_ds = -p.lopt * df4 - dg_ds * cos - g * dcos
    df_dsdot = -a * f1 * df2_dv * cos * cos - CE_DAMPING
    df_da = -(f1 * f2 + a * f1 * df2_da) * cos
    df_dl = np.array(np.broadcast_to(df4, np.shape(f)))
    return f, df_dl, df_ds, df_dsdot, df_da


def contraction_residual(l_mtu: Any, s: Any, sdot: Any, a: Any, params: MuscleParameters) -> Any:
    """Contraction-dynamics residual f [F_max] (see contraction_residual_derivatives)."""
    return contraction_residual_derivatives(l_mtu, s, sdot, a, params)[0]


def _velocity_closed_form(
    r: np.ndarray, k: np.ndarray, c: np.ndarray, a: np.ndarray, p: MuscleParameters
) -> np.ndarray:
    """Root x of r - k f_FV(c x, a) - d x = 0 from the branch quadratics (float only).

    r = F4 - F3 cos(phi), k = a F1 cos(phi), c = cos(phi), d = CE damping. Concentric
    (c x < 0): (r - d x)(lam vmax - c x/A) - k (lam vmax + c x) = 0; eccentric (c x >= 0):
    (r - d x)(c x + C) - k (gmax c x + C) = 0 with C = lam c3. The root has the sign of
    f(0) = r - k.
    """
    d = CE_DAMPING
    lam = VMAX_ACTIVATION_C0 + VMAX_ACTIVATION_C1 * a
    lv = lam * p.vmax
    C = lam * p.c3
    A, g = p.hill_a, p.gmax
    f0 = r - k
    conc = f0 * c < 0
    alpha = np.where(conc, d * c / A, -d * c)
    beta = np.where(conc, -(r * c / A + d * lv + k * c), r * c - d * C - k * g * c)
    gamma = np.where(conc, lv * f0, C * f0)
    disc = np.sqrt(np.maximum(beta * beta - 4.0 * alpha * gamma, 0.0))
    qq = -0.5 * (beta + np.where(beta >= 0, disc, -disc))
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = qq / alpha
        r2 = np.where(qq != 0, gamma / qq, 0.0)
    ok2 = np.isfinite(r2) & (r2 * np.sign(f0) >= 0)
    x = np.where(ok2, r2, r1)
    return np.where(np.isfinite(x), x, 0.0)


def contraction_velocity(
    l_mtu: Any,
    s: Any,
    a: Any,
    params: MuscleParameters,
    tol: float = 1e-12,
    max_iter: int = 100,
) -> Any:
    """Solve the contraction residual f(l_mtu, s, sdot, a) = 0 for sdot (forward simulation).

    f is strictly decreasing in sdot (df/dsdot <= -0.001 thanks to the CE damping), and
    because -A < f_FV < gmax the root lies in ``[(f0 - B)/0.001, (f0 + B)/0.001]`` with
    f0 = F4 - F3 cos(phi), B = |a| F1 |cos(phi)| max(A, gmax). The sign of f(0) tells the
    branch (concentric iff f(0) cos(phi) < 0); on that branch f = 0 times the positive
    denominator of f_FV is a quadratic in sdot, whose root on the right half-line is the
    start of a vectorised safeguarded Newton iteration (bisection whenever a Newton step
    leaves the bracket), which runs until ``|f| <= tol (1 + |F4|)`` (usually 0-2 steps).

    For AutoDiffXd inputs the float root is found first and one implicit-function Newton
    step in AutoDiffXd gives d sdot = -(df/d(l, s, a))/(df/dsdot) exactly.

    Args:
        l_mtu: muscle-tendon length [m], shape (..., 92).
        s: contraction state [-].
        a: activation [-].
        params: muscle parameters.
        tol: tolerance on |f| relative to 1 + |F4| [F_max].
        max_iter: maximal number of iterations.

    Returns:
        sdot [1/s], the broadcast input shape.
    """
    if _is_object(l_mtu, s, a):
        sdot0 = contraction_velocity(_values(l_mtu), _values(s), _values(a), params, tol, max_iter)
        f, _, _, dfd, _ = contraction_residual_derivatives(l_mtu, s, sdot0, a, params)
        return sdot0 - f / dfd
    l_mtu, s, a = np.broadcast_arrays(
        np.asarray(l_mtu, float), np.asarray(s, float), np.asarray(a, float)
    )
    p = params
    f4, _ = _see(l_mtu, s, p)
    lce, cos, _ = _fiber(s, p)
    f3, _ = _elastic(lce - p.pee_slack, p.k1_pee, p.kpee)
    f1 = np.exp(-(((lce - 1.0) / p.width) ** 2))
    f0 = f4 - f3 * cos
    bound = np.abs(a) * f1 * np.abs(cos) * np.maximum(p.hill_a, p.gmax)
    lo = (f0 - bound) / CE_DAMPING - 1.0
    hi = (f0 + bound) / CE_DAMPING + 1.0
    x = np.clip(_velocity_closed_form(f0, a * f1 * cos, cos, a, p), lo, hi)
    scale = 1.0 + np.abs(f4)  # |f| is limited by the rounding of F4
    for _ in range(max_iter):
        f, _, _, dfd, _ = contraction_residual_derivatives(l_mtu, s, x, a, p)
        if np.all(np.abs(f) <= tol * scale):
            break
        pos = f > 0  # root is above x
        lo = np.where(pos, x, lo)
        hi = np.where(pos, hi, x)
        newton = x - f / dfd
        ok = (newton >= lo) & (newton <= hi)
        x = np.where(ok, newton, 0.5 * (lo + hi))
    return x


# ------------------------------------------------------------------------------------------
# Activation dynamics (S2)
# ------------------------------------------------------------------------------------------


def activation_rate(a: Any, e: Any, params: MuscleParameters) -> Any:
    """da/dt = (e/Tact + (1 - e)/Tdeact) (e - a) [1/s]; shape like the inputs (..., 92)."""
    e = np.asarray(e)
    return (e / params.tact + (1.0 - e) / params.tdeact) * (e - np.asarray(a))


def activation_residual(adot: Any, a: Any, e: Any, params: MuscleParameters) -> Any:
    """Activation residual (S2) adot - (e/Tact + (1 - e)/Tdeact)(e - a) [1/s].

    Args:
        adot: da/dt [1/s], shape (..., 92).
        a: activation [-].
        e: neural excitation [-].
        params: muscle parameters (``tact``, ``tdeact`` [s]).
    """
    return np.asarray(adot) - activation_rate(a, e, params)


def activation_residual_derivatives(
    adot: Any, a: Any, e: Any, params: MuscleParameters
) -> tuple[Any, Any, Any, Any]:
    """Activation residual and its elementwise partials wrt adot [-], a [1/s], e [1/s].

    With r(e) = e/Tact + (1 - e)/Tdeact: d/dadot = 1, d/da = r(e),
    d/de = -(r(e) + (1/Tact - 1/Tdeact)(e - a)).
    """
    adot = np.asarray(adot)
    a = np.asarray(a)
    e = np.asarray(e)
    r = e / params.tact + (1.0 - e) / params.tdeact
    res = adot - r * (e - a)
    d_adot = np.ones(np.broadcast(adot, a, e, params.tact).shape)
    d_a = np.array(np.broadcast_to(r, np.shape(res)))
    d_e = -(r + (1.0 / params.tact - 1.0 / params.tdeact) * (e - a))
    return res, d_adot, d_a, d_e
