"""Worker processes for the per-node AutoDiffXd passes of the dynamics residual.

The multibody rows' derivatives (:meth:`RunmadDynamics.multibody_ad_batch`) are one Drake
AutoDiffXd pass per node, and pydrake holds the GIL during each pass, so threads cannot run
two at once. :class:`NodeWorkers` starts ``processes - 1`` Python worker processes, each
with its own :class:`~runmad_drake.dynamics.residual.RunmadDynamics` of the same model, and
splits a batch of nodes between them and the calling process. Nodes are independent, so
the split changes nothing in the result (tested bit for bit).

Workers are plain ``python -c`` subprocesses (running :func:`_serve`) talking over two
pipes with length-prefixed pickles, not ``multiprocessing``: a ``spawn``/``forkserver``
child re-imports the user's ``__main__`` module, which re-runs scripts that lack an
``if __name__ == "__main__"`` guard; ``fork`` after pydrake has started threads is unsafe.
Workers run in their own session (a terminal's Ctrl-C reaches only the parent, which
decides what an interruption means), import the package from the same directory as the
parent, and exit when their input pipe closes, so they never outlive the parent. A batch
that fails or is interrupted half-way stops all workers at once (their pipes would be out
of step) and the dynamics falls back to the serial path.
"""

from __future__ import annotations

import os
import pickle
import signal
import struct
import subprocess
import sys
import weakref
from collections.abc import Callable

import numpy as np

_HEADER = struct.Struct("<Q")


def _send(stream, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)))
    stream.write(data)
    stream.flush()


def _recv(stream):
    head = stream.read(_HEADER.size)
    if len(head) < _HEADER.size:
        raise EOFError("pipe closed")
    (size,) = _HEADER.unpack(head)
    data = stream.read(size)
    if len(data) < size:
        raise EOFError("pipe closed")
    return pickle.loads(data)


def worker_loadable(model) -> bool:
    """True if a worker can load ``model`` itself: it comes from
    :func:`~runmad_drake.model.load_runmad` (workers load it again by its ``knee``)."""
    from runmad_drake.model import load_runmad

    knee = getattr(model, "knee", None)
    return knee is not None and load_runmad(knee) is model


