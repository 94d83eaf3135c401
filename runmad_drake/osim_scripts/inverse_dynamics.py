"""OpenSim's inverse dynamics of an exported result (run in its own process).

Usage::

    python inverse_dynamics.py --folder DIR [--tool [--cutoff HZ]]

``DIR`` is an export folder (``runmad export``): ``model.osim``, ``states.sto``,
``accelerations.sto``, ``kinematics.mot``, ``grf.mot`` and ``external_loads.xml``.

Default (the recipe that agrees with the transcription): OpenSim's
``InverseDynamicsSolver`` on ``model.osim`` with every force of the model disabled (muscles,
actuators) and the external loads added, at each row of ``states.sto`` (coordinate values
and speeds as exported) with the accelerations of ``accelerations.sto`` (the scheme's
backward-Euler rates). Writes ``DIR/inverse_dynamics.sto``.

``--tool``: OpenSim's ``InverseDynamicsTool`` the ordinary way instead (``kinematics.mot``,
its own spline derivatives, low-pass filter at ``--cutoff`` Hz or none), writing
``DIR/inverse_dynamics_tool.sto``; for comparison.

Prints ``{"time": [...], "coordinates": [...], "forces": [[...], ...] (rows × coordinates,
N·m or N), "file": ...}`` as JSON. Imports only opensim and the standard library.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys


def _columns(table) -> dict[str, list[float]]:
    labels = list(table.getColumnLabels())
    return {lab: list(table.getDependentColumn(lab).to_numpy()) for lab in labels}


def _write_sto(path: str, name: str, time: list[float], cols: dict[str, list[float]]) -> None:
    labels = ["time", *cols]
    with open(path + ".tmp", "w") as f:
        f.write(f"{name}\nversion=1\nnRows={len(time)}\nnColumns={len(labels)}\n")
        f.write("inDegrees=no\nendheader\n" + "\t".join(labels) + "\n")
        for k, t in enumerate(time):
            f.write("\t".join(repr(float(v)) for v in [t, *(c[k] for c in cols.values())]))
            f.write("\n")
    os.replace(path + ".tmp", path)


def recipe(folder: str) -> dict:
    """Inverse dynamics with the exported speeds and the scheme's accelerations."""
    import opensim as osim

    model = osim.Model(os.path.join(folder, "model.osim"))
    forces = model.updForceSet()
    for i in range(forces.getSize()):
        forces.get(i).set_appliesForce(False)
    loads = osim.ExternalLoads(os.path.join(folder, "external_loads.xml"), True)
    data = osim.Storage(os.path.join(folder, loads.getDataFileName()))
    for i in range(loads.getSize()):
        force = loads.get(i).clone()
        force.setDataSource(data)
        model.addForce(force)
    state = model.initSystem()
    states = osim.TimeSeriesTable(os.path.join(folder, "states.sto"))
    accel = _columns(osim.TimeSeriesTable(os.path.join(folder, "accelerations.sto")))
    cols = _columns(states)
    time = list(states.getIndependentColumn())
    coords = model.getCoordinateSet()
    # the mobility index of each coordinate's speed
    probe = osim.State(state)
    mobility = {}
    for i in range(coords.getSize()):
        c = coords.get(i)
        probe.updU().setToZero()
        c.setSpeedValue(probe, 1.0)
        u = probe.getU()
        mobility[c.getName()] = max(range(u.size()), key=lambda k, u=u: abs(u.get(k)))
    names = [coords.get(i).getName() for i in range(coords.getSize())]
    paths = {n: coords.get(i).getAbsolutePathString() for i, n in enumerate(names)}
    solver = osim.InverseDynamicsSolver(model)
    rows = []
    for k, t in enumerate(time):
        state.setTime(t)
        for n in names:
            c = coords.get(n)
            if not c.getLocked(state):
                c.setValue(state, cols[f"{paths[n]}/value"][k], False)
            c.setSpeedValue(state, cols[f"{paths[n]}/speed"][k])
        model.realizeVelocity(state)
        udot = osim.Vector(state.getNU(), 0.0)
        for n in names:
            if n in accel:
                udot.set(mobility[n], accel[n][k])
        tau = solver.solve(state, udot)
        rows.append([tau.get(mobility[n]) for n in names])
    out = os.path.join(folder, "inverse_dynamics.sto")
    kinds = {n: ("_force" if coords.get(n).getMotionType() == 2 else "_moment") for n in names}
    _write_sto(
        out,
        "inverse_dynamics",
        time,
        {n + kinds[n]: [r[j] for r in rows] for j, n in enumerate(names)},
    )
    return {"time": time, "coordinates": names, "forces": rows, "file": out}


def tool(folder: str, cutoff: float) -> dict:
    """OpenSim's InverseDynamicsTool the ordinary way (its spline derivatives)."""
    import opensim as osim

    model = osim.Model(os.path.join(folder, "model.osim"))
    kin = osim.Storage(os.path.join(folder, "kinematics.mot"))
    idt = osim.InverseDynamicsTool()
    idt.setModel(model)
    idt.setCoordinatesFileName(os.path.join(folder, "kinematics.mot"))
    idt.setExternalLoadsFileName(os.path.join(folder, "external_loads.xml"))
    idt.setLowpassCutoffFrequency(cutoff)
    idt.setStartTime(kin.getFirstTime())
    idt.setEndTime(kin.getLastTime())
    excluded = osim.ArrayStr()
    excluded.append("Actuators")
    idt.setExcludedForces(excluded)
    idt.setResultsDir(folder)
    idt.setOutputGenForceFileName("inverse_dynamics_tool.sto")
    if not idt.run():
        raise RuntimeError("InverseDynamicsTool failed")
    out = os.path.join(folder, "inverse_dynamics_tool.sto")
    table = osim.TimeSeriesTable(out)
    cols = _columns(table)
    names = [lab.rsplit("_", 1)[0] for lab in cols]
    rows = [list(r) for r in zip(*cols.values(), strict=True)]
    return {
        "time": list(table.getIndependentColumn()),
        "coordinates": names,
        "forces": rows,
        "file": out,
    }


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--folder", required=True)
    ap.add_argument("--tool", action="store_true")
    ap.add_argument("--cutoff", type=float, default=-1.0)
    args = ap.parse_args(argv)
    import opensim as osim

    osim.Logger.setLevelString("error")  # keep stdout clean for the JSON
    out = tool(args.folder, args.cutoff) if args.tool else recipe(args.folder)
    if any(not math.isfinite(v) for row in out["forces"] for v in row):
        raise RuntimeError("OpenSim returned non-finite generalized forces")
    sys.stdout.write("\n" + json.dumps(out) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
