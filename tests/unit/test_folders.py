"""One run per output folder (runmad_drake.io.folders and write_outputs): an earlier run is
kept whole (file hashes before and after), a failed run never mixes into a converged one,
stale files never stay beside a new result, leftovers of a crash are cleaned up."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import pytest

from runmad_drake.io.folders import (
    holds_other_files,
    is_run_folder,
    publish_run,
    run_succeeded,
    staging_folder,
)
from runmad_drake.io.results import Result
from runmad_drake.pipeline.outputs import write_outputs

DATA = Path(__file__).resolve().parents[1] / "data"


def _hashes(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _fake_run(folder: Path, success: bool, extra: str | None = None) -> None:
    folder.mkdir(parents=True)
    (folder / "summary.json").write_text(json.dumps({"success": success}))
    if extra:
        (folder / extra).write_text("from this run")


def _stage(target: Path, success: bool) -> Path:
    staging = staging_folder(target)
    (staging / "summary.json").write_text(json.dumps({"success": success}))
    return staging


def test_a_new_target_becomes_the_run(tmp_path):
    target = tmp_path / "a" / "out"
    staging = _stage(target, True)
    assert staging.parent == target.parent and staging.name.startswith(".out.staging-")
    assert publish_run(staging, target, True) == target
    assert run_succeeded(target) and not staging.exists()


def test_a_converged_run_keeps_the_earlier_one_in_previous(tmp_path):
    target = tmp_path / "out"
    _fake_run(target, True, extra="animation.html")
    _fake_run(target / "previous", True)  # the run before that: dropped (one level)
    before = _hashes(target)
    assert publish_run(_stage(target, True), target, True) == target
    assert not (target / "animation.html").exists()  # no stale file beside the new run
    kept = target / "previous"
    assert _hashes(kept) == {k: v for k, v in before.items() if not k.startswith("previous/")}
    assert not (kept / "previous").exists()


def test_a_failed_run_never_touches_a_converged_one(tmp_path):
    target = tmp_path / "out"
    _fake_run(target, True, extra="kinematics.mot")
    before = _hashes(target)
    where = publish_run(_stage(target, False), target, False)
    assert where == tmp_path / "out.failed" and not run_succeeded(where)
    assert _hashes(target) == before
    # a second failure replaces the first in out.failed, the converged run stays
    assert publish_run(_stage(target, False), target, False) == where
    assert _hashes(target) == before


def test_a_failed_run_replaces_an_earlier_failed_one(tmp_path):
    target = tmp_path / "out"
    _fake_run(target, False)
    assert publish_run(_stage(target, False), target, False) == target
    assert not run_succeeded(target / "previous")


def test_a_folder_of_other_files_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    assert holds_other_files(tmp_path) and not is_run_folder(tmp_path)
    with pytest.raises(FileExistsError, match="not a runmad run"):
        publish_run(_stage(tmp_path / "x", True), tmp_path, True)
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_leftovers_of_a_crashed_run_are_removed_by_the_next(tmp_path):
    target = tmp_path / "out"
    crashed = staging_folder(target)
    (crashed / "result.npz").write_bytes(b"half")
    fresh = staging_folder(target)
    assert not crashed.exists() and fresh.is_dir() and not any(fresh.iterdir())


def test_write_outputs_publishes_whole_runs(model, dyn, tmp_path):
    """Two real runs into one folder: the converged N = 10 result, then the same result
    marked as not converged: the second goes to ``out.failed``, the first stays bit for
    bit; a third, converged, run keeps the first in ``previous/``."""
    good = Result.load(DATA / "straight_N10.npz")
    bad = Result.load(DATA / "straight_N10.npz")
    bad.solver = dataclasses.replace(
        bad.solver, success=False, status="Maximum_Iterations_Exceeded"
    )
    out = tmp_path / "out"
    kw = dict(figures=False, animation=False)
    assert write_outputs(good, model, dyn, out, **kw) == out
    before = _hashes(out)
    assert set(before) >= {"result.npz", "summary.json", "kinematics.mot", "grf.mot"}
    assert write_outputs(bad, model, dyn, out, **kw) == tmp_path / "out.failed"
    assert _hashes(out) == before
    assert write_outputs(good, model, dyn, out, **kw) == out
    assert _hashes(out / "previous") == before
    assert not list(tmp_path.glob(".out.*"))  # nothing left aside


def test_an_interrupt_while_writing_leaves_the_earlier_run_whole(model, dyn, tmp_path, monkeypatch):
    """A second Ctrl-C or SIGTERM while the files are written (here: while the OpenSim
    files are exported) ends the write: the earlier run stays bit for bit, nothing of the
    new run is left aside."""
    import runmad_drake.pipeline.outputs as outputs

    good = Result.load(DATA / "straight_N10.npz")
    out = tmp_path / "out"
    write_outputs(good, model, dyn, out, figures=False, animation=False)
    before = _hashes(out)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(outputs, "export_opensim", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_outputs(good, model, dyn, out, figures=False, animation=False)
    assert _hashes(out) == before
    assert not list(tmp_path.glob(".out.*"))
