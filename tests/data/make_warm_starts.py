"""Regenerate the golden warm starts of the tests, solved with ipopt-mumps through the
pipeline (:func:`runmad_drake.pipeline.solve_problem`, packaged as every run's result):

* ``straight``: ``straight_N10.npz``, straight running at N = 10 intervals
  (``RunningSettings(n_intervals=10)``: no impulse bands);
* ``curved``: ``curved_predict_N8.npz``, the reduced predicted curved running (N = 8,
  default ``CurvedSettings``: the straight data tracked on the 3.734 m circle, 2.733 m/s,
  T = 0.733 s, clearance on).

Usage::

    python tests/data/make_warm_starts.py straight|curved [--init PREVIOUS.npz] [--max-iter N]

Without ``--init`` a problem starts from its data guess; with it from a previous result
(warm barrier; re-placed on the circle for ``curved``), so that a change of the model (such
as refitted muscle paths) keeps the same gait: the files in the repository were made with
``--init`` their predecessors (the curved one derived from the converged N = 50 prediction).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from runmad_drake.data.tracking import load_bundled
from runmad_drake.dynamics.residual import RunmadDynamics
from runmad_drake.io.results import Result
from runmad_drake.model import load_runmad
from runmad_drake.pipeline import JobSettings, solve_problem
from runmad_drake.problems.curved import CurvedSettings, build_curved
from runmad_drake.problems.running import RunningSettings, build_running

HERE = Path(__file__).parent
FILES = {"straight": HERE / "straight_N10.npz", "curved": HERE / "curved_predict_N8.npz"}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("which", choices=sorted(FILES))
    ap.add_argument("--init", type=Path, default=None, help="result .npz to start from")
    ap.add_argument("--max-iter", type=int, default=4000)
    args = ap.parse_args()
    model = load_runmad()
    dyn = RunmadDynamics(model)
    if args.which == "straight":
        problem = build_running(model, dyn, load_bundled("straight"), RunningSettings(10))
    else:
        problem = build_curved(model, dyn, None, CurvedSettings(n_intervals=8))
    start = None if args.init is None else Result.load(args.init)
    job = JobSettings(init="data", max_iter=args.max_iter)
    result, sr = solve_problem(problem, job, initial_result=start)
    print(sr.summary())
    result.save(FILES[args.which], protect_success=False)
    print(f"wrote {FILES[args.which]}")


if __name__ == "__main__":
    main()
