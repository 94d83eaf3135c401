"""OpenSim-side reference evaluations for the model parity tests (run as a subprocess).

Usage: ``python opensim_eval.py IN.json OUT.json``. Never imported by the package (OpenSim
and casadi cannot live in one process). Exit code 3 if ``import opensim`` fails.

IN.json keys:
  osim (path), talus_massless (bool: set talus_r/l mass and inertia to 0),
  strip_forces (bool: remove every force/muscle, for mass matrix and inverse dynamics),
  dof_names (33 names), q (N, 33) [rad or m], qdot (N, 33), qddot (N, 33),
  want: subset of ["info", "kinematics", "mass_matrix", "inverse_dynamics", "muscles",
  "spline"], spline_theta (K,) knee angles for the spline check, muscle_dofs
  {muscle: [dof names]} for the moment arms.
OUT.json: the requested results, all in OpenSim's coordinates restricted to dof_names
(which are the 33 unlocked coordinates); locked coordinates kept at 0 with zero speed.
"""

from __future__ import annotations

import json
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

try:
    import opensim as osim
except Exception as exc:  # pragma: no cover - exercised only without opensim
    print(f"opensim unavailable: {exc}", file=sys.stderr)
    sys.exit(3)

import numpy as np


def _prepare_osim(src: str, talus_massless: bool, strip_forces: bool) -> str:
    tree = ET.parse(src)
    root = tree.getroot()
    model = root.find("Model")
    if talus_massless:
        for b in model.find("BodySet/objects").findall("Body"):
            if b.get("name") in ("talus_r", "talus_l"):
                b.find("mass").text = "0"
                for k in ("xx", "yy", "zz", "xy", "xz", "yz"):
                    el = b.find(f"inertia_{k}")
                    if el is not None:
                        el.text = "0"
    if strip_forces:
        fs = model.find("ForceSet")
        if fs is not None:
            objs = fs.find("objects")
            for child in list(objs):
                objs.remove(child)
            groups = fs.find("groups")
            if groups is not None:
                for child in list(groups):
                    groups.remove(child)
    fd, path = tempfile.mkstemp(suffix=".osim")
    with open(fd, "wb") as fh:
        tree.write(fh, encoding="UTF-8", xml_declaration=True)
    return path


