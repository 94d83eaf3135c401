"""Solve results, per-iteration records, the solvers' log files, IPOPT output parsing and
our own violation check.

The constraint violation in :class:`SolveResult` is computed by :func:`constraint_violation`
from the program's constraints at the returned ``x`` -- the same code for every backend --
so results of different solvers are comparable.
"""

from __future__ import annotations

import os
import re
import tempfile
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydrake.solvers import MathematicalProgram

__all__ = [
    "IterationRecord",
    "SolveResult",
    "IpoptReport",
    "SolverLog",
    "parse_ipopt_output",
    "parse_ipopt_iterations",
    "constraint_violation",
    "constraint_violations",
    "evaluate_objective",
    "build_result",
    "variable_index",
]


@dataclass
class IterationRecord:
    """One solver iteration.

    Attributes:
        iter: iteration number (IPOPT: 0 = initial point; SNOPT: major iteration).
        objective: objective value (unscaled for ours/SNOPT; IPOPT's printed value).
        inf_pr: primal infeasibility (IPOPT's ``inf_pr``: max constraint violation,
            possibly scaled; SNOPT: its "Feasible" column), NaN if unknown.
        inf_du: dual infeasibility (IPOPT ``inf_du``; SNOPT "Optimal"), NaN if unknown.
        elapsed_s: wall time since the start of the solve when the iteration was
            reported, seconds; NaN if unknown.
        restoration: True for IPOPT restoration-phase iterations.
    """

    iter: int
    objective: float
    inf_pr: float = float("nan")
    inf_du: float = float("nan")
    elapsed_s: float = float("nan")
    restoration: bool = False


@dataclass
class IpoptReport:
    """Problem sizes and final figures printed by IPOPT (``None`` where not printed).

    Attributes:
        n_variables: "Total number of variables".
        n_eq: "Total number of equality constraints".
        n_ineq: "Total number of inequality constraints".
        nnz_jac_eq: "Number of nonzeros in equality constraint Jacobian".
        nnz_jac_ineq: "Number of nonzeros in inequality constraint Jacobian".
        nnz_hess: "Number of nonzeros in Lagrangian Hessian".
        iterations: "Number of Iterations".
        exit_message: text after "EXIT:".
        version: IPOPT version string; linear_solver: the linear solver it names.
        timing: IPOPT timing statistics (name -> wall seconds) if printed.
    """

    n_variables: int | None = None
    n_eq: int | None = None
    n_ineq: int | None = None
    nnz_jac_eq: int | None = None
    nnz_jac_ineq: int | None = None
    nnz_hess: int | None = None
    iterations: int | None = None
    exit_message: str | None = None
    version: str | None = None
    linear_solver: str | None = None
    timing: dict[str, float] = field(default_factory=dict)

    @property
    def nnz_jac(self) -> int | None:
        """Total Jacobian nonzeros (equality + inequality), or None."""
        if self.nnz_jac_eq is None or self.nnz_jac_ineq is None:
            return None
        return self.nnz_jac_eq + self.nnz_jac_ineq


_INT_FIELDS = {
    "n_variables": r"Total number of variables\.*:\s*(\d+)",
    "n_eq": r"Total number of equality constraints\.*:\s*(\d+)",
    "n_ineq": r"Total number of inequality constraints\.*:\s*(\d+)",
    "nnz_jac_eq": r"Number of nonzeros in equality constraint Jacobian\.*:\s*(\d+)",
    "nnz_jac_ineq": r"Number of nonzeros in inequality constraint Jacobian\.*:\s*(\d+)",
    "nnz_hess": r"Number of nonzeros in Lagrangian Hessian\.*:\s*(\d+)",
    "iterations": r"Number of Iterations\.*:\s*(\d+)",
}

_ITER_LINE = re.compile(
    r"^\s*(\d+)(r?)\s+([-+]?[\d.]+(?:[eE][-+]?\d+)?)\s+([-+]?[\d.]+(?:[eE][-+]?\d+)?)"
    r"\s+([-+]?[\d.]+(?:[eE][-+]?\d+)?)\s+[-+]?[\d.]+\s",
    re.M,
)


def parse_ipopt_output(text: str) -> IpoptReport:
    """Parse IPOPT's printed output (console or ``output_file``, print level >= 5).

    Args:
        text: the output text.

    Returns:
        An :class:`IpoptReport`; use ``nnz_jac_eq``/``nnz_jac_ineq`` to check that IPOPT
        received the Jacobian nonzero count you expect.  For a log holding several solves,
        the last one is reported.
    """
    start = text.rfind("This is Ipopt version")
    if start > 0:
        text = text[start:]
    r = IpoptReport()
    for name, pat in _INT_FIELDS.items():
        m = re.findall(pat, text)
        if m:
            setattr(r, name, int(m[-1]))
    m = re.findall(r"EXIT: (.*)", text)
    if m:
        r.exit_message = m[-1].strip()
    m = re.search(r"Ipopt version (\S+), running with linear solver ([^\n]*?)\.?\n", text)
    if m:
        r.version, r.linear_solver = m.group(1).rstrip(","), m.group(2).strip()
    for mm in re.finditer(
        r"^\s*(\w[\w ]*?)\.*:\s*[\d.eE+-]+\s*\(sys:\s*[\d.eE+-]+\s*wall:\s*([\d.eE+-]+)\)",
        text,
        re.M,
    ):
        r.timing[mm.group(1)] = float(mm.group(2))
    return r


