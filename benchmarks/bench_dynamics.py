"""Benchmark of the implicit dynamics: residual and residual + Jacobian, 1 and 50 nodes.

Run: ``python benchmarks/bench_dynamics.py [--repeats N]``. Prints a table (median wall
time of N runs after one warm-up) and writes it atomically to
``benchmarks/results/dynamics.txt``. The pieces (force elements and Drake calls) are timed
separately per node to show what dominates. Goal: ≤ 2 ms per node for residual +
Jacobian.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff
from pydrake.multibody.tree import MultibodyForces, MultibodyForces_

from runmad_drake import layout
from runmad_drake.dynamics import RunmadDynamics, contact, muscles
from runmad_drake.io.atomic import atomic_write_text
from runmad_drake.model import load_runmad

RESULT = Path(__file__).resolve().parent / "results" / "dynamics.txt"
GOAL_MS_PER_NODE = 2.0


def median_time(fun: Callable[[], object], repeats: int) -> float:
    """Median wall time [s] of ``repeats`` calls of ``fun`` after one warm-up call."""
    fun()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fun()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def nodes(model, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n random nodes (x, xdot (n, 250), u (n, 102)) in the running bounds, feet near y=0."""
    rng = np.random.default_rng(seed)
    lo, hi = model.dofs.bounds["running"].T
    X = np.empty((n, layout.N_STATES))
    XD = rng.uniform(-3, 3, (n, layout.N_STATES))
    U = np.empty((n, layout.N_CONTROLS))
    for k in range(n):
        q = 0.5 * (lo + (hi - lo) * rng.random(layout.N_DOF)) + 0.5 * model.dofs.default
        q[model.dof_names.index("pelvis_ty")] = 0.9 + 0.1 * rng.random()
        X[k, layout.Q] = q
    X[:, layout.QDOT] = rng.uniform(-2, 2, (n, layout.N_DOF))
    X[:, layout.S] = rng.uniform(0.6, 1.4, (n, layout.N_MUSCLES))
    X[:, layout.A] = rng.uniform(0, 1, (n, layout.N_MUSCLES))
    U[:, layout.E] = rng.uniform(0, 1, (n, layout.N_MUSCLES))
    U[:, layout.M] = rng.uniform(-2, 2, (n, layout.N_ARM_TORQUES))
    return X, XD, U


