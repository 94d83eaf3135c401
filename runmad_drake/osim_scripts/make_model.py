"""Write the OpenSim model that matches the Drake plant (run in its own process).

Usage::

    python make_model.py --source gait3d_pelvis213.osim --out runmad.osim --name runmad \
        --massless talus_r talus_l --actuator arm_flex_r_torque:arm_flex_r:50 ...

Loads ``--source`` with OpenSim (which upgrades an older file to the current format),
renames the model, makes the ``--massless`` bodies massless (mass 0, inertia 0, as the
plant), and adds one ``CoordinateActuator`` per ``--actuator NAME:COORDINATE:LIMIT``
(optimal force 1 N·m, so its control is the torque in N·m; controls within ±LIMIT).
The six pelvis coordinates are unclamped, within ±2π rad and ±100 m (a cycle on a circle
turns the pelvis and takes it anywhere on the ground).
Prints ``{"mass_kg", "massless", "actuators", "n_states", "opensim_version"}`` as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import sys


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--source", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--name", required=True)
    ap.add_argument("--massless", nargs="*", default=[])
    ap.add_argument("--actuator", action="append", default=[])
    args = ap.parse_args(argv)
    import opensim as osim

    osim.Logger.setLevelString("error")
    model = osim.Model(args.source)
    model.setName(args.name)
    for name in args.massless:
        body = model.updBodySet().get(name)
        body.setMass(0.0)
        body.setInertia(osim.Inertia(0.0, 0.0, 0.0))
    # the pelvis goes wherever a run or a circle takes it: no clamped ranges there
    joint = model.getJointSet().get("ground_pelvis")
    for i in range(joint.numCoordinates()):
        c = joint.upd_coordinates(i)
        c.set_clamped(False)
        wide = 2 * math.pi if c.getMotionType() == 1 else 100.0  # rad or m
        c.setRangeMin(-wide)
        c.setRangeMax(wide)
    for spec in args.actuator:
        name, coordinate, limit = spec.split(":")
        act = osim.CoordinateActuator(coordinate)
        act.setName(name)
        act.setOptimalForce(1.0)
        act.setMinControl(-float(limit))
        act.setMaxControl(float(limit))
        model.addForce(act)
    model.finalizeConnections()
    state = model.initSystem()
    model.printToXML(args.out)
    out = {
        "mass_kg": model.getTotalMass(state),
        "massless": args.massless,
        "actuators": [s.split(":")[0] for s in args.actuator],
        "n_states": model.getNumStateVariables(),
        "opensim_version": osim.__version__,
    }
    sys.stdout.write("\n" + json.dumps(out) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
