"""Benchmark of the implicit runMaD residual f(x, xdot, u) and its sparse Jacobian, before
and after the speed-up, and of one evaluation of the ``ipopt-mumps`` NLP at N = 50.

"before" is the implementation at git commit ``BASELINE_REF`` (``residual.py`` and
``ipopt_mumps.py`` loaded from ``git show``; per-binding evaluation, Jacobians at every
point); "after" is the working tree (batched, lazy Jacobians). The two are timed
interleaved (before, after, before, ...) so that load from other processes on this shared
2-core machine hits both alike; we report the median and the spread (min–max) of the
repeats, as wall time and as process CPU time, and check that both give the same numbers.

Run ``python benchmarks/bench_residual.py [--repeats 7]``; prints a table and writes
``benchmarks/results/residual.txt`` (atomically).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from runmad_drake import layout  # noqa: E402
from runmad_drake.dynamics.residual import RunmadDynamics  # noqa: E402
from runmad_drake.io.atomic import atomic_open  # noqa: E402
from runmad_drake.model import load_runmad  # noqa: E402
from runmad_drake.solvers.nlp import AssembledNLP  # noqa: E402
from runmad_drake.transcription.collocation import build_trajectory  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "residual.txt"
#: Commit with the implementation before the speed-up (residual 4.9 ms/node).
BASELINE_REF = "d6c0217"
#: Modules moved since ``BASELINE_REF``: the name the baseline imports -> today's module.
MOVED_MODULES = {"runmad_drake.dynamics.layout": layout}
N_NODES = 50


def load_baseline(relpath: str, module_name: str, package: str):
    """The module ``relpath`` as of ``BASELINE_REF`` (``None`` if git is unavailable or
    it no longer imports)."""
    try:
        src = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{BASELINE_REF}:{relpath}"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    spec = importlib.util.spec_from_loader(f"{package}.{module_name}", loader=None)
    mod = importlib.util.module_from_spec(spec)
    mod.__package__ = package
    sys.modules[spec.name] = mod
    for name, module in MOVED_MODULES.items():
        sys.modules.setdefault(name, module)
    try:
        exec(compile(src, f"{BASELINE_REF}:{relpath}", "exec"), mod.__dict__)
    except ImportError as exc:
        print(f"baseline {BASELINE_REF}:{relpath} not loaded ({exc}); timing 'after' only")
        return None
    return mod


def random_nodes(model, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` random nodes in the running bounds with the feet near the ground:
    ``x, xdot (n, 250)``, ``u (n, 102)``."""
    rng = np.random.default_rng(seed)
    lo = np.array([d["paper_bound_running_lower"] for d in model.dofs.records])
    hi = np.array([d["paper_bound_running_upper"] for d in model.dofs.records])
    x = np.empty((n, layout.N_STATES))
    q = 0.5 * (lo + (hi - lo) * rng.random((n, layout.N_DOF))) + 0.5 * model.dofs.default
    q[:, model.dof_names.index("pelvis_ty")] = 0.9 + 0.1 * rng.random(n)
    x[:, layout.Q] = q
    x[:, layout.QDOT] = rng.uniform(-2, 2, (n, layout.N_DOF))
    x[:, layout.S] = rng.uniform(0.6, 1.4, (n, layout.N_MUSCLES))
    x[:, layout.A] = rng.uniform(0.0, 1.0, (n, layout.N_MUSCLES))
    xdot = rng.uniform(-3, 3, (n, layout.N_STATES))
    u = np.empty((n, layout.N_CONTROLS))
    u[:, layout.E] = rng.uniform(0, 1, (n, layout.N_MUSCLES))
    u[:, layout.M] = rng.uniform(-2, 2, (n, layout.N_ARM_TORQUES))
    return x, xdot, u


def interleaved(fns: list[Callable[[], object] | None], repeats: int, inner: int) -> list:
    """Time the functions interleaved; per function ``(wall, cpu)`` arrays of seconds per
    call, ``repeats`` samples of ``inner`` calls each (``None`` entries stay ``None``)."""
    for fn in fns:
        if fn is not None:
            fn()  # warm up
    out = [None if fn is None else ([], []) for fn in fns]
    for _ in range(repeats):
        for fn, acc in zip(fns, out, strict=True):
            if fn is None:
                continue
            w0, c0 = time.perf_counter(), time.process_time()
            for _ in range(inner):
                fn()
            acc[0].append((time.perf_counter() - w0) / inner)
            acc[1].append((time.process_time() - c0) / inner)
    return [None if a is None else (np.array(a[0]), np.array(a[1])) for a in out]


def fmt(sample, per: int = 1) -> str:
    """``median [min–max]`` in ms (per node if ``per`` > 1)."""
    if sample is None:
        return f"{'–':>24s}"
    s = sample / per * 1e3
    return f"{np.median(s):8.3f} [{s.min():6.3f}–{s.max():6.3f}]"


def rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    """max |a − b| / max(1, |b|)."""
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))


