"""OpenSim's muscle moment arms at the poses of a motion (run in its own process).

Usage::

    python moment_arms.py --model MODEL.osim --kinematics kinematics.mot \
        --pairs pairs.json --out arms.json

``pairs.json``: ``{muscle: [coordinate, ...]}``, the coordinates each muscle's moment arm
is wanted about. Writes ``{muscle: {coordinate: [moment arm per row, m]}}`` to ``--out``
(``Muscle.computeMomentArm`` at every row of the ``.mot``, degrees converted where the
header says inDegrees=yes) and prints ``{"rows": n, "out": path}``. Imports only opensim
and the standard library.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--model", required=True)
    ap.add_argument("--kinematics", required=True)
    ap.add_argument("--pairs", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    import opensim as osim

    osim.Logger.setLevelString("error")
    model = osim.Model(args.model)
    state = model.initSystem()
    coords = model.getCoordinateSet()
    muscles = model.getMuscles()
    with open(args.pairs) as f:
        pairs = json.load(f)
    table = osim.TimeSeriesTable(args.kinematics)
    degrees = table.hasTableMetaDataKey("inDegrees") and (
        table.getTableMetaDataAsString("inDegrees").strip().lower() == "yes"
    )
    labels = list(table.getColumnLabels())
    out = {m: {c: [] for c in cs} for m, cs in pairs.items()}
    for i in range(table.getNumRows()):
        row = table.getRowAtIndex(i)
        for j, lab in enumerate(labels):
            c = coords.get(lab)
            v = row[j]
            if degrees and c.getMotionType() == osim.Coordinate.Rotational:
                v = math.radians(v)
            c.setValue(state, v, False)
        model.realizePosition(state)
        for m, cs in pairs.items():
            muscle = muscles.get(m)
            for c in cs:
                out[m][c].append(muscle.computeMomentArm(state, coords.get(c)))
    with open(args.out + ".tmp", "w") as f:
        json.dump(out, f)
    os.replace(args.out + ".tmp", args.out)
    sys.stdout.write("\n" + json.dumps({"rows": table.getNumRows(), "out": args.out}) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
