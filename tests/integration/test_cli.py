"""The ``runmad`` command line: every user-error path ends with a one-line message naming
the problem and exit status 2 (no traceback); a real standing solve writes the documented
output folder."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from runmad_drake.cli import main
from runmad_drake.data.names import DOF_NAMES
from runmad_drake.problems.base import RUNNING_RANDOM_ATTEMPTS


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``python -m runmad_drake.cli`` in a subprocess (the installed entry point's code)."""
    return subprocess.run(
        [sys.executable, "-m", "runmad_drake.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


def write_mot(path: Path, names: list[str], data: np.ndarray) -> None:
    lines = [
        "Coordinates",
        "version=1",
        f"nRows={data.shape[0]}",
        f"nColumns={data.shape[1] + 1}",
        "inDegrees=yes",
        "endheader",
        "\t".join(["time", *names]),
    ]
    t = np.linspace(0, 0.8, data.shape[0])
    for k in range(data.shape[0]):
        lines.append("\t".join(f"{v:.6f}" for v in [t[k], *data[k]]))
    path.write_text("\n".join(lines) + "\n")


def assert_user_error(proc: subprocess.CompletedProcess, *fragments: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    err = proc.stderr.strip().splitlines()[-1]
    assert "error" in err
    for f in fragments:
        assert f in err, (f, err)


def test_missing_file():
    proc = run_cli("export", "/nonexistent/result.npz", "--to", "/tmp/x")
    assert_user_error(proc, "file not found", "/nonexistent/result.npz")


def test_unknown_dof_name_in_data(tmp_path):
    names = list(DOF_NAMES)
    names[9] = "knee_angel_r"  # typo
    write_mot(tmp_path / "trial.mot", names, np.zeros((21, len(names))))
    proc = run_cli(
        "run",
        "--nodes",
        "4",
        "--track-data",
        str(tmp_path / "trial.mot"),
        "--out",
        str(tmp_path / "out"),
    )
    assert_user_error(proc, "knee_angel_r")


def test_nan_in_data(tmp_path):
    data = np.zeros((21, len(DOF_NAMES)))
    data[3, 7] = np.nan
    write_mot(tmp_path / "trial.mot", list(DOF_NAMES), data)
    proc = run_cli(
        "run",
        "--nodes",
        "4",
        "--track-data",
        str(tmp_path / "trial.mot"),
        "--out",
        str(tmp_path / "out"),
    )
    assert_user_error(proc, "NaN")


@pytest.mark.parametrize("radius", ["-3", "0"])
def test_negative_radius(radius):
    proc = run_cli("curve", "--radius", radius, "--speed", "3")
    assert_user_error(proc, "--radius", "> 0")


def test_radius_smaller_than_half_chord(tmp_path):
    # 0.733 s at 6 m/s is a 4.4 m chord: r = 1.5 m < c/2
    proc = run_cli(
        "curve", "--radius", "1.5", "--speed", "6", "--nodes", "4", "--out", str(tmp_path / "out")
    )
    assert_user_error(proc, "radius 1.5 m is too small", "chord")


@pytest.mark.parametrize("nodes", ["1", "0", "-5"])
def test_too_few_nodes(nodes):
    proc = run_cli("run", "--nodes", nodes)
    assert_user_error(proc, "--nodes must be >= 2")


@pytest.mark.parametrize("attempts", ["0", "-2"])
def test_too_few_random_attempts(attempts):
    proc = run_cli("standing", "--random-attempts", attempts)
    assert_user_error(proc, "--random-attempts must be >= 1")


def test_random_attempts_reach_the_job(monkeypatch, tmp_path):
    """``--random-attempts N`` becomes ``JobSettings.random_attempts``; without it "auto"."""
    import runmad_drake.pipeline as pipeline

    seen = []

    def fake_solve(problem, job, initial_result=None, knee="spline"):
        seen.append(job.random_attempts)
        raise SystemExit(0)

    monkeypatch.setattr(pipeline, "solve_problem", fake_solve)
    for extra, expected in (([], "auto"), (["--random-attempts", "3"], 3)):
        with pytest.raises(SystemExit):
            main(["standing", "--out", str(tmp_path / "o"), "--quiet", *extra])
        assert seen[-1] == expected


def test_mumps_blas_reaches_the_job(monkeypatch, tmp_path):
    """``--mumps-blas casadi|scipy-openblas`` becomes the job's ``SolverOptions`` field;
    without it the job sets nothing (the package default, scipy-openblas); a bad value is
    refused."""
    import runmad_drake.pipeline as pipeline

    seen = []

    def fake_solve(problem, job, initial_result=None, knee="spline"):
        seen.append(dict(job.options))
        raise SystemExit(0)

    monkeypatch.setattr(pipeline, "solve_problem", fake_solve)
    for extra, expected in (
        ([], {}),
        (["--mumps-blas", "scipy-openblas"], {"mumps_blas": "scipy-openblas"}),
        (["--mumps-blas", "casadi"], {"mumps_blas": "casadi"}),
    ):
        with pytest.raises(SystemExit):
            main(["standing", "--out", str(tmp_path / "o"), "--quiet", *extra])
        assert seen[-1] == expected
    proc = run_cli("standing", "--mumps-blas", "mkl")
    assert (
        proc.returncode == 2 and "--mumps-blas" in proc.stderr and "scipy-openblas" in proc.stderr
    )


@pytest.mark.parametrize(
    ("command", "flag", "band", "fragment"),
    [
        ("run", "--impulse-band", "1.1,0.9", "0 <= LO <= HI"),
        ("run", "--impulse-band", "abc", "two numbers LO,HI"),
        ("run", "--foot-impulse-band", "0.6,0.4", "0 <= LO <= HI"),
        ("curve", "--foot-impulse-band", "0.4", "two numbers LO,HI"),
        ("run", "--impulse-band", "0.9,inf", "0 <= LO <= HI"),
    ],
)
def test_bad_impulse_band(command, flag, band, fragment):
    extra = ("--radius", "5", "--speed", "3") if command == "curve" else ()
    proc = run_cli(command, "--nodes", "4", *extra, flag, band)
    assert_user_error(proc, flag, fragment)


def test_bad_init_file(tmp_path):
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"not a result")
    proc = run_cli("run", "--nodes", "4", "--init", str(bad), "--out", str(tmp_path / "o"))
    assert_user_error(proc, "broken.npz")


def test_standing_writes_the_output_folder(tmp_path, capsys):
    """A real (small) job through the CLI's code path: standing, default seed."""
    out = tmp_path / "standing"
    status = main(["standing", "--out", str(out), "--quiet", "--no-animation"])
    assert status == 0
    lines = capsys.readouterr().out.strip().splitlines()
    line = [x for x in lines if x.startswith("standing: ")][-1]
    assert line.split()[1] in ("Solve_Succeeded", "Solved_To_Acceptable_Level"), line
    assert str(out) in line
    for name in (
        "result.npz",
        "kinematics.mot",
        "states.sto",
        "controls.sto",
        "grf.mot",
        "external_loads.xml",
        "summary.json",
    ):
        assert (out / name).is_file(), name
    assert (out / "figures" / "pose.png").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] and abs(summary["checks"]["vertical_grf_bw"] - 1) < 0.005
    start = summary["random_start"]  # standing is a multi-start: its seeds are recorded
    assert start["attempts"][0]["seed"] == 10 and start["seed"] in [
        a["seed"] for a in start["attempts"]
    ]
    # export and plot of the saved result
    assert main(["export", str(out / "result.npz"), "--to", str(tmp_path / "exp")]) == 0
    assert (tmp_path / "exp" / "kinematics.mot").is_file()
    assert main(["plot", str(out / "result.npz"), "--to", str(tmp_path / "fig")]) == 0
    assert (tmp_path / "fig" / "pose.pdf").is_file()


def test_impulse_band_defaults():
    """``run`` adds the recommended bands unless told 'none'; ``curve`` follows
    ``CURVE_BANDS_BY_DEFAULT``."""
    from runmad_drake.cli import CURVE_BANDS_BY_DEFAULT, build_parser
    from runmad_drake.transcription.constraints import (
        RECOMMENDED_FOOT_IMPULSE_BAND,
        RECOMMENDED_IMPULSE_BAND,
    )

    parser = build_parser()
    args = parser.parse_args(["run"])
    assert args.impulse_band == RECOMMENDED_IMPULSE_BAND == (0.98, 1.02)
    assert args.foot_impulse_band == RECOMMENDED_FOOT_IMPULSE_BAND == (0.4, 0.6)
    args = parser.parse_args(["run", "--impulse-band", "none", "--foot-impulse-band", "None"])
    assert args.impulse_band is None and args.foot_impulse_band is None
    args = parser.parse_args(["run", "--foot-impulse-band", "0.45,0.55"])
    assert args.foot_impulse_band == (0.45, 0.55)
    args = parser.parse_args(["curve", "--radius", "5", "--speed", "3"])
    assert CURVE_BANDS_BY_DEFAULT is False  # measured: a poor optimum from random
    assert args.impulse_band is None and args.foot_impulse_band is None
    args = parser.parse_args(["curve", "--radius", "5", "--speed", "3", "--impulse-band", "1,1"])
    assert args.impulse_band == (1.0, 1.0)


@pytest.mark.parametrize(
    ("extra", "expected"),
    [((), ((0.98, 1.02), (0.4, 0.6))), (("--impulse-band", "none", "--foot-impulse-band",
                                         "none"), (None, None))],
)  # fmt: skip
def test_run_passes_the_bands_to_the_problem(tmp_path, extra, expected):
    """What ``runmad run`` solved, read back from the saved result's settings (a 4-node
    problem, 3 iterations: only the wiring is under test)."""
    from runmad_drake.io.results import Result

    out = tmp_path / "out"
    argv = ["run", "--nodes", "4", "--init", "data", "--max-iter", "3", "--random-attempts", "1"]
    argv += ["--quiet", "--no-figures"]  # this test is about the bands
    main([*argv, "--no-animation", "--out", str(out), *extra])
    failed = tmp_path / "out.failed" / "result.npz"
    saved = out / "result.npz" if (out / "result.npz").is_file() else failed
    settings = Result.load(saved).problem["settings"]
    got = (settings["vertical_impulse_band"], settings["foot_impulse_band"])
    assert tuple(None if b is None else tuple(b) for b in got) == expected


@pytest.mark.parametrize(("command", "default"), [("run", "random"), ("curve", "data")])
def test_init_reaches_the_job(monkeypatch, tmp_path, command, default):
    """The default start: ``run`` random (the multi-start; ``--starts 1`` keeps it in this
    process), ``curve`` the tracked data (no initial result either way); ``--init data`` /
    ``random`` reach the job; ``standing`` solves standing first (a problem without a
    speed); the removed ``random-smooth`` start is refused naming ``--init``."""
    import runmad_drake.pipeline as pipeline

    seen = []

    def fake_solve(problem, job, initial_result=None, knee="spline"):
        seen.append((problem.speed is None, job.init, initial_result))
        raise SystemExit(0)

    monkeypatch.setattr(pipeline, "solve_problem", fake_solve)
    argv = [command, "--nodes", "4", "--quiet", "--starts", "1", "--out", str(tmp_path / "o")]
    if command == "curve":
        argv += ["--radius", "5", "--speed", "3"]
    for extra, expected in (([], (False, default, None)),
                            (["--init", "data"], (False, "data", None)),
                            (["--init", "random"], (False, "random", None))):  # fmt: skip
        with pytest.raises(SystemExit):
            main([*argv, *extra])
        assert seen[-1] == expected
    with pytest.raises(SystemExit):
        main([*argv, "--init", "standing"])
    assert seen[-1][0] is True  # the first solve is standing's
    assert main([*argv, "--init", "random-smooth"]) == 2


@pytest.mark.parametrize(("extra", "parallel"), [([], 2), (["--starts", "3"], 3),
                                                 (["--random-attempts", "3", "--starts", "4"], 3),
                                                 (["--starts", "1"], None)])  # fmt: skip
def test_random_starts_run_in_parallel_by_default(monkeypatch, tmp_path, extra, parallel):
    """``--init random`` solves min(--starts, --random-attempts) starts at a time on a Dask
    cluster (default --starts: the cores, at most 4, here made 2); ``--starts 1`` is the
    sequential multi-start in this process."""
    import runmad_drake.pipeline as pipeline
    import runmad_drake.study.cluster as cluster
    import runmad_drake.study.starts as starts

    seen = []
    monkeypatch.setattr(cluster, "default_workers", lambda limit=None: 2)
    monkeypatch.setattr(cluster, "open_client", _fake_client)
    monkeypatch.setattr(cluster, "dashboard_address", lambda client: None)

    def fake_parallel(client, spec, job, k, attempts, policy, on_start_done=None):
        seen.append(("parallel", k, attempts, policy, spec.kind))
        raise SystemExit(0)

    def fake_solve(problem, job, initial_result=None, knee="spline"):
        seen.append(("sequential", job.random_attempts))
        raise SystemExit(0)

    monkeypatch.setattr(starts, "solve_parallel_starts", fake_parallel)
    monkeypatch.setattr(pipeline, "solve_problem", fake_solve)
    argv = ["run", "--nodes", "4", "--quiet", "--init", "random", "--out", str(tmp_path / "o")]
    with pytest.raises(SystemExit):
        main([*argv, *extra])
    if parallel is None:
        assert seen == [("sequential", "auto")]
    else:
        attempts = 3 if "--random-attempts" in extra else RUNNING_RANDOM_ATTEMPTS
        assert seen == [("parallel", parallel, attempts, "first", "running")]


@contextlib.contextmanager
def _fake_client(*args, **kwargs):
    yield None


def test_a_converged_cycle_that_is_not_a_running_gait_exits_1(monkeypatch, tmp_path, capsys):
    """The CLI's verdict on a converged result: the checked-in N = 10 cycle (converged, but
    1.041 BW on average) is written, the last line says why it is not accepted, and the
    exit status is 1; the data-started N = 50 optimum is accepted with status 0. The solve
    is replaced by loading the result: only the verdict is under test."""
    import runmad_drake.pipeline as pipeline
    from runmad_drake.io.results import Result

    data = Path(__file__).resolve().parents[1] / "data"
    for name, status, last in (
        ("straight_N10.npz", 1, "converged, but not an accepted running gait: mean vertical GRF"),
        ("straight_N50.npz", 0, "accepted running gait: every one of"),
    ):
        result = Result.load(data / name)
        monkeypatch.setattr(pipeline, "solve_problem", lambda *a, r=result, **k: (r, None))
        out = tmp_path / name
        argv = ["run", "--nodes", "4", "--init", "data", "--quiet", "--no-figures"]
        assert main([*argv, "--no-animation", "--out", str(out)]) == status
        assert result.solver.success
        lines = capsys.readouterr().out.strip().splitlines()
        assert lines[-1].startswith(last), lines[-1]
        summary = json.loads((out / "summary.json").read_text())
        assert summary["acceptance"]["accepted"] is (status == 0)
        assert summary["check_failures"] == summary["acceptance"]["failures"]
        assert (out / "result.npz").is_file()


def test_an_interrupted_solve_exits_130_after_writing(monkeypatch, tmp_path, capsys):
    """A solve stopped by Ctrl-C (status "interrupted") writes its last iterate and exits
    130, with a last line that says so (the solve is replaced: only the ending is tested)."""
    import dataclasses

    import runmad_drake.pipeline as pipeline
    from runmad_drake.io.results import Result

    result = Result.load(Path(__file__).resolve().parents[1] / "data" / "straight_N10.npz")
    result.solver = dataclasses.replace(result.solver, status="interrupted", success=False)
    monkeypatch.setattr(pipeline, "solve_problem", lambda *a, **k: (result, None))
    out = tmp_path / "o"
    argv = ["run", "--nodes", "4", "--init", "data", "--quiet", "--no-figures", "--no-animation"]
    assert main([*argv, "--out", str(out)]) == 130
    assert capsys.readouterr().out.strip().splitlines()[-1].startswith("interrupted: the last")
    assert Result.load(out / "result.npz").solver.status == "interrupted"


@pytest.mark.parametrize(
    ("command", "flag", "target", "fragment"),
    [
        ("standing", "--out", "file", "names a file, not a folder"),
        ("standing", "--out", "file/sub", "is below a file"),
        ("run", "--out", "", "must name a folder"),
        ("export", "--to", "file", "names a file, not a folder"),
        ("plot", "--to", "file", "names a file, not a folder"),
    ],
)
def test_a_bad_output_folder_is_refused_before_any_work(tmp_path, command, flag, target, fragment):
    """The output location is checked first: one line naming the option, exit status 2,
    and the file that was in the way is untouched."""
    blocker = tmp_path / "file"
    blocker.write_text("keep me")
    path = "" if target == "" else str(tmp_path / target)
    result = Path(__file__).resolve().parents[1] / "data" / "straight_N10.npz"
    args = [command, str(result)] if command in ("export", "plot") else [command]
    proc = run_cli(*args, flag, path)
    assert_user_error(proc, flag, fragment)
    assert blocker.read_text() == "keep me"


@pytest.mark.parametrize("signal_name", ["SIGTERM", "SIGHUP"])
def test_a_scheduler_signal_stops_the_solve_and_keeps_the_last_iterate(tmp_path, signal_name):
    """A real ``runmad run`` process gets SIGTERM (as SLURM or ``timeout`` send) or SIGHUP
    in the middle of its iterations: it stops at the next iteration, writes the last
    iterate as an interrupted result, says so and exits 130."""
    import signal
    import time

    from runmad_drake.io.results import Result

    out = tmp_path / "out"
    # the whole cycle: the half cycle of N = 6 (3 intervals) can end before the signal
    argv = [
        "run",
        "--nodes",
        "6",
        "--symmetry",
        "full",
        "--init",
        "random",
        "--random-attempts",
        "1",
    ]
    argv += ["--max-iter", "3000", "--no-figures", "--no-animation", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "runmad_drake.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 300
    try:
        for line in proc.stdout:  # progress: one line per iteration
            if line.startswith("iter") and int(line.split()[1].rstrip("r")) >= 5:
                proc.send_signal(getattr(signal, signal_name))
                break
            assert time.monotonic() < deadline, "no iterations within 300 s"
        rest, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, (proc.returncode, err[-2000:])
    assert "Traceback" not in err
    assert rest.strip().splitlines()[-1].startswith("interrupted: the last iterate is written")
    assert Result.load(out / "result.npz").solver.status == "interrupted"


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (("run", "--nodes", "5", "--coarse-nodes", "10"), "--coarse-nodes must be less than"),
        (
            ("curve", "--radius", "5", "--speed", "3", "--nodes", "4", "--coarse-nodes", "4"),
            "--coarse-nodes must be less than",
        ),  # fmt: skip
        (("run", "--nodes", "1000000", "--max-iter", "3"), "GiB of memory"),
        (("run", "--nodes", "x"), "--nodes must be an integer"),
        (("curve", "--speed", "3"), "required: --radius"),
    ],
)
def test_what_would_be_ignored_or_run_out_of_memory_is_refused(tmp_path, args, fragment):
    """A coarse stage that would be skipped, a problem too large for the machine's memory
    (refused from the estimate before anything is built) and argparse's own errors: one
    line, exit status 2."""
    proc = run_cli(*args, "--out", str(tmp_path / "o"))
    assert_user_error(proc, fragment)
    assert "usage:" not in proc.stderr


