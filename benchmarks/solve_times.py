"""Solve times of the paper's three problems from random initial guesses.

Usage::

    python benchmarks/solve_times.py [--nodes 50] [--solvers ipopt-mumps,ipopt] \
        [--problems standing,straight,curved] [--max-iter 5000] [--seed 0]

Writes ``benchmarks/results/solve_times.md`` (a Markdown table; atomic write) and
``benchmarks/results/solve_times.json``: per problem and backend the wall time, iterations,
s/iteration, the split of the time into function/Jacobian evaluations and the rest
(IPOPT's linear algebra and Python overhead), final objective, constraint violation and
peak memory (RSS) of the process.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def build(name: str, model, dyn, nodes: int):
    """The problem ``name`` at ``nodes`` intervals."""
    from runmad_drake.data.tracking import load_bundled

    if name == "standing":
        from runmad_drake.problems.standing import build_standing

        return build_standing(model, dyn)
    if name == "straight":
        from runmad_drake.problems.running import RunningSettings, build_running

        return build_running(
            model, dyn, load_bundled("straight"), RunningSettings(n_intervals=nodes)
        )
    if name == "curved":
        from runmad_drake.problems import curved

        settings = curved.CurvedSettings(n_intervals=nodes)
        data = curved.tracking_data_for(settings)
        return curved.build_curved(model, dyn, data, settings)
    raise ValueError(f"unknown problem {name!r}")


def run_one(name: str, solver: str, model, dyn, nodes: int, seed: int, max_iter: int) -> dict:
    """Solve one problem with one backend and return the measurements."""
    from runmad_drake.pipeline import JobSettings, solve_problem

    problem = build(name, model, dyn, nodes)
    t0 = time.perf_counter()
    result, sr = solve_problem(
        problem, JobSettings(solver=solver, seed=seed, max_iter=max_iter, progress=False)
    )
    wall = time.perf_counter() - t0
    details = sr.details or {}
    eval_time = details.get("evaluation_time_s", details.get("jacobian_time_s"))
    return {
        "problem": name,
        "solver": solver,
        "nodes": 1 if name == "standing" else nodes,
        "status": sr.status,
        "success": bool(sr.success),
        "iterations": int(sr.iterations),
        "wall_time_s": wall,
        "s_per_iteration": wall / max(1, sr.iterations),
        "evaluation_time_s": eval_time,
        "objective": float(sr.objective),
        "constraint_violation": float(sr.constraint_violation),
        "peak_rss_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def markdown(rows: list[dict]) -> str:
    """The table of ``rows`` as Markdown."""
    head = (
        "| problem | N | backend | status | iterations | wall time [s] | s/iteration | "
        "evaluations [s] | objective | max violation | peak RSS [MiB] |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        ev = r["evaluation_time_s"]
        lines.append(
            f"| {r['problem']} | {r['nodes']} | {r['solver']} | {r['status']} | "
            f"{r['iterations']} | {r['wall_time_s']:.1f} | {r['s_per_iteration']:.3f} | "
            f"{'' if ev is None else f'{ev:.1f}'} | {r['objective']:.6g} | "
            f"{r['constraint_violation']:.1e} | {r['peak_rss_MiB']:.0f} |"
        )
    total = sum(r["wall_time_s"] for r in rows if r["solver"] == rows[0]["solver"])
    foot = f"\nTotal ({rows[0]['solver']}): {total / 60:.1f} min. Paper: 77 min for all three.\n"
    return head + "\n".join(lines) + "\n" + foot


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=50)
    ap.add_argument("--solvers", default="ipopt-mumps")
    ap.add_argument("--problems", default="standing,straight,curved")
    ap.add_argument("--max-iter", type=int, default=5000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tag", default="solve_times")
    args = ap.parse_args(argv)
    from runmad_drake.dynamics.residual import RunmadDynamics
    from runmad_drake.io.atomic import atomic_write_text
    from runmad_drake.model import load_runmad

    model = load_runmad()
    dyn = RunmadDynamics(model)
    rows = []
    for solver in args.solvers.split(","):
        for name in args.problems.split(","):
            row = run_one(name, solver, model, dyn, args.nodes, args.seed, args.max_iter)
            rows.append(row)
            print(json.dumps(row), flush=True)
    RESULTS.mkdir(exist_ok=True)
    meta = {
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "cpus": __import__("os").cpu_count(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "load_average_at_end": list(np.round(__import__("os").getloadavg(), 2)),
    }
    atomic_write_text(
        RESULTS / f"{args.tag}.json", json.dumps({"meta": meta, "rows": rows}, indent=1)
    )
    md = f"# {args.tag}\n\n{json.dumps(meta)}\n\n" + markdown(rows)
    atomic_write_text(RESULTS / f"{args.tag}.md", md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
