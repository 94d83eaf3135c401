"""Standing from a random initial guess (the paper's first problem), end to end.

    python examples/standing.py [--seed 2] [--out out/standing]

Writes the output folder (result.npz, OpenSim files, figures, animation.html).
"""

from __future__ import annotations

import argparse

from runmad_drake.dynamics import RunmadDynamics
from runmad_drake.model import load_runmad
from runmad_drake.pipeline import JobSettings, solve_problem, write_outputs
from runmad_drake.problems import build_standing
from runmad_drake.problems.standing import DEFAULT_SEED


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED)
    ap.add_argument("--out", default="out/standing")
    args = ap.parse_args()
    model = load_runmad()
    dyn = RunmadDynamics(model)
    result, sr = solve_problem(build_standing(model, dyn), JobSettings(seed=args.seed))
    write_outputs(result, model, dyn, args.out)
    print(sr.summary(), "->", args.out)


if __name__ == "__main__":
    main()
