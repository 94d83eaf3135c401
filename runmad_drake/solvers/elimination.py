"""Substitution of defined variables before IPOPT sees the program (``ipopt-mumps``).

Backward Euler's kinematic rows ``q̇_k − (q_k − q_{k−1}) / h = 0`` (33 per interval,
``h = T / N``) each *define* one variable: the generalized velocity ``q̇_k`` at the end
node of the interval. :class:`ReducedNLP` substitutes those variables by their difference
quotients: IPOPT's variables are the others, ``z`` (the kept entries of the program's
``x``), and every function of the program is evaluated at

    x(z):  x[kept] = z,   x[q̇_k] = (z[q_k] − z[q_{k−1}]) / (T / N),

with the chain rule ``∂/∂z = ∂/∂x · ∂x/∂z`` for the gradient and the Jacobian. The
defining rows are then exactly zero and are not passed to IPOPT. A substituted variable's
bounds (``|q̇| ≤ 30`` rad/s or m/s, Table S2) become rows ``lbx ≤ x[q̇_k](z) ≤ ubx`` of
IPOPT's problem, so the feasible set is the program's, unchanged.

Why: per node, the matrix MUMPS factorises loses the 33 velocity columns and the 33
kinematic rows and gains 33 bound rows with their 33 slack columns, so its dimension is
unchanged; but the new rows couple only the coordinates of two nodes, and the factor
fills in less. Measured at N = 50 (IPOPT's first factorisation at the data guess,
MUMPS's ``INFO(9)``; ``benchmarks/results/profile_N50.md``, session 17): straight
running 3.95 → 3.32 million factor entries (−16 %), curved running 4.63 → 3.64 million
(−21 %).

Which rows define which variables is declared by the evaluators, not guessed: a
registered sparse constraint whose evaluator has ``input_definitions()`` (see
:class:`~runmad_drake.transcription.collocation.InputDefinitions`) offers them; a
definition is used when its row is an equality ``= 0``, its variable is not fixed, not
defined twice (the first definition is used) and not itself an input of a used
definition.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import scipy.sparse as sp

from .ipopt_mumps import bound_violation, coo_to_csc

__all__ = ["ReducedNLP", "collect_definitions"]

# kinds of the reduced Jacobian's entries: a copied entry, and the three entries of a
# substituted column (its plus and minus coordinates and the duration)
_COPY, _PLUS, _MINUS, _DURATION = 0, 1, 2, 3


def collect_definitions(nlp: Any) -> dict[str, np.ndarray]:
    """The usable definitions of ``nlp``'s constraint blocks, in program positions.

    Args:
        nlp: an :class:`~runmad_drake.solvers.ipopt_mumps.AssembledNLP`.

    Returns:
        dict of ``(k,)`` arrays: ``rows`` (rows of g), ``defined``, ``plus``, ``minus``
        (variable indices), ``duration_index`` (variable index of ``T``, −1 for a
        constant), ``duration`` (the constant [s], NaN for a variable) and ``n_intervals``.
        Empty arrays when there is none.
    """
    keys = ("rows", "defined", "plus", "minus", "duration_index", "duration", "n_intervals")
    parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    for bl in nlp.blocks:
        fn = getattr(getattr(bl, "ev", None), "input_definitions", None)
        d = fn() if callable(fn) else None
        if d is None or len(d.rows) == 0:
            continue
        idx = np.asarray(bl.idx, dtype=np.int64)
        k = len(d.rows)
        parts["rows"].append(bl.offset + np.asarray(d.rows, dtype=np.int64))
        parts["defined"].append(idx[np.asarray(d.defined, dtype=np.int64)])
        parts["plus"].append(idx[np.asarray(d.plus, dtype=np.int64)])
        parts["minus"].append(idx[np.asarray(d.minus, dtype=np.int64)])
        t = -1 if d.duration_input is None else int(idx[d.duration_input])
        parts["duration_index"].append(np.full(k, t, dtype=np.int64))
        parts["duration"].append(np.full(k, np.nan if d.duration is None else float(d.duration)))
        parts["n_intervals"].append(np.full(k, int(d.n_intervals), dtype=np.int64))
    out = {
        k: (np.concatenate(v) if v else np.zeros(0, dtype=float if k == "duration" else np.int64))
        for k, v in parts.items()
    }
    if out["rows"].size == 0:
        return out
    # in turn: an equality row = 0 defining a free variable; a variable defined twice keeps
    # its first definition (the other row stays a row); a variable that is an input of a
    # kept definition is not substituted (no chains; its own row stays a row)
    ok = (nlp.lbg[out["rows"]] == 0.0) & (nlp.ubg[out["rows"]] == 0.0)
    ok &= nlp.lbx[out["defined"]] < nlp.ubx[out["defined"]]
    out = {k: v[ok] for k, v in out.items()}
    first = np.zeros(out["defined"].size, dtype=bool)
    first[np.unique(out["defined"], return_index=True)[1]] = True
    out = {k: v[first] for k, v in out.items()}
    inputs = np.concatenate([out["plus"], out["minus"], out["duration_index"]])
    ok = ~np.isin(out["defined"], inputs)
    return {k: v[ok] for k, v in out.items()}


class ReducedNLP:
    """An :class:`~runmad_drake.solvers.ipopt_mumps.AssembledNLP` with its defined
    variables substituted (module docstring), seen by IPOPT through the same interface.

    IPOPT's variables ``z`` are ``x[kept]``; its rows are the program's IPOPT rows minus
    the defining rows, followed by one row ``x[d](z)`` per substituted variable ``d`` with
    a finite bound (bounds: that variable's). :meth:`expand` maps ``z`` to the program's
    ``x``, :meth:`reduce` ``x`` to ``z``.

    Args:
        nlp: the assembled program.
        definitions: :func:`collect_definitions` of it (computed if not given).

    Attributes:
        nlp: the program; n, lbx, ubx: IPOPT's variables and their bounds;
        ipopt_m, ipopt_lbg, ipopt_ubg, ipopt_jac_indptr, ipopt_jac_indices: IPOPT's rows,
        their bounds and the CSC structure of their Jacobian (ipopt_m, n);
        kept: program indices of the variables IPOPT keeps (n,);
        nnz: nonzeros of IPOPT's Jacobian;
        num_substituted: number of substituted variables; num_bound_rows: of those, with
        a bound row; chain_time_s: wall time [s] spent in the substitution and the chain
        rule (on top of the program's own evaluations, ``nlp.eval_time_s``).
    """

    def __init__(self, nlp: Any, definitions: dict[str, np.ndarray] | None = None) -> None:
        defs = collect_definitions(nlp) if definitions is None else definitions
        self.nlp = nlp
        n_x = nlp.n
        self._defined = defs["defined"]
        self._plus, self._minus = defs["plus"], defs["minus"]
        self._t_index = defs["duration_index"]
        self._t_const = defs["duration"]
        self._n_int = defs["n_intervals"].astype(float)
        self._t_var = self._t_index >= 0
        k = self._defined.size
        self.num_substituted = int(k)
        is_def = np.zeros(n_x, dtype=bool)
        is_def[self._defined] = True
        def_of = np.full(n_x, -1, dtype=np.int64)
        def_of[self._defined] = np.arange(k)
        self.kept = np.flatnonzero(~is_def)
        n = self.n = int(self.kept.size)
        pos = np.full(n_x, -1, dtype=np.int64)
        pos[self.kept] = np.arange(n)
        self.lbx, self.ubx = nlp.lbx[self.kept].copy(), nlp.ubx[self.kept].copy()
        # rows: the program's IPOPT rows without the defining rows, then the bound rows
        dropped = np.isin(nlp.ipopt_rows, defs["rows"])
        self._g_keep = np.flatnonzero(~dropped)
        new_row = np.full(nlp.ipopt_m, -1, dtype=np.int64)
        new_row[self._g_keep] = np.arange(self._g_keep.size)
        lb_d, ub_d = nlp.lbx[self._defined], nlp.ubx[self._defined]
        self._bounded = np.flatnonzero(np.isfinite(lb_d) | np.isfinite(ub_d))
        self.num_bound_rows = int(self._bounded.size)
        m = self.ipopt_m = int(self._g_keep.size + self._bounded.size)
        self.ipopt_lbg = np.concatenate([nlp.ipopt_lbg[self._g_keep], lb_d[self._bounded]])
        self.ipopt_ubg = np.concatenate([nlp.ipopt_ubg[self._g_keep], ub_d[self._bounded]])
        # Jacobian entries (row, col, source, kind, definition) of the reduced problem
        src_nnz = int(nlp.ipopt_jac_indices.size)
        cols = np.repeat(np.arange(n_x), np.diff(nlp.ipopt_jac_indptr))
        rows = new_row[nlp.ipopt_jac_indices]
        live = rows >= 0
        slot = np.arange(src_nnz)
        copy = live & ~is_def[cols]
        sub = live & is_def[cols]
        e_sub = def_of[cols[sub]]
        b_rows = self._g_keep.size + np.arange(self._bounded.size)
        one = np.full(self._bounded.size, src_nnz)  # the constant 1 appended to the data
        parts = [(rows[copy], pos[cols[copy]], slot[copy], _COPY, np.zeros(copy.sum(), np.int64))]
        for r, s, e in ((rows[sub], slot[sub], e_sub), (b_rows, one, self._bounded)):
            parts.append((r, pos[self._plus[e]], s, _PLUS, e))
            parts.append((r, pos[self._minus[e]], s, _MINUS, e))
            t = self._t_var[e]
            parts.append((r[t], pos[self._t_index[e[t]]], s[t], _DURATION, e[t]))
        t_rows = np.concatenate([p[0] for p in parts])
        t_cols = np.concatenate([p[1] for p in parts])
        self._src = np.concatenate([p[2] for p in parts])
        self._kind = np.concatenate([np.full(p[0].size, p[3], dtype=np.int8) for p in parts])
        self._def = np.concatenate([p[4] for p in parts])
        self._slot, self.ipopt_jac_indices, self.ipopt_jac_indptr = coo_to_csc(t_rows, t_cols, m, n)
        self.nnz = int(self.ipopt_jac_indices.size)
        # gradient: grad_z = grad_x[kept] + the substituted entries' chain rule
        e_all = np.arange(k)
        g_cols = [pos[self._plus], pos[self._minus], pos[self._t_index[self._t_var]]]
        self._grad_cols = np.concatenate(g_cols)
        self._grad_def = np.concatenate([e_all, e_all, e_all[self._t_var]])
        self._grad_kind = np.concatenate(
            [np.full(k, _PLUS), np.full(k, _MINUS), np.full(int(self._t_var.sum()), _DURATION)]
        ).astype(np.int8)
        self._cache_z: np.ndarray | None = None
        self._cache: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.chain_time_s = 0.0

    # ------------------------------------------------------------------ mapping
    def _durations(self, x: np.ndarray) -> np.ndarray:
        """``T`` [s] of each definition at the program point ``x``."""
        return np.where(self._t_var, x[np.maximum(self._t_index, 0)], self._t_const)

    def expand(self, z: np.ndarray) -> np.ndarray:
        """The program's point ``x`` (nlp.n,) of IPOPT's point ``z`` (n,)."""
        x = np.empty(self.nlp.n)
        x[self.kept] = np.asarray(z, dtype=float).ravel()
        h = self._durations(x) / self._n_int
        # the same arithmetic as the interval evaluator's difference quotient, so the
        # defining rows are exactly zero
        x[self._defined] = (x[self._plus] - x[self._minus]) / h
        return x

    def reduce(self, x: np.ndarray) -> np.ndarray:
        """IPOPT's point ``z`` (n,) of a program point ``x`` (nlp.n,) (its kept entries)."""
        return np.asarray(x, dtype=float).ravel()[self.kept].copy()

    def _factor_table(self, x: np.ndarray) -> np.ndarray:
        """``(4, k)``: per definition, the factor of an entry of each kind at the program
        point ``x`` (rows ``_COPY`` 1, ``_PLUS`` ``∂x[d]/∂z[p] = N/T``, ``_MINUS``
        ``−N/T``, ``_DURATION`` ``∂x[d]/∂T = −x[d]/T``); index it ``[kind, e]``."""
        if not self._defined.size:  # nothing substituted: every entry is a copy
            return np.ones((4, 1))
        T = self._durations(x)
        inv_h = self._n_int / T
        return np.stack([np.ones_like(T), inv_h, -inv_h, -x[self._defined] / T])

    # ------------------------------------------------------------------ evaluation
    def evaluate_values(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        """``(f, g (ipopt_m,))`` at ``z``."""
        t0 = time.perf_counter()
        x = self.expand(z)
        self.chain_time_s += time.perf_counter() - t0
        f, g = self.nlp.evaluate_values(x)
        return f, self._rows(x, self.nlp.for_ipopt(g))

    def evaluate(self, z: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """``(f, grad f (n,), g (ipopt_m,), jac g CSC data (nnz,))`` at ``z``, cached on
        ``z`` (casadi asks for the gradient and the Jacobian at a point separately)."""
        z = np.asarray(z, dtype=float).ravel()
        if self._cache_z is not None and np.array_equal(z, self._cache_z):
            return self._cache  # type: ignore[return-value]
        t0 = time.perf_counter()
        x = self.expand(z)
        t_eval = time.perf_counter()
        f, grad_x, g, jac = self.nlp.evaluate(x)
        t0 -= time.perf_counter() - t_eval  # the program's own evaluation is not ours
        g_i, jac_i = self.nlp.for_ipopt(g, jac)
        table = self._factor_table(x)
        source = np.append(jac_i, 1.0)[self._src]
        data = np.bincount(
            self._slot, weights=source * table[self._kind, self._def], minlength=self.nnz
        )
        gd = grad_x[self._defined][self._grad_def]
        chain = gd * table[self._grad_kind, self._grad_def]
        grad = grad_x[self.kept] + np.bincount(self._grad_cols, weights=chain, minlength=self.n)
        self._cache_z = z.copy()
        self._cache = (f, grad, self._rows(x, g_i), data)
        self.chain_time_s += time.perf_counter() - t0
        return self._cache

    def _rows(self, x: np.ndarray, g_ipopt: np.ndarray) -> np.ndarray:
        return np.concatenate([g_ipopt[self._g_keep], x[self._defined[self._bounded]]])

    def for_ipopt(self, g: np.ndarray, jac: np.ndarray | None = None):
        """Identity: :meth:`evaluate` already returns IPOPT's rows."""
        return g if jac is None else (g, jac)

    def primal_infeasibility(
        self,
        z: np.ndarray,
        g: np.ndarray,
        lbg: np.ndarray | None = None,
        ubg: np.ndarray | None = None,
    ) -> float:
        """Max violation of IPOPT's row bounds (by ``g``, (ipopt_m,)) and of the bounds of
        ``z``."""
        lbg = self.ipopt_lbg if lbg is None else lbg
        ubg = self.ipopt_ubg if ubg is None else ubg
        return bound_violation(z, self.lbx, self.ubx, g, lbg, ubg)

    def jacobian(self, z: np.ndarray):
        """IPOPT's Jacobian at ``z`` as a scipy CSC matrix (ipopt_m, n)."""
        data = self.evaluate(z)[3]
        return sp.csc_matrix(
            (data, self.ipopt_jac_indices, self.ipopt_jac_indptr), shape=(self.ipopt_m, self.n)
        )
