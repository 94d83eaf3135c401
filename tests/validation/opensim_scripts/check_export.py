"""Standalone OpenSim 4.6 check of files written by runmad_drake.io (run in a subprocess).

Usage::

    python check_export.py --table FILE [--table FILE ...] [--external-loads XML]
                           [--model OSIM --kinematics MOT] [--model-info OSIM]
                           [--model OSIM --states STO]

Loads every ``--table`` with ``opensim.TimeSeriesTable`` and ``opensim.Storage``, an
ExternalLoads XML with ``opensim.ExternalLoads`` (and evaluates its forces from the data
file), and, with ``--model``/``--kinematics``, sets the model's coordinates from the
``.mot`` row by row and reports the ground positions of the ``CP_*`` contact markers;
``--model-info`` reports a model's mass, bodies, actuators and states, ``--model`` with
``--states`` makes a ``StatesTrajectory`` of a states file.
Prints one JSON object as the last line of stdout. Imports only opensim and the standard
library, never runmad_drake (opensim and casadi must not share a process).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys


def table_info(path: str) -> dict:
    import opensim as osim

    table = osim.TimeSeriesTable(path)
    labels = list(table.getColumnLabels())
    n = table.getNumRows()
    times = list(table.getIndependentColumn())
    rows = []
    for i in range(n):
        row = table.getRowAtIndex(i)
        rows.append([row[j] for j in range(row.size())])
    meta = {}
    for key in ("inDegrees", "nRows", "nColumns", "version"):
        if table.hasTableMetaDataKey(key):
            meta[key] = table.getTableMetaDataAsString(key)
    sto = osim.Storage(path)
    arr = sto.getColumnLabels()
    sto_labels = [arr.get(j) for j in range(arr.getSize())]
    first = sto.getStateVector(0)
    sto_first = [first.getTime()] + [first.getData().get(j) for j in range(first.getSize())]
    return {
        "labels": labels,
        "nrows": n,
        "ncols": table.getNumColumns(),
        "time": times,
        "data": rows,
        "metadata": meta,
        "storage_labels": sto_labels,
        "storage_nrows": sto.getSize(),
        "storage_in_degrees": bool(sto.isInDegrees()),
        "storage_first_row": sto_first,
    }


def external_loads_info(path: str) -> dict:
    """Load an ExternalLoads XML, apply its forces to a two-body model (calcn_r, calcn_l)
    and evaluate force, point and torque at the time of the data file's third row."""
    import opensim as osim

    ext = osim.ExternalLoads(path, True)
    datafile = ext.getDataFileName()
    full = datafile if os.path.isabs(datafile) else os.path.join(os.path.dirname(path), datafile)
    sto = osim.Storage(full)
    row = min(2, sto.getSize() - 1)
    t_eval = sto.getStateVector(row).getTime()
    model = osim.Model()
    bodies = {ext.get(i).get_applied_to_body() for i in range(ext.getSize())}
    for b in sorted(bodies):
        body = osim.Body(b, 1.0, osim.Vec3(0), osim.Inertia(1, 1, 1))
        model.addBody(body)
        model.addJoint(osim.FreeJoint("j_" + b, model.getGround(), body))
    forces = []
    efs = []
    for i in range(ext.getSize()):
        ef = ext.get(i).clone()
        forces.append(
            {
                "name": ef.getName(),
                "applied_to_body": ef.get_applied_to_body(),
                "force_expressed_in_body": ef.get_force_expressed_in_body(),
                "point_expressed_in_body": ef.get_point_expressed_in_body(),
                "force_identifier": ef.get_force_identifier(),
                "point_identifier": ef.get_point_identifier(),
                "torque_identifier": ef.get_torque_identifier(),
            }
        )
        ef.setDataSource(sto)
        model.addForce(ef)
        efs.append(ef)
    model.initSystem()
    for info, ef in zip(forces, efs, strict=True):
        f, p, m = ef.getForceAtTime(t_eval), ef.getPointAtTime(t_eval), ef.getTorqueAtTime(t_eval)
        info["force"] = [f.get(k) for k in range(3)]
        info["point"] = [p.get(k) for k in range(3)]
        info["torque"] = [m.get(k) for k in range(3)]
    return {
        "datafile": datafile,
        "n_forces": ext.getSize(),
        "eval_row": row,
        "eval_time": t_eval,
        "forces": forces,
    }