def main() -> None:
    """Run the benchmark and write the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="samples per measurement")
    args = ap.parse_args()
    R = max(3, args.repeats)

    model = load_runmad()
    after = RunmadDynamics(model)
    old_res = load_baseline(
        "runmad_drake/dynamics/residual.py", "_bench_residual_before", "runmad_drake.dynamics"
    )
    old_nlp = load_baseline(
        "runmad_drake/solvers/ipopt_mumps.py", "_bench_ipopt_before", "runmad_drake.solvers"
    )
    before = old_res.RunmadDynamics(model) if old_res is not None else None

    X, XD, U = random_nodes(model, N_NODES)
    x1, xd1, u1 = X[:1], XD[:1], U[:1]
    checks = []
    if before is not None:
        fb, jb = before.residual_and_jacobian(X, XD, U)
        fa, ja = after.residual_and_jacobian(X, XD, U)
        assert all(
            np.array_equal(p, q)
            for p, q in zip(before.jacobian_sparsity, after.jacobian_sparsity, strict=True)
        )
        checks.append(f"residual: max rel. diff before/after {rel_diff(fa, fb):.1e}")
        checks.append(
            f"Jacobian: max rel. diff before/after {rel_diff(ja, jb):.1e}"
            f" (same pattern, nnz {after.nnz})"
        )
        checks.append(
            f"residual() vs residual_and_jacobian(): {rel_diff(after.residual(X, XD, U), fa):.1e}"
        )

    def pair(fb, fa):
        return [fb if before is not None else None, fa]

    rows: list[tuple[str, object, object, int]] = []
    b, a = interleaved(
        pair(lambda: before.residual(x1, xd1, u1), lambda: after.residual(x1, xd1, u1)), R, 20
    )
    rows.append(("residual, 1 node", b, a, 1))
    b, a = interleaved(
        pair(
            lambda: before.residual_and_jacobian(x1, xd1, u1),
            lambda: after.residual_and_jacobian(x1, xd1, u1),
        ),
        R,
        5,
    )
    rows.append(("residual + Jacobian, 1 node", b, a, 1))
    b, a = interleaved(
        pair(lambda: before.residual(X, XD, U), lambda: after.residual(X, XD, U)), R, 1
    )
    rows.append((f"residual, {N_NODES} nodes (per node)", b, a, N_NODES))
    b, a = interleaved(
        pair(
            lambda: before.residual_and_jacobian(X, XD, U),
            lambda: after.residual_and_jacobian(X, XD, U),
        ),
        R,
        1,
    )
    rows.append((f"residual + Jacobian, {N_NODES} nodes (per node)", b, a, N_NODES))

    # Two threads over halves of the nodes (each with its own Drake contexts).
    other = RunmadDynamics(model)
    half = N_NODES // 2
    pool = ThreadPoolExecutor(2)

    def threaded():
        jobs = [
            pool.submit(after.residual_and_jacobian, X[:half], XD[:half], U[:half]),
            pool.submit(other.residual_and_jacobian, X[half:], XD[half:], U[half:]),
        ]
        return [j.result() for j in jobs]

    (t,) = interleaved([threaded], R, 1)
    rows.append((f"residual + Jacobian, {N_NODES} nodes, 2 threads (per node)", None, t, N_NODES))
    pool.shutdown()

    # One ipopt-mumps NLP evaluation at N = 50 (x: the random nodes, T = 0.7 s).
    def nlp_point(dyn):
        traj = build_trajectory(dyn, N_NODES)
        prog = traj.prog
        z = np.zeros(prog.num_vars())
        Xn, _, Un = random_nodes(model, N_NODES + 1, seed=1)
        z[traj.var_index(traj.x)] = Xn
        z[traj.var_index(traj.u)] = Un
        z[traj.var_index(np.array([traj.duration]))] = 0.7
        return prog, z

    prog_a, z = nlp_point(after)
    nlp_a = AssembledNLP(prog_a)
    nlp_b = None
    if before is not None and old_nlp is not None:
        prog_b, _ = nlp_point(before)
        nlp_b = old_nlp.AssembledNLP(prog_b)
        ra, rb = nlp_a.evaluate(z), nlp_b.evaluate(z)
        checks.append(
            "NLP g, jac g: max rel. diff before/after "
            f"{rel_diff(ra[2], rb[2]):.1e}, {rel_diff(ra[3], rb[3]):.1e}"
        )
        nlp_a._cache_x = None
        gv = nlp_a.evaluate_values(z)[1]
        checks.append(f"NLP evaluate_values() vs evaluate(): {rel_diff(gv, ra[2]):.1e}")

    def fresh(nlp, full: bool):
        def run():
            nlp._cache_x = None  # defeat the per-point cache
            if hasattr(nlp, "_vcache_x"):
                nlp._vcache_x = None
            return nlp.evaluate(z) if full else nlp.evaluate_values(z)

        return run

    b, a = interleaved([None if nlp_b is None else fresh(nlp_b, True), fresh(nlp_a, True)], R, 1)
    rows.append((f"ipopt-mumps f, grad f, g, jac g, N = {N_NODES}", b, a, 1))
    # before: the old backend computed the Jacobian at every point (also for f, g only)
    (a,) = interleaved([fresh(nlp_a, False)], R, 1)
    rows.append((f"ipopt-mumps f, g only (line search), N = {N_NODES}", b, a, 1))

    load = os.getloadavg()
    lines = [
        f"runMaD residual benchmark  (python {platform.python_version()}, {platform.machine()}, "
        f"{os.cpu_count()} cores, {time.strftime('%Y-%m-%d %H:%M')})",
        f"before = git {BASELINE_REF}, after = working tree; {R} interleaved repeats;"
        f" median [min–max] ms; load average at end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}",
        "",
        f"{'wall time':58s} {'before':>24s} {'after':>24s} {'speed-up':>9s}",
        "-" * 118,
    ]

    def table(k: int) -> None:
        for name, sb, sa, per in rows:
            sp = "" if sb is None else f"{np.median(sb[k]) / np.median(sa[k]):8.1f}x"
            lines.append(
                f"{name:58s} {fmt(None if sb is None else sb[k], per)} {fmt(sa[k], per)} {sp:>9s}"
            )

    table(0)
    lines += ["", f"{'CPU time of this process':58s}", "-" * 118]
    table(1)
    lines += ["", "checks:"] + [f"  {c}" for c in checks]
    text = "\n".join(lines) + "\n"
    print(text, end="")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(RESULTS, "w") as fh:
        fh.write(text)


if __name__ == "__main__":
    main()
