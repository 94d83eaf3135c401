"""A table of bad inputs, as a careless or unlucky user gives them, through the CLI and the
Python API: each ends in one clear line (or a ``ValueError``) that names the option or
field, with the documented exit status, never a traceback, and nothing written.

The CLI cases run in-process (``runmad_drake.cli.main``), so the table costs seconds; the
subprocess tests in ``test_cli.py`` check the same endings from a real process."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from runmad_drake.cli import main

RESULT = str(Path(__file__).resolve().parents[1] / "data" / "straight_N10.npz")

#: (arguments, exit status, a fragment of the one error line). ``{tmp}`` is a fresh folder,
#: ``{file}`` an existing plain file in it.
CLI_CASES = [
    (["run", "--nodes", "x"], 2, "--nodes must be an integer"),
    (["run", "--nodes", "1"], 2, "--nodes must be >= 2"),
    (["run", "--nodes", "-5"], 2, "--nodes must be >= 2"),
    (["run", "--nodes", "2.5"], 2, "--nodes must be an integer"),
    (["run", "--nodes", "1000000"], 2, "GiB of memory"),
    (["run", "--coarse-nodes", "60"], 2, "--coarse-nodes must be less than"),
    (["run", "--coarse-nodes", "1"], 2, "--coarse-nodes must be >= 2"),
    (["run", "--max-iter", "0"], 2, "--max-iter must be >= 1"),
    (["run", "--max-iter", "many"], 2, "--max-iter must be an integer"),
    (["run", "--random-attempts", "0"], 2, "--random-attempts must be >= 1"),
    (["run", "--seed", "s"], 2, "invalid int value"),
    (["run", "--seed", "-1", "--init", "random"], 2, "--seed must be an integer >= 0"),
    (["run", "--solver", "gurobi"], 2, "invalid choice"),
    (["run", "--mumps-blas", "mkl"], 2, "invalid choice"),
    (["run", "--duration", "0"], 2, "--duration must be > 0.0"),
    (["run", "--duration", "nan"], 2, "--duration must be finite"),
    (["run", "--duration", "inf"], 2, "--duration must be finite"),
    (["run", "--duration", "30"], 2, "duration must be in [0.05, 10] s"),
    (["run", "--impulse-band", "1.1,0.9"], 2, "0 <= LO <= HI"),
    (["run", "--impulse-band", "abc"], 2, "two numbers LO,HI"),
    (["run", "--impulse-band", "0.9"], 2, "two numbers LO,HI"),
    (["run", "--impulse-band=-1,1"], 2, "0 <= LO <= HI"),
    (["run", "--impulse-band", "-1,1"], 2, "expected one argument"),
    (["run", "--foot-impulse-band", "0.6,0.4"], 2, "0 <= LO <= HI"),
    (["run", "--foot-impulse-band", "0.4,inf"], 2, "0 <= LO <= HI"),
    (["run", "--init", "random-smooth"], 2, "--init must be one of"),
    (["run", "--init", "{file}"], 2, "not a runmad_drake result file"),
    (["run", "--init", "{tmp}/missing.npz"], 2, "--init must be one of"),
    (["run", "--track-data", "{tmp}/missing.mot"], 2, "file not found"),
    (["run", "--track-grf", "{tmp}/missing.mot"], 2, "file not found"),
    (["run", "--track-data", "{file}"], 2, "no 'endheader' line"),
    (["run", "--out", "{file}"], 2, "--out names a file, not a folder"),
    (["run", "--out", "{file}/sub"], 2, "--out is below a file"),
    (["run", "--out", ""], 2, "--out must name a folder"),
    (["run", "--out", "{tmp}/mine"], 2, "holds files that are not a runmad run"),
    (["run", "--out", "."], 2, "--out is the current folder or above it"),
    (["run", "--out", ".."], 2, "--out is the current folder or above it"),
    (["run", "--out", "{link}"], 2, "is a symbolic link"),
    (["show", RESULT, "--port", "70000"], 2, "--port must be at most 65535"),
    (["run", "--out", "/proc/runmad_test"], 2, "--out: cannot write in /proc"),
    (["run", "--unknown-option"], 2, "unrecognized arguments"),
    (["curve"], 2, "required: --radius, --speed"),
    (["curve", "--radius", "5"], 2, "required: --speed"),
    (["curve", "--radius", "-5", "--speed", "3"], 2, "--radius must be > 0.0"),
    (["curve", "--radius", "0", "--speed", "3"], 2, "--radius must be > 0.0"),
    (["curve", "--radius", "nan", "--speed", "3"], 2, "--radius must be finite"),
    (["curve", "--radius", "0.5", "--speed", "3"], 2, "radius"),
    (["curve", "--radius", "5", "--speed", "0"], 2, "--speed must be > 0.0"),
    (["curve", "--radius", "5", "--speed", "inf"], 2, "--speed must be finite"),
    (["curve", "--radius", "5", "--speed", "30"], 2, "--speed must be in [0.5, 10] m/s"),
    (["curve", "--radius", "5", "--speed", "3", "--turn", "up"], 2, "invalid choice"),
    (["curve", "--radius", "5", "--speed", "3", "--mode", "guess"], 2, "invalid choice"),
    (
        ["curve", "--radius", "5", "--speed", "3", "--mode", "track", "--turn", "right"],
        2,
        "turn must be 'left' in mode 'track'",
    ),  # fmt: skip
    (
        ["curve", "--radius", "5", "--speed", "3", "--nodes", "4", "--coarse-nodes", "8"],
        2,
        "--coarse-nodes must be less than",
    ),  # fmt: skip
    (["standing", "--out", "{file}"], 2, "--out names a file"),
    (["standing", "--random-attempts", "x"], 2, "--random-attempts must be an integer"),
    (["show", "{tmp}/missing.npz"], 2, "file not found"),
    (["show", "{file}"], 2, "not a runmad_drake result file"),
    (["show", RESULT, "--rate", "0"], 2, "--rate must be > 0.0"),
    (["show", RESULT, "--loops", "0"], 2, "--loops must be >= 1"),
    (["show", RESULT, "--port", "0"], 2, "--port must be >= 1"),
    (["export", RESULT], 2, "required: --to"),
    (["export", RESULT, "--to", "{file}"], 2, "--to names a file"),
    (["export", "{file}", "--to", "{tmp}/x"], 2, "not a runmad_drake result file"),
    (["plot", RESULT, "--to", "{file}"], 2, "--to names a file"),
    (["plot", "{tmp}/missing.npz"], 2, "file not found"),
    ([], 2, "required: command"),
    (["fly"], 2, "invalid choice"),
]


@pytest.mark.parametrize(("argv", "status", "fragment"), CLI_CASES)
def test_a_bad_command_line_ends_in_one_line(tmp_path, capsys, monkeypatch, argv, status, fragment):
    """Run in ``tmp_path`` (the default output folders land there): afterwards it holds
    exactly what it held before."""
    monkeypatch.chdir(tmp_path)
    plain = tmp_path / "notes.txt"
    plain.write_text("not a result")
    (tmp_path / "link").symlink_to(tmp_path / "elsewhere")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("a user's own file")
    argv = [a.format(tmp=tmp_path, file=plain, link=tmp_path / "link") for a in argv]
    before = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors exit from the parser
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == status, (code, err)
    assert err and "Traceback" not in "\n".join(err)
    assert len(err) == 1 and err[0].startswith("runmad: error: "), err
    assert fragment in err[0], err[0]
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == before


def _running(**kw):
    from runmad_drake.problems import RunningSettings

    RunningSettings(**kw).validate()


def _curved(**kw):
    from runmad_drake.problems import CurvedSettings

    CurvedSettings(**kw).validate()


def _job(**kw):
    from runmad_drake.pipeline import JobSettings

    JobSettings(**kw)


#: (a call with bad settings, the field its ValueError must name).
API_CASES = [
    (lambda: _running(n_intervals=None), "n_intervals"),
    (lambda: _running(n_intervals=1), "n_intervals"),
    (lambda: _running(n_intervals="50"), "n_intervals"),
    (lambda: _running(speed=(math.nan, 0.0)), "speed"),
    (lambda: _running(speed=4.0), "speed"),
    (lambda: _running(speed=(4.0,)), "speed"),
    (lambda: _running(muscle_effort_weight=math.nan), "muscle_effort_weight"),
    (lambda: _running(tracking_weight=math.inf), "tracking_weight"),
    (lambda: _running(regularization_weight=-1.0), "regularization_weight"),
    (lambda: _running(duration=-0.5), "duration"),
    (lambda: _running(duration_bounds=(0.5, math.inf)), "duration_bounds"),
    (lambda: _running(duration_bounds=(1.0, 0.5)), "duration_bounds"),
    (lambda: _running(tracked_angles="knee_angle_r"), "tracked_angles"),
    (lambda: _running(scheme="rk4"), "scheme"),
    (lambda: _running(vertical_impulse_band=(1.1, 0.9)), "vertical_impulse_band"),
    (lambda: _running(foot_impulse_band="0.4,0.6"), "foot_impulse_band"),
    (lambda: _curved(radius=math.nan), "radius"),
    (lambda: _curved(radius=-3.0), "radius"),
    (lambda: _curved(speed=4.0), "speed"),
    (lambda: _curved(mode="guess"), "mode"),
    (lambda: _curved(clearance_m=0.5), "clearance_m"),
    (lambda: _curved(torque_effort_weight=math.inf), "torque_effort_weight"),
    (lambda: _job(max_iter=0), "max_iter"),
    (lambda: _job(tol=-1.0), "tol"),
    (lambda: _job(seed=-3), "seed"),
    (lambda: _job(solver="gurobi"), "solver"),
    (lambda: _job(coarse_nodes=1), "coarse_nodes"),
]


@pytest.mark.parametrize(("call", "field"), API_CASES)
def test_bad_settings_raise_a_value_error_naming_the_field(call, field):
    with pytest.raises(ValueError, match=field):
        call()


def test_main_leaves_the_signal_handlers_as_it_found_them(tmp_path, monkeypatch):
    """``main`` makes SIGTERM and SIGHUP stop a solve while it runs and gives them back
    afterwards; a signal the caller ignores (``nohup``'s SIGHUP) stays ignored."""
    import signal

    monkeypatch.chdir(tmp_path)
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    old_hup = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        assert main(["export", RESULT, "--to", str(tmp_path / "notes")]) == 0
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
        assert signal.getsignal(signal.SIGTERM) is before[signal.SIGTERM]
    finally:
        signal.signal(signal.SIGHUP, old_hup)
