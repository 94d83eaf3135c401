"""Throughput of ``runmad sweep`` on this machine: the same 4-task study with 1 worker and
with 2 (a local Dask cluster, one single-threaded worker process each), and the peak
memory of each worker process.

Usage::

    python benchmarks/study_throughput.py [--nodes 20] [--max-iter 300] [--tag study_throughput]

The study: ``runmad run`` at four speeds (3.8–4.1 m/s) from the checked-in N = 10 result,
``--nodes`` intervals, at most ``--max-iter`` iterations, no figures. Each configuration
solves into a fresh study folder; the 1-worker run comes first. Writes
``benchmarks/results/<tag>.md`` (atomic).
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import solve_times  # noqa: E402

from runmad_drake.cli.spec import load_study  # noqa: E402
from runmad_drake.cli.sweep import run_study  # noqa: E402
from runmad_drake.io.atomic import atomic_write_text  # noqa: E402
from runmad_drake.study.cluster import open_client  # noqa: E402

GOLDEN = Path(__file__).resolve().parents[1] / "tests" / "data" / "straight_N10.npz"
SPEEDS = (3.8, 3.9, 4.0, 4.1)


def _peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def spec_text(nodes: int, max_iter: int) -> str:
    """The 4-task study file."""
    return f"""[study]
command = "run"
out = "study"

[options]
nodes = {nodes}
init = "{GOLDEN}"
max-iter = {max_iter}
no-figures = true
no-animation = true

[grid]
speed = {list(SPEEDS)}
"""


def measure(workers: int, nodes: int, max_iter: int) -> dict:
    """One configuration: wall time of the whole study and each worker's peak RSS."""
    with tempfile.TemporaryDirectory(prefix="runmad_throughput_") as tmp:
        spec = Path(tmp) / "study.toml"
        spec.write_text(spec_text(nodes, max_iter))
        study = load_study(spec)
        with open_client(workers) as client:
            client.wait_for_workers(workers)
            t0 = time.perf_counter()
            rows = run_study(study, client, say=lambda line: print(line, flush=True))
            wall = time.perf_counter() - t0
            peaks = sorted(client.run(_peak_rss_mib).values())
    return {
        "workers": workers,
        "wall_s": wall,
        "tasks": len(rows),
        "iterations": [rows[t.id].get("iterations") for t in study.tasks],
        "solve_s": [rows[t.id].get("wall_time_s") for t in study.tasks],
        "statuses": [rows[t.id].get("status") for t in study.tasks],
        "peak_rss_MiB_per_worker": peaks,
    }


def main(argv: list[str] | None = None) -> int:
    """Run both configurations and write the table; returns 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=20)
    ap.add_argument("--max-iter", type=int, default=300)
    ap.add_argument("--tag", default="study_throughput")
    args = ap.parse_args(argv)
    runs = [measure(w, args.nodes, args.max_iter) for w in (1, 2)]
    one, two = runs
    lines = [
        "| workers | study wall time [s] | tasks | iterations per task | solve time per task [s] "
        "| peak RSS per worker [MiB] |",
        "|---|---|---|---|---|---|",
    ]
    for r in runs:
        lines.append(
            f"| {r['workers']} | {r['wall_s']:.1f} | {r['tasks']} | "
            f"{', '.join(str(i) for i in r['iterations'])} | "
            f"{', '.join(f'{s:.1f}' for s in r['solve_s'])} | "
            f"{', '.join(f'{m:.0f}' for m in r['peak_rss_MiB_per_worker'])} |"
        )
    speedup = one["wall_s"] / two["wall_s"]
    lines += ["", f"Throughput with 2 workers: **{speedup:.2f}×** that of 1 (goal ≥ 1.8×)."]
    meta = solve_times._meta()
    body = "\n".join(lines) + "\n"
    title = f"# runmad sweep: a 4-task study with 1 and 2 workers (N = {args.nodes})"
    md = f"{title}\n\n{json.dumps(meta)}\n\n{body}"
    solve_times.RESULTS.mkdir(exist_ok=True)
    atomic_write_text(solve_times.RESULTS / f"{args.tag}.md", md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
