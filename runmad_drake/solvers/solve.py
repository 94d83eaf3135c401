"""The solve step: any ``MathematicalProgram`` + a solver name -> :class:`SolveResult`.

Backends:

- ``"ipopt-mumps"``: IPOPT 3.14 + MUMPS from the casadi wheel, driven by numpy callbacks
  that assemble the program's bindings (:mod:`runmad_drake.solvers.ipopt_mumps`).
- ``"ipopt"``: Drake's ``IpoptSolver`` (SPRAL).
- ``"snopt"``: Drake's ``SnoptSolver`` (if available in the installed drake).

Progress and Ctrl-C: while a solve runs, SIGINT (Ctrl-C) is caught (main thread only) and
sets a stop flag; the backend stops at the next point where Python code runs (casadi's
IPOPT: the intermediate callback, i.e. at the end of the current iteration; Drake's solvers:
a visualization callback run at each objective evaluation) and returns the last iterate
with status ``"interrupted"``.  A second Ctrl-C raises ``KeyboardInterrupt`` immediately.
A ``progress`` callback that raises ``KeyboardInterrupt`` has the same effect as Ctrl-C.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydrake.solvers import MathematicalProgram

from .monitor import ProgressCallback, SolveMonitor, print_progress
from .options import SOLVER_NAMES, SolverOptions
from .result import SolveResult

__all__ = ["solve", "print_progress", "ProgressCallback", "SolveMonitor", "available_solvers"]


def available_solvers() -> list[str]:
    """Names of the backends usable in this environment (casadi is not imported here)."""
    import importlib.util

    from pydrake.solvers import IpoptSolver, SnoptSolver

    out = []
    if importlib.util.find_spec("casadi") is not None:
        out.append("ipopt-mumps")
    if IpoptSolver().available() and IpoptSolver().enabled():
        out.append("ipopt")
    if SnoptSolver().available() and SnoptSolver().enabled():
        out.append("snopt")
    return out


def _initial_guess(prog: MathematicalProgram, initial_guess: Any) -> np.ndarray:
    n = prog.num_vars()
    if initial_guess is None:
        x0 = np.asarray(prog.GetInitialGuess(prog.decision_variables()), dtype=float).ravel()
        return np.where(np.isnan(x0), 0.0, x0)
    x0 = np.asarray(initial_guess, dtype=float).ravel()
    if x0.size != n:
        raise ValueError(f"initial_guess has {x0.size} entries, the program has {n} variables")
    if not np.all(np.isfinite(x0)):
        raise ValueError("initial_guess contains NaN or inf")
    return x0.copy()


def solve(
    prog: MathematicalProgram,
    solver: str = "ipopt-mumps",
    initial_guess: np.ndarray | None = None,
    options: SolverOptions | None = None,
    progress: ProgressCallback | bool | str | None = None,
    history: bool = True,
) -> SolveResult:
    """Solve ``prog`` with the named backend.

    Args:
        prog: any ``pydrake.solvers.MathematicalProgram`` (the ``ipopt-mumps`` backend
            supports bounding-box, linear (in)equality, linear/quadratic and generic
            constraints/costs; others raise ``NotImplementedError``).
        solver: ``"ipopt-mumps"`` (default), ``"ipopt"`` or ``"snopt"``.
        initial_guess: full decision vector (num_vars,); None = the program's initial
            guess (``prog.SetInitialGuess``; unset entries 0).
        options: :class:`SolverOptions`; None = defaults.
        progress: None (silent), True/"print" (print each iteration: iteration, objective,
            infeasibility, elapsed s) or a callback ``progress(IterationRecord)``; raising
            ``KeyboardInterrupt`` in it stops the solve like Ctrl-C.
        history: record per-iteration :class:`IterationRecord` s in the result.

    Returns:
        A :class:`SolveResult`; ``x`` is the solution or, on failure/interruption, the last
        iterate.  ``objective`` and ``constraint_violation`` are evaluated by us at ``x``.
    """
    if solver not in SOLVER_NAMES:
        raise ValueError(f"solver must be one of {list(SOLVER_NAMES)} (got {solver!r})")
    if options is None:
        options = SolverOptions()
    elif not isinstance(options, SolverOptions):
        raise TypeError(f"options must be a SolverOptions (got {type(options).__name__})")
    else:
        options.validate()
    x0 = _initial_guess(prog, initial_guess)
    monitor = SolveMonitor(progress, history)
    if solver == "ipopt-mumps":
        from .ipopt_mumps import solve_ipopt_mumps as backend
    elif solver == "ipopt":
        from .drake_backends import solve_drake_ipopt as backend
    else:
        from .drake_backends import solve_drake_snopt as backend
    with monitor.signal_guard():
        return backend(prog, x0, options, monitor)
