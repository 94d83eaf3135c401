"""Regenerate ``tests/data/straight_N10.npz``: straight running at N = 10 intervals,
solved with ipopt-mumps from the data-based initial guess (``problems.running.data_guess``)
with the data-start barrier options (``pipeline.DATA_START_IPOPT_OPTIONS``).

Usage: ``python tests/data/make_straight_warm_start.py [--max-iter 4000]`` (822 iterations,
about 3 min on the 2-core machine). The saved result warm-starts the reduced running test.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from runmad_drake.data.tracking import load_bundled
from runmad_drake.dynamics.residual import RunmadDynamics
from runmad_drake.model import load_runmad
from runmad_drake.pipeline import DATA_START_IPOPT_OPTIONS, package_result
from runmad_drake.problems.running import RunningSettings, build_running, data_guess
from runmad_drake.solvers import SolverOptions, solve

OUT = Path(__file__).with_name("straight_N10.npz")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-iter", type=int, default=4000)
    args = ap.parse_args()
    model = load_runmad()
    dyn = RunmadDynamics(model)
    problem = build_running(model, dyn, load_bundled("straight"), RunningSettings(n_intervals=10))
    options = SolverOptions(
        **{**problem.solver_defaults, "max_iter": args.max_iter, "extra": DATA_START_IPOPT_OPTIONS}
    )
    sr = solve(
        problem.prog,
        "ipopt-mumps",
        initial_guess=data_guess(problem),
        options=options,
        progress=True,
    )
    print(sr.summary())
    package_result(problem, sr).save(OUT, protect_success=False)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
