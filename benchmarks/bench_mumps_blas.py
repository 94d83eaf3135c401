"""Benchmark of MUMPS's BLAS (``SolverOptions.mumps_blas``) on IPOPT's own KKT systems.

A random start cannot compare two BLAS builds: their kernels round differently, so the two
solves take different paths after a few iterations and factorise different matrices. This
benchmark gives IPOPT the same linear systems in both runs. It solves, for ``--iterations``
iterations, the equality-constrained least-squares problem

    min 1/2 sum_i w_i (x_i - t_i)^2   s.t.   J x = J x_0,   lbx <= x <= ubx

where ``J`` is straight running's constraint Jacobian at ``x_0`` (N = 50, the benchmark's
impulse bands), ``lbx``/``ubx`` its variable bounds, and ``w``, ``t`` fixed random weights
and targets (seed 0). With the package's IPOPT options (L-BFGS, MUMPS with our ordering,
scaling and pivot tolerance), every iteration factorises the KKT matrix
``[σI + Σ, Jᵀ; J, 0]`` of the real problem's sparsity, with IPOPT's own barrier diagonal
``Σ``. The problem is convex, so both BLAS builds take the same number of iterations along
nearly the same path (the table shows the objective after the last one).

``x_0``: the data guess (default) or a saved straight-running result (``--result``, e.g. a
solution; its bounds then sit near the active set, as in a late exact stage).

Each run is a fresh process (the swap is permanent for a process); the variants alternate,
one run at a time. Reported per run: IPOPT's ``StdAugSystemSolverMultiSolve`` time
(factorisations and solves, the "linear solver" of ``solve_times.py``) and the wall time.

Run ``OPENBLAS_NUM_THREADS=1 python benchmarks/bench_mumps_blas.py [--rounds 3]
[--iterations 30] [--result straight.npz] [--tag NAME]``; prints the table and writes
``benchmarks/results/mumps_blas[_NAME].md`` (atomically).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
VARIANTS = ("casadi", "scipy-openblas")


def _child(variant: str, iterations: int, nodes: int, result: str | None) -> dict:
    """One run (in its own process): build the least-squares problem and solve it."""
    import casadi as ca
    import numpy as np

    from runmad_drake.solvers import SolverOptions
    from runmad_drake.solvers.blas import blas_in_use, use_scipy_openblas

    if variant == "scipy-openblas":
        use_scipy_openblas(1)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import solve_times

    from runmad_drake.dynamics.residual import RunmadDynamics
    from runmad_drake.model import load_runmad
    from runmad_drake.solvers.nlp import AssembledNLP
    from runmad_drake.transcription.constraints import (
        RECOMMENDED_FOOT_IMPULSE_BAND,
        RECOMMENDED_IMPULSE_BAND,
    )

    model = load_runmad()
    dyn = RunmadDynamics(model)
    # the benchmark command's bands (README) are the recommended ones
    bands = (RECOMMENDED_IMPULSE_BAND, RECOMMENDED_FOOT_IMPULSE_BAND)
    problem = solve_times.build("straight", model, dyn, nodes, *bands)
    if result is None:
        x0 = problem.data_guess(problem)
    else:
        from runmad_drake.io.results import Result
        from runmad_drake.pipeline import JobSettings, initial_guess

        x0 = initial_guess(problem, JobSettings(solver="ipopt-mumps"), Result.load(result))
    nlp = AssembledNLP(problem.prog)
    x0 = np.clip(x0, nlp.lbx, nlp.ubx)
    jac = nlp.jacobian(x0).tocsc()
    m, n = jac.shape
    rng = np.random.default_rng(0)
    target = np.clip(x0 + 0.05 * rng.standard_normal(n), nlp.lbx, nlp.ubx)
    weight = np.exp(rng.uniform(-2.0, 2.0, n))
    pattern = ca.Sparsity(m, n, jac.indptr.tolist(), jac.indices.tolist())
    x = ca.MX.sym("x", n)
    f = 0.5 * ca.sum1(ca.DM(weight) * (x - ca.DM(target)) ** 2)
    g = ca.mtimes(ca.DM(pattern, jac.data), x)
    rhs = jac @ x0
    with tempfile.TemporaryDirectory() as tmp:
        log_path = os.path.join(tmp, "ipopt.out")
        ipopt = SolverOptions(max_iter=iterations, tol=1e-12, print_timing_statistics=True)
        opts = {**ipopt.ipopt_options("ipopt-mumps"), "sb": "yes", "output_file": log_path}
        opts["file_print_level"] = 5
        solver = ca.nlpsol(
            "lsq", "ipopt", {"x": x, "f": f, "g": g}, {"ipopt": opts, "print_time": False}
        )
        t0 = time.perf_counter()
        sol = solver(x0=x0, lbx=nlp.lbx, ubx=nlp.ubx, lbg=rhs, ubg=rhs)
        wall = time.perf_counter() - t0
        log = Path(log_path).read_text(errors="replace")
    linear = re.search(r"StdAugSystemSolverMultiSolve\.*:\s+([\d.]+)", log)
    return {
        "variant": variant,
        "iterations": int(solver.stats()["iter_count"]),
        "objective": float(sol["f"]),
        "linear_solver_s": float(linear.group(1)) if linear else None,
        "wall_s": wall,
        "kkt_rows": n + m,
        "jacobian_nnz": int(jac.nnz),
        "blas": blas_in_use(),
    }


def _run_child(variant: str, args: argparse.Namespace) -> dict:
    cmd = [sys.executable, __file__, "--one", variant, "--iterations", str(args.iterations),
           "--nodes", str(args.nodes)]  # fmt: skip
    if args.result:
        cmd += ["--result", args.result]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def markdown(runs: list[dict], args: argparse.Namespace) -> str:
    """The runs as a Markdown table plus a per-variant summary."""
    start = "the data guess" if not args.result else f"`{Path(args.result).name}`"
    lines = [
        "# MUMPS's BLAS on IPOPT's KKT systems of straight running",
        "",
        json.dumps(
            {
                "python": platform.python_version(),
                "machine": platform.machine(),
                "cpus": os.cpu_count(),
                "date": time.strftime("%Y-%m-%d %H:%M"),
                "command": "python benchmarks/bench_mumps_blas.py " + " ".join(sys.argv[1:]),
                "environment": {k: v for k, v in os.environ.items() if k.endswith("NUM_THREADS")},
            }
        ),  # fmt: skip
        "",
        f"N = {args.nodes}, linearised at {start}; {args.iterations} IPOPT iterations per run; "
        f"KKT {runs[0]['kkt_rows']} rows, Jacobian {runs[0]['jacobian_nnz']} nonzeros. "
        "Runs in the order made, one at a time.",
        "",
        "| run | BLAS | iterations | linear solver [s] | wall [s] | objective |",
        "|---|---|---|---|---|---|",
    ]
    for k, r in enumerate(runs, 1):
        blas = r["blas"]
        name = blas["library"] + (f" ({blas['core']})" if blas.get("core") else "")
        lines.append(
            f"| {k} | {name} | {r['iterations']} | {r['linear_solver_s']:.2f} | "
            f"{r['wall_s']:.2f} | {r['objective']:.10g} |"
        )
    lines.append("")
    med = {}
    for variant in VARIANTS:
        mine = [r["linear_solver_s"] for r in runs if r["variant"] == variant]
        med[variant] = statistics.median(mine)
        lines.append(
            f"* {variant}: linear solver min {min(mine):.2f} s, median {med[variant]:.2f} s"
        )
    change = 100.0 * (med["scipy-openblas"] / med["casadi"] - 1.0)
    lines.append(f"* scipy-openblas against casadi (medians): {change:+.1f} %")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--nodes", type=int, default=50)
    ap.add_argument("--result", default=None, help="a saved straight-running result (.npz)")
    ap.add_argument("--tag", default=None)
    ap.add_argument("--one", choices=VARIANTS, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    for name in ("rounds", "iterations", "nodes"):
        if getattr(args, name) < 1:
            ap.error(f"--{name} must be >= 1 (got {getattr(args, name)})")
    if args.result is not None and not Path(args.result).is_file():
        ap.error(f"--result: file not found: {args.result}")
    if args.one is not None:
        print(json.dumps(_child(args.one, args.iterations, args.nodes, args.result)))
        return 0
    runs = []
    for _ in range(args.rounds):
        for variant in VARIANTS:
            runs.append(_run_child(variant, args))
            print(json.dumps({k: runs[-1][k] for k in ("variant", "linear_solver_s", "wall_s",
                                                       "objective")}), flush=True)  # fmt: skip
    text = markdown(runs, args)
    print(text)
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"mumps_blas{'_' + args.tag if args.tag else ''}.md"
    from runmad_drake.io.atomic import atomic_open

    with atomic_open(path, "w") as fh:
        fh.write(text)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
