"""Any ``MathematicalProgram`` as a sparse NLP on numpy: :class:`AssembledNLP` walks the
program's bindings and assembles, with numpy and scipy only,

- variable bounds ``lbx, ubx`` (n,) from bounding-box constraints (intersected),
- constraints ``lbg <= g(x) <= ubg`` (m,) from linear (in)equality constraints (constant
  sparse Jacobian), registered :class:`~runmad_drake.solvers.sparse.SparseEvaluator` s
  (``value_and_jacobian`` called directly), and any other generic/quadratic constraint
  (through the evaluator's ``Eval`` with AutoDiffXd, seeded with a column-colouring
  compressed seed from the declared gradient sparsity, or dense when none is declared),
- the objective ``f(x)`` and its dense gradient from linear, quadratic, registered sparse
  and generic (AutoDiffXd) costs,
- the Jacobian of ``g`` in CSC form with the exact union of the declared structures
  (duplicate (row, col) entries summed, no other structural zeros).

``f, g`` (IPOPT's ``eval_f``/``eval_g``, e.g. at line-search trial points) are evaluated
without derivatives; ``grad f, jac g`` (and ``f, g`` again) at the points where IPOPT asks
for derivatives; both are cached on ``x``. Registered sparse constraints that share one
evaluator object with ``batch_value_and_jacobian`` (and optionally ``batch_value``), such
as the collocation defects of all intervals, are evaluated in one batched call per point;
so are registered costs sharing a batch-capable evaluator (same sums, same order).
(pydrake holds the GIL in ``CalcInverseDynamics``, so a thread pool would not help.)

Unsupported bindings (Lorentz cones, PSD/LMI, exponential cones, complementarity, L2-norm
costs, binary variables) raise ``NotImplementedError`` naming the type.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sp
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import MathematicalProgram
from pydrake.symbolic import Variable

from .sparse import registered_evaluator

__all__ = [
    "AssembledNLP",
    "bound_violation",
    "column_coloring",
    "coo_to_csc",
    "expected_ipopt_counts",
]

_UNSUPPORTED_CONSTRAINTS = (
    "lorentz_cone_constraints",
    "rotated_lorentz_cone_constraints",
    "positive_semidefinite_constraints",
    "linear_matrix_inequality_constraints",
    "exponential_cone_constraints",
    "linear_complementarity_constraints",
)


def column_coloring(rows: np.ndarray, cols: np.ndarray, num_cols: int) -> np.ndarray:
    """Greedy colouring of Jacobian columns so that no two columns of one colour share a row.

    Args:
        rows, cols: nonzero positions (nnz,).
        num_cols: number of columns n.

    Returns:
        colour index per column, shape (n,), values in [0, num_colours).
    """
    pat = sp.csc_matrix(
        (np.ones(rows.size), (rows, cols)), shape=(int(rows.max(initial=-1)) + 1, num_cols)
    )
    pat_r = pat.tocsr()
    colour = np.full(num_cols, -1, dtype=np.int64)
    for c in range(num_cols):
        r_of_c = pat.indices[pat.indptr[c] : pat.indptr[c + 1]]
        forbidden = set()
        for r in r_of_c:
            nb = pat_r.indices[pat_r.indptr[r] : pat_r.indptr[r + 1]]
            forbidden.update(colour[nb][colour[nb] >= 0].tolist())
        k = 0
        while k in forbidden:
            k += 1
        colour[c] = k
    return colour


def coo_to_csc(
    rows: np.ndarray, cols: np.ndarray, m: int, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The CSC structure of an ``(m, n)`` matrix given by COO entries ``(rows, cols)``
    (``(k,)`` each), duplicates merged.

    Returns:
        ``(slot, indices, indptr)``: the CSC data slot of each COO entry ``(k,)`` (sum the
        entries into it, e.g. ``np.bincount(slot, weights=values, minlength=nnz)``), the
        row of each slot ``(nnz,)`` (sorted within each column) and the column pointers
        ``(n + 1,)``.
    """
    key = np.asarray(cols, dtype=np.int64) * max(m, 1) + np.asarray(rows, dtype=np.int64)
    ukey, slot = np.unique(key, return_inverse=True)
    indices = (ukey % max(m, 1)).astype(np.int64)
    indptr = np.searchsorted(ukey // max(m, 1), np.arange(n + 1)).astype(np.int64)
    return slot.astype(np.int64), indices, indptr


class _Block:
    """One constraint binding: rows [offset, offset+m) of g, nonzeros (rows, cols) local."""

    kind = "generic"

    def __init__(self, name: str, idx: np.ndarray, m: int, lb: np.ndarray, ub: np.ndarray):
        self.name, self.idx, self.m = name, idx, m
        self.lb, self.ub = lb, ub
        self.rows = np.zeros(0, dtype=np.int64)
        self.cols = np.zeros(0, dtype=np.int64)

    def eval(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Value ``(m,)`` and Jacobian data ``(len(rows),)`` at the binding's inputs ``z``."""
        raise NotImplementedError

    def value(self, z: np.ndarray) -> np.ndarray:
        """Value ``(m,)`` only (default: from :meth:`eval`)."""
        return self.eval(z)[0]


class _LinearBlock(_Block):
    kind = "linear"

    def __init__(self, name: str, idx: np.ndarray, A: sp.spmatrix, lb: np.ndarray, ub: np.ndarray):
        A = sp.coo_matrix(A)
        A.sum_duplicates()
        super().__init__(name, idx, A.shape[0], lb, ub)
        self.A = A.tocsr()
        self.rows, self.cols, self.data = A.row.astype(np.int64), A.col.astype(np.int64), A.data

    def eval(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.A @ z, self.data

    def value(self, z: np.ndarray) -> np.ndarray:
        return self.A @ z


class _SparseBlock(_Block):
    kind = "sparse"

    def __init__(self, name: str, idx: np.ndarray, ev: Any, lb: np.ndarray, ub: np.ndarray):
        super().__init__(name, idx, int(ev.num_outputs), lb, ub)
        self.ev = ev
        r, c = ev.sparsity
        self.rows, self.cols = np.asarray(r, np.int64), np.asarray(c, np.int64)

    def eval(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v, d = self.ev.value_and_jacobian(z)
        return np.asarray(v, dtype=float).ravel(), np.asarray(d, dtype=float).ravel()

    def value(self, z: np.ndarray) -> np.ndarray:
        if hasattr(self.ev, "value"):
            return np.asarray(self.ev.value(z), dtype=float).ravel()
        return self.eval(z)[0]


class _BatchGroup:
    """Sparse blocks that share one evaluator offering ``batch_value_and_jacobian``.

    Evaluated with one call per evaluation of ``x``: ``Z = x[idx]`` ``(n_b, num_inputs)``
    -> values ``(n_b, m)`` and Jacobian data ``(n_b, nnz)``; ``batch_value(Z)`` (if the
    evaluator has it) for values only.

    Attributes:
        ev: the shared evaluator; blocks: the grouped blocks (row order).
        idx: ``(n_b, num_inputs)`` variable indices; g_index ``(n_b, m)`` rows of g;
        d_index ``(n_b, nnz)`` positions in the COO Jacobian data.
    """

    def __init__(self, ev: Any, blocks: list[_SparseBlock]) -> None:
        self.ev = ev
        self.blocks = blocks
        self.name = f"{blocks[0].name} (+{len(blocks) - 1} batched)"
        self.idx = np.stack([bl.idx for bl in blocks])
        self.m = blocks[0].m
        self.nnz = blocks[0].rows.size
        self.g_index = np.empty((0, self.m), dtype=np.int64)
        self.d_index = np.empty((0, self.nnz), dtype=np.int64)

    def set_offsets(self, d_offsets: dict[int, int]) -> None:
        """Fix ``g_index``/``d_index`` after the blocks' row offsets are assigned."""
        self.g_index = np.stack([bl.offset + np.arange(self.m) for bl in self.blocks])
        self.d_index = np.stack([d_offsets[id(bl)] + np.arange(self.nnz) for bl in self.blocks])

    def _check(self, v: np.ndarray, d: np.ndarray | None) -> None:
        nb = self.idx.shape[0]
        if v.shape != (nb, self.m) or (d is not None and d.shape != (nb, self.nnz)):
            raise ValueError(
                f"batched constraint {self.name!r} returned values {v.shape} / Jacobian "
                f"{None if d is None else d.shape}, expected {(nb, self.m)} / {(nb, self.nnz)}"
            )

    def eval(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values ``(n_b, m)`` and Jacobian data ``(n_b, nnz)`` at the NLP point ``x``."""
        v, d = self.ev.batch_value_and_jacobian(x[self.idx])
        v, d = np.asarray(v, dtype=float), np.asarray(d, dtype=float)
        self._check(v, d)
        return v, d

    def value(self, x: np.ndarray) -> np.ndarray:
        """Values ``(n_b, m)`` at the NLP point ``x``."""
        if hasattr(self.ev, "batch_value"):
            v = np.asarray(self.ev.batch_value(x[self.idx]), dtype=float)
            self._check(v, None)
            return v
        return self.eval(x)[0]


def _batch_owner(ev: Any) -> Any:
    """What evaluates ``ev``'s bindings together: its ``batch_term`` (a shared object that
    evaluates given rows of a table, e.g. :class:`~runmad_drake.transcription.costs.
    TrackingTerm`) if it has one, else the evaluator itself."""
    term = getattr(ev, "batch_term", None)
    return ev if term is None else term


def _shared_evaluator_groups(blocks: list[_Block], methods: tuple[str, ...]) -> list[list[int]]:
    """Positions of the blocks that can be batched, one list per owner
    (:func:`_batch_owner`): >= 2 sparse blocks (binding order) sharing one owner that has
    all ``methods``, with the same input size."""
    by_ev: dict[int, list[int]] = {}
    for i, bl in enumerate(blocks):
        if not isinstance(bl, _SparseBlock):
            continue
        owner = _batch_owner(bl.ev)
        if all(hasattr(owner, m) for m in methods):
            by_ev.setdefault(id(owner), []).append(i)
    return [
        members
        for members in by_ev.values()
        if len(members) >= 2 and len({blocks[i].idx.size for i in members}) == 1
    ]


def _batch_groups(blocks: list[_Block]) -> tuple[list[_BatchGroup], list[_Block]]:
    """Split constraint blocks into batch groups (>= 2 sparse blocks sharing one evaluator
    with ``batch_value_and_jacobian``, same input size) and the remaining single blocks."""
    positions = [
        m
        for m in _shared_evaluator_groups(blocks, ("batch_value_and_jacobian",))
        if _batch_owner(blocks[m[0]].ev) is blocks[m[0]].ev  # constraints have no terms
    ]
    groups = [_BatchGroup(blocks[m[0]].ev, [blocks[i] for i in m]) for m in positions]
    grouped = {i for m in positions for i in m}
    singles = [bl for i, bl in enumerate(blocks) if i not in grouped]
    return groups, singles


class _CostGroup(NamedTuple):
    """Cost blocks evaluated with one call: ``value(Z)`` -> ``(n_b, 1)``,
    ``value_and_jacobian(Z)`` -> ``(n_b, 1), (n_b, nnz)`` for the blocks' inputs ``Z = x[idx]``
    ``(n_b, k)``; ``positions`` ``(n_b,)`` in the table, ``d_index`` ``(n_b, nnz)`` into the
    gradient data."""

    value: Callable[[np.ndarray], np.ndarray]
    value_and_jacobian: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    idx: np.ndarray
    positions: np.ndarray
    d_index: np.ndarray


class _CostTable:
    """The generic cost blocks of a program, evaluated together.

    Blocks whose evaluators share one owner (:func:`_batch_owner`) offering
    ``batch_value`` and ``batch_value_and_jacobian`` are evaluated with one call per point:
    a shared evaluator as ``batch_value(Z)``, a term (each node's evaluator with its
    ``batch_row``) as ``batch_value(Z, rows)``; ``Z (n_b, k)`` -> values ``(n_b, 1)``,
    gradient data ``(n_b, nnz)``. The others are evaluated one by one. The values are
    returned in binding order and the gradient data concatenated in binding order, so the
    caller's sum and its single ``np.add.at`` perform the same floating-point operations in
    the same order as block-by-block evaluation (for evaluators whose batched rows equal
    their single results bit for bit, as the package's do).

    Attributes:
        blocks: the cost blocks (binding order); grad_index ``(Σ nnz,)``: the variable of
        each gradient entry; groups: :class:`_CostGroup` list; singles: ``(position, block,
        data offset)``.
    """

    def __init__(self, blocks: list[_Block], batch: bool) -> None:
        self.blocks = blocks
        sizes = [bl.cols.size for bl in blocks]
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.nnz = int(offsets[-1])
        self.grad_index = (
            np.concatenate([bl.idx[bl.cols] for bl in blocks]) if blocks else np.zeros(0, np.int64)
        )
        methods = ("batch_value", "batch_value_and_jacobian")
        self.groups = []
        grouped: set[int] = set()
        for members in _shared_evaluator_groups(blocks, methods) if batch else []:
            pos = np.array(members, dtype=np.int64)
            nnz = sizes[members[0]]
            d_index = offsets[pos][:, None] + np.arange(nnz)[None, :]
            idx = np.stack([blocks[i].idx for i in members])
            owner = _batch_owner(blocks[members[0]].ev)
            if owner is blocks[members[0]].ev:
                value, value_and_jacobian = owner.batch_value, owner.batch_value_and_jacobian
            else:
                rows = np.array([blocks[i].ev.batch_row for i in members], dtype=np.intp)
                value = functools.partial(owner.batch_value, rows=rows)
                value_and_jacobian = functools.partial(owner.batch_value_and_jacobian, rows=rows)
            self.groups.append(_CostGroup(value, value_and_jacobian, idx, pos, d_index))
            grouped.update(members)
        self.singles = [(i, bl, int(offsets[i])) for i, bl in enumerate(blocks) if i not in grouped]

    def evaluate(self, x: np.ndarray, gradient: bool) -> tuple[list[float], np.ndarray | None]:
        """Values (binding order) and, if ``gradient``, the gradient data ``(Σ nnz,)``."""
        values = np.empty(len(self.blocks))
        data = np.empty(self.nnz) if gradient else None
        for grp in self.groups:
            Z = x[grp.idx]
            if gradient:
                v, d = grp.value_and_jacobian(Z)
                data[grp.d_index] = d
            else:
                v = grp.value(Z)
            values[grp.positions] = np.asarray(v, dtype=float)[:, 0]
        for i, bl, off in self.singles:
            if gradient:
                v, d = bl.eval(x[bl.idx])
                data[off : off + d.size] = d
            else:
                v = bl.value(x[bl.idx])
            values[i] = v[0]
        return values.tolist(), data


class _AutoDiffBlock(_Block):
    """Any Drake evaluator through ``Eval`` with AutoDiffXd and a compressed seed."""

    kind = "autodiff"

    def __init__(self, name: str, idx: np.ndarray, ev: Any, lb: np.ndarray, ub: np.ndarray):
        m = int(ev.num_outputs())
        super().__init__(name, idx, m, lb, ub)
        self.ev = ev
        k = idx.size
        pattern = None
        if hasattr(ev, "gradient_sparsity_pattern"):
            pattern = ev.gradient_sparsity_pattern()
        if pattern is None:
            self.rows = np.repeat(np.arange(m, dtype=np.int64), k)
            self.cols = np.tile(np.arange(k, dtype=np.int64), m)
            colour = np.arange(k, dtype=np.int64)
        else:
            pr = np.array([p[0] for p in pattern], dtype=np.int64)
            pc = np.array([p[1] for p in pattern], dtype=np.int64)
            key = np.unique(pr * max(k, 1) + pc)
            self.rows, self.cols = key // max(k, 1), key % max(k, 1)
            colour = column_coloring(self.rows, self.cols, k) if k else np.zeros(0, np.int64)
        ncol = int(colour.max()) + 1 if colour.size else 0
        self.seed = np.zeros((k, ncol))
        self.seed[np.arange(k), colour] = 1.0
        self.colour_of_nz = colour[self.cols]
        self.num_colours = ncol

    def value(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(self.ev.Eval(np.asarray(z, dtype=float)), dtype=float).ravel()

    def eval(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        za = InitializeAutoDiff(z.reshape(-1, 1), self.seed).ravel()
        y = np.asarray(self.ev.Eval(za)).ravel()
        v = ExtractValue(y).ravel().astype(float)
        G = ExtractGradient(y)
        if G.shape[1] != self.num_colours:  # constant outputs carry empty gradients
            G = np.zeros((self.m, self.num_colours))
        return v, G[self.rows, self.colour_of_nz]


class AssembledNLP:
    """The program as ``min f(x) s.t. lbg <= g(x) <= ubg, lbx <= x <= ubx`` on numpy.

    Evaluation: :meth:`evaluate_values` gives ``f, g`` only (IPOPT's ``eval_f``/``eval_g``,
    e.g. line-search trial points), :meth:`evaluate` also ``grad f`` and ``jac g``
    (``eval_grad_f``/``eval_jac_g``); each is cached on ``x``. Registered sparse
    constraints that share one evaluator object offering ``batch_value_and_jacobian``
    (e.g. the collocation defects of all intervals) are evaluated with one batched call per
    point (``batch_value`` for values only); so are registered costs whose evaluators share
    one owner offering ``batch_value`` and ``batch_value_and_jacobian`` (the per-node
    effort and regularisation terms, and the tracking terms' per-node evaluators through
    their ``batch_term``; :class:`_CostTable`), summed in binding order so that ``f`` and
    ``grad f`` equal the binding-by-binding results bit for bit; all others binding by
    binding.

    Args:
        prog: the program; bindings are read once (later changes are not seen).
        batch: group bindings that share a batch-capable evaluator (default True).
        lazy_jacobian: evaluate Jacobians only when IPOPT asks for them (default True);
            False evaluates ``f, grad f, g, jac g`` together at every new point.

    Attributes:
        n, m: numbers of variables and constraint rows.
        lbx, ubx: variable bounds (n,); lbg, ubg: constraint bounds (m,).
        jac_indptr, jac_indices: CSC structure of the (m, n) Jacobian of g; ``nnz``.
        blocks: constraint blocks in row order (names via ``block.name``).
        groups: the batch groups (each covers several of ``blocks``).
        num_evaluations: distinct points at which ``f, g`` were evaluated;
        num_jacobian_evaluations: of those, with derivatives; eval_time_s,
        jacobian_time_s: wall time of all evaluations / of those with derivatives [s].
    """

    def __init__(
        self, prog: MathematicalProgram, batch: bool = True, lazy_jacobian: bool = True
    ) -> None:
        self.prog = prog
        n = self.n = int(prog.num_vars())
        self._check_supported(prog)
        self.lbx = np.full(n, -np.inf)
        self.ubx = np.full(n, np.inf)
        for b in prog.bounding_box_constraints():
            idx = self._idx(b)
            ev = b.evaluator()
            np.maximum.at(self.lbx, idx, np.asarray(ev.lower_bound(), float))
            np.minimum.at(self.ubx, idx, np.asarray(ev.upper_bound(), float))
        bad = np.flatnonzero(self.lbx > self.ubx)
        if bad.size:
            v = prog.decision_variables()[bad[0]]
            raise ValueError(f"variable {v.get_name()} has lower bound > upper bound")
        blocks: list[_Block] = []
        for b in list(prog.linear_equality_constraints()) + list(prog.linear_constraints()):
            ev = b.evaluator()
            blocks.append(
                _LinearBlock(
                    self._name(b),
                    self._idx(b),
                    ev.get_sparse_A(),
                    np.asarray(ev.lower_bound(), float),
                    np.asarray(ev.upper_bound(), float),
                )
            )
        for b in list(prog.generic_constraints()) + list(prog.quadratic_constraints()):
            ev = b.evaluator()
            lb, ub = np.asarray(ev.lower_bound(), float), np.asarray(ev.upper_bound(), float)
            sev = registered_evaluator(prog, b)
            if sev is not None:
                blocks.append(_SparseBlock(self._name(b), self._idx(b), sev, lb, ub))
            else:
                blocks.append(_AutoDiffBlock(self._name(b), self._idx(b), ev, lb, ub))
        self.blocks = blocks
        self._assemble_jacobian()
        self.lbg = np.concatenate([bl.lb for bl in blocks]) if blocks else np.zeros(0)
        self.ubg = np.concatenate([bl.ub for bl in blocks]) if blocks else np.zeros(0)
        self._select_ipopt_rows()
        # costs
        self.lin_costs = [
            (self._idx(b), np.asarray(b.evaluator().a(), float), float(b.evaluator().b()))
            for b in prog.linear_costs()
        ]
        self.quad_costs = []
        for b in prog.quadratic_costs():
            ev = b.evaluator()
            Q = sp.csr_matrix(np.asarray(ev.Q(), float))
            self.quad_costs.append((self._idx(b), Q, np.asarray(ev.b(), float), float(ev.c())))
        self.gen_costs: list[_Block] = []
        for b in prog.generic_costs():
            ev = b.evaluator()
            sev = registered_evaluator(prog, b)
            one = np.zeros(1)
            if sev is not None:
                self.gen_costs.append(_SparseBlock(self._name(b), self._idx(b), sev, one, one))
            else:
                self.gen_costs.append(_AutoDiffBlock(self._name(b), self._idx(b), ev, one, one))
        self._cost_table = _CostTable(self.gen_costs, batch)
        self.lazy_jacobian = bool(lazy_jacobian)
        if batch:
            self.groups, self._singles = _batch_groups(self.blocks)
        else:
            self.groups, self._singles = [], list(self.blocks)
        for grp in self.groups:
            grp.set_offsets(self._d_offsets)
        self._cache_x: np.ndarray | None = None
        self._cache: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._vcache_x: np.ndarray | None = None
        self._vcache: tuple[float, np.ndarray] | None = None
        self.num_evaluations = 0
        self.num_jacobian_evaluations = 0
        self.eval_time_s = 0.0
        self.jacobian_time_s = 0.0

    # ------------------------------------------------------------------ setup helpers
    def _idx(self, b: Any) -> np.ndarray:
        return np.asarray(self.prog.FindDecisionVariableIndices(b.variables()), dtype=np.int64)

    @staticmethod
    def _name(b: Any) -> str:
        ev = b.evaluator()
        return ev.get_description() or type(ev).__name__

    @staticmethod
    def _check_supported(prog: MathematicalProgram) -> None:
        for attr in _UNSUPPORTED_CONSTRAINTS:
            bs = getattr(prog, attr)()
            if len(bs):
                t = type(bs[0].evaluator()).__name__
                raise NotImplementedError(
                    f"ipopt-mumps backend: {t} bindings ({attr}) are not supported; "
                    "use solver='ipopt' or 'snopt'"
                )
        if len(prog.l2norm_costs()):
            raise NotImplementedError(
                "ipopt-mumps backend: L2NormCost bindings are not supported (non-smooth)"
            )
        for v in prog.decision_variables():
            if v.get_type() != Variable.Type.CONTINUOUS:
                raise NotImplementedError(
                    f"ipopt-mumps backend: variable {v.get_name()} of type {v.get_type()} "
                    "(only continuous variables are supported)"
                )

    def _assemble_jacobian(self) -> None:
        rows, cols, off, doff = [], [], 0, 0
        self._d_offsets: dict[int, int] = {}  # id(block) -> start in the COO data
        for bl in self.blocks:
            bl.offset = off
            self._d_offsets[id(bl)] = doff
            rows.append(bl.rows + off)
            cols.append(bl.idx[bl.cols])
            off += bl.m
            doff += bl.rows.size
        self.m = off
        r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
        c = np.concatenate(cols) if cols else np.zeros(0, np.int64)
        self.coo_nnz = r.size
        # CSC with duplicates merged; jac_pos maps each COO entry to its CSC data slot
        self.jac_pos, self.jac_rows, self.jac_indptr = coo_to_csc(r, c, self.m, self.n)
        self.nnz = int(self.jac_rows.size)
        self.jac_indices = self.jac_rows

    def _select_ipopt_rows(self) -> None:
        """Rows IPOPT sees: all but the *free* ones (both bounds infinite, e.g. the joint
        rows of a soft-dynamics first stage). A free row constrains nothing, but IPOPT would
        keep it as an inequality with an unbounded slack: a larger KKT system (+64 %
        linear-solver time per iteration with 1350 free rows at N = 50) and line-search
        infeasibility from ``g(x) − s`` on trial points."""
        free = ~(np.isfinite(self.lbg) | np.isfinite(self.ubg))
        #: Indices of the rows passed to IPOPT (``ipopt_m`` of them).
        self.ipopt_rows = np.flatnonzero(~free)
        self.ipopt_m = int(self.ipopt_rows.size)
        #: Bounds of those rows.
        self.ipopt_lbg, self.ipopt_ubg = self.lbg[self.ipopt_rows], self.ubg[self.ipopt_rows]
        if not free.any():
            self._ipopt_nz = None
            self.ipopt_jac_indptr, self.ipopt_jac_indices = self.jac_indptr, self.jac_indices
            return
        new_row = np.cumsum(~free) - 1
        keep_nz = ~free[self.jac_rows]
        #: Positions in the CSC data of the nonzeros of the passed rows.
        self._ipopt_nz = np.flatnonzero(keep_nz)
        count = np.concatenate([[0], np.cumsum(keep_nz)])
        self.ipopt_jac_indptr = count[self.jac_indptr].astype(np.int64)
        self.ipopt_jac_indices = new_row[self.jac_rows[keep_nz]].astype(np.int64)

    def for_ipopt(self, g: np.ndarray, jac: np.ndarray | None = None):
        """``g`` (m,) restricted to :attr:`ipopt_rows`, and (if given) the CSC Jacobian data
        (nnz,) restricted to their nonzeros (structure ``ipopt_jac_indptr``,
        ``ipopt_jac_indices``)."""
        if self._ipopt_nz is None:
            return g if jac is None else (g, jac)
        if jac is None:
            return g[self.ipopt_rows]
        return g[self.ipopt_rows], jac[self._ipopt_nz]

    # ------------------------------------------------------------------ evaluation
    def _objective(self, x: np.ndarray, gradient: bool) -> tuple[float, np.ndarray | None]:
        """Objective and (if ``gradient``) its dense gradient (n,) at ``x``."""
        f = 0.0
        grad = np.zeros(self.n) if gradient else None
        for idx, a, b in self.lin_costs:
            f += float(a @ x[idx]) + b
            if gradient:
                np.add.at(grad, idx, a)
        for idx, Q, b, c in self.quad_costs:
            z = x[idx]
            Qz = Q @ z
            f += 0.5 * float(z @ Qz) + float(b @ z) + c
            if gradient:
                np.add.at(grad, idx, 0.5 * (Qz + Q.T @ z) + b)
        values, data = self._cost_table.evaluate(x, gradient)
        for v in values:  # binding order, as block-by-block evaluation adds them
            f += v
        if gradient and data.size:
            np.add.at(grad, self._cost_table.grad_index, data)
        return f, grad

    def _constraints(self, x: np.ndarray, jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """``g`` (m,) and (if ``jacobian``) the COO Jacobian data (coo_nnz,) at ``x``."""
        g = np.empty(self.m)
        d = np.empty(self.coo_nnz) if jacobian else None
        for grp in self.groups:
            if jacobian:
                v, jd = grp.eval(x)
                d[grp.d_index] = jd
            else:
                v = grp.value(x)
            g[grp.g_index] = v
        for bl in self._singles:
            z = x[bl.idx]
            if jacobian:
                v, jd = bl.eval(z)
                if jd.size != bl.rows.size:
                    raise ValueError(
                        f"constraint {bl.name!r} returned {jd.size} Jacobian entries, "
                        f"expected {bl.rows.size}"
                    )
                o = self._d_offsets[id(bl)]
                d[o : o + jd.size] = jd
            else:
                v = bl.value(z)
            if v.size != bl.m:
                raise ValueError(
                    f"constraint {bl.name!r} returned {v.size} values, expected {bl.m}"
                )
            g[bl.offset : bl.offset + bl.m] = v
        return g, d

    def evaluate_values(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """``(f, g (m,))`` at ``x`` (n,), cached on x; no derivatives are computed (unless
        ``lazy_jacobian`` is False: then this is :meth:`evaluate`)."""
        x = np.asarray(x, dtype=float).ravel()
        if self._cache_x is not None and np.array_equal(x, self._cache_x):
            return self._cache[0], self._cache[2]  # type: ignore[index]
        if not self.lazy_jacobian:
            f, _, g, _ = self.evaluate(x)
            return f, g
        if self._vcache_x is not None and np.array_equal(x, self._vcache_x):
            return self._vcache  # type: ignore[return-value]
        t0 = time.perf_counter()
        # constraints first: costs may reuse what they computed at x (e.g. foot forces)
        g, _ = self._constraints(x, jacobian=False)
        f, _ = self._objective(x, gradient=False)
        self._vcache_x = x.copy()
        self._vcache = (f, g)
        self.num_evaluations += 1
        self.eval_time_s += time.perf_counter() - t0
        return self._vcache

    def evaluate(self, x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """``(f, grad f (n,), g (m,), jac g CSC data (nnz,))`` at ``x`` (n,), cached on x."""
        x = np.asarray(x, dtype=float).ravel()
        if self._cache_x is not None and np.array_equal(x, self._cache_x):
            return self._cache  # type: ignore[return-value]
        t0 = time.perf_counter()
        g, d = self._constraints(x, jacobian=True)
        f, grad = self._objective(x, gradient=True)
        jac = np.bincount(self.jac_pos, weights=d, minlength=self.nnz) if self.nnz else d
        if self._vcache_x is None or not np.array_equal(x, self._vcache_x):
            self.num_evaluations += 1  # a point not seen by evaluate_values
        self._cache_x = x.copy()
        self._cache = (f, grad, g, jac)
        self.num_jacobian_evaluations += 1
        dt = time.perf_counter() - t0
        self.eval_time_s += dt
        self.jacobian_time_s += dt
        return self._cache

    def expected_ipopt_counts(self) -> dict[str, int]:
        """The problem sizes IPOPT should report for this program (either IPOPT backend).

        IPOPT (default ``fixed_variable_treatment=make_parameter``) removes variables with
        ``lbx == ubx`` together with their Jacobian columns; rows with ``lbg == ubg`` are
        equalities, the others inequalities.  Free rows (both bounds infinite) are counted
        as inequalities, as Drake's ``IpoptSolver`` passes them; the ``ipopt-mumps``
        backend does not pass them (:meth:`for_ipopt`), so subtract them for it (the
        problems solved by both backends in the tests have none).  Compare with
        :class:`IpoptReport` fields.

        Returns:
            dict with ``n_variables``, ``n_eq``, ``n_ineq``, ``nnz_jac_eq``, ``nnz_jac_ineq``.
        """
        fixed = self.lbx == self.ubx
        eq = self.lbg == self.ubg
        cols = np.repeat(np.arange(self.n), np.diff(self.jac_indptr))
        keep = ~fixed[cols]
        row_eq = eq[self.jac_rows]
        return {
            "n_variables": int(np.count_nonzero(~fixed)),
            "n_eq": int(np.count_nonzero(eq)),
            "n_ineq": int(np.count_nonzero(~eq)),
            "nnz_jac_eq": int(np.count_nonzero(keep & row_eq)),
            "nnz_jac_ineq": int(np.count_nonzero(keep & ~row_eq)),
        }

    def jacobian(self, x: np.ndarray) -> sp.csc_matrix:
        """Jacobian of g at ``x`` as a scipy CSC matrix (m, n)."""
        data = self.evaluate(x)[3]
        return sp.csc_matrix((data, self.jac_indices, self.jac_indptr), shape=(self.m, self.n))

    def primal_infeasibility(
        self,
        x: np.ndarray,
        g: np.ndarray,
        lbg: np.ndarray | None = None,
        ubg: np.ndarray | None = None,
    ) -> float:
        """Max violation of the bounds on g and x (n,) (IPOPT's unscaled inf_pr); ``g``
        (m,) against :attr:`lbg`, :attr:`ubg`, or against ``lbg``, ``ubg`` of its size
        (e.g. the rows passed to IPOPT)."""
        lbg = self.lbg if lbg is None else lbg
        ubg = self.ubg if ubg is None else ubg
        return bound_violation(x, self.lbx, self.ubx, g, lbg, ubg)


def bound_violation(
    x: np.ndarray,
    lbx: np.ndarray,
    ubx: np.ndarray,
    g: np.ndarray,
    lbg: np.ndarray,
    ubg: np.ndarray,
) -> float:
    """Max violation of ``lbx <= x <= ubx`` (n,) and ``lbg <= g <= ubg`` (m,), in the
    units of x and g (0 when both hold)."""
    vals = [0.0]
    if g.size:
        vals.append(float(np.max(np.maximum(lbg - g, g - ubg), initial=0.0)))
    vals.append(float(np.max(np.maximum(lbx - x, x - ubx), initial=0.0)))
    return max(vals)


def expected_ipopt_counts(prog: MathematicalProgram) -> dict[str, int]:
    """Sizes and Jacobian nonzero counts IPOPT should print for ``prog`` (both IPOPT
    backends): see :meth:`AssembledNLP.expected_ipopt_counts`.  Compare with
    ``SolveResult.ipopt_report`` (``n_variables``, ``n_eq``, ``n_ineq``, ``nnz_jac_eq``,
    ``nnz_jac_ineq``)."""
    return AssembledNLP(prog).expected_ipopt_counts()