def main() -> None:
    inp = json.loads(Path(sys.argv[1]).read_text())
    want = set(inp.get("want", []))
    osim.Logger.setLevelString("error")
    path = _prepare_osim(
        inp["osim"], bool(inp.get("talus_massless")), bool(inp.get("strip_forces"))
    )
    model = osim.Model(path)
    state = model.initSystem()
    cs = model.getCoordinateSet()
    coords = {cs.get(i).getName(): cs.get(i) for i in range(cs.getSize())}
    dof_names = inp["dof_names"]
    nq, nu = state.getNQ(), state.getNU()

    # coordinate -> Q and U index, found by setting one coordinate at a time
    q_index, u_index = {}, {}
    for name, c in coords.items():
        state.updQ().setToZero()
        state.updU().setToZero()
        c.setValue(state, 0.123, False)
        c.setSpeedValue(state, 0.321)
        Q = np.array([state.getQ().get(i) for i in range(nq)])
        U = np.array([state.getU().get(i) for i in range(nu)])
        q_index[name] = int(np.argmax(np.abs(Q - 0.0)))
        u_index[name] = int(np.argmax(np.abs(U)))
    uidx = np.array([u_index[n] for n in dof_names])
    out: dict = {}

    if "info" in want:
        out["coordinates"] = [
            {
                "name": n,
                "default_value": c.getDefaultValue(),
                "range": [c.getRangeMin(), c.getRangeMax()],
                "locked": bool(c.getDefaultLocked()),
            }
            for n, c in coords.items()
        ]
        out["bodies"] = [
            {
                "name": model.getBodySet().get(i).getName(),
                "mass": model.getBodySet().get(i).getMass(),
            }
            for i in range(model.getBodySet().getSize())
        ]
        out["gravity"] = [model.getGravity().get(i) for i in range(3)]
        out["total_mass"] = model.getTotalMass(state)

    if "spline" in want:
        res = {}
        for jn in ("knee_r", "knee_l"):
            st = osim.CustomJoint.safeDownCast(model.getJointSet().get(jn)).getSpatialTransform()
            for k, ax in ((3, "x"), (4, "y")):
                f = st.getTransformAxis(k).getFunction()
                vals, d1, d2 = [], [], []
                for th in inp["spline_theta"]:
                    x = osim.Vector(1, float(th))
                    vals.append(f.calcValue(x))
                    d1.append(f.calcDerivative(osim.StdVectorInt([0]), x))
                    d2.append(f.calcDerivative(osim.StdVectorInt([0, 0]), x))
                res[f"{jn}_{ax}"] = {"value": vals, "d1": d1, "d2": d2}
        out["spline"] = res

    q = np.atleast_2d(np.asarray(inp.get("q", []), dtype=float))
    qdot = np.atleast_2d(np.asarray(inp.get("qdot", np.zeros_like(q)), dtype=float))
    qddot = np.atleast_2d(np.asarray(inp.get("qddot", np.zeros_like(q)), dtype=float))
    kin_bodies, kin_markers, mass, idyn, lengths, marms = [], [], [], [], [], []
    muscles = model.getMuscles()
    muscle_dofs = inp.get("muscle_dofs", {})
    for p in range(q.shape[0] if q.size else 0):
        state.updQ().setToZero()
        state.updU().setToZero()
        for n, c in coords.items():
            if n not in dof_names:
                c.setValue(state, 0.0, False)
        for j, n in enumerate(dof_names):
            state.updQ().set(q_index[n], float(q[p, j]))
            state.updU().set(u_index[n], float(qdot[p, j]))
        model.realizeVelocity(state)
        if "kinematics" in want:
            bs = model.getBodySet()
            kin_bodies.append(
                {
                    bs.get(i).getName(): [
                        bs.get(i).getPositionInGround(state).get(k) for k in range(3)
                    ]
                    for i in range(bs.getSize())
                }
            )
            ms = model.getMarkerSet()
            kin_markers.append(
                {
                    ms.get(i).getName(): [
                        ms.get(i).getLocationInGround(state).get(k) for k in range(3)
                    ]
                    for i in range(ms.getSize())
                }
            )
        if "mass_matrix" in want:
            M = osim.Matrix()
            model.getMatterSubsystem().calcM(state, M)
            Mn = np.array([[M.get(i, k) for k in range(nu)] for i in range(nu)])
            mass.append(Mn[np.ix_(uidx, uidx)].tolist())
        if "inverse_dynamics" in want:
            model.realizeDynamics(state)
            udot = osim.Vector(nu, 0.0)
            for j in range(len(dof_names)):
                udot.set(int(uidx[j]), float(qddot[p, j]))
            tau = osim.InverseDynamicsSolver(model).solve(state, udot)
            idyn.append([tau.get(int(i)) for i in uidx])
        if "muscles" in want:
            model.realizePosition(state)
            lens, arms = [], []
            for i in range(muscles.getSize()):
                mu = muscles.get(i)
                lens.append(mu.getLength(state))
                arms.append(
                    [
                        mu.computeMomentArm(state, coords[d])
                        for d in muscle_dofs.get(mu.getName(), [])
                    ]
                )
            lengths.append(lens)
            marms.append(arms)
    if "kinematics" in want:
        out["body_origins"] = kin_bodies
        out["markers"] = kin_markers
    if "mass_matrix" in want:
        out["mass_matrix"] = mass
    if "inverse_dynamics" in want:
        out["inverse_dynamics"] = idyn
    if "muscles" in want:
        out["muscle_names"] = [muscles.get(i).getName() for i in range(muscles.getSize())]
        out["lengths"] = lengths
        out["moment_arms"] = marms
    Path(sys.argv[2]).write_text(json.dumps(out))
    Path(path).unlink()


if __name__ == "__main__":
    main()
