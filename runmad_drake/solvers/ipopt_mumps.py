"""``ipopt-mumps`` backend: IPOPT 3.14 + MUMPS from the casadi wheel, on numpy callbacks.

:class:`AssembledNLP` walks a ``MathematicalProgram``'s bindings and assembles, with numpy
and scipy only,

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

All of ``f, grad f, g, jac g`` at one ``x`` come from one evaluation of each evaluator
(cached on ``x``).  :func:`solve_ipopt_mumps` hands them to ``casadi.nlpsol('ipopt')`` via a
``casadi.Callback`` that declares its Jacobian sparsity (``has_jac_sparsity`` /
``get_jac_sparsity`` and ``get_jacobian``).  casadi is imported only inside that function.
Live progress records carry our unscaled ``inf_pr`` and ``inf_du = NaN`` (casadi's iteration
callback gets no dual infeasibility); the final history uses IPOPT's own per-iteration
``inf_pr``/``inf_du`` from ``solver.stats()``.

Unsupported bindings (Lorentz cones, PSD/LMI, exponential cones, complementarity, L2-norm
costs, binary variables) raise ``NotImplementedError`` naming the type.
"""

from __future__ import annotations

import os
import tempfile
import time
from typing import Any

import numpy as np
import scipy.sparse as sp
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import MathematicalProgram
from pydrake.symbolic import Variable

from .options import SolverOptions
from .result import IterationRecord, SolveResult, build_result, parse_ipopt_output
from .solve import SolveMonitor
from .sparse import registered_evaluator

__all__ = ["AssembledNLP", "solve_ipopt_mumps", "column_coloring", "expected_ipopt_counts"]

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