def main(argv: list[str] | None = None) -> str:
    """Run the benchmark, print the table and write it to ``RESULT``; returns the text."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="timed runs per entry (median)")
    args = ap.parse_args(argv)
    r = args.repeats

    model = load_runmad()
    dyn = RunmadDynamics(model)
    rows: list[tuple[str, int, float]] = []  # (name, nodes, seconds per call)

    for n in (1, 50):
        X, XD, U = nodes(model, n)
        reps = r if n == 1 else max(3, r // 2)
        rows.append(
            ("residual", n, median_time(lambda X=X, XD=XD, U=U: dyn.residual(X, XD, U), reps))
        )
        rows.append(
            (
                "residual_and_jacobian",
                n,
                median_time(lambda X=X, XD=XD, U=U: dyn.residual_and_jacobian(X, XD, U), reps),
            )
        )

    # ---- pieces, per node (1 node) and vectorised over 50 nodes where they are numpy
    X, XD, U = nodes(model, 50, seed=1)
    p = muscles.MuscleParameters.from_records(model.muscle_records)
    paths = muscles.MusclePaths(
        model.dof_names, model.muscle_records, model.sidecar["fit_range_rad"]
    )
    q, qd = X[:, layout.Q], X[:, layout.QDOT]
    s, a, sd = X[:, layout.S], X[:, layout.A], XD[:, layout.S]
    L = paths.lengths(q)
    for n, sl in ((1, slice(0, 1)), (50, slice(None))):
        rows += [
            (
                "  muscle paths L, dL/dq",
                n,
                median_time(lambda sl=sl: paths.lengths_and_jacobian(q[sl]), r),
            ),
            (
                "  path Hessian (weighted)",
                n,
                median_time(lambda sl=sl: paths.weighted_hessian(q[sl], L[sl]), r),
            ),
            (
                "  contraction residual + derivs",
                n,
                median_time(
                    lambda sl=sl: muscles.contraction_residual_derivatives(
                        L[sl], s[sl], sd[sl], a[sl], p
                    ),
                    r,
                ),
            ),
            (
                "  contraction_velocity (forward sim)",
                n,
                median_time(lambda sl=sl: muscles.contraction_velocity(L[sl], s[sl], a[sl], p), r),
            ),
        ]
    pts = np.zeros((50, 16, 3))
    rows.append(
        (
            "  contact forces + derivs (numpy)",
            50,
            median_time(lambda: contact.contact_forces_and_derivatives(pts, pts), r),
        )
    )
    plant, ctx = model.plant, model.plant.CreateDefaultContext()
    model.set_state(ctx, q[0], qd[0])
    af = model.full_accelerations(q[0], qd[0], XD[0, layout.QDOT])

    def id_float() -> None:
        model.set_state(ctx, q[0], qd[0])
        f = MultibodyForces(plant)
        plant.CalcForceElementsContribution(ctx, f)
        plant.CalcInverseDynamics(ctx, af, f)

    rows.append(("  Drake inverse dynamics (float)", 1, median_time(id_float, r)))
    rows.append(
        ("  Drake mass matrix (float)", 1, median_time(lambda: plant.CalcMassMatrix(ctx), r))
    )
    pad = model.plant_ad
    cad = pad.CreateDefaultContext()
    nf = plant.num_positions()
    qf = model.full_positions(q[0])
    vf = model.full_velocities(q[0], qd[0])

    def id_ad() -> None:
        pad.SetPositions(cad, InitializeAutoDiff(qf, np.eye(nf, 66))[:, 0])
        pad.SetVelocities(cad, InitializeAutoDiff(vf, np.eye(nf, 66, k=33))[:, 0])
        forces = MultibodyForces_[AutoDiffXd](pad)
        pad.CalcForceElementsContribution(cad, forces)
        pad.CalcInverseDynamics(cad, InitializeAutoDiff(af, np.zeros((nf, 66)))[:, 0], forces)

    rows.append(("  Drake inverse dynamics (AutoDiff, 66)", 1, median_time(id_ad, r)))

    # ---- table
    lines = [
        "runmad_drake dynamics benchmark (median wall time)",
        f"host: {platform.node()}  cpus: {os.cpu_count()}  python {platform.python_version()}",
        f"repeats: {r}",
        "",
        f"{'entry':42s} {'nodes':>5s} {'total [ms]':>11s} {'per node [ms]':>14s}",
    ]
    for name, n, t in rows:
        lines.append(f"{name:42s} {n:5d} {1e3 * t:11.3f} {1e3 * t / n:14.3f}")
    rj = {n: t for name, n, t in rows if name == "residual_and_jacobian"}
    per_node = 1e3 * rj[50] / 50
    verdict = "meets" if per_node <= GOAL_MS_PER_NODE else "misses"
    lines += [
        "",
        f"residual + Jacobian: {per_node:.2f} ms/node at 50 nodes "
        f"({verdict} the goal of {GOAL_MS_PER_NODE} ms/node).",
    ]
    t_ad = next(t for name, n, t in rows if "AutoDiff" in name)
    numpy_50 = sum(t for name, n, t in rows if n == 50 and name.startswith("  ")) / 50
    lines.append(
        f"Drake AutoDiffXd inverse dynamics alone (no contact): {1e3 * t_ad:.2f} ms/node = "
        f"{100 * t_ad / (rj[50] / 50):.0f}% of residual + Jacobian; numpy force elements "
        f"(vectorised over 50 nodes): {1e3 * numpy_50:.3f} ms/node."
    )
    text = "\n".join(lines) + "\n"
    print(text, end="")
    RESULT.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(RESULT, text)
    return text


if __name__ == "__main__":
    main()
