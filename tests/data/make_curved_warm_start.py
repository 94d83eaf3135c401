"""Regenerate ``tests/data/curved_predict_N8.npz``: the warm start of
tests/integration/test_curved_problem.py, the reduced predicted curved running (N = 8,
default ``CurvedSettings``: the straight data tracked on the 3.734 m circle, 2.733 m/s,
T = 0.733 s, clearance on), solved with ipopt-mumps through the pipeline
(:func:`runmad_drake.pipeline.solve_problem`).

Usage::

    python tests/data/make_curved_warm_start.py [--init PREVIOUS.npz] [--max-iter 3000]

Without ``--init`` it starts from the data re-placed on the circle; with it from a previous
result (re-placed on the circle, warm barrier), so that a change of the model keeps the
same gait: the file in the repository was made with ``--init`` the previous
``curved_predict_N8.npz`` (itself derived from the converged N = 50 prediction).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from runmad_drake.dynamics.residual import RunmadDynamics
from runmad_drake.io.results import Result
from runmad_drake.model.runmad import load_runmad
from runmad_drake.pipeline import JobSettings, solve_problem
from runmad_drake.problems.curved import CurvedSettings, build_curved

OUT = Path(__file__).with_name("curved_predict_N8.npz")


def main() -> None:
    """Solve and write ``OUT``."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--init", type=Path, default=None, help="result .npz to start from")
    ap.add_argument("--max-iter", type=int, default=3000)
    args = ap.parse_args()
    model = load_runmad()
    problem = build_curved(model, RunmadDynamics(model), None, CurvedSettings(n_intervals=8))
    start = None if args.init is None else Result.load(args.init)
    job = JobSettings(init="data", max_iter=args.max_iter)
    result, sr = solve_problem(problem, job, initial_result=start)
    print(sr.summary())
    result.save(OUT, protect_success=False)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
