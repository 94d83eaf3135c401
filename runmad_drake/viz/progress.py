"""What a run tells the person who started it: one header per stage, the iterations of the
stage as one live line on a terminal (``rich``) or one line every :data:`LOG_INTERVAL_S`
seconds in a log, and a closing table.

The library reports through the ``runmad_drake`` logger (stage headers, the one-time
compile of the model's dynamics) and a per-iteration callback
(:class:`~runmad_drake.solvers.monitor.SolveMonitor`); :class:`RunReporter` is both a
``logging.Handler`` for that logger and the callback.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from typing import Any

from rich.console import Console
from rich.live import Live
from rich.table import Table
from rich.text import Text

#: Seconds between two iteration lines when the output is not a terminal (a log file).
LOG_INTERVAL_S = 10.0
#: The logger the library reports stages and one-time work to.
LOGGER = "runmad_drake"


def _iteration_text(rec: Any, per_iteration: float | None) -> str:
    parts = [f"iteration {rec.iter:5d}{'r' if rec.restoration else ' '}"]
    parts.append(f"objective {rec.objective: .6e}")
    parts.append(f"constraint violation {rec.inf_pr:.1e}")
    if math.isfinite(rec.inf_du):  # the live records of ipopt-mumps have none
        parts.append(f"dual infeasibility {rec.inf_du:.1e}")
    if per_iteration is not None:
        parts.append(f"{per_iteration:.3f} s/iteration")
    parts.append(f"elapsed {rec.elapsed_s:7.1f} s")
    return "  ".join(parts)


class RunReporter(logging.Handler):
    """Stage headers and iteration progress for a person: on a terminal one live line per
    stage, else (a log) one line every :data:`LOG_INTERVAL_S`; ``quiet`` prints neither.

    Use as a context manager (it attaches itself to the ``runmad_drake`` logger) and pass
    it as the solve's ``progress`` callback.
    """

    def __init__(self, quiet: bool = False, console: Console | None = None) -> None:
        super().__init__(logging.INFO)
        self.quiet = quiet
        self.console = console or Console(file=sys.stdout, highlight=False, soft_wrap=True)
        self.live: Live | None = None
        self.last_logged = -math.inf
        self.first: tuple[int, float] | None = None
        self.last = None

    # ---------------------------------------------------------------- logging.Handler
    def emit(self, record: logging.LogRecord) -> None:
        """A stage header (or a one-time note) from the library."""
        self.end_stage()
        if not self.quiet:
            self.console.print(Text(record.getMessage(), style="bold"))

    # ---------------------------------------------------------------- progress callback
    def __call__(self, rec: Any) -> None:
        """One iteration of the running stage (``IterationRecord``)."""
        if self.quiet:
            return
        if self.first is None or rec.iter < self.first[0]:
            self.first = (rec.iter, rec.elapsed_s)
        done = rec.iter - self.first[0]
        per_iteration = (rec.elapsed_s - self.first[1]) / done if done > 0 else None
        text = _iteration_text(rec, per_iteration)
        self.last = text
        if self.console.is_terminal:
            if self.live is None:
                self.live = Live(Text(text), console=self.console, auto_refresh=False)
                self.live.start()
            self.live.update(Text(text), refresh=True)
        elif time.monotonic() - self.last_logged >= LOG_INTERVAL_S:
            self.last_logged = time.monotonic()
            self.console.print(text)

    def end_stage(self) -> None:
        """Close the running stage's progress (its last iteration stays on screen)."""
        if self.live is not None:
            self.live.stop()
            self.live = None
        elif self.last is not None and not self.quiet and not self.console.is_terminal:
            self.console.print(self.last)  # the stage's last iteration, in a log too
        self.last, self.first, self.last_logged = None, None, -math.inf

    # ---------------------------------------------------------------- context
    def __enter__(self) -> RunReporter:
        logger = logging.getLogger(LOGGER)
        self._level = logger.level
        logger.addHandler(self)
        logger.setLevel(logging.INFO)
        return self

    def __exit__(self, *exc: Any) -> None:
        self.end_stage()
        logger = logging.getLogger(LOGGER)
        logger.removeHandler(self)
        logger.setLevel(self._level)


def summary_table(summary: dict, folder: str) -> Table:
    """The closing table of a run from its ``summary.json`` content: status, wall time,
    iterations, objective terms, the verdict's checks (value, bound, pass/fail)."""
    table = Table(title=f"{summary.get('problem')}: {summary.get('status')}", show_header=False)
    table.add_column("what")
    table.add_column("value")
    table.add_column("", justify="center")
    table.add_row("wall time", f"{summary.get('wall_time_s', 0.0):.1f} s", "")
    table.add_row("iterations", str(summary.get("iterations")), "")
    table.add_row("objective", f"{summary.get('objective', float('nan')):.6g}", "")
    for name, value in (summary.get("objective_terms") or {}).items():
        table.add_row(f"  {name}", f"{value:.6g}", "")
    verdict = summary.get("acceptance")
    if verdict is not None:
        for check in verdict["checks"]:
            value = check["value"]
            shown = f"{value:.4g}" if isinstance(value, float) else str(value)
            table.add_row(check["name"], f"{shown}  ({check['bound']})",
                          "pass" if check["passed"] else "FAIL")  # fmt: skip
    table.add_row("files", f"{folder}/", "")
    return table