def test_init_standing_counts_the_standing_solve(tmp_path):
    """``--init standing`` solves standing first (with ``--random-attempts``) and reports
    its iterations and time in the run's totals and in ``problem["standing_start"]``."""
    from runmad_drake.io.results import Result

    out = tmp_path / "o"
    argv = ["run", "--nodes", "4", "--init", "standing", "--random-attempts", "1"]
    argv += ["--max-iter", "3", "--quiet", "--no-figures", "--no-animation", "--out", str(out)]
    assert main(argv) in (0, 1)
    found = [p for p in (out, tmp_path / "o.failed") if (p / "result.npz").is_file()]
    result = Result.load(found[0] / "result.npz")
    standing = result.problem["standing_start"]
    assert standing["iterations"] > 0 and standing["status"] in (
        "Solve_Succeeded", "Solved_To_Acceptable_Level")  # fmt: skip
    assert result.solver.iterations >= standing["iterations"] + 1
    assert result.solver.wall_time >= standing["wall_time_s"]


def test_a_standing_start_that_fails_exits_1_naming_the_option(monkeypatch, tmp_path, capsys):
    """``--init standing`` solves standing first; if that does not converge the run ends
    with exit status 1 (a solve failed, not a usage error) and one line naming ``--init``;
    nothing is written."""
    import dataclasses

    import runmad_drake.pipeline as pipeline
    from runmad_drake.io.results import Result

    failed = Result.load(Path(__file__).resolve().parents[1] / "data" / "straight_N10.npz")
    failed.solver = dataclasses.replace(
        failed.solver, status="Maximum_Iterations_Exceeded", success=False
    )
    monkeypatch.setattr(pipeline, "solve_problem", lambda *a, **k: (failed, None))
    out = tmp_path / "o"
    assert main(["run", "--nodes", "4", "--init", "standing", "--quiet", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--init standing" in err[0] and "Maximum_Iterations" in err[0]
    assert not out.exists()


def test_results_that_cannot_be_used_are_named(tmp_path):
    """A result with NaN states is refused by ``plot`` (not a raw Drake failure), a text
    file given to ``--init`` is "not a runmad_drake result file" (not numpy's pickle hint)."""
    from runmad_drake.io.results import Result

    good = Result.load(Path(__file__).resolve().parents[1] / "data" / "straight_N10.npz")
    x = good.x.copy()
    x[3, 5] = np.nan
    bad = Result(time=good.time, x=x, u=good.u, duration=good.duration, speed=good.speed,
                 problem=good.problem, solver=good.solver, periodic=good.periodic,
                 model_hash=good.model_hash)  # fmt: skip
    bad.save(tmp_path / "nan.npz", protect_success=False)
    proc = run_cli("plot", str(tmp_path / "nan.npz"), "--to", str(tmp_path / "fig"))
    assert_user_error(proc, "not finite", "node 3")
    (tmp_path / "notes.txt").write_text("not a result")
    proc = run_cli("run", "--init", str(tmp_path / "notes.txt"), "--out", str(tmp_path / "o"))
    assert_user_error(proc, "not a runmad_drake result file")


def test_a_log_of_a_run_says_what_is_happening(tmp_path):
    """A run's output in a log (no terminal): a header per start, iteration lines at most
    every 10 s (plus each stage's last), never ``nan``, the closing table with the times
    and objective terms, the next commands, Drake's meshcat line not shown, and the last
    line saying what happened and where the files are."""
    import time

    out = tmp_path / "o"
    t0 = time.monotonic()
    proc = run_cli("standing", "--random-attempts", "2", "--no-figures", "--out", str(out))
    elapsed = time.monotonic() - t0
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.strip().splitlines()
    headers = [x for x in lines if x.startswith("standing: start from random, seed ")]
    assert 1 <= len(headers) <= 2
    iterations = [x for x in lines if x.startswith("iteration ")]
    assert 1 <= len(iterations) <= 2 * (elapsed / 10 + 2)
    assert all("nan" not in x for x in lines)
    assert any("wall time" in x for x in lines) and any("muscle_effort" in x for x in lines)
    assert any(x.startswith("next: runmad show ") for x in lines)
    assert "Meshcat listening" not in proc.stdout + proc.stderr
    assert lines[-1].startswith("standing: Solve") and lines[-1].endswith(f"-> {out}/")
    quiet = run_cli("standing", "--random-attempts", "1", "--no-figures", "--no-animation",
                    "--quiet", "--out", str(tmp_path / "q"))  # fmt: skip
    assert quiet.stdout.strip().count("\n") == 0  # the one closing line


def test_export_opensim_id_without_opensim_is_one_line(tmp_path, monkeypatch, capsys):
    """Without OpenSim, ``--opensim-id`` is refused before anything is written (exit 2,
    one line naming the extra)."""
    from runmad_drake import osim_scripts

    monkeypatch.setattr(osim_scripts, "opensim_installed", lambda: False)
    good = Path(__file__).resolve().parents[1] / "data" / "straight_N10.npz"
    out = tmp_path / "o"
    assert main(["export", str(good), "--to", str(out), "--opensim-id"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--opensim-id needs OpenSim" in err[0] and "[validate]" in err[0]
    assert not out.exists() or not any(out.iterdir())


def test_an_earlier_models_result_can_start_a_solve_but_not_be_exported(tmp_path, capsys):
    """A result of another version of the model is refused by ``export`` (it names both
    hashes and how to go on) and accepted by ``--init`` with a note."""
    from runmad_drake.io.results import Result

    good = Result.load(Path(__file__).resolve().parents[1] / "data" / "straight_N10.npz")
    good.model_hash = "0123456789abcdef"
    good.save(tmp_path / "old.npz", protect_success=False)
    assert main(["export", str(tmp_path / "old.npz"), "--to", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err
    assert "'0123456789abcdef'" in err and "--init" in err
    code = main(
        [
            "run",
            "--nodes",
            "10",
            "--init",
            str(tmp_path / "old.npz"),
            "--max-iter",
            "1",
            "--no-figures",
            "--no-animation",
            "--quiet",
            "--out",
            str(tmp_path / "r"),
        ]
    )
    assert code == 1  # one iteration: not converged, but it ran from the old result
    assert "only the initial guess" in capsys.readouterr().out
