"""Benchmark of one IPOPT iteration's function evaluations in the ``ipopt-mumps`` backend
at N = 50, this checkout against an earlier commit, with a bit-for-bit check.

An *iteration-like* evaluation is what IPOPT asks for per iteration in the benchmark's
solves: one ``AssembledNLP.evaluate`` (f, ∇f, g, Jacobian) and two ``evaluate_values``
(line-search trial points). Each version runs in its own worker process (the earlier
commit from a temporary ``git worktree``), builds the problem and evaluates it at the same
random points within the bounds (fixed seed); rounds alternate between the versions so
that load on this shared 2-core machine hits both alike. Reported: the minimum and the
median over the repeats [ms], and whether both versions return the same f, ∇f, g and
Jacobian values to the last bit (a SHA-256 of their bytes).

Problems: ``straight`` (the exact problem with the benchmark's impulse bands 0.98–1.02 BW
and 0.4–0.6 BW per foot), ``straight-soft`` (its soft first stage: the joint rows as a
penalty of weight 100) and ``curved``.

Run ``python benchmarks/bench_evaluation.py --baseline <commit> [--problems straight,curved]
[--rounds 3] [--repeats 7] [--tag NAME]``; prints a table and writes
``benchmarks/results/evaluation[_NAME].md`` (atomically).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path(__file__).resolve().parent / "results"
PROBLEMS = ("straight", "straight-soft", "curved")
#: The benchmark's impulse bands for straight running [BW] (README command).
IMPULSE_BAND = (0.98, 1.02)
FOOT_IMPULSE_BAND = (0.4, 0.6)
#: Soft first stage of straight running (``problems.running.SOFT_START_WEIGHT``/``_ROWS``).
SOFT_WEIGHT, SOFT_ROWS = 100.0, "joints"


def _worker(problem: str, nodes: int, points: int, repeats: int) -> dict:
    """Build ``problem`` with the package found on ``sys.path`` and time it (runs in the
    worker process)."""
    import numpy as np

    sys.path.insert(0, str(Path(os.environ["RUNMAD_BENCH_ROOT"]) / "benchmarks"))
    import solve_times

    from runmad_drake.dynamics.residual import RunmadDynamics
    from runmad_drake.model import load_runmad

    try:
        from runmad_drake.solvers.nlp import AssembledNLP
    except ImportError:  # a baseline commit from before the solvers.nlp module
        from runmad_drake.solvers.ipopt_mumps import AssembledNLP
    try:
        from runmad_drake.solvers.allocator import retain_freed_memory

        retain_freed_memory()  # as the solves do (absent in older baseline commits)
    except ImportError:
        pass
    model = load_runmad()
    dyn = RunmadDynamics(model)
    name = "straight" if problem.startswith("straight") else problem
    bands = (IMPULSE_BAND, FOOT_IMPULSE_BAND) if name == "straight" else (None, None)
    prob = solve_times.build(name, model, dyn, nodes, *bands)
    if problem == "straight-soft":
        from runmad_drake.transcription.soft_dynamics import soften_multibody_rows

        soften_multibody_rows(prob, SOFT_WEIGHT, SOFT_ROWS)
    nlp = AssembledNLP(prob.prog)
    rng = np.random.default_rng(0)
    lb, ub = nlp.lbx.copy(), nlp.ubx.copy()
    lb[~np.isfinite(lb)], ub[~np.isfinite(ub)] = -1.0, 1.0
    xs = [lb + (ub - lb) * rng.uniform(0.3, 0.7, lb.size) for _ in range(points)]
    digest = hashlib.sha256()
    for x in xs:  # warm-up (compiles, caches) and the bit-for-bit fingerprint
        f, grad, g, jac = nlp.evaluate(x)
        fv, gv = nlp.evaluate_values(x + 1e-9)
        for a in (f, grad, g, jac, fv, gv):
            digest.update(np.asarray(a, dtype=np.float64).tobytes())
    per_iteration, per_jacobian, per_values = [], [], []
    for r in range(repeats):
        shift = (r + 1) * 1e-8  # new points every repeat: no cache hits
        tj = tv = 0.0
        for x in xs:
            t0 = time.perf_counter()
            nlp.evaluate(x + shift)
            t1 = time.perf_counter()
            nlp.evaluate_values(x + shift + 1e-10)
            nlp.evaluate_values(x + shift + 2e-10)
            t2 = time.perf_counter()
            tj += t1 - t0
            tv += t2 - t1
        per_jacobian.append(1e3 * tj / points)
        per_values.append(1e3 * tv / (2 * points))
        per_iteration.append(1e3 * (tj + tv) / points)
    return {
        "iteration_ms": per_iteration,
        "evaluate_ms": per_jacobian,
        "values_ms": per_values,
        "sha256": digest.hexdigest(),
        "n": int(nlp.n),
        "m": int(nlp.m),
    }


def _run_worker(root: Path, problem: str, nodes: int, points: int, repeats: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root), RUNMAD_BENCH_ROOT=str(root))
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", problem]
    cmd += ["--nodes", str(nodes), "--points", str(points), "--repeats", str(repeats)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"worker for {problem} in {root} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _commit(root: Path, ref: str = "HEAD") -> str:
    return subprocess.run(
        ["git", "-C", str(root), "rev-parse", "--short", ref],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()


def _stats(values: list[float]) -> str:
    import numpy as np

    return f"{min(values):.1f} / {float(np.median(values)):.1f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", help="commit to compare against (default: none)")
    ap.add_argument("--problems", default="straight,straight-soft,curved")
    ap.add_argument("--nodes", type=int, default=50)
    ap.add_argument("--points", type=int, default=10, help="random points per repeat")
    ap.add_argument("--repeats", type=int, default=5, help="repeats per worker")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds of workers")
    ap.add_argument("--tag", default="", help="suffix of the results file")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(_worker(args.worker, args.nodes, args.points, args.repeats)))
        return 0
    problems = [p.strip() for p in args.problems.split(",") if p.strip()]
    for p in problems:
        if p not in PROBLEMS:
            ap.error(f"--problems: unknown problem {p!r} (expected one of {', '.join(PROBLEMS)})")
    for name in ("nodes", "points", "repeats", "rounds"):
        if getattr(args, name) < (2 if name == "nodes" else 1):
            ap.error(f"--{name} must be >= {2 if name == 'nodes' else 1}")
    versions = [("this checkout", ROOT, _commit(ROOT) + ("+" if _dirty() else ""))]
    tmp = None
    if args.baseline:
        tmp = tempfile.mkdtemp(prefix="runmad_bench_baseline_")
        base = Path(tmp) / "tree"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(base), args.baseline],
            check=True,
            capture_output=True,
        )
        versions.insert(0, ("baseline", base, _commit(ROOT, args.baseline)))
    try:
        results: dict[tuple[str, str], list[dict]] = {}
        for rnd in range(args.rounds):
            for problem in problems:
                order = versions if rnd % 2 == 0 else versions[::-1]
                for label, root, _ in order:
                    res = _run_worker(root, problem, args.nodes, args.points, args.repeats)
                    results.setdefault((problem, label), []).append(res)
                    print(
                        f"round {rnd + 1} {problem:14s} {label:14s} iteration "
                        f"{min(res['iteration_ms']):.1f} ms",
                        flush=True,
                    )
    finally:
        if tmp is not None:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                check=False,
                capture_output=True,
            )
    lines = _report(args, problems, versions, results)
    print("\n".join(lines))
    RESULTS.mkdir(exist_ok=True)
    sys.path.insert(0, str(ROOT))
    from runmad_drake.io.atomic import atomic_open

    path = RESULTS / f"evaluation{'_' + args.tag if args.tag else ''}.md"
    with atomic_open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print(f"wrote {path}")
    return 0


def _dirty() -> bool:
    out = subprocess.run(
        ["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
        capture_output=True,
        text=True,
        check=False,
    )
    return bool(out.stdout.strip())


def _report(args, problems, versions, results) -> list[str]:
    meta = {
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "nodes": args.nodes,
        "points": args.points,
        "repeats": args.repeats,
        "rounds": args.rounds,
        "versions": {label: commit for label, _, commit in versions},
        "command": "python benchmarks/bench_evaluation.py " + " ".join(sys.argv[1:]),
    }
    lines = [
        f"# Function evaluations per IPOPT iteration (ipopt-mumps), N = {args.nodes}",
        "",
        json.dumps(meta),
        "",
        "One iteration = 1 `evaluate` (f, ∇f, g, Jacobian) + 2 `evaluate_values`; "
        "min / median over all repeats [ms].",
        "",
        "| problem | version | commit | iteration [ms] | evaluate [ms] | values [ms] | "
        "same bits as baseline |",
        "|---|---|---|---|---|---|---|",
    ]
    for problem in problems:
        base_sha = None
        for label, _, commit in versions:
            runs = results[(problem, label)]
            shas = {r["sha256"] for r in runs}
            sha = shas.pop() if len(shas) == 1 else None
            if label == "baseline":
                base_sha, same = sha, "—"
            elif base_sha is None and len(versions) > 1:
                same = "no"
            else:
                same = "—" if len(versions) == 1 else ("yes" if sha == base_sha else "no")
            it = [v for r in runs for v in r["iteration_ms"]]
            ev = [v for r in runs for v in r["evaluate_ms"]]
            va = [v for r in runs for v in r["values_ms"]]
            lines.append(
                f"| {problem} | {label} | {commit} | {_stats(it)} | {_stats(ev)} | "
                f"{_stats(va)} | {same} |"
            )
    return lines


if __name__ == "__main__":
    sys.exit(main())
