"""Random starts in parallel against one at a time: ``runmad run|curve --init random
--starts 2`` against ``--starts 1``, per seed, wall time to an accepted gait.

Usage::

    # straight running (N = 50, the half cycle of runmad run), seeds 0-7, each seed with
    # --starts 1 and then --starts 2, one command at a time; then curved running (N = 20,
    # two seeds per run, at most 1500 exact iterations per start)
    python benchmarks/parallel_starts.py --seeds 0-7 --problems run --tag parallel_starts
    python benchmarks/parallel_starts.py --seeds 0-7 --problems curve --curve-nodes 20 \
        --curve-options "--random-attempts 2 --max-iter 1500" --tag parallel_starts --resume
    # add the rows an interrupted run did not reach, and run failed commands again
    python benchmarks/parallel_starts.py ... --resume

Every row is one real command line (``python -m runmad_drake.cli …``, its default route:
``--random-attempts`` 4, policy ``first``, no figures or animation), timed from start to
exit, so the wall time holds what a user waits for: the process, the model, the Dask
cluster (``--starts 2``), every seed tried. ``--starts 1`` solves the seeds ``s, s + 1, …``
one after another until one is accepted; ``--starts 2`` solves them two at a time, one
worker process per core, and stops the other start when one is accepted. The verdict is
the one of ``runmad run`` (``summary.json``'s ``acceptance``). Commands run one at a
time, the two forms of a seed next to each other, so that both see the same machine.
Writes ``benchmarks/results/<tag>.md`` and ``.json`` after every command (atomic).
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from statistics import median

sys.path.insert(0, str(Path(__file__).resolve().parent))
import solve_times  # noqa: E402
from symmetry import _seeds  # noqa: E402

PROBLEMS = ("run", "curve")
#: The bundled curved trial's circle and speed, ‖(2.705, 0.388)‖ m/s (the paper's problem).
CURVE_ARGS = ("--radius", "3.734", "--speed", "2.733")


def _problems(text: str) -> list[str]:
    names = [t for t in text.split(",") if t]
    if not names or set(names) - set(PROBLEMS):
        raise argparse.ArgumentTypeError(f"--problems: a comma list of {PROBLEMS}, got {text!r}")
    return names


def command(problem: str, seed: int, starts: int, out: Path, args) -> list[str]:
    """The command line of one row."""
    cmd = [sys.executable, "-m", "runmad_drake.cli", problem, "--init", "random"]
    cmd += ["--seed", str(seed), "--starts", str(starts), "--out", str(out)]
    cmd += ["--quiet", "--no-figures", "--no-animation"]
    if problem == "curve":
        cmd += [*CURVE_ARGS, *shlex.split(args.curve_options)]
    return [*cmd, "--nodes", str(_nodes(problem, args))]


def _nodes(problem: str, args) -> int:
    return args.curve_nodes if problem == "curve" else args.run_nodes


def _options(problem: str, args) -> str:
    return args.curve_options if problem == "curve" else ""


def run_row(problem: str, seed: int, starts: int, args) -> dict:
    """Run one command; its wall time and what its ``summary.json`` says."""
    with tempfile.TemporaryDirectory(prefix="runmad_starts_") as tmp:
        out = Path(tmp) / "out"
        cmd = command(problem, seed, starts, out, args)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        row = {
            "problem": problem, "nodes": _nodes(problem, args), "seed": seed, "starts": starts,
            "wall_s": wall, "options": _options(problem, args),
            "returncode": proc.returncode, "command": " ".join(cmd[1:]),
        }  # fmt: skip
        summary_path = out / "summary.json"
        if not summary_path.is_file():
            row["error"] = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
            return row
        s = json.loads(summary_path.read_text())
    acc = s.get("acceptance") or {}
    rs = s.get("random_start") or {}
    attempts = rs.get("attempts") or []
    row.update(
        accepted=bool(acc.get("accepted")),
        status=s.get("status"),
        iterations=s.get("iterations"),
        objective=s.get("objective"),
        kept_seed=rs.get("seed"),
        starts_tried=[
            {k: a.get(k) for k in ("seed", "accepted", "iterations", "wall_time_s", "objective",
                                   "status", "rejected_because")}
            for a in attempts
        ],
        failures=s.get("check_failures"),
    )  # fmt: skip
    return row


def _cell(r: dict | None) -> str:
    if r is None:
        return "—"
    if "accepted" not in r:
        return f"failed (exit {r['returncode']}), {r['wall_s']:.0f} s"
    tried = r["starts_tried"]
    marks = {True: "✓", False: "✗"}
    seeds = ", ".join(
        f"{a['seed']}" + (" stopped" if a.get("status") == "stopped" else marks[a["accepted"]])
        for a in tried
    )
    verdict = "**accepted**" if r["accepted"] else "rejected"
    obj = f", J = {r['objective']:.2f}" if r.get("objective") is not None else ""
    return f"{r['wall_s']:.0f} s, {verdict}{obj} (seeds {seeds})"


def _config(r: dict) -> tuple[str, int, str]:
    """What a row measured apart from its seed and form: problem, N, further options."""
    return (r["problem"], r["nodes"], r.get("options", ""))


def markdown(rows: list[dict], args) -> str:
    """Per configuration (problem, N, options): the per-seed table and the summary per form.
    The wall time is the command's, to its end: to the accepted gait, or to giving up."""
    by = {(*_config(r), r["seed"], r["starts"]): r for r in rows}
    out = []
    for config in dict.fromkeys(_config(r) for r in rows):
        problem, nodes, options = config
        out += [
            f"## runmad {problem} --init random{' ' + options if options else ''} (N = {nodes})",
            "",
            "| seed | --starts 1 | --starts 2 |",
            "|---|---|---|",
        ]
        seeds = sorted({r["seed"] for r in rows if _config(r) == config})
        for seed in seeds:
            out.append(
                f"| {seed} | {_cell(by.get((*config, seed, 1)))} | "
                f"{_cell(by.get((*config, seed, 2)))} |"
            )
        out += ["", "| form | runs | accepted | median wall [s] | range [s] | "
                "median wall of the accepted [s] |", "|---|---|---|---|---|---|"]  # fmt: skip
        for starts in (1, 2):
            rs = [by[(*config, s, starts)] for s in seeds if (*config, s, starts) in by]
            if not rs:
                continue
            walls = [r["wall_s"] for r in rs]
            good = [r["wall_s"] for r in rs if r.get("accepted")]
            out.append(
                f"| --starts {starts} | {len(rs)} | {len(good)} of {len(rs)} | "
                f"{median(walls):.0f} | {min(walls):.0f}–{max(walls):.0f} | "
                f"{f'{median(good):.0f}' if good else '–'} |"
            )
        out.append("")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Run the rows (one command at a time) and write the tables; returns 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=_seeds, default=_seeds("0-7"))
    ap.add_argument("--problems", type=_problems, default=list(PROBLEMS))
    ap.add_argument("--run-nodes", type=int, default=50)
    ap.add_argument("--curve-nodes", type=int, default=50)
    ap.add_argument(
        "--curve-options",
        default="",
        help="further options of every runmad curve command, e.g. '--random-attempts 2 "
        "--max-iter 1500' (a curved random start can run 5000 exact iterations)",
    )
    ap.add_argument("--tag", default="parallel_starts")
    ap.add_argument("--resume", action="store_true", help="keep the rows of an earlier run")
    args = ap.parse_args(argv)
    path = solve_times.RESULTS / f"{args.tag}.json"
    rows = json.loads(path.read_text())["rows"] if args.resume and path.is_file() else []
    rows = [r for r in rows if "error" not in r]  # a command that failed runs again
    for r in rows:
        r.setdefault("options", "")
    done = {(*_config(r), r["seed"], r["starts"]) for r in rows}
    title = "Random starts in parallel (--starts 2) against one at a time (--starts 1)"
    for seed in args.seeds:
        for problem in args.problems:
            for starts in (1, 2):
                config = (problem, _nodes(problem, args), _options(problem, args))
                if (*config, seed, starts) in done:
                    continue
                row = run_row(problem, seed, starts, args)
                keys = ("problem", "seed", "starts", "wall_s", "accepted", "kept_seed")
                print(json.dumps({k: row.get(k) for k in keys}), flush=True)
                rows.append(row)
                solve_times._write(args.tag, title, rows, markdown(rows, args))
    return 0


if __name__ == "__main__":
    sys.exit(main())
