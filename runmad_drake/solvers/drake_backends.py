"""Backends on Drake's own solvers: ``IpoptSolver`` (``"ipopt"``) and ``SnoptSolver``.

Both are called by :func:`~runmad_drake.solvers.solve.solve` as ``backend(prog, x0,
options, monitor)``: the program, the initial guess (num_vars,), the :class:`SolverOptions`
and the :class:`SolveMonitor` (progress, history, stop requests); both return a
:class:`SolveResult`.

Iterations, history and progress: Drake exposes no per-iteration callback, so we

- let the solver write its log to a temporary file (IPOPT ``output_file`` with
  ``file_print_level=5``; SNOPT via ``CommonSolverOption.kPrintFileName``),
- add a temporary visualization callback over all decision variables (Drake's solvers call
  it at every new point at which the objective is evaluated).  It reads the lines newly
  written to the log (IPOPT flushes each iteration line) and reports them as progress.
  The point evaluated just before a new iteration line appears is the accepted iterate, so
  it is remembered as "the last iterate".

Interruption (Ctrl-C or a progress callback raising ``KeyboardInterrupt``): the next
visualization callback raises :class:`SolveInterrupted`, which unwinds the C++ solver
(IPOPT re-raises it, SNOPT wraps it in a ``RuntimeError``); we return the last accepted
iterate with status ``"interrupted"``.  Ctrl-C is noticed only at the next objective
evaluation, i.e. within one iteration (a long factorisation is not cut short).  The
callback is removed from the program afterwards.

SNOPT's print file is buffered, so its live progress may lag (and an interrupted SNOPT solve
returns the last point SNOPT evaluated, which may be a line-search trial point); the full
history and the major-iteration count are parsed from the file after the solve.
``max_wall_time_s`` is enforced for SNOPT by the same callback (``"wall_time_exceeded"``).
"""

from __future__ import annotations

import re
import time
from typing import Any

import numpy as np
from pydrake.solvers import (
    CommonSolverOption,
    IpoptSolver,
    MathematicalProgram,
    SnoptSolver,
)
from pydrake.solvers import SolverOptions as DrakeSolverOptions

from .monitor import SolveInterrupted, SolveMonitor
from .options import SolverOptions
from .result import (
    IterationRecord,
    SolveResult,
    SolverLog,
    build_result,
    parse_ipopt_iterations,
    parse_ipopt_output,
)

__all__ = ["solve_drake_ipopt", "solve_drake_snopt", "IPOPT_STATUS_NAMES", "parse_snopt_print"]

#: IPOPT 3.14 ``SolverReturn`` (Drake's ``IpoptSolverDetails.status``) -> the matching
#: ``ApplicationReturnStatus`` name that casadi reports, so both IPOPT backends agree.
IPOPT_STATUS_NAMES: dict[int, str] = {
    0: "Solve_Succeeded",
    1: "Maximum_Iterations_Exceeded",
    2: "Maximum_CpuTime_Exceeded",
    3: "Maximum_WallTime_Exceeded",
    4: "Search_Direction_Becomes_Too_Small",
    5: "Solved_To_Acceptable_Level",
    6: "Infeasible_Problem_Detected",
    7: "User_Requested_Stop",
    8: "Feasible_Point_Found",
    9: "Diverging_Iterates",
    10: "Restoration_Failed",
    11: "Error_In_Step_Computation",
    12: "Invalid_Number_Detected",
    13: "Not_Enough_Degrees_Of_Freedom",
    14: "Invalid_Option",
    15: "Insufficient_Memory",
    16: "Internal_Error",
    17: "Unassigned",
}
_IPOPT_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level", "Feasible_Point_Found")


class _LogFollower:
    """Incrementally reads a growing log file and turns new complete lines into records."""

    def __init__(self, path: str, parse: Any) -> None:
        self.path = path
        self.parse = parse
        self.pos = 0
        self.partial = ""
        self.seen = 0

    def new_records(self) -> list[IterationRecord]:
        try:
            with open(self.path, errors="replace") as fh:
                fh.seek(self.pos)
                chunk = fh.read()
                self.pos = fh.tell()
        except OSError:
            return []
        if not chunk:
            return []
        text = self.partial + chunk
        cut = text.rfind("\n") + 1
        self.partial = text[cut:]
        return self.parse(text[:cut])


