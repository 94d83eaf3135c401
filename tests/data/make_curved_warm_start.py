"""Make ``curved_predict_N8.npz``: the warm start of tests/integration/test_curved_problem.py.

Solves the reduced predicted curved running (N = 8, default CurvedSettings: straight
data tracked on the 3.734 m circle, 2.733 m/s, T = 0.733 s, clearance on) from the data
guess (:func:`runmad_drake.problems.curved.data_guess`, with the data-start barrier
options of :mod:`runmad_drake.pipeline`) and saves the result
(:class:`runmad_drake.io.results.Result`, a few tens of kB)::

    /work/venv/bin/python tests/data/make_curved_warm_start.py [--max-iter 3000]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from runmad_drake.dynamics.residual import RunmadDynamics
from runmad_drake.io.results import Result, SolverInfo
from runmad_drake.model.runmad import load_runmad
from runmad_drake.problems.curved import CurvedSettings, build_curved, curve_report, data_guess
from runmad_drake.solvers import SolverOptions, solve

OUT = Path(__file__).with_name("curved_predict_N8.npz")


def main() -> None:
    """Solve and write ``OUT``."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-iter", type=int, default=3000)
    ap.add_argument("--init", type=Path, default=None, help="result .npz to restart from")
    args = ap.parse_args()
    model = load_runmad()
    pb = build_curved(model, RunmadDynamics(model), None, CurvedSettings(n_intervals=8))
    z0 = data_guess(pb)
    if args.init is not None:
        from runmad_drake.transcription.initial_guess import guess_from_trajectory

        r0 = Result.load(args.init)
        z0 = guess_from_trajectory(pb.traj, r0.x, r0.u, duration=r0.duration)
    from runmad_drake.pipeline import DATA_START_IPOPT_OPTIONS, WARM_START_IPOPT_OPTIONS

    barrier = DATA_START_IPOPT_OPTIONS if args.init is None else WARM_START_IPOPT_OPTIONS
    opts = SolverOptions(
        tol=1e-4, constr_viol_tol=1e-5, max_iter=args.max_iter, extra=dict(barrier)
    )
    res = solve(pb.prog, "ipopt-mumps", initial_guess=z0, options=opts, progress=True)
    traj = pb.traj
    T = traj.duration_value(res.x)
    r = Result(
        time=np.linspace(0, T, traj.n_nodes),
        x=res.x[traj.var_index(traj.x)],
        u=res.x[traj.var_index(traj.u)],
        duration=T,
        speed=float(np.hypot(*pb.speed)),
        problem={"name": pb.name, "n_intervals": 8},
        solver=SolverInfo(
            status=res.status,
            success=res.success,
            iterations=res.iterations,
            wall_time=res.wall_time_s,
            constraint_violation=res.constraint_violation,
            objective=res.objective,
            solver=res.solver,
        ),
        periodic=False,
    )
    r.save(OUT, protect_success=False)
    print(res.status, res.iterations, f"{res.wall_time_s:.1f} s", res.constraint_violation)
    print(curve_report(pb, res.x))


if __name__ == "__main__":
    main()