def markers_from_kinematics(model_path: str, mot_path: str) -> dict:
    import opensim as osim

    model = osim.Model(model_path)
    state = model.initSystem()
    cs = model.getCoordinateSet()
    table = osim.TimeSeriesTable(mot_path)
    in_deg = table.hasTableMetaDataKey("inDegrees") and (
        table.getTableMetaDataAsString("inDegrees").strip().lower() == "yes"
    )
    labels = list(table.getColumnLabels())
    markers = model.getMarkerSet()
    names = [markers.get(i).getName() for i in range(markers.getSize())]
    names = [n for n in names if n.startswith("CP_")]
    missing = [lab for lab in labels if not cs.contains(lab)]
    if missing:
        return {"error": f"coordinates not in model: {missing}"}
    positions = []
    for i in range(table.getNumRows()):
        row = table.getRowAtIndex(i)
        for j, lab in enumerate(labels):
            c = cs.get(lab)
            v = row[j]
            if in_deg and c.getMotionType() == osim.Coordinate.Rotational:
                v = math.radians(v)
            c.setValue(state, v, False)
        model.realizePosition(state)
        pos = []
        for n in names:
            loc = markers.get(n).getLocationInGround(state)
            pos.append([loc.get(0), loc.get(1), loc.get(2)])
        positions.append(pos)
    return {"marker_names": names, "positions": positions}


def model_info(path: str) -> dict:
    """Mass, bodies, actuators and states of a model file, and its document version."""
    import opensim as osim

    model = osim.Model(path)
    state = model.initSystem()
    bodies = model.getBodySet()
    forces = model.getForceSet()
    actuators = {}
    for i in range(forces.getSize()):
        f = forces.get(i)
        info = {"class": f.getConcreteClassName()}
        if info["class"] == "CoordinateActuator":
            ca = osim.CoordinateActuator.safeDownCast(f)
            info.update(coordinate=ca.get_coordinate(), optimal_force=ca.getOptimalForce(),
                        min_control=ca.getMinControl(), max_control=ca.getMaxControl())  # fmt: skip
        actuators[f.getName()] = info
    with open(path) as fh:
        head = fh.read(200)
    return {
        "name": model.getName(),
        "document_version": head.split('Version="', 1)[1].split('"', 1)[0],
        "mass_kg": model.getTotalMass(state),
        "body_mass_kg": {
            bodies.get(i).getName(): bodies.get(i).getMass() for i in range(bodies.getSize())
        },  # fmt: skip
        "actuators": actuators,
        "n_states": model.getNumStateVariables(),
    }


def states_trajectory(model_path: str, states_path: str) -> dict:
    """``StatesTrajectory.createFromStatesTable`` without allowing missing columns; the
    coordinate values and the activations of the first state as OpenSim reads them."""
    import opensim as osim

    model = osim.Model(model_path)
    model.initSystem()
    table = osim.TimeSeriesTable(states_path)
    traj = osim.StatesTrajectory.createFromStatesTable(model, table, False, False)
    first = traj.get(0)
    cs = model.getCoordinateSet()
    muscles = model.getMuscles()

    def value(path: str) -> float:
        return model.getStateVariableValue(first, path)

    coords = [cs.get(i) for i in range(cs.getSize())]
    names = [muscles.get(i).getName() for i in range(muscles.getSize())]
    return {
        "n_states": traj.getSize(),
        "times": [traj.get(i).getTime() for i in range(traj.getSize())],
        "values": {c.getName(): value(c.getAbsolutePathString() + "/value") for c in coords},
        "value_rows": [
            [
                model.getStateVariableValue(traj.get(i), c.getAbsolutePathString() + "/value")
                for c in coords
            ]
            for i in range(traj.getSize())
        ],
        "coordinates": [c.getName() for c in coords],
        "activation": {n: value(f"/forceset/{n}/activation") for n in names},
        "fiber_length": {n: value(f"/forceset/{n}/fiber_length") for n in names},
    }


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--table", action="append", default=[])
    ap.add_argument("--external-loads")
    ap.add_argument("--model")
    ap.add_argument("--kinematics")
    ap.add_argument("--model-info")
    ap.add_argument("--states", help="with --model: a states file for a StatesTrajectory")
    args = ap.parse_args(argv)
    import opensim as osim

    osim.Logger.setLevelString("error")  # keep stdout clean for the JSON
    out: dict = {"opensim_version": osim.__version__, "tables": {}}
    for path in args.table:
        out["tables"][path] = table_info(path)
    if args.external_loads:
        out["external_loads"] = external_loads_info(args.external_loads)
    if args.model and args.kinematics:
        out["markers"] = markers_from_kinematics(args.model, args.kinematics)
    if args.model_info:
        out["model"] = model_info(args.model_info)
    if args.model and args.states:
        out["states_trajectory"] = states_trajectory(args.model, args.states)
    sys.stdout.write("\n" + json.dumps(out) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