class NodeWorkers:
    """``processes - 1`` worker processes evaluating node batches of a model's dynamics.

    Args:
        model: a model from :func:`runmad_drake.model.load_runmad` (the workers load the
            same one by its ``knee`` option; other models raise ``ValueError``).
        processes: total processes sharing a batch, >= 2 (this one included).
        multibody: the evaluation path of the workers' multibody rows (``RunmadDynamics``'s
            ``multibody``; the parent's, so that the rows are the serial ones; None: the
            default of ``RunmadDynamics``).

    Raises:
        RuntimeError: a worker could not start.
    """

    def __init__(self, model, processes: int, multibody: str | None = None) -> None:
        if int(processes) < 2:
            raise ValueError(f"NodeWorkers needs processes >= 2, got {processes}")
        if not worker_loadable(model):
            raise ValueError(
                "parallel evaluation needs a model from runmad_drake.model.load_runmad "
                "(workers load the same model by its knee option)"
            )
        self.processes = int(processes)
        #: False once a batch failed: the workers are stopped and must not be used.
        self.usable = True
        self._procs: list[subprocess.Popen] = []
        # the workers import this very package (sys.path[0] = its parent directory)
        package_root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        code = (
            f"import sys; sys.path.insert(0, {package_root!r}); "
            "from runmad_drake.dynamics.parallel import _serve; "
            f"sys.exit(_serve({model.knee!r}, {multibody!r}))"
        )
        env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
        try:
            for _ in range(self.processes - 1):
                self._procs.append(
                    subprocess.Popen(
                        [sys.executable, "-c", code],
                        stdin=subprocess.PIPE,
                        stdout=subprocess.PIPE,
                        env=env,
                        start_new_session=True,
                    )
                )
            for proc in self._procs:
                if self._receive(proc) != "ready":
                    raise RuntimeError("a dynamics worker did not start")
        except BaseException:
            self.abort()
            raise
        # stop the workers when this object is collected or the interpreter exits
        self._finalizer = weakref.finalize(self, _stop, list(self._procs))

    def _receive(self, proc: subprocess.Popen):
        try:
            msg = _recv(proc.stdout)
        except EOFError:
            try:
                code = proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                code = None
            raise RuntimeError(f"a dynamics worker exited (exit code {code})") from None
        if isinstance(msg, tuple) and msg and msg[0] == "error":
            raise RuntimeError(f"dynamics worker failed: {msg[1]}")
        return msg

    def multibody_ad_batch(
        self,
        q: np.ndarray,
        qdot: np.ndarray,
        qddot: np.ndarray,
        local: Callable[[np.ndarray, np.ndarray, np.ndarray], tuple],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``RunmadDynamics.multibody_ad_batch`` of ``(n, 33)`` inputs, split into
        contiguous chunks: the workers' chunks are sent first, ``local`` evaluates the
        first chunk in this process meanwhile, and the outputs are concatenated in node
        order (shapes as the serial method).

        Any failure or interruption (also ``KeyboardInterrupt``) stops all workers before
        it propagates, since unread replies would put the pipes out of step; ``usable``
        is then False.
        """
        if not self.usable:
            raise RuntimeError("the dynamics workers were stopped after a failed batch")
        # array_split puts the larger chunks first: only trailing chunks can be empty
        mine, *theirs = np.array_split(np.arange(q.shape[0]), self.processes)
        busy = [(proc, idx) for proc, idx in zip(self._procs, theirs, strict=True) if idx.size]
        try:
            for proc, idx in busy:
                _send(proc.stdin, (q[idx], qdot[idx], qddot[idx]))
            parts = [local(q[mine], qdot[mine], qddot[mine])]
            parts += [self._receive(proc)[1] for proc, _ in busy]
        except OSError as exc:  # a pipe broke: the worker is gone
            self.abort()
            raise RuntimeError(f"a dynamics worker exited ({exc})") from exc
        except BaseException:
            self.abort()
            raise
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(4))

    def abort(self) -> None:
        """Kill the workers at once (after a failure; idempotent)."""
        self.usable = False
        for proc in self._procs:
            if proc.poll() is None:
                proc.kill()
        self.close()

    def close(self) -> None:
        """Stop the workers (idempotent)."""
        finalizer = getattr(self, "_finalizer", None)
        if finalizer is not None:
            finalizer.detach()
        _stop(self._procs)
        self._procs = []


def _stop(procs: list[subprocess.Popen]) -> None:
    """Close the workers' pipes (a worker exits at the end of its input, or at once if it
    was writing a reply nobody reads) and wait for them; kill after 10 s."""
    for proc in procs:
        for stream in (proc.stdout, proc.stdin):
            try:
                if stream:
                    stream.close()
            except OSError:
                pass
    for proc in procs:
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _serve(knee: str, multibody: str | None = None) -> int:
    """Worker loop: read ``(q, qdot, qddot)`` batches from stdin, write the results.

    The replies go to a duplicate of the original stdout; file descriptor 1 itself is
    pointed at stderr, so that nothing else (Python or C++) can write into the pipe."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    inp = sys.stdin.buffer
    from runmad_drake.dynamics.residual import RunmadDynamics
    from runmad_drake.model import load_runmad

    dynamics = RunmadDynamics(load_runmad(knee), multibody)
    try:
        _send(out, "ready")
        while True:
            try:
                batch = _recv(inp)
            except EOFError:
                return 0
            try:
                reply = ("ok", dynamics.multibody_ad_batch(*batch))
            except Exception as exc:  # reported to the parent, which raises
                reply = ("error", f"{type(exc).__name__}: {exc}")
            _send(out, reply)
    except OSError:  # the parent closed the pipe (it stopped or was killed)
        return 0