def parse_ipopt_iterations(text: str) -> list[IterationRecord]:
    """Per-iteration records (iter, objective, inf_pr, inf_du) from IPOPT's output text.

    ``elapsed_s`` is NaN (the output has no time stamps).  Lines of the restoration
    phase (``12r``) are included with ``restoration=True``.
    """
    start = text.rfind("This is Ipopt version")
    if start > 0:
        text = text[start:]
    out = []
    for m in _ITER_LINE.finditer(text):
        out.append(
            IterationRecord(
                iter=int(m.group(1)),
                objective=float(m.group(3)),
                inf_pr=float(m.group(4)),
                inf_du=float(m.group(5)),
                restoration=m.group(2) == "r",
            )
        )
    return out


# --------------------------------------------------------------------------- log files
class SolverLog:
    """The file a backend has its solver write its log to, as a context manager.

    Args:
        prefix: prefix of the temporary directory that holds the file when ``path`` is None
            (the directory is removed on leaving the ``with`` block).
        name: the file's name in that directory.
        path: a file of the caller's choosing instead (kept).
    """

    def __init__(self, prefix: str, name: str, path: Any = None) -> None:
        self._tmpdir: tempfile.TemporaryDirectory | None = None
        if path is None:
            self._tmpdir = tempfile.TemporaryDirectory(prefix=prefix)
            path = os.path.join(self._tmpdir.name, name)
        self.path = str(path)

    @classmethod
    def for_ipopt(cls, opts: dict[str, Any], prefix: str) -> SolverLog:
        """IPOPT's ``output_file`` of ``opts``: set to a temporary ``ipopt.out`` unless given,
        ``file_print_level`` 5 unless given (the level :func:`parse_ipopt_output` needs);
        an existing file of that name is removed, so the text is this solve's alone."""
        log = cls(prefix, "ipopt.out", opts.get("output_file"))
        if log.temporary:
            opts["output_file"] = log.path
        opts.setdefault("file_print_level", 5)
        if os.path.exists(log.path):
            os.remove(log.path)
        return log

    @property
    def temporary(self) -> bool:
        """True for a file in a temporary directory."""
        return self._tmpdir is not None

    def read(self) -> str:
        """The text written so far ("" if there is no file)."""
        try:
            with open(self.path, errors="replace") as fh:
                return fh.read()
        except OSError:
            return ""

    def recorded_options(self, opts: dict[str, Any]) -> dict[str, Any]:
        """``opts`` as a result records them: a temporary ``output_file`` as
        ``"<temporary>"`` (its path is gone after the solve)."""
        return {**opts, "output_file": "<temporary>"} if self.temporary else opts

    def __enter__(self) -> SolverLog:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._tmpdir is not None:
            self._tmpdir.cleanup()


# --------------------------------------------------------------------------- evaluation
def _binding_x(prog: MathematicalProgram, binding: Any, x: np.ndarray) -> np.ndarray:
    idx = prog.FindDecisionVariableIndices(binding.variables())
    return x[np.asarray(idx, dtype=np.int64)]


def constraint_violations(prog: MathematicalProgram, x: np.ndarray) -> list[tuple[str, float]]:
    """Max absolute bound violation of every constraint binding of ``prog`` at ``x``.

    Args:
        prog: the program.
        x: full decision vector, shape (num_vars,).

    Returns:
        ``[(description or type name, max violation >= 0), ...]`` in the order of
        ``prog.GetAllConstraints()``; violation in the constraint's units, computed as
        ``max(lb - v, v - ub, 0)`` over the rows (infinite bounds ignored); NaN values
        count as infinite violation.
    """
    x = np.asarray(x, dtype=float).ravel()
    out = []
    for b in prog.GetAllConstraints():
        ev = b.evaluator()
        v = np.asarray(ev.Eval(_binding_x(prog, b, x)), dtype=float).ravel()
        lb, ub = np.asarray(ev.lower_bound()), np.asarray(ev.upper_bound())
        with np.errstate(invalid="ignore"):
            viol = np.maximum(np.maximum(lb - v, v - ub), 0.0)
        viol[np.isnan(v)] = np.inf
        name = ev.get_description() or type(ev).__name__
        out.append((name, float(viol.max()) if viol.size else 0.0))
    return out


def constraint_violation(prog: MathematicalProgram, x: np.ndarray) -> float:
    """Max absolute constraint violation of ``prog`` at ``x`` (num_vars,) over all bindings
    (bounding boxes, linear and generic constraints), in the constraints' units."""
    vals = [v for _, v in constraint_violations(prog, x)]
    return max(vals) if vals else 0.0


