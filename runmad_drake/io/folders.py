"""Output folders that hold one run each: written aside, published in one rename.

A run's files are written into a staging folder beside the target
(``.<name>.staging-<random>`` in the same parent, so the final rename stays on one file
system) and published by :func:`publish_run`:

* an empty or missing target becomes the run;
* a target that holds an earlier run: a **successful** new run replaces it and the earlier
  run moves to ``<target>/previous/`` (one level: the earlier run's own ``previous/`` is
  dropped); an **unsuccessful** new run (not converged, interrupted) never touches an
  earlier successful run: it goes to the sibling ``<target>.failed/`` (replacing an earlier
  one there); over an earlier unsuccessful run it replaces it as a successful one would.

So files of two runs never mix, a stale figure or animation never stays beside a new
result, and a crash while writing leaves the target as it was (the staging folder is
removed by the next run into the same target: :func:`staging_folder`).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

#: Files whose presence makes a folder a run folder (one of them is enough).
RUN_MARKERS = ("summary.json", "result.npz", "result.failed.npz")
#: The folder inside a run folder that keeps the run before it.
PREVIOUS = "previous"


def is_run_folder(path: Path) -> bool:
    """True when ``path`` is a folder written by a run (it has one of :data:`RUN_MARKERS`)."""
    return path.is_dir() and any((path / m).is_file() for m in RUN_MARKERS)


def holds_other_files(path: Path) -> bool:
    """True when ``path`` is a non-empty folder that is not a run folder (publishing a run
    there would move a user's files: the callers refuse such a target)."""
    return path.is_dir() and not is_run_folder(path) and any(path.iterdir())


def run_succeeded(path: Path) -> bool:
    """Whether the run in folder ``path`` converged (its ``summary.json`` says so; without
    one, its ``result.npz`` exists and a ``result.failed.npz`` does not)."""
    summary = path / "summary.json"
    if summary.is_file():
        try:
            return bool(json.loads(summary.read_text()).get("success", False))
        except (OSError, ValueError):
            return False
    return (path / "result.npz").is_file() and not (path / "result.failed.npz").is_file()


def staging_folder(target: str | os.PathLike[str]) -> Path:
    """A new, empty staging folder beside ``target`` (created, with its parents), after
    removing what earlier runs into the same target left behind."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    for stale in target.parent.glob(f".{target.name}.staging-*"):
        shutil.rmtree(stale, ignore_errors=True)
    return Path(tempfile.mkdtemp(prefix=f".{target.name}.staging-", dir=target.parent))


def publish_run(staging: Path, target: str | os.PathLike[str], success: bool) -> Path:
    """Move the run written in ``staging`` into place (module docstring for the rules).

    Args:
        staging: the folder from :func:`staging_folder`, complete.
        target: the output folder the user asked for.
        success: whether the new run converged.

    Returns:
        Where the run is now: ``target``, or ``<target>.failed`` for an unsuccessful run
        beside an earlier successful one.

    Raises:
        FileExistsError: ``target`` is a non-empty folder that is not a run folder.
    """
    target = Path(target)
    staging.chmod(0o755)  # mkdtemp creates 0700; results are meant to be shared
    if not target.exists() or (target.is_dir() and not any(target.iterdir())):
        if target.exists():
            target.rmdir()
        staging.rename(target)
        return target
    if holds_other_files(target):
        raise FileExistsError(f"{target} holds files that are not a runmad run; not replaced")
    if not success and run_succeeded(target):
        failed = target.with_name(target.name + ".failed")
        if failed.exists():
            shutil.rmtree(failed)
        staging.rename(failed)
        return failed
    aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.previous-", dir=target.parent))
    aside.rmdir()
    target.rename(aside)
    staging.rename(target)
    shutil.rmtree(aside / PREVIOUS, ignore_errors=True)
    aside.rename(target / PREVIOUS)
    return target