class _Tracker:
    """The visualization callback: progress, last accepted iterate, stop requests."""

    def __init__(
        self,
        monitor: SolveMonitor,
        follower: _LogFollower,
        x0: np.ndarray,
        wall_limit: float | None,
    ) -> None:
        self.monitor = monitor
        self.follower = follower
        self.prev_x: np.ndarray | None = None
        self.last_iterate = x0.copy()
        self.wall_limit = wall_limit
        self.n_reported = 0
        self.calls = 0

    def poll(self) -> None:
        recs = self.follower.new_records()
        if recs:
            if self.prev_x is not None:
                self.last_iterate = self.prev_x
            t = self.monitor.elapsed()
            for r in recs:
                r.elapsed_s = t
                self.monitor.report(r)
                self.n_reported += 1

    def __call__(self, z: np.ndarray) -> None:
        self.calls += 1
        self.poll()
        self.prev_x = np.array(z, dtype=float)
        if self.wall_limit is not None and self.monitor.elapsed() > self.wall_limit:
            self.monitor.request_stop("wall_time_exceeded")
        if self.monitor.stop_requested:
            raise SolveInterrupted(self.monitor.stop_reason)


def _available(solver: Any) -> Any:
    """``solver`` if this drake build has it enabled, else ``RuntimeError``."""
    if not (solver.available() and solver.enabled()):
        raise RuntimeError(f"Drake's {type(solver).__name__} is not available in this drake build")
    return solver


def _drake_options(solver: Any, opts: dict[str, Any]) -> DrakeSolverOptions:
    """``opts`` as Drake ``SolverOptions`` of ``solver``."""
    so = DrakeSolverOptions()
    for k, v in opts.items():
        if isinstance(v, bool):
            raise ValueError(f"solver option {k!r}: use 'yes'/'no' strings, not bool")
        so.SetOption(solver.solver_id(), k, v)
    return so


def _history_with_times(
    parsed: list[IterationRecord], live: list[IterationRecord], total: float
) -> list[IterationRecord]:
    """Parsed records with the elapsed times observed live (total time for the rest)."""
    for i, r in enumerate(parsed):
        r.elapsed_s = live[i].elapsed_s if i < len(live) else total
    return parsed


def _run(
    prog: MathematicalProgram,
    solver: Any,
    x0: np.ndarray,
    so: DrakeSolverOptions,
    tracker: _Tracker,
) -> tuple[Any, float]:
    """Solve with the tracker installed as visualization callback: (Drake's result, None
    when interrupted; wall time [s])."""
    t0 = time.perf_counter()
    binding = prog.AddVisualizationCallback(tracker, prog.decision_variables())
    result = None
    try:
        tracker.monitor.start()
        result = solver.Solve(prog, x0, so)
    except (SolveInterrupted, KeyboardInterrupt, RuntimeError) as exc:
        if not tracker.monitor.stop_requested and isinstance(exc, RuntimeError):
            raise
        if isinstance(exc, KeyboardInterrupt):
            tracker.monitor.request_stop("interrupted")
    finally:
        prog.RemoveVisualizationCallback(binding)
    return result, time.perf_counter() - t0


def _build(
    prog: MathematicalProgram,
    monitor: SolveMonitor,
    parsed: list[IterationRecord],
    wall: float,
    **fields: Any,
) -> SolveResult:
    """:func:`build_result` with the history ``parsed`` from the log, timed by ``monitor``."""
    hist = _history_with_times(parsed, monitor.history, wall) if monitor.keep_history else []
    return build_result(prog, wall_time_s=wall, history=hist, **fields)


def solve_drake_ipopt(
    prog: MathematicalProgram, x0: np.ndarray, options: SolverOptions, monitor: SolveMonitor
) -> SolveResult:
    """Solve with Drake's ``IpoptSolver``: ``options.ipopt_options("ipopt")`` passed as Drake
    ``SolverOptions`` (``spral_scaling="none"`` by default); ``status`` is IPOPT's
    ApplicationReturnStatus name."""
    solver = _available(IpoptSolver())
    opts = options.ipopt_options("ipopt")
    with SolverLog.for_ipopt(opts, "runmad_ipopt_") as log:
        tracker = _Tracker(monitor, _LogFollower(log.path, parse_ipopt_iterations), x0, None)
        result, wall = _run(prog, solver, x0, _drake_options(solver, opts), tracker)
        tracker.poll()
        text = log.read()
    report = parse_ipopt_output(text)
    parsed = parse_ipopt_iterations(text)
    details: dict[str, Any] = {}
    if result is None:
        x = tracker.last_iterate
        status, success = monitor.stop_reason, False
        iterations = max(len(parsed) - 1, 0)
    else:
        x = np.asarray(result.GetSolution(prog.decision_variables()), dtype=float)
        det = result.get_solver_details()
        code = int(det.status)
        status = IPOPT_STATUS_NAMES.get(code, f"SolverReturn_{code}")
        success = status in _IPOPT_SUCCESS and bool(result.is_success())
        iterations = report.iterations if report.iterations is not None else len(parsed) - 1
        details.update(
            drake_status=code,
            drake_status_string=det.ConvertStatusToString(),
            drake_solution_result=str(result.get_solution_result()),
        )
    return _build(
        prog,
        monitor,
        parsed,
        wall,
        x=x,
        success=success,
        status=status,
        iterations=max(int(iterations), 0),
        solver="ipopt",
        options=options,
        solver_options=log.recorded_options(opts),
        ipopt_report=report,
        log=text,
        details=details,
    )