def evaluate_objective(prog: MathematicalProgram, x: np.ndarray) -> float:
    """Sum of all costs of ``prog`` at ``x`` (num_vars,)."""
    x = np.asarray(x, dtype=float).ravel()
    total = 0.0
    for b in prog.GetAllCosts():
        total += float(np.asarray(b.evaluator().Eval(_binding_x(prog, b, x))).ravel()[0])
    return total


# --------------------------------------------------------------------------- result
@dataclass
class SolveResult:
    """Outcome of :func:`runmad_drake.solvers.solve`.

    Attributes:
        x: full decision vector, shape (num_vars,), in ``prog.decision_variables()`` order
            (the last iterate when the solve failed or was interrupted).
        success: True if the solver reports convergence (IPOPT ``Solve_Succeeded`` or
            ``Solved_To_Acceptable_Level``; SNOPT info 1..3 as Drake maps them).
        status: the solver's own status string: IPOPT's ApplicationReturnStatus name
            (e.g. ``"Solve_Succeeded"``, ``"Maximum_Iterations_Exceeded"``,
            ``"Maximum_WallTime_Exceeded"``) for both IPOPT backends, ``"SNOPT <info>: ..."``
            for SNOPT, or ``"interrupted"`` (Ctrl-C or a progress callback raising
            ``KeyboardInterrupt``) / ``"wall_time_exceeded"`` (SNOPT only).
        iterations: iterations performed (IPOPT iterations; SNOPT major iterations).
        wall_time_s: wall time of the solver call, seconds.
        objective: objective at ``x`` (evaluated by us from the program's costs).
        constraint_violation: max absolute constraint violation at ``x`` (by us, same
            method for every backend; see :func:`constraint_violation`).
        history: per-iteration records (empty if ``history=False``).
        solver: backend name (``"ipopt-mumps"``, ``"ipopt"``, ``"snopt"``).
        options: the :class:`SolverOptions` requested.
        solver_options: the option dictionary actually passed to the solver.
        ipopt_report: sizes/nonzero counts parsed from IPOPT's output (IPOPT backends).
        log: IPOPT output file / SNOPT print file text, if kept (else None).
        variable_index: ``Variable.get_id() -> index into x``.
        details: backend-specific extras (e.g. casadi timing stats, Drake status code).
    """

    x: np.ndarray
    success: bool
    status: str
    iterations: int
    wall_time_s: float
    objective: float
    constraint_violation: float
    history: list[IterationRecord]
    solver: str
    options: Any
    solver_options: dict[str, Any]
    ipopt_report: IpoptReport | None = None
    log: str | None = None
    variable_index: dict[int, int] = field(default_factory=dict, repr=False)
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def interrupted(self) -> bool:
        """True if the solve was stopped by Ctrl-C / a progress callback."""
        return self.status == "interrupted"

    @property
    def s_per_iteration(self) -> float:
        """Wall time per iteration, seconds (NaN for 0 iterations)."""
        return self.wall_time_s / self.iterations if self.iterations else float("nan")

    def value(self, vars: Any) -> np.ndarray | float:
        """Values of decision variables.

        Args:
            vars: a ``pydrake.symbolic.Variable`` or an array (any shape) of them.

        Returns:
            A float for a single Variable, else an array of ``vars``' shape.
        """
        if hasattr(vars, "get_id"):
            return float(self.x[self.variable_index[vars.get_id()]])
        arr = np.asarray(vars, dtype=object)
        idx = np.fromiter(
            (self.variable_index[v.get_id()] for v in arr.ravel()), dtype=np.int64, count=arr.size
        )
        return self.x[idx].reshape(arr.shape)

    GetSolution = value

    def summary(self) -> str:
        """One-line human-readable summary."""
        return (
            f"{self.solver}: {self.status} after {self.iterations} iterations, "
            f"{self.wall_time_s:.2f} s ({self.s_per_iteration:.4f} s/iter), "
            f"objective {self.objective:.8g}, max violation {self.constraint_violation:.2e}"
        )


def variable_index(prog: MathematicalProgram) -> dict[int, int]:
    """``Variable.get_id() -> position`` in ``prog.decision_variables()``."""
    return {v.get_id(): i for i, v in enumerate(prog.decision_variables())}


def build_result(
    prog: MathematicalProgram,
    x: np.ndarray,
    *,
    success: bool,
    status: str,
    iterations: int,
    wall_time_s: float,
    history: list[IterationRecord],
    solver: str,
    options: Any,
    solver_options: dict[str, Any],
    ipopt_report: IpoptReport | None = None,
    log: str | None = None,
    details: dict[str, Any] | None = None,
) -> SolveResult:
    """Assemble a :class:`SolveResult`, evaluating objective and violation at ``x`` ourselves."""
    x = np.asarray(x, dtype=float).ravel().copy()
    return SolveResult(
        x=x,
        success=bool(success),
        status=status,
        iterations=int(iterations),
        wall_time_s=float(wall_time_s),
        objective=evaluate_objective(prog, x),
        constraint_violation=constraint_violation(prog, x),
        history=history,
        solver=solver,
        options=options,
        solver_options=dict(solver_options),
        ipopt_report=ipopt_report,
        log=log,
        variable_index=variable_index(prog),
        details=details or {},
    )
