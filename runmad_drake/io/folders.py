"""Output folders that hold one run each: written aside, published in one rename.

A run's files are written into a staging folder beside the target
(``.<name>.staging-<pid>-<random>`` in the same parent, so the final rename stays on one
file system) and published by :func:`publish_run`:

* an empty or missing target becomes the run;
* a target that holds an earlier run: a **good** new run (converged, and an accepted gait
  where it has a verdict) replaces it and the earlier run moves to ``<target>/previous/``
  (one level: the earlier run's own ``previous/`` is dropped); a new run that is **not
  good** never touches an earlier good run: it goes to the sibling ``<target>.failed/``
  (replacing an earlier run there); over an earlier run that was not good either, it
  replaces it as a good one would.

So files of two runs never mix, a stale figure or animation never stays beside a new
result, and a crash while writing leaves the target as it was. The two renames of a
publication run with Ctrl-C, SIGTERM and SIGHUP held back; should a process still die
between them, the next run into the same target puts the earlier run back
(:func:`staging_folder`), and it removes the staging folders of runs that are no longer
alive (never those of a run still writing).
"""

from __future__ import annotations

import contextlib
import glob
import json
import os
import shutil
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path

#: Files whose presence makes a folder a run folder (one of them is enough): every run
#: writes its result first.
RUN_MARKERS = ("result.npz", "result.failed.npz")
#: The folder inside a run folder that keeps the run before it.
PREVIOUS = "previous"
#: Signals held back while a run is published (:func:`publish_run`).
_HELD = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


def is_run_folder(path: Path) -> bool:
    """True when ``path`` is a folder written by a run (it has one of :data:`RUN_MARKERS`)."""
    return (
        path.is_dir() and not path.is_symlink() and any((path / m).is_file() for m in RUN_MARKERS)
    )


def holds_other_files(path: Path) -> bool:
    """True when ``path`` is a non-empty folder that is not a run folder (publishing a run
    there would move a user's files: the callers refuse such a target)."""
    return path.is_dir() and not is_run_folder(path) and any(path.iterdir())


def unusable_target(path: Path) -> str | None:
    """Why a run cannot be published at ``path`` (a sentence), or None: a symbolic link, a
    folder of other files, or a ``<path>.failed`` that is a link or holds other files."""
    failed = path.with_name(path.name + ".failed")
    if path.is_symlink():
        return f"{path} is a symbolic link; give the folder it points to"
    if holds_other_files(path):
        return f"{path} holds files that are not a runmad run"
    if failed.is_symlink() or holds_other_files(failed):
        return f"{failed} (where an unconverged run would go) holds files that are not a run"
    return None


def run_succeeded(path: Path) -> bool:
    """Whether the run in folder ``path`` is good: its ``summary.json`` says it converged
    and, where it has a verdict, that the gait was accepted; without a summary, its
    ``result.npz`` exists and a ``result.failed.npz`` does not."""
    summary = path / "summary.json"
    if summary.is_file():
        try:
            doc = json.loads(summary.read_text())
        except (OSError, ValueError):
            return False
        accepted = (doc.get("acceptance") or {}).get("accepted", True)
        return bool(doc.get("success", False)) and bool(accepted)
    return (path / "result.npz").is_file() and not (path / "result.failed.npz").is_file()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _leftovers(target: Path, kind: str) -> list[Path]:
    pattern = os.path.join(glob.escape(str(target.parent)), f".{glob.escape(target.name)}.{kind}-*")
    return [Path(p) for p in glob.glob(pattern)]


def staging_folder(target: str | os.PathLike[str]) -> Path:
    """A new, empty staging folder beside ``target`` (created, with its parents). First it
    puts back an earlier run that a dead process left aside while publishing, and removes
    the staging folders of processes that are no longer alive."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    for aside in sorted(_leftovers(target, "previous")):
        if not target.exists():
            aside.rename(target)  # a publication that died between its two renames
        elif not (target / PREVIOUS).exists():
            aside.rename(target / PREVIOUS)  # ... or before its last rename
    for stale in _leftovers(target, "staging"):
        pid = stale.name.rsplit(".staging-", 1)[1].split("-", 1)[0]
        if not (pid.isdigit() and _alive(int(pid))):
            shutil.rmtree(stale, ignore_errors=True)
    prefix = f".{target.name}.staging-{os.getpid()}-"
    return Path(tempfile.mkdtemp(prefix=prefix, dir=target.parent))


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Hold back :data:`_HELD` signals (delivered when the block ends)."""
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
    except (AttributeError, ValueError, OSError):  # not the main thread, or no such call
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def publish_run(staging: Path, target: str | os.PathLike[str], success: bool) -> Path:
    """Move the run written in ``staging`` into place (module docstring for the rules).

    Args:
        staging: the folder from :func:`staging_folder`, complete.
        target: the output folder the user asked for.
        success: whether the new run is good (converged, and accepted where judged).

    Returns:
        Where the run is now: ``target``, or ``<target>.failed`` for a run that is not good
        beside an earlier good one.

    Raises:
        FileExistsError: ``target`` cannot take a run (:func:`unusable_target`).
    """
    target = Path(target)
    why = unusable_target(target)
    if why is not None:
        raise FileExistsError(f"{why}; not replaced")
    staging.chmod(0o755)  # mkdtemp creates 0700; results are meant to be shared
    with _signals_held():
        if not target.exists() or not any(target.iterdir()):
            if target.exists():
                target.rmdir()
            staging.rename(target)
            return target
        if not success and run_succeeded(target):
            failed = target.with_name(target.name + ".failed")
            if failed.exists():
                shutil.rmtree(failed)  # a run folder (unusable_target checked it)
            staging.rename(failed)
            return failed
        aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.previous-", dir=target.parent))
        aside.rmdir()
        target.rename(aside)
        staging.rename(target)
        shutil.rmtree(aside / PREVIOUS, ignore_errors=True)
        aside.rename(target / PREVIOUS)
    return target
