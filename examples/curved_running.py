"""Curved running end to end: build, solve, save.

Examples::

    # the paper's third problem: predict curved running from straight-running data
    python examples/curved_running.py --mode predict --nodes 50 --out out/curved_predict
    # the same without the clearance constraints (legs may interpenetrate)
    python examples/curved_running.py --no-clearance --out out/curved_predict_noclr
    # track the measured curved running
    python examples/curved_running.py --mode track --out out/curved_track
    # any circle: 10 m radius, right turn, 3.5 m/s
    python examples/curved_running.py --radius 10 --turn right --speed 3.5 0 --out out/r10

Writes ``result.npz`` (:class:`runmad_drake.io.results.Result`) and ``curve_report.json``
(geometry of the solution: end-to-start rotation vs θ, circle fit, minimum distance
between the legs, inward GRF impulse vs m v²/r T, mean lean) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from runmad_drake.data.tracking import load_bundled
from runmad_drake.dynamics import RunmadDynamics
from runmad_drake.io.results import Result
from runmad_drake.model import load_runmad
from runmad_drake.pipeline import NAMED_INITS, JobSettings, solve_problem, write_outputs
from runmad_drake.problems import CurvedSettings, build_curved
from runmad_drake.problems.curved import curve_report


def _radius(text: str) -> float:
    return math.inf if text.lower() in ("inf", "infinity", "straight") else float(text)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else str(float(obj))
    return obj


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit code (0 when IPOPT converged)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--mode", choices=("predict", "track"), default="predict")
    ap.add_argument(
        "--radius", type=_radius, default=None, help="m, 2..50 or inf (default: data's 3.734)"
    )
    ap.add_argument("--speed", type=float, nargs=2, default=None, metavar=("VX", "VZ"), help="m/s")
    ap.add_argument("--turn", choices=("left", "right"), default="left")
    ap.add_argument("--nodes", type=int, default=50, help="number of intervals N")
    ap.add_argument(
        "--duration", type=float, default=None, help="fixed duration [s] (default: data's)"
    )
    ap.add_argument("--free-duration", action="store_true", help="duration as a decision variable")
    ap.add_argument("--clearance", dest="clearance", action="store_true", default=True)
    ap.add_argument("--no-clearance", dest="clearance", action="store_false")
    ap.add_argument("--clearance-m", type=float, default=0.01, help="sphere clearance [m]")
    ap.add_argument(
        "--init",
        default="data",
        help="'data', 'random' or a result .npz to warm-start from",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--coarse-nodes", type=int, default=None, help="solve at this N first, then --nodes"
    )
    ap.add_argument("--max-iter", type=int, default=5000)
    ap.add_argument("--tol", type=float, default=5e-4)
    ap.add_argument("--out", type=Path, default=Path("out/curved"))
    args = ap.parse_args(argv)

    duration = None if args.free_duration else (args.duration if args.duration else "data")
    settings = CurvedSettings(
        mode=args.mode,
        radius=args.radius,
        turn=args.turn,
        speed=tuple(args.speed) if args.speed else None,
        n_intervals=args.nodes,
        duration=duration,
        clearance=args.clearance,
        clearance_m=args.clearance_m,
    )
    model = load_runmad()
    dynamics = RunmadDynamics(model)
    t0 = time.perf_counter()
    problem = build_curved(model, dynamics, None, settings)
    print(
        f"built {problem.name} in {time.perf_counter() - t0:.1f} s: "
        f"{problem.prog.num_vars()} variables, theta = {problem.theta():.4f} rad"
    )
    initial = None if args.init in NAMED_INITS else Result.load(args.init)
    job = JobSettings(
        init=args.init if initial is None else "random",
        seed=args.seed,
        tol=args.tol,
        max_iter=args.max_iter,
        coarse_nodes=args.coarse_nodes,
    )
    result, res = solve_problem(problem, job, initial_result=initial)
    print(
        f"{res.status}: {res.iterations} iterations, {res.wall_time_s:.1f} s, "
        f"constraint violation {res.constraint_violation:.2e}"
    )
    z = res.x
    write_outputs(
        result,
        model,
        problem.dynamics,
        args.out,
        tracking=problem.data,
        compare_with=load_bundled("curved"),  # the paper's Fig. S2
    )
    report = curve_report(problem, z)
    (args.out / "curve_report.json").write_text(json.dumps(_jsonable(report), indent=1))
    print(json.dumps(_jsonable(report), indent=1))
    return 0 if res.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
