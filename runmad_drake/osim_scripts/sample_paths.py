"""OpenSim's muscle-tendon lengths and moment arms on a set of poses (own process).

Usage::

    python sample_paths.py --model MODEL.osim --poses poses.json --out samples.json

``poses.json``: ``[{"coordinates": [names], "values": [[rad, ...], ...] (poses ×
coordinates), "muscles": [names]}, ...]``, one entry per group of muscles that span the
same coordinates (all other coordinates at their defaults). Writes, per group,
``{"lengths": poses × muscles [m], "moment_arms": poses × muscles × coordinates [m]}``
(``Muscle.getLength`` and ``Muscle.computeMomentArm``) to ``--out`` and prints
``{"groups": n, "poses": total}``. Imports only opensim and the standard library.
"""

from __future__ import annotations

import argparse
import json
import os
import sys


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--model", required=True)
    ap.add_argument("--poses", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    import opensim as osim

    osim.Logger.setLevelString("error")
    model = osim.Model(args.model)
    state = model.initSystem()
    coords = model.getCoordinateSet()
    muscles = model.getMuscles()
    with open(args.poses) as f:
        groups = json.load(f)
    out, total = [], 0
    for g in groups:
        cs = [coords.get(n) for n in g["coordinates"]]
        ms = [muscles.get(n) for n in g["muscles"]]
        lengths, arms = [], []
        for pose in g["values"]:
            for c, v in zip(cs, pose, strict=True):
                c.setValue(state, v, False)
            model.realizePosition(state)
            lengths.append([m.getLength(state) for m in ms])
            arms.append([[m.computeMomentArm(state, c) for c in cs] for m in ms])
        for c in cs:
            c.setValue(state, c.getDefaultValue(), False)
        out.append({"lengths": lengths, "moment_arms": arms})
        total += len(g["values"])
    with open(args.out + ".tmp", "w") as f:
        json.dump(out, f)
    os.replace(args.out + ".tmp", args.out)
    sys.stdout.write("\n" + json.dumps({"groups": len(out), "poses": total}) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
