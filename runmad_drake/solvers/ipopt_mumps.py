"""``ipopt-mumps`` backend: IPOPT 3.14 + MUMPS from the casadi wheel, on numpy callbacks
over the program assembled by :class:`~runmad_drake.solvers.nlp.AssembledNLP`.

:func:`solve_ipopt_mumps` hands it to ``casadi.nlpsol('ipopt')`` via a
``casadi.Callback`` that declares its Jacobian sparsity (``has_jac_sparsity`` /
``get_jac_sparsity`` and ``get_jacobian``).  casadi is imported only inside that function.
Live progress records carry our unscaled ``inf_pr`` and ``inf_du = NaN`` (casadi's iteration
callback gets no dual infeasibility); the final history uses IPOPT's own per-iteration
``inf_pr``/``inf_du`` from ``solver.stats()``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from pydrake.solvers import MathematicalProgram

from .allocator import retain_freed_memory
from .blas import blas_in_use, use_scipy_openblas
from .monitor import SolveMonitor
from .nlp import AssembledNLP
from .options import SolverOptions
from .result import IterationRecord, SolveResult, SolverLog, build_result, parse_ipopt_output

__all__ = ["solve_ipopt_mumps"]


def _write(buffer: Any, values: np.ndarray) -> None:
    """Copy ``values`` into a casadi output buffer (skipped when casadi passes none)."""
    if buffer is None:
        return
    out = np.frombuffer(buffer, dtype=np.float64)
    if out.size:
        out[:] = values


def _make_callbacks(ca: Any, nlp: AssembledNLP) -> Any:
    """A casadi.Callback x (n) -> (f (1), g (ipopt_m)) with a sparse Jacobian callback
    (the rows of :attr:`AssembledNLP.ipopt_rows`)."""
    n, m = nlp.n, nlp.ipopt_m
    sp_j = ca.Sparsity(m, n, nlp.ipopt_jac_indptr.tolist(), nlp.ipopt_jac_indices.tolist())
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
            _, grad, g, jac = nlp.evaluate(np.asarray(arg[0]).ravel())
            return [ca.DM(grad.reshape(1, -1)), ca.DM(sp_j, nlp.for_ipopt(g, jac)[1])]

        def has_eval_buffer(self) -> bool:
            return True

        def eval_buffer(self, arg: tuple, res: tuple) -> int:
            # copy-free: write straight into casadi's nonzero buffers (a DM of the
            # Jacobian costs ~12 ms per call at N = 50)
            _, grad, g, jac = nlp.evaluate(np.frombuffer(arg[0], dtype=np.float64))
            _write(res[0], grad)
            _write(res[1], nlp.for_ipopt(g, jac)[1])
            return 0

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
            f, g = nlp.evaluate_values(np.asarray(arg[0]).ravel())
            return [ca.DM(f), ca.DM(nlp.for_ipopt(g))]

        def has_eval_buffer(self) -> bool:
            return True

        def eval_buffer(self, arg: tuple, res: tuple) -> int:
            f, g = nlp.evaluate_values(np.frombuffer(arg[0], dtype=np.float64))
            _write(res[0], np.array([f]))
            _write(res[1], nlp.for_ipopt(g))
            return 0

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
    n, m = nlp.n, nlp.ipopt_m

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

        def _record(self, x: np.ndarray, f: float, g: np.ndarray) -> int:
            """Report IPOPT's current iterate ``x`` (n,) (kept), ``f``, ``g`` (ipopt_m,);
            1 asks IPOPT to stop."""
            self.last_x = x
            t = monitor.elapsed()
            self.times.append(t)
            rec = IterationRecord(
                iter=self.count,
                objective=f,
                inf_pr=nlp.primal_infeasibility(x, g, nlp.ipopt_lbg, nlp.ipopt_ubg),
                elapsed_s=t,
            )
            self.count += 1
            monitor.report(rec)
            return 1 if monitor.stop_requested else 0

        def eval(self, arg: list) -> list:
            x = np.asarray(arg[0], dtype=float).ravel()
            g = np.asarray(arg[2], dtype=float).ravel()
            return [self._record(x, float(np.asarray(arg[1]).ravel()[0]), g)]

        def has_eval_buffer(self) -> bool:
            return True

        def eval_buffer(self, arg: tuple, res: tuple) -> int:
            # casadi's buffers directly: building DMs of x, g and the multipliers and
            # converting them cost ~3 ms per iteration at N = 50
            x = np.frombuffer(arg[0], dtype=np.float64).copy()
            f = float(np.frombuffer(arg[1], dtype=np.float64)[0])
            g = np.frombuffer(arg[2], dtype=np.float64)
            _write(res[0], np.array([float(self._record(x, f, g))]))
            return 0

    return IterCallback()


def solve_ipopt_mumps(
    prog: MathematicalProgram, x0: np.ndarray, options: SolverOptions, monitor: SolveMonitor
) -> SolveResult:
    """Solve ``prog`` with casadi's IPOPT + MUMPS on our assembled numpy NLP.

    Args:
        prog: the program (see :class:`AssembledNLP` for supported bindings).
        x0: initial guess (num_vars,).
        options: settings (``options.ipopt_options("ipopt-mumps")``;
            ``options.retain_freed_memory`` changes glibc's malloc settings for the whole
            process, see :mod:`runmad_drake.solvers.allocator`; ``options.mumps_blas``
            may swap the BLAS of casadi's MUMPS for the whole process, see
            :mod:`runmad_drake.solvers.blas`).
        monitor: progress/history/stop bookkeeping.

    Returns:
        A :class:`SolveResult` with casadi's ``return_status`` (IPOPT's ApplicationReturnStatus
        name) or ``"interrupted"``, ``iter_count`` iterations, history from IPOPT's
        per-iteration statistics (``inf_pr``/``inf_du`` as IPOPT printed them) with our time
        stamps, and ``details`` holding casadi's timing stats, evaluation counts and which
        allocator settings were applied (``retain_freed_memory``: None when not asked)
        and which BLAS MUMPS called (``blas``, :func:`~runmad_drake.solvers.blas.
        blas_in_use`). ``details["ipopt_jacobian_nnz"]`` counts the nonzeros of IPOPT's Jacobian.
    """
    import casadi as ca  # only here: casadi and opensim cannot share a process

    t_setup = time.perf_counter()
    allocator = retain_freed_memory() if options.retain_freed_memory else None
    if options.mumps_blas == "scipy-openblas":
        use_scipy_openblas(options.mumps_blas_threads)
    nlp = AssembledNLP(prog)
    opts = options.ipopt_options("ipopt-mumps")
    with SolverLog.for_ipopt(opts, "runmad_ipopt_mumps_") as logfile:
        opts.setdefault("sb", "yes")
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
        monitor.start()
        t0 = time.perf_counter()
        sol = solver(x0=x0, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.ipopt_lbg, ubg=nlp.ipopt_ubg)
        wall = time.perf_counter() - t0
        log = logfile.read()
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
        "retain_freed_memory": allocator,
        "blas": blas_in_use(),
        "num_evaluations": nlp.num_evaluations,
        "num_jacobian_evaluations": nlp.num_jacobian_evaluations,
        "eval_time_s": nlp.eval_time_s,
        "jacobian_time_s": nlp.jacobian_time_s,
        "batched_bindings": sum(len(grp.blocks) for grp in nlp.groups),
        "jacobian_nnz": nlp.nnz,
        "ipopt_jacobian_nnz": int(nlp.ipopt_jac_indices.size),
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
        solver_options=logfile.recorded_options(opts),
        ipopt_report=parse_ipopt_output(log),
        log=log,
        details=details,
    )
