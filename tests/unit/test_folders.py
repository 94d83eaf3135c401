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
    unusable_target,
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
    (folder / "result.npz").write_bytes(b"a result")
    if extra:
        (folder / extra).write_text("from this run")


def _stage(target: Path, success: bool) -> Path:
    staging = staging_folder(target)
    (staging / "summary.json").write_text(json.dumps({"success": success}))
    (staging / "result.npz").write_bytes(b"the new result")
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
    """A staging folder of a process that is gone is removed; one of a live process (here
    this one: another run writing into the same folder) is not."""
    target = tmp_path / "out"
    crashed = tmp_path / ".out.staging-999999999-abc"  # no such process
    crashed.mkdir()
    (crashed / "result.npz").write_bytes(b"half")
    live = staging_folder(target)
    fresh = staging_folder(target)
    assert not crashed.exists() and live.is_dir() and fresh.is_dir() and fresh != live


def test_a_publication_cut_between_its_renames_is_repaired(tmp_path):
    """If a process died after moving the earlier run aside and before moving the new run
    in, the next run puts the earlier run back before anything else."""
    target = tmp_path / "out"
    _fake_run(target, True, extra="kinematics.mot")
    before = _hashes(target)
    aside = tmp_path / ".out.previous-xyz"
    target.rename(aside)  # the state a kill between the two renames leaves
    staging_folder(target)
    assert _hashes(target) == before and not aside.exists()


def test_targets_that_cannot_take_a_run_are_named(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    assert "symbolic link" in unusable_target(tmp_path / "link")
    (tmp_path / "out.failed").mkdir()
    (tmp_path / "out.failed" / "thesis.tex").write_text("mine")
    assert "out.failed" in unusable_target(tmp_path / "out")
    with pytest.raises(FileExistsError):
        publish_run(_stage(tmp_path / "out", False), tmp_path / "out", False)
    assert (tmp_path / "out.failed" / "thesis.tex").read_text() == "mine"
    assert unusable_target(tmp_path / "new") is None


def test_write_outputs_publishes_whole_runs(model, dyn, tmp_path):
    """Two real runs into one folder: the accepted N = 50 result, then the same result
    marked as not converged: the second goes to ``out.failed``, the first stays bit for
    bit; a third, good, run keeps the first in ``previous/``; a converged N = 10 cycle
    that is not an accepted gait goes to ``out.failed`` too."""
    good = Result.load(DATA / "straight_N50.npz")
    bad = Result.load(DATA / "straight_N50.npz")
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
    rejected = Result.load(DATA / "straight_N10.npz")  # converged, 1.041 BW on average
    assert write_outputs(rejected, model, dyn, out, **kw) == tmp_path / "out.failed"
    assert not list(tmp_path.glob(".out.*"))  # nothing left aside


def test_an_interrupt_while_writing_leaves_the_earlier_run_whole(model, dyn, tmp_path, monkeypatch):
    """A second Ctrl-C or SIGTERM while the files are written (here: while the OpenSim
    files are exported) ends the write: the earlier run stays bit for bit, nothing of the
    new run is left aside."""
    import runmad_drake.pipeline.outputs as outputs

    good = Result.load(DATA / "straight_N50.npz")
    out = tmp_path / "out"
    write_outputs(good, model, dyn, out, figures=False, animation=False)
    before = _hashes(out)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(outputs, "export_opensim", interrupted)
    with pytest.raises(KeyboardInterrupt) as stopped:
        write_outputs(good, model, dyn, out, figures=False, animation=False)
    assert _hashes(out) == before
    assert not list(tmp_path.glob(".out.*"))
    # what was written (the result, first) is kept aside, and the exception says where
    incomplete = tmp_path / "out.incomplete"
    assert (incomplete / "result.npz").is_file()
    assert str(incomplete) in " ".join(stopped.value.__notes__)