# --------------------------------------------------------------------------- SNOPT
_SNOPT_FLOAT = r"[-+]?\d*\.\d+E[-+]\d+"
_SNOPT_LONG = re.compile(r"[-+]?\d\.\d{6,}E[-+]\d+")


def _parse_snopt_lines(text: str) -> list[IterationRecord]:
    out: list[IterationRecord] = []
    in_table = False
    for line in text.splitlines():
        if "Itns" in line and "Major" in line and "Minors" in line:
            in_table = True
            continue
        if not in_table:
            continue
        toks = line.replace("(", " ").replace(")", " ").split()
        if len(toks) < 4 or not (toks[0].isdigit() and toks[1].isdigit() and toks[2].isdigit()):
            if line.strip().startswith("SNOPT"):
                in_table = False
            continue
        major = int(toks[1])
        rest = toks[3:]
        merit_i = next((i for i, t in enumerate(rest) if _SNOPT_LONG.fullmatch(t)), None)
        obj = float(rest[merit_i]) if merit_i is not None else float("nan")
        mid = rest[:merit_i] if merit_i is not None else rest
        ncon_i = next((i for i, t in enumerate(mid) if t.isdigit()), None)
        after = mid[ncon_i + 1 :] if ncon_i is not None else mid
        floats = [float(t) for t in after if re.fullmatch(_SNOPT_FLOAT, t)]
        feas, opt = (
            (floats + [float("nan")] * 2)[:2]
            if len(floats) >= 2
            else (float("nan"), floats[0] if floats else float("nan"))
        )
        if out and out[-1].iter == major:
            out[-1] = IterationRecord(major, obj, feas, opt)
        else:
            out.append(IterationRecord(major, obj, feas, opt))
    return out


def parse_snopt_print(text: str) -> tuple[list[IterationRecord], int | None, str | None]:
    """Parse a SNOPT print file: (major-iteration records, major iterations, EXIT/INFO text).

    Records hold (major iteration, merit function, "Feasible", "Optimal") columns.
    """
    recs = _parse_snopt_lines(text)
    m = re.findall(r"No\. of major iterations\s+(\d+)", text)
    majors = int(m[-1]) if m else None
    info = re.findall(r"SNOPT\w? INFO\s+(\d+\s*--.*)", text)
    return recs, majors, info[-1].strip() if info else None


def solve_drake_snopt(
    prog: MathematicalProgram, x0: np.ndarray, options: SolverOptions, monitor: SolveMonitor
) -> SolveResult:
    """Solve with Drake's ``SnoptSolver`` (``options.snopt_options()``; RuntimeError if SNOPT
    is unavailable); ``status`` is ``"SNOPT <info>: <message>"``, ``iterations`` the number
    of major iterations."""
    solver = _available(SnoptSolver())
    opts = options.snopt_options()
    with SolverLog("runmad_snopt_", "snopt.out") as log:
        so = _drake_options(solver, opts)
        so.SetOption(CommonSolverOption.kPrintFileName, log.path)
        follower = _LogFollower(log.path, _parse_snopt_lines)
        tracker = _Tracker(monitor, follower, x0, options.max_wall_time_s)
        result, wall = _run(prog, solver, x0, so, tracker)
        text = log.read()
    parsed, majors, info = parse_snopt_print(text)
    details: dict[str, Any] = {}
    if result is None:
        x = tracker.last_iterate if tracker.prev_x is None else tracker.prev_x
        status, success = monitor.stop_reason, False
        iterations = parsed[-1].iter if parsed else 0
    else:
        x = np.asarray(result.GetSolution(prog.decision_variables()), dtype=float)
        code = int(result.get_solver_details().info)
        status = f"SNOPT {info}" if info else f"SNOPT {code}"
        success = bool(result.is_success())
        iterations = majors if majors is not None else (parsed[-1].iter if parsed else 0)
        details.update(snopt_info=code, drake_solution_result=str(result.get_solution_result()))
    return _build(
        prog,
        monitor,
        parsed,
        wall,
        x=x,
        success=success,
        status=status,
        iterations=iterations,
        solver="snopt",
        options=options,
        solver_options=opts,
        log=text,
        details=details,
    )
