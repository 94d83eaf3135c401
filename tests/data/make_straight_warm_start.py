"""Regenerate ``tests/data/straight_N10.npz``: straight running at N = 10 intervals
(``RunningSettings(n_intervals=10)``: no impulse bands), solved with ipopt-mumps through the
pipeline (:func:`runmad_drake.pipeline.solve_problem`, the result packaged as every run's).

Usage::

    python tests/data/make_straight_warm_start.py [--init PREVIOUS.npz] [--max-iter 4000]

Without ``--init`` it starts from the data guess; with it from a previous result (warm
barrier), so that a change of the model (e.g. refitted muscle paths) keeps the same gait:
the file in the repository was made with ``--init`` the previous ``straight_N10.npz``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from runmad_drake.data.tracking import load_bundled
from runmad_drake.dynamics.residual import RunmadDynamics
from runmad_drake.io.results import Result
from runmad_drake.model import load_runmad
from runmad_drake.pipeline import JobSettings, solve_problem
from runmad_drake.problems.running import RunningSettings, build_running

OUT = Path(__file__).with_name("straight_N10.npz")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--init", type=Path, default=None, help="result .npz to start from")
    ap.add_argument("--max-iter", type=int, default=4000)
    args = ap.parse_args()
    model = load_runmad()
    dyn = RunmadDynamics(model)
    problem = build_running(model, dyn, load_bundled("straight"), RunningSettings(n_intervals=10))
    start = None if args.init is None else Result.load(args.init)
    job = JobSettings(init="data", max_iter=args.max_iter)
    result, sr = solve_problem(problem, job, initial_result=start)
    print(sr.summary())
    result.save(OUT, protect_success=False)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
