"""Straight running as a symmetric half cycle against the whole cycle, on the same starts.

Usage::

    # random guesses (seeds 0-15), the data and the standing start, both forms, two solves
    # at a time with one BLAS thread each; then s/iteration at N = 50 and 100
    python benchmarks/symmetry.py --seeds 0-15 --starts random,data,standing \
        --forms half,full --jobs 2 --scaling 50,100 --tag symmetry_n50
    # add rows to an earlier run (skips the (form, start, seed) it holds)
    python benchmarks/symmetry.py ... --resume

Every solve is one ``benchmarks/solve_times.py --one`` subprocess (the package's staged
pipeline, as ``runmad run``: the impulse bands of ``runmad run``, a soft first stage from
random and standing starts), judged by the acceptance check of ``runmad run``, with its
tracking quality (angle RMS [deg], GRF RMS [% BW], samples within ±1 SD). ``N`` is the
cycle's resolution: the half cycle solves ``N / 2`` intervals over ``T / 2``. ``--scaling``
measures s/iteration from the data guess (40 iterations, one solve at a time). Writes
``benchmarks/results/<tag>.md`` and ``.json`` after every solve (atomic writes).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path
from statistics import median

sys.path.insert(0, str(Path(__file__).resolve().parent))
import solve_times  # noqa: E402
from distributed import as_completed  # noqa: E402

from runmad_drake.study.cluster import open_client  # noqa: E402
from runmad_drake.transcription.constraints import (  # noqa: E402
    RECOMMENDED_FOOT_IMPULSE_BAND,
    RECOMMENDED_IMPULSE_BAND,
)

FORMS = ("half", "full")
STARTS = ("random", "data", "standing")


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def spec(form: str, start: str, seed: int, args, warm: str | None = None) -> dict:
    """The ``solve_times.run_one`` arguments of one solve."""
    out = {
        "name": "straight", "solver": "ipopt-mumps", "nodes": args.nodes, "seed": seed,
        "max_iter": args.max_iter, "init": "data" if start == "standing" else start,
        "coarse_nodes": None, "staged": True, "symmetry": form,
        "impulse_band": list(RECOMMENDED_IMPULSE_BAND),
        "foot_impulse_band": list(RECOMMENDED_FOOT_IMPULSE_BAND),
        "stage_wall_limit_s": args.stage_wall_limit,
        "duration_bounds": args.duration_bounds,
    }  # fmt: skip
    if warm is not None:
        out.update(warm_start=warm, start_label="standing")
    return out


def _key(row: dict) -> tuple:
    return (row.get("symmetry"), row.get("start"), row.get("seed"))


def _mean(values) -> float | None:
    values = [v for v in values if v is not None]
    return sum(values) / len(values) if values else None


def _quality(row: dict) -> tuple[str, str, str, str]:
    q = row.get("tracking") or {}
    ang = _mean((q.get("angles_rms_deg") or {}).values())
    grf = _mean((q.get("grf_rms_percent_bw") or {}).values())

    def pct(v):
        return "" if v is None else f"{100 * v:.0f} %"

    return (
        "" if ang is None else f"{ang:.2f}",
        "" if grf is None else f"{grf:.1f}",
        pct(q.get("angles_within_1sd")),
        pct(q.get("grf_within_1sd")),
    )


def markdown(rows: list[dict]) -> str:
    """The table of every solve and the summary per form and start."""
    head = (
        "| start | seed | form | status | accepted | iterations | wall time [s] | "
        "s/iteration | objective | angle RMS [deg] | GRF RMS [% BW] | angles within 1 SD | "
        "GRFs within 1 SD | why rejected |\n" + "|---" * 14 + "|\n"
    )
    lines = []
    fmt = solve_times._fmt
    order = sorted(rows, key=lambda r: (STARTS.index(r["start"]), r["seed"] or 0,
                                        FORMS.index(r["symmetry"])))  # fmt: skip
    for r in order:
        ok = r.get("gait_check") == "pass"
        a, g, wa, wg = _quality(r)
        why = "" if ok else (r.get("gait_check") or r["status"])
        lines.append(
            f"| {r['start']} | {'' if r['start'] != 'random' else r['seed']} | {r['symmetry']} "
            f"| {r['status']} | {'yes' if ok else 'no'} | {r['iterations'] or ''} | "
            f"{fmt(r['wall_time_s'])} | {fmt(r['s_per_iteration'], '.3f')} "
            f"| {fmt(r['objective'], '.4g')} | {a} | {g} | {wa} | {wg} | {why} |"
        )
    out = [head + "\n".join(lines)]
    summary = ["", "| start | form | solves | accepted | median wall time [s] | "
               "median s/iteration |", "|---|---|---|---|---|---|"]  # fmt: skip
    for start in STARTS:
        for form in FORMS:
            sel = [r for r in rows if r["start"] == start and r["symmetry"] == form]
            if not sel:
                continue
            acc = sum(r.get("gait_check") == "pass" for r in sel)
            walls = [r["wall_time_s"] for r in sel if r["wall_time_s"] is not None]
            spi = [r["s_per_iteration"] for r in sel if r["s_per_iteration"] is not None]
            summary.append(
                f"| {start} | {form} | {len(sel)} | {acc} of {len(sel)} | "
                f"{solve_times._fmt(median(walls) if walls else None)} | "
                f"{solve_times._fmt(median(spi) if spi else None, '.3f')} |"
            )
    out.append("\n".join(summary))
    return "\n".join(out) + "\n"


def scaling_markdown(rows: list[dict]) -> str:
    """s/iteration of both forms against the cycle's N."""
    lines = [
        "| N (cycle) | form | intervals solved | iterations | s/iteration | "
        "linear solver [s/it] | peak RSS [MiB] |",
        "|---" * 7 + "|",
    ]
    for r in sorted(rows, key=lambda r: (r["nodes"], FORMS.index(r["symmetry"]))):
        it = max(1, r["iterations"] or 1)
        ls = r.get("linear_solver_s")
        lines.append(
            f"| {r['nodes']} | {r['symmetry']} | "
            f"{r['nodes'] // 2 if r['symmetry'] == 'half' else r['nodes']} | {r['iterations']} "
            f"| {r['s_per_iteration']:.3f} | {'' if ls is None else f'{ls / it:.3f}'} "
            f"| {r['peak_rss_MiB']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-15", help="random seeds, e.g. 0-15 or 0,3,5")
    ap.add_argument("--starts", default="random,data,standing")
    ap.add_argument("--forms", default="half,full")
    ap.add_argument(
        "--full-seeds", default=None, help="random seeds of the full cycle (default: --seeds)"
    )
    ap.add_argument("--nodes", type=int, default=50, help="the cycle's N (even)")
    ap.add_argument("--max-iter", type=int, default=4000)
    ap.add_argument("--stage-wall-limit", type=float, default=900.0, metavar="S")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument(
        "--duration-bounds",
        choices=("auto", "paper"),
        default="auto",
        help="bounds of the cycle duration: auto (as `runmad run`: the data's cycle "
        "75-125 %%) or paper (0.2-2 s)",
    )
    ap.add_argument("--scaling", default=None, metavar="N,N", help="s/iteration at these N")
    ap.add_argument("--scaling-iterations", type=int, default=40)
    ap.add_argument("--tag", default="symmetry_n50")
    ap.add_argument("--resume", action="store_true", help="keep the rows of an earlier run")
    args = ap.parse_args(argv)
    forms = [f for f in args.forms.split(",") if f]
    starts = [s for s in args.starts.split(",") if s]
    bad = [f for f in forms if f not in FORMS] + [s for s in starts if s not in STARTS]
    if bad:
        ap.error(f"unknown form or start {bad}: forms {FORMS}, starts {STARTS}")
    if args.nodes % 2:
        ap.error(f"--nodes must be even (the half cycle solves N / 2), got {args.nodes}")
    path = solve_times.RESULTS / f"{args.tag}.json"
    old = json.loads(path.read_text()) if args.resume and path.exists() else {}
    rows: list[dict] = list(old.get("rows", []))
    scaling: list[dict] = list(old.get("scaling", []))
    done = {_key(r) for r in rows}
    title = f"Straight running: the symmetric half cycle against the whole cycle, N = {args.nodes}"

    def write() -> None:
        table = markdown(rows) if rows else ""
        if scaling:
            table += "\n" + scaling_markdown(scaling)
        solve_times._write(args.tag, title, rows, table, {"scaling": scaling})

    env = dict(os.environ)
    for key in solve_times._THREAD_VARIABLES:
        env.setdefault(key, str(solve_times._threads(args.jobs)))
    with tempfile.TemporaryDirectory(prefix="runmad_symmetry_") as tmp:
        todo: list[tuple[tuple, dict]] = []
        warm = None
        if "standing" in starts:
            warm = os.path.join(tmp, "standing.npz")
            standing = {"name": "standing", "solver": "ipopt-mumps", "nodes": 1,
                        "seed": solve_times.SEEDS["standing"], "max_iter": args.max_iter,
                        "save_to": warm}  # fmt: skip
            solve_times.run_subprocess(standing, env=env)
        for start in starts:
            seeds = _seeds(args.seeds) if start == "random" else [None]
            full_seeds = set(_seeds(args.full_seeds)) if args.full_seeds else set(seeds)
            for seed in seeds:
                for form in forms:
                    key = (form, start, seed)
                    skip = form == "full" and start == "random" and seed not in full_seeds
                    if key not in done and not skip:
                        s = spec(form, start, 0 if seed is None else seed, args,
                                 warm if start == "standing" else None)  # fmt: skip
                        todo.append((key, s))

        def one(item):
            key, s = item
            row = solve_times.run_subprocess(s, env=env)
            row["symmetry"], row["start"], row["seed"] = key
            return row

        with open_client(args.jobs, worker_env=solve_times.worker_path()) as client:
            futures = [client.submit(one, item, pure=False) for item in todo]
            for future in as_completed(futures):
                row = future.result()
                rows.append(row)
                print(json.dumps(row), flush=True)
                write()
    if args.scaling:
        one_thread = {**os.environ, **dict.fromkeys(solve_times._THREAD_VARIABLES, "1")}
        for n in (int(v) for v in args.scaling.split(",")):
            for form in forms:
                row = solve_times.run_subprocess(
                    {"name": "straight", "solver": "ipopt-mumps", "nodes": n, "seed": 0,
                     "max_iter": args.scaling_iterations, "init": "data", "staged": False,
                     "symmetry": form}, env=one_thread,
                )  # fmt: skip
                scaling = [r for r in scaling if (r["nodes"], r["symmetry"]) != (n, form)]
                scaling.append(row)
                write()
    write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
