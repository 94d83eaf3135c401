"""Straight running at the data's 4.0 m/s tracking the bundled data, end to end.

    python examples/straight_running.py [--nodes 50]
        [--init random|standing|data|RESULT] [--seed 0] [--out out/running]
        [--paper-problem]

The problem of ``runmad run``: the symmetric half cycle, the duration within the data's
cycle ± 25 %, the recommended vertical impulse bands (the cycle's mean vertical GRF
1 BW ± 2 %, each foot 0.4–0.6 BW: without them cold starts ended floating or hopping on one
leg); ``--paper-problem`` solves the paper's (the whole cycle, 0.2–2 s, no bands).
``--init random`` (default) starts from seeded random guesses within the bounds, seed after
seed until one is an accepted gait (the paper's claim; a soft-dynamics first stage runs
first, see ``JobSettings.soft_start_weight``); ``standing`` from a standing solution (also
with the soft stage); ``data`` from the tracked data on the nodes (not accepted today,
docs/performance.md); or a saved result (resampled to N, warm start).
Writes the output folder (result.npz, OpenSim files, figures incl. the Fig. S1-style
angles/moments/GRFs vs data, animation.html) and prints the tracking quality.
"""

from __future__ import annotations

import argparse
import json

from runmad_drake.analysis.checks import tracking_quality
from runmad_drake.data import load_bundled
from runmad_drake.dynamics import RunmadDynamics
from runmad_drake.io.results import Result
from runmad_drake.model import load_runmad
from runmad_drake.pipeline import NAMED_INITS, JobSettings, solve_problem, write_outputs
from runmad_drake.problems import RunningSettings, build_running, build_standing
from runmad_drake.problems.running import recommended_duration_bounds
from runmad_drake.problems.standing import DEFAULT_SEED
from runmad_drake.transcription.constraints import (
    RECOMMENDED_FOOT_IMPULSE_BAND,
    RECOMMENDED_IMPULSE_BAND,
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=50)
    ap.add_argument("--init", default="random")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/running")
    ap.add_argument("--paper-problem", action="store_true", help="whole cycle, no bands")
    args = ap.parse_args()
    model = load_runmad()
    dyn = RunmadDynamics(model)
    data = load_bundled("straight")
    ours = {} if args.paper_problem else {
        "vertical_impulse_band": RECOMMENDED_IMPULSE_BAND,
        "foot_impulse_band": RECOMMENDED_FOOT_IMPULSE_BAND,
        "symmetry": "half",
        "duration_bounds": recommended_duration_bounds(data),
    }  # fmt: skip
    problem = build_running(model, dyn, data, RunningSettings(n_intervals=args.nodes, **ours))
    initial = None
    init = args.init
    if init == "standing":
        initial, _ = solve_problem(build_standing(model, dyn), JobSettings(seed=DEFAULT_SEED))
        init = "random"
    elif init not in NAMED_INITS:
        initial, init = Result.load(init), "random"
    result, sr = solve_problem(
        problem, JobSettings(init=init, seed=args.seed), initial_result=initial
    )
    write_outputs(result, model, dyn, args.out, tracking=data)
    print(sr.summary(), "->", args.out)
    print(json.dumps(tracking_quality(result, model, dyn, data), indent=1))


if __name__ == "__main__":
    main()