class _Block:
    """One constraint binding: rows [offset, offset+m) of g, nonzeros (rows, cols) local."""

    kind = "generic"

    def __init__(self, name: str, idx: np.ndarray, m: int, lb: np.ndarray, ub: np.ndarray):
        self.name, self.idx, self.m = name, idx, m
        self.lb, self.ub = lb, ub
        self.rows = np.zeros(0, dtype=np.int64)
        self.cols = np.zeros(0, dtype=np.int64)

    def eval(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError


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

    Args:
        prog: the program; bindings are read once (later changes are not seen).

    Attributes:
        n, m: numbers of variables and constraint rows.
        lbx, ubx: variable bounds (n,); lbg, ubg: constraint bounds (m,).
        jac_indptr, jac_indices: CSC structure of the (m, n) Jacobian of g; ``nnz``.
        blocks: constraint blocks in row order (names via ``block.name``).
    """

    def __init__(self, prog: MathematicalProgram) -> None:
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
        self._cache_x: np.ndarray | None = None
        self._cache: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.num_evaluations = 0
        self.eval_time_s = 0.0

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
        rows, cols, off = [], [], 0
        for bl in self.blocks:
            bl.offset = off
            rows.append(bl.rows + off)
            cols.append(bl.idx[bl.cols])
            off += bl.m
        self.m = off
        r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
        c = np.concatenate(cols) if cols else np.zeros(0, np.int64)
        self.coo_nnz = r.size
        # CSC with duplicates merged; pos maps each COO entry to its CSC data slot
        key = c * max(self.m, 1) + r
        ukey, pos = np.unique(key, return_inverse=True)
        self.jac_pos = pos.astype(np.int64)
        self.nnz = int(ukey.size)
        self.jac_rows = (ukey % max(self.m, 1)).astype(np.int64)
        jcols = (ukey // max(self.m, 1)).astype(np.int64)
        self.jac_indices = self.jac_rows
        self.jac_indptr = np.searchsorted(jcols, np.arange(self.n + 1)).astype(np.int64)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """``(f, grad f (n,), g (m,), jac g CSC data (nnz,))`` at ``x`` (n,), cached on x."""
        x = np.asarray(x, dtype=float).ravel()
        if self._cache_x is not None and np.array_equal(x, self._cache_x):
            return self._cache  # type: ignore[return-value]
        t0 = time.perf_counter()
        f = 0.0
        grad = np.zeros(self.n)
        for idx, a, b in self.lin_costs:
            f += float(a @ x[idx]) + b
            np.add.at(grad, idx, a)
        for idx, Q, b, c in self.quad_costs:
            z = x[idx]
            Qz = Q @ z
            f += 0.5 * float(z @ Qz) + float(b @ z) + c
            np.add.at(grad, idx, 0.5 * (Qz + Q.T @ z) + b)
        for bl in self.gen_costs:
            v, d = bl.eval(x[bl.idx])
            f += float(v[0])
            np.add.at(grad, bl.idx[bl.cols], d)
        gs, ds = [], []
        for bl in self.blocks:
            v, d = bl.eval(x[bl.idx])
            if v.size != bl.m or d.size != bl.rows.size:
                raise ValueError(
                    f"constraint {bl.name!r} returned {v.size} values / {d.size} Jacobian "
                    f"entries, expected {bl.m} / {bl.rows.size}"
                )
            gs.append(v)
            ds.append(d)
        g = np.concatenate(gs) if gs else np.zeros(0)
        d = np.concatenate(ds) if ds else np.zeros(0)
        jac = np.bincount(self.jac_pos, weights=d, minlength=self.nnz) if self.nnz else d
        self._cache_x = x.copy()
        self._cache = (f, grad, g, jac)
        self.num_evaluations += 1
        self.eval_time_s += time.perf_counter() - t0
        return self._cache

    def expected_ipopt_counts(self) -> dict[str, int]:
        """The problem sizes IPOPT should report for this program (either IPOPT backend).

        IPOPT (default ``fixed_variable_treatment=make_parameter``) removes variables with
        ``lbx == ubx`` together with their Jacobian columns; rows with ``lbg == ubg`` are
        equalities, the others inequalities.  Compare with :class:`IpoptReport` fields.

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

    def primal_infeasibility(self, x: np.ndarray, g: np.ndarray) -> float:
        """Max violation of the bounds on g (m,) and x (n,) (IPOPT's unscaled inf_pr)."""
        vals = [0.0]
        if g.size:
            vals.append(float(np.max(np.maximum(self.lbg - g, g - self.ubg), initial=0.0)))
        vals.append(float(np.max(np.maximum(self.lbx - x, x - self.ubx), initial=0.0)))
        return max(vals)


def expected_ipopt_counts(prog: MathematicalProgram) -> dict[str, int]:
    """Sizes and Jacobian nonzero counts IPOPT should print for ``prog`` (both IPOPT
    backends): see :meth:`AssembledNLP.expected_ipopt_counts`.  Compare with
    ``SolveResult.ipopt_report`` (``n_variables``, ``n_eq``, ``n_ineq``, ``nnz_jac_eq``,
    ``nnz_jac_ineq``)."""
    return AssembledNLP(prog).expected_ipopt_counts()


def _make_callbacks(ca: Any, nlp: AssembledNLP) -> Any:
    """A casadi.Callback x (n) -> (f (1), g (m)) with a sparse Jacobian callback."""
    n, m = nlp.n, nlp.m
    sp_j = ca.Sparsity(m, n, nlp.jac_indptr.tolist(), nlp.jac_indices.tolist())
    sp_grad = ca.Sparsity.dense(1, n)

    class JacCallback(ca.Callback):
        def __init__(self, name: str, opts: dict) -> None:
            ca.Callback.__init__(self)
            self.construct(name, opts)

        def get_n_in(self) -> int:
            return 3

        def get_n_out(self) -> int:
            return 2

        def get_sparsity_in(self, i: int) -> Any:
            return [ca.Sparsity.dense(n, 1), ca.Sparsity(1, 1), ca.Sparsity(m, 1)][i]

        def get_sparsity_out(self, i: int) -> Any:
            return sp_grad if i == 0 else sp_j

        def eval(self, arg: list) -> list:
            _, grad, _, jac = nlp.evaluate(np.asarray(arg[0]).ravel())
            return [ca.DM(grad.reshape(1, -1)), ca.DM(sp_j, jac)]

    class NlpCallback(ca.Callback):
        def __init__(self) -> None:
            ca.Callback.__init__(self)
            self.construct("runmad_nlp", {"enable_fd": False})

        def get_n_in(self) -> int:
            return 1

        def get_n_out(self) -> int:
            return 2

        def get_sparsity_in(self, i: int) -> Any:
            return ca.Sparsity.dense(n, 1)

        def get_sparsity_out(self, i: int) -> Any:
            return ca.Sparsity.dense(1, 1) if i == 0 else ca.Sparsity.dense(m, 1)

        def eval(self, arg: list) -> list:
            f, _, g, _ = nlp.evaluate(np.asarray(arg[0]).ravel())
            return [ca.DM(f), ca.DM(g)]

        def has_jacobian(self) -> bool:
            return True

        def has_jac_sparsity(self, oind: int, iind: int) -> bool:
            return True

        def get_jac_sparsity(self, oind: int, iind: int, symmetric: bool) -> Any:
            return sp_grad if oind == 0 else sp_j

        def get_jacobian(self, name: str, inames: list, onames: list, opts: dict) -> Any:
            self._jac = JacCallback(name, opts)
            return self._jac

    return NlpCallback()


def _make_iteration_callback(ca: Any, nlp: AssembledNLP, monitor: SolveMonitor) -> Any:
    n, m = nlp.n, nlp.m

    class IterCallback(ca.Callback):
        def __init__(self) -> None:
            ca.Callback.__init__(self)
            self.count = 0
            self.last_x: np.ndarray | None = None
            self.times: list[float] = []
            self.construct("runmad_iter", {})

        def get_n_in(self) -> int:
            return ca.nlpsol_n_out()

        def get_n_out(self) -> int:
            return 1

        def get_name_in(self, i: int) -> str:
            return ca.nlpsol_out(i)

        def get_name_out(self, i: int) -> str:
            return "ret"

        def get_sparsity_in(self, i: int) -> Any:
            name = ca.nlpsol_out(i)
            if name in ("f",):
                return ca.Sparsity.dense(1, 1)
            if name in ("x", "lam_x"):
                return ca.Sparsity.dense(n, 1)
            if name in ("g", "lam_g"):
                return ca.Sparsity.dense(m, 1)
            return ca.Sparsity(0, 0)

        def eval(self, arg: list) -> list:
            x = np.asarray(arg[0], dtype=float).ravel()
            g = np.asarray(arg[2], dtype=float).ravel()
            self.last_x = x
            t = monitor.elapsed()
            self.times.append(t)
            rec = IterationRecord(
                iter=self.count,
                objective=float(np.asarray(arg[1]).ravel()[0]),
                inf_pr=nlp.primal_infeasibility(x, g),
                elapsed_s=t,
            )
            self.count += 1
            monitor.report(rec)
            return [1 if monitor.stop_requested else 0]

    return IterCallback()


def solve_ipopt_mumps(
    prog: MathematicalProgram, x0: np.ndarray, options: SolverOptions, monitor: SolveMonitor
) -> SolveResult:
    """Solve ``prog`` with casadi's IPOPT + MUMPS on our assembled numpy NLP.

    Args:
        prog: the program (see :class:`AssembledNLP` for supported bindings).
        x0: initial guess (num_vars,).
        options: settings (``options.ipopt_options("ipopt-mumps")``).
        monitor: progress/history/stop bookkeeping.

    Returns:
        A :class:`SolveResult` with casadi's ``return_status`` (IPOPT's ApplicationReturnStatus
        name) or ``"interrupted"``, ``iter_count`` iterations, history from IPOPT's
        per-iteration statistics (``inf_pr``/``inf_du`` as IPOPT printed them) with our time
        stamps, and ``details`` holding casadi's timing stats and evaluation counts.
    """
    import casadi as ca  # only here: casadi and opensim cannot share a process

    t_setup = time.perf_counter()
    nlp = AssembledNLP(prog)
    opts = options.ipopt_options("ipopt-mumps")
    tmpdir = None
    if "output_file" not in opts:
        tmpdir = tempfile.TemporaryDirectory(prefix="runmad_ipopt_mumps_")
        opts["output_file"] = os.path.join(tmpdir.name, "ipopt.out")
    opts.setdefault("file_print_level", 5)
    opts.setdefault("sb", "yes")
    logpath = str(opts["output_file"])
    if os.path.exists(logpath):
        os.remove(logpath)
    fcb = _make_callbacks(ca, nlp)
    icb = _make_iteration_callback(ca, nlp, monitor)
    X = ca.MX.sym("x", nlp.n)
    out = fcb(X)
    solver = ca.nlpsol(
        "runmad_ipopt",
        "ipopt",
        {"x": X, "f": out[0], "g": out[1]},
        {
            "ipopt": opts,
            "print_time": False,
            "iteration_callback": icb,
            "iteration_callback_ignore_errors": False,
        },
    )
    setup_s = time.perf_counter() - t_setup
    try:
        monitor.start()
        t0 = time.perf_counter()
        sol = solver(x0=x0, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
        wall = time.perf_counter() - t0
        try:
            with open(logpath, errors="replace") as fh:
                log = fh.read()
        except OSError:
            log = ""
    finally:
        if tmpdir is not None:
            tmpdir.cleanup()
    st = solver.stats()
    x = np.asarray(sol["x"], dtype=float).ravel()
    status = str(st.get("return_status", "unknown"))
    iterations = int(st.get("iter_count", max(icb.count - 1, 0)))
    if monitor.stop_requested:
        status, success = monitor.stop_reason, False
        if icb.last_x is not None:
            x = icb.last_x
    else:
        success = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    hist: list[IterationRecord] = []
    if monitor.keep_history:
        its = st.get("iterations", {})
        objs, prs, dus = its.get("obj", []), its.get("inf_pr", []), its.get("inf_du", [])
        rest = its.get("restoration", [False] * len(objs))
        for k in range(len(objs)):
            t = icb.times[k] if k < len(icb.times) else wall
            hist.append(
                IterationRecord(k, float(objs[k]), float(prs[k]), float(dus[k]), t, bool(rest[k]))
            )
        if not hist:
            hist = list(monitor.history)
    details = {
        "setup_s": setup_s,
        "num_evaluations": nlp.num_evaluations,
        "eval_time_s": nlp.eval_time_s,
        "jacobian_nnz": nlp.nnz,
        "jacobian_coo_entries": nlp.coo_nnz,
        "casadi_t_wall": {k: v for k, v in st.items() if k.startswith("t_wall")},
        "casadi_n_call": {k: v for k, v in st.items() if k.startswith("n_call")},
        "block_kinds": {
            k: sum(b.kind == k for b in nlp.blocks) for k in ("linear", "sparse", "autodiff")
        },
    }
    return build_result(
        prog,
        x,
        success=success,
        status=status,
        iterations=iterations,
        wall_time_s=wall,
        history=hist,
        solver="ipopt-mumps",
        options=options,
        solver_options=opts if tmpdir is None else {**opts, "output_file": "<temporary>"},
        ipopt_report=parse_ipopt_output(log),
        log=log,
        details=details,
    )
