"""Per-solve bookkeeping the backends share: iteration history, progress output, and
stop requests (Ctrl-C, SIGTERM or SIGHUP: the first asks the solve to stop at the next
iteration, the second raises ``KeyboardInterrupt``)."""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

from .result import IterationRecord

__all__ = ["STOP_SIGNALS", "ProgressCallback", "SolveInterrupted", "SolveMonitor", "print_progress"]

#: Signals that stop a solve at its next iteration with the last iterate kept: Ctrl-C and
#: what job schedulers (SLURM, ``timeout``, container stops) send.
STOP_SIGNALS = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)

#: Set by a stop signal within a :func:`stop_scope` (one study: all the stages of a solve):
#: every solve that starts after it stops at its first iteration, so a signal that comes
#: between two stages still ends the study with its last iterate kept.
stop_event = threading.Event()
_scope_depth = 0


@contextlib.contextmanager
def stop_scope() -> Iterator[None]:
    """Within the block, the first of :data:`STOP_SIGNALS` outside a running solve sets
    :data:`stop_event` (the next solve stops at once), the second raises
    ``KeyboardInterrupt``; inside a solve, :meth:`SolveMonitor.signal_guard` handles them.
    Nested scopes are one scope; the event is cleared when the outermost one ends."""
    global _scope_depth
    outermost = _scope_depth == 0
    old = {}
    if outermost and threading.current_thread() is threading.main_thread():

        def handler(signum: int, frame: Any) -> None:
            if stop_event.is_set():
                raise KeyboardInterrupt
            stop_event.set()

        old = {s: signal.getsignal(s) for s in STOP_SIGNALS
               if signal.getsignal(s) is not signal.SIG_IGN}  # fmt: skip
        for s in old:
            signal.signal(s, handler)
    _scope_depth += 1
    try:
        yield
    finally:
        _scope_depth -= 1
        if outermost:
            for s, h in old.items():
                signal.signal(s, h)
            stop_event.clear()


#: ``progress(record)`` is called once per iteration; raise KeyboardInterrupt to stop.
ProgressCallback = Callable[[IterationRecord], Any]


def print_progress(rec: IterationRecord) -> None:
    """Print one iteration: iteration, objective, infeasibility, elapsed time (s)."""
    tag = "r" if rec.restoration else " "
    print(
        f"iter {rec.iter:5d}{tag} objective {rec.objective: .8e}  inf_pr {rec.inf_pr:.2e}  "
        f"inf_du {rec.inf_du:.2e}  elapsed {rec.elapsed_s:8.2f} s",
        flush=True,
    )


class SolveInterrupted(Exception):  # noqa: N818 (control-flow signal, not an error)
    """Raised inside solver callbacks to unwind a Drake solver after a stop request."""


class SolveMonitor:
    """Per-solve bookkeeping shared by the backends: history, progress, stop requests.

    Args:
        progress: None, True/"print" (print each iteration) or a callback taking an
            :class:`IterationRecord`.
        history: keep per-iteration records.
    """

    def __init__(self, progress: ProgressCallback | bool | str | None, history: bool) -> None:
        if progress is True or progress == "print":
            self.progress: ProgressCallback | None = print_progress
        elif progress is None or progress is False:
            self.progress = None
        elif callable(progress):
            self.progress = progress
        else:
            raise ValueError(
                f"progress must be None, True, 'print' or a callable (got {progress!r})"
            )
        self.keep_history = history
        self.history: list[IterationRecord] = []
        self.stop_requested = False
        self.stop_reason = "interrupted"
        self.t0 = time.perf_counter()

    def elapsed(self) -> float:
        """Seconds since the monitor was (re)started."""
        return time.perf_counter() - self.t0

    def start(self) -> None:
        """Reset the clock (call right before the solver starts); a stop signal that came
        earlier in the study (:data:`stop_event`) stops this solve at once."""
        self.t0 = time.perf_counter()
        if stop_event.is_set():
            self.request_stop("interrupted")

    def request_stop(self, reason: str = "interrupted") -> None:
        """Ask the running solve to stop at the next opportunity."""
        if not self.stop_requested:
            self.stop_requested = True
            self.stop_reason = reason

    def report(self, rec: IterationRecord) -> None:
        """Record an iteration and call the progress callback (KeyboardInterrupt -> stop)."""
        if self.keep_history:
            self.history.append(rec)
        if self.progress is not None:
            try:
                self.progress(rec)
            except KeyboardInterrupt:
                self.request_stop("interrupted")

    @contextlib.contextmanager
    def signal_guard(self) -> Iterator[None]:
        """Within the block, the first of :data:`STOP_SIGNALS` (Ctrl-C, or a scheduler's
        SIGTERM / SIGHUP) only requests a stop; the second raises ``KeyboardInterrupt``."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        # a signal the caller ignores (nohup's SIGHUP) stays ignored
        old = {
            s: signal.getsignal(s)
            for s in STOP_SIGNALS
            if signal.getsignal(s) is not signal.SIG_IGN
        }

        def handler(signum: int, frame: Any) -> None:
            if self.stop_requested:
                for s, h in old.items():
                    signal.signal(s, h)
                raise KeyboardInterrupt
            self.request_stop("interrupted")
            if _scope_depth > 0:  # the study's later stages stop too
                stop_event.set()

        for s in old:
            signal.signal(s, handler)
        try:
            yield
        finally:
            for s, h in old.items():
                signal.signal(s, h)
