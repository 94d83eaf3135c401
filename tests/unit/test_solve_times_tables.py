"""The benchmark's tables (``benchmarks/solve_times.py``): the per-seed summary of
``--seeds`` and its argument checks, on hand-made rows (no solve)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "solve_times.py"
_spec = importlib.util.spec_from_file_location("solve_times", _PATH)
solve_times = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(solve_times)


def _row(problem: str, seed: int, group_seed: int, *, success=True, gait="pass", wall=100.0):
    return {
        "problem": problem, "seed": seed, "group_seed": group_seed, "solver": "ipopt-mumps",
        "init": "random", "nodes": 50, "multibody": "symbolic",
        "status": "Solve_Succeeded" if success else "Maximum_WallTime_Exceeded",
        "success": success, "gait_check": None if problem == "standing" else gait,
        "iterations": 1000, "max_iter": 4000, "stages": {}, "wall_time_s": wall,
        "s_per_iteration": wall / 1000, "linear_solver_s": 0.8 * wall, "evaluations_s": 1.0,
        "overhead_s": 0.1, "ipopt_other_s": 0.1, "objective": 6.7,
        "constraint_violation": 1e-9, "peak_rss_MiB": 450.0,
    }  # fmt: skip


def _group(seed: int, wall_s: float) -> dict:
    return {"solver": "ipopt-mumps", "seed": seed, "jobs": 2, "wall_s": wall_s,
            "blas_threads": 1, "capped": False}  # fmt: skip


def test_a_group_passes_only_if_every_solve_converged_and_every_gait_passes():
    good = [_row("standing", 10, 0), _row("straight", 0, 0), _row("curved", 0, 0)]
    assert solve_times.group_passes(good)
    assert not solve_times.group_passes([*good[:2], _row("curved", 0, 0, gait="stance 82 %")])
    assert not solve_times.group_passes([*good[1:], _row("standing", 10, 0, success=False)])
    assert not solve_times.group_passes([])
    # a running row without a gait check (a stopped run) does not pass either
    assert not solve_times.group_passes([*good[:2], _row("curved", 0, 0, gait=None)])


def test_seed_summary_counts_passing_groups_and_takes_medians_of_their_wall_clocks():
    rows = [
        _row("straight", 0, 0), _row("curved", 0, 0),  # passes, 6 min
        _row("straight", 1, 1, gait="right stance 82 %"), _row("curved", 1, 1),  # fails, 9 min
        _row("straight", 2, 2), _row("curved", 2, 2),  # passes, 10 min
    ]  # fmt: skip
    groups = [_group(0, 360.0), _group(1, 540.0), _group(2, 600.0)]
    text = solve_times.seeds_markdown(rows, groups)
    assert "2 of 3 groups pass" in text
    # all groups: 6, 9, 10 min; the passing ones: 6 and 10 min
    assert "group wall clock: median 9.0 min, range 6.0–10.0 min" in text
    assert "passing groups: median 8.0 min" in text
    seed_lines = [line for line in text.splitlines() if line.startswith("| 1 |")]
    assert len(seed_lines) == 1 and "**gait fails**: right stance 82 %" in seed_lines[0]
    assert seed_lines[0].endswith("| 9.0 | no |")
    assert "* seed 2: ipopt-mumps: **10.0 min wall clock** for 2 problems" in text


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--seeds", "0,x"], "--seeds: expected comma-separated integers"),
        (["--seeds", "0,-1"], "--seeds: expected distinct integers >= 0"),
        (["--seeds", "1,1"], "--seeds: expected distinct integers >= 0"),
        (["--seeds", "0,1", "--seed", "2"], "--seed and --seeds exclude each other"),
        (["--seeds", "0,1", "--scaling", "25"], "--seeds does not apply to --scaling"),
    ],
)
def test_bad_seeds_are_rejected_by_name(argv, message, capsys, monkeypatch):
    def no_solve(*args, **kwargs):
        raise AssertionError("rejected arguments must not start a solve")

    for name in ("run_subprocess", "run_concurrently", "_write"):
        monkeypatch.setattr(solve_times, name, no_solve)
    with pytest.raises(SystemExit):
        solve_times.main(argv)
    assert message in capsys.readouterr().err


def test_capped_backends_are_extrapolated_at_the_first_seeds_iteration_counts():
    rows = [_row("straight", 0, 0, wall=500.0), {**_row("straight", 1, 1), "iterations": 2000}]
    capped = {**_row("straight", 0, 0, success=False, wall=30.0), "solver": "ipopt",
              "iterations": 3, "max_iter": 3, "s_per_iteration": 10.0}  # fmt: skip
    groups = [_group(0, 500.0), _group(1, 700.0),
              {**_group(0, 30.0), "solver": "ipopt", "jobs": 1, "capped": True}]  # fmt: skip
    text = solve_times.seeds_markdown([*rows, capped], groups)
    # 10 s/iteration at ipopt-mumps's 1000 iterations of seed 0: ~167 min
    assert (
        "* seed 0: ipopt: 0.5 min for 1 problems (iteration-capped; at ipopt-mumps's "
        "iteration counts: ~167 min for straight)" in text
    )
    assert "**ipopt**" not in text  # no per-seed summary for a capped backend


def test_seeds_run_one_group_per_seed_and_keep_each_finished_group(monkeypatch):
    """main() with --seeds: one group per seed (standing keeps its own seed), a capped
    backend runs the first seed only, and the results are written after every group."""
    groups, writes = [], []

    def fake_concurrently(specs, jobs, timeout_s=None):
        groups.append([(s["solver"], s["name"], s["seed"]) for s in specs])
        rows = [_row(s["name"], s["seed"], 0) for s in specs]
        return [{k: v for k, v in r.items() if k != "group_seed"} for r in rows], 60.0

    def fake_subprocess(spec, timeout_s=None, env=None):
        groups.append([(spec["solver"], spec["name"], spec["seed"])])
        row = {**_row(spec["name"], spec["seed"], 0, success=False), "solver": spec["solver"]}
        return {k: v for k, v in row.items() if k != "group_seed"}

    monkeypatch.setattr(solve_times, "run_concurrently", fake_concurrently)
    monkeypatch.setattr(solve_times, "run_subprocess", fake_subprocess)
    monkeypatch.setattr(
        solve_times, "_write", lambda tag, title, rows, table, extra=None: writes.append(
            (title, [dict(r) for r in rows], table))
    )  # fmt: skip
    solve_times.main(
        ["--solvers", "ipopt-mumps,ipopt", "--iteration-cap", "ipopt=3", "--jobs", "2",
         "--problems", "standing,straight", "--seeds", "3,5"]
    )  # fmt: skip
    standing = solve_times.SEEDS["standing"]
    assert groups == [
        [("ipopt-mumps", "standing", standing), ("ipopt-mumps", "straight", 3)],
        [("ipopt-mumps", "standing", standing), ("ipopt-mumps", "straight", 5)],
        [("ipopt", "standing", standing)],  # capped, run one at a time: seed 3 only
        [("ipopt", "straight", 3)],
    ]
    assert [w[0].endswith("(partial)") for w in writes] == [True, True, True, False]
    assert [len(w[1]) for w in writes] == [2, 4, 6, 6]
    final_rows, table = writes[-1][1], writes[-1][2]
    assert [r["group_seed"] for r in final_rows] == [3, 3, 5, 5, 3, 3]
    assert "2 of 2 groups pass" in table


def _capture_specs(monkeypatch) -> list[dict]:
    """Make ``solve_times.main`` record each solve's ``run_one`` arguments in the returned
    list (answering with a passing row) instead of solving, and write nothing."""
    seen: list[dict] = []

    def fake_subprocess(spec, timeout_s=None, env=None):
        seen.append(dict(spec))
        return {**_row(spec["name"], spec["seed"], 0), "solver": spec["solver"]}

    monkeypatch.setattr(solve_times, "run_subprocess", fake_subprocess)
    monkeypatch.setattr(solve_times, "_write", lambda *a, **k: None)
    return seen


def test_impulse_bands_reach_the_band_problems_only(monkeypatch, capsys):
    """``--impulse-band`` / ``--foot-impulse-band LO,HI`` set ``run_one``'s bands of the
    problems the bands apply to (``--band-problems``, default straight running); a bad
    band is rejected by name."""
    seen = _capture_specs(monkeypatch)
    solve_times.main(
        ["--solvers", "ipopt-mumps", "--problems", "standing,straight,curved",
         "--impulse-band", "0.98,1.02", "--foot-impulse-band", "0.4,0.6"]
    )  # fmt: skip
    by_name = {s["name"]: s for s in seen}
    assert by_name["straight"]["impulse_band"] == [0.98, 1.02]
    assert by_name["straight"]["foot_impulse_band"] == [0.4, 0.6]
    for name in ("standing", "curved"):
        assert "impulse_band" not in by_name[name] and "foot_impulse_band" not in by_name[name]
    seen.clear()
    solve_times.main(
        ["--solvers", "ipopt-mumps", "--problems", "straight,curved", "--band-problems",
         "straight,curved", "--impulse-band", "0.98,1.02"]
    )  # fmt: skip
    assert [s["impulse_band"] for s in seen] == [[0.98, 1.02], [0.98, 1.02]]
    with pytest.raises(SystemExit):
        solve_times.main(["--problems", "straight", "--impulse-band", "1.02,0.98"])
    assert "--impulse-band" in capsys.readouterr().err
