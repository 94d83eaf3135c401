"""Benchmark of the runMaD model: load time, mass matrix, inverse dynamics (double and
AutoDiffXd with 99 derivatives = ∂/∂(q, q̇, q̈) of the 33 minimal coordinates), the 33-DOF
maps and the 92 muscle lengths + moment arms.

Run ``python benchmarks/bench_model.py``; prints a table and writes
``benchmarks/results/model.txt`` (atomically).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pydrake.autodiffutils import InitializeAutoDiff  # noqa: E402
from pydrake.multibody.tree import MultibodyForces_  # noqa: E402

from runmad_drake.dynamics.muscles import MusclePaths  # noqa: E402
from runmad_drake.io.atomic import atomic_write_text  # noqa: E402
from runmad_drake.model.runmad import RunmadModel  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "model.txt"


def timeit(fn, min_time: float = 0.3, max_reps: int = 20000) -> float:
    """Median time per call [s] over batches totalling ≥ ``min_time`` seconds."""
    fn()
    n, t = 1, 0.0
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        t = time.perf_counter() - t0
        if t > 0.05 or n >= max_reps:
            break
        n *= 4
    reps = max(3, int(min_time / max(t, 1e-9)))
    samples = []
    for _ in range(min(reps, 7)):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        samples.append((time.perf_counter() - t0) / n)
    return float(np.median(samples))


def main(argv: list[str] | None = None) -> None:
    """Run all benchmarks and write the table."""
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args(argv)
    rows: list[tuple[str, float]] = []
    t0 = time.perf_counter()
    model = RunmadModel("spline")
    rows.append(("load_runmad() (parse SDF, finalize, tables; uncached)", time.perf_counter() - t0))
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(0)
    lo, hi = model.dofs.bounds["running"].T
    q = rng.uniform(lo, hi)
    qd = rng.uniform(-3, 3, 33)
    qdd = rng.uniform(-20, 20, 33)
    model.set_state(ctx, q, qd)

    def mass_full():
        plant.SetPositions(ctx, model.full_positions(q))
        plant.CalcMassMatrix(ctx)

    rows.append(("CalcMassMatrix (37x37, incl. SetPositions)", timeit(mass_full)))
    rows.append(("minimal mass matrix G^T M G (33x33)", timeit(lambda: model.mass_matrix(q))))
    forces = MultibodyForces_[float](plant)
    a_full = model.full_accelerations(q, qd, qdd)

    def id_double():
        plant.SetPositions(ctx, model.full_positions(q))
        plant.SetVelocities(ctx, model.full_velocities(q, qd))
        plant.CalcForceElementsContribution(ctx, forces)
        plant.CalcInverseDynamics(ctx, a_full, forces)

    rows.append(("CalcInverseDynamics double (+gravity, incl. state set)", timeit(id_double)))
    rows.append(
        (
            "minimal inverse dynamics G^T ID(phi, Gqd, Gqdd+Gdot qd)",
            timeit(lambda: model.inverse_dynamics(q, qd, qdd)),
        )
    )
    rows.append(
        (
            "maps: full_positions + G + full_accelerations",
            timeit(
                lambda: (
                    model.full_positions(q),
                    model.position_map_jacobian(q),
                    model.full_accelerations(q, qd, qdd),
                )
            ),
        )
    )
    # AutoDiffXd with 99 derivatives (q, qdot, qddot of the 33 minimal coordinates)
    t0 = time.perf_counter()
    pad = model.plant_ad
    rows.append(("plant.ToAutoDiffXd() (first use)", time.perf_counter() - t0))
    ctx_ad = pad.CreateDefaultContext()
    G = model.position_map_jacobian(q)
    _, _, d2 = model.knee_translations(q)
    Z = np.zeros((37, 33))
    dv_dq = Z.copy()
    dv_dq[model.knee_position_index, model.knee_dof_index] = d2 * qd[model.knee_dof_index]
    da_dq = Z.copy()
    da_dq[model.knee_position_index, model.knee_dof_index] = d2 * qdd[model.knee_dof_index]
    da_dqd = Z.copy()
    da_dqd[model.knee_position_index, model.knee_dof_index] = 2 * d2 * qd[model.knee_dof_index]
    q_ad = InitializeAutoDiff(model.full_positions(q), np.hstack([G, Z, Z]))
    v_ad = InitializeAutoDiff(model.full_velocities(q, qd), np.hstack([dv_dq, G, Z]))
    a_ad = InitializeAutoDiff(a_full, np.hstack([da_dq, da_dqd, G]))
    forces_ad = MultibodyForces_[type(q_ad[0, 0])](pad)

    def id_ad():
        pad.SetPositions(ctx_ad, q_ad)
        pad.SetVelocities(ctx_ad, v_ad)
        pad.CalcForceElementsContribution(ctx_ad, forces_ad)
        pad.CalcInverseDynamics(ctx_ad, a_ad, forces_ad)

    rows.append(("CalcInverseDynamics AutoDiffXd, 99 derivatives", timeit(id_ad, 0.5, 50)))
    mp = MusclePaths(model.dof_names, model.muscle_records, model.sidecar["fit_range_rad"])
    rows.append(
        (
            "92 muscle lengths + dL/dq (one pose)",
            timeit(lambda: mp.lengths_and_jacobian(q, dense=False)),
        )
    )
    Q = rng.uniform(lo, hi, size=(100, 33))
    rows.append(
        (
            "92 muscle lengths + dL/dq, 100 poses (per pose)",
            timeit(lambda: mp.lengths_and_jacobian(Q, dense=False)) / 100,
        )
    )
    lines = [
        f"runMaD model benchmark  (python {platform.python_version()}, {platform.machine()}, "
        f"{time.strftime('%Y-%m-%d %H:%M')})",
        f"{'operation':62s} {'time':>12s}",
        "-" * 76,
    ]
    for name, t in rows:
        lines.append(f"{name:62s} {t * 1e6:10.1f} us")
    text = "\n".join(lines) + "\n"
    print(text, end="")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(RESULTS, text)


if __name__ == "__main__":
    main()
