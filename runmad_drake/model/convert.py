"""Convert the runMaD OpenSim model (gait3d_pelvis213.osim) to ``models/runmad.sdf`` plus
the sidecar ``models/runmad.json``.

Run ``python -m runmad_drake.model.convert [--shared DIR] [--out DIR]``. The output is
deterministic: re-running reproduces the committed files byte for byte.

How the .osim joints become Drake joints (all 1-dof, chained through massless links):

* An OpenSim ``CustomJoint`` gives ``X_FM(q) = [R(q), p(q)]`` with the rotation a
  body-fixed sequence ``R = R(a1, f1) · R(a2, f2) · R(a3, f3)`` (axis a2 expressed in the frame
  already rotated by the first rotation, ...) and the translation ``p = Σ f_i(q) t_i``
  along the axes t_i fixed in the parent joint frame F. (Checked against OpenSim 4.6 in
  ``tests/validation/test_model_opensim.py``: body origins agree to < 1e-12 m.)
* Drake realisation: F (on the parent, at ``location_in_parent``/``orientation_in_parent``)
  → prismatic t1 → prismatic t2 → prismatic t3 → revolute a1 → revolute a2 → revolute a3
  → M (on the child, at ``location``/``orientation``), skipping primitives whose function
  is the constant 0. Intermediate links have mass 0 and inertia 0.
* Pelvis: prismatic x, y, z in ground (pelvis_tx/ty/tz), then revolute y
  (pelvis_rotation), x (pelvis_obliquity), z (pelvis_tilt).
* Hips, lumbar, shoulders: three chained revolutes in the .osim axis order.
* Knee: prismatic x (``knee_tx_<s>``) and prismatic y (``knee_ty_<s>``) in the femur frame,
  positions prescribed as functions of the knee angle (sidecar ``knee_coupling``), then
  revolute z (``knee_angle_<s>``).
* Ankle, subtalar, mtp, elbow, pro/sup: one revolute about the .osim's oblique axis.
* Wrists (locked coordinates, value 0): weld.

Drake joint names equal the .osim coordinate names for every DOF. The two tali are
massless (mass 0, inertia 0), everything else keeps the .osim mass and inertia.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix

from runmad_drake import osim_scripts
from runmad_drake.constants import (
    ARM_ACTUATOR_NAME,
    ARM_CONTROL_LIMIT,
    ARM_TORQUE_SCALE,
    BODY_MASS,
    GRAVITY,
)
from runmad_drake.model import muscle_fit
from runmad_drake.model.knee import Polynomial, SimmSpline
from runmad_drake.model.mirror import coordinate_mirror_signs
from runmad_drake.model.osim import Joint, OsimModel, euler_xyz_body_fixed, parse_osim
from runmad_drake.model.paths import (
    BUNDLED_TRACKING_DIR,
    MODELS_DIR,
    OPENSIM_MODEL_PATH,
    SHARED_RUNMAD_DIR,
)

#: Bodies treated as massless (the paper and the toolbox leave the talus mass out).
MASSLESS_BODIES = ("talus_r", "talus_l")
#: Toolbox commit the reference data comes from.
TOOLBOX_COMMIT = "9bc6cedcc96c54cd279f4ac54fcb5a811e416e53"
OSIM_NAME = "gait3d_pelvis213.osim"
FORMAT_VERSION = 1


# ----------------------------------------------------------------------------------------
# small helpers
def _fmt(x: float) -> str:
    """Deterministic float formatting for the SDF (shortest repr, no -0)."""
    x = float(x)
    if x == 0.0:
        return "0"
    return repr(x)


def _vec(v) -> str:
    return " ".join(_fmt(a) for a in v)


def _rpy(R: np.ndarray) -> np.ndarray:
    """SDFormat roll-pitch-yaw (R = Rz(y)·Ry(p)·Rx(r)) of a rotation matrix.

    Drake's conversion handles the gimbal-lock case (pitch = ±90°, e.g. capsules along y).
    """
    return RollPitchYaw(RotationMatrix(np.asarray(R, dtype=float))).vector()


def _pose(p: np.ndarray, R: np.ndarray | None = None) -> str:
    rpy = np.zeros(3) if R is None else _rpy(R)
    vals = [0.0 if abs(v) < 1e-15 else v for v in (*p, *rpy)]
    return _vec(vals)


def _align_z(direction: np.ndarray) -> np.ndarray:
    """A rotation whose z axis is ``direction`` (for capsules)."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def _cell(v: str):
    """CSV cell → JSON value: '' and 'nan' → None, ints, floats, else the string."""
    s = v.strip()
    if s == "" or s.lower() == "nan":
        return None
    try:
        return int(s)
    except ValueError:
        pass
    try:
        f = float(s)
    except ValueError:
        return s
    return None if math.isnan(f) else f


def _read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return [{k: _cell(v) for k, v in row.items()} for row in csv.DictReader(fh)]


# ----------------------------------------------------------------------------------------
# joints
def _joint_primitives(joint: Joint) -> list[dict]:
    """The Drake 1-dof primitives of one .osim joint: dicts with ``name``, ``type``
    ("prismatic"/"revolute"), ``axis`` (3,) in F, ``coordinate`` and ``role``."""
    locked = {c.name for c in joint.coordinates if c.locked}
    prims: list[dict] = []
    trans = [a for a in joint.axes if a.kind == "translation"]
    rots = [a for a in joint.axes if a.kind == "rotation"]
    side = joint.name[-1]
    for ax in trans + rots:
        fn = ax.function
        if fn["type"] == "Constant":
            if fn["value"] != 0.0:
                raise NotImplementedError(f"nonzero constant transform in {joint.name}")
            continue
        if ax.coordinate in locked:
            continue
        if fn["type"] == "LinearFunction":
            if fn["coefficients"] != [1.0, 0.0]:
                raise NotImplementedError(f"non-identity LinearFunction in {joint.name}")
            role = "dof"
            name = ax.coordinate
        elif fn["type"] == "SimmSpline":
            if ax.kind != "translation" or not joint.name.startswith("knee"):
                raise NotImplementedError(f"unexpected spline in {joint.name}")
            role = "knee_translation"
            name = {0: f"knee_tx_{side}", 1: f"knee_ty_{side}"}[int(np.argmax(np.abs(ax.axis)))]
        else:
            raise NotImplementedError(fn["type"])
        prims.append(
            {
                "name": name,
                "type": "prismatic" if ax.kind == "translation" else "revolute",
                "axis": ax.axis / np.linalg.norm(ax.axis),
                "coordinate": ax.coordinate,
                "role": role,
            }
        )
    return prims


# ----------------------------------------------------------------------------------------
# visual geometry (no meshes available: simple shapes sized from the segment geometry)
def _visuals(model: OsimModel, knee_x0: dict, knee_y0: dict) -> dict[str, list[tuple]]:
    def child_loc(joint_name: str) -> np.ndarray:
        return next(j for j in model.joints if j.name == joint_name).location_in_parent

    vis: dict[str, list[tuple]] = {}
    for s, sg in (("r", 1.0), ("l", -1.0)):
        knee = np.array([knee_x0[s], knee_y0[s], 0.0])
        vis[f"femur_{s}"] = [("capsule", np.zeros(3), knee, 0.055)]
        vis[f"tibia_{s}"] = [("capsule", np.zeros(3), child_loc(f"ankle_{s}"), 0.042)]
        vis[f"talus_{s}"] = [("sphere", np.zeros(3), 0.03)]
        vis[f"calcn_{s}"] = [
            ("ellipsoid", np.array([0.09, 0.005, 0.0]), np.array([0.11, 0.03, 0.045]))
        ]
        vis[f"toes_{s}"] = [
            ("ellipsoid", np.array([0.03, 0.0, -0.005 * sg]), np.array([0.04, 0.02, 0.045]))
        ]
        vis[f"humerus_{s}"] = [("capsule", np.zeros(3), child_loc(f"elbow_{s}"), 0.04)]
        vis[f"ulna_{s}"] = [("capsule", np.zeros(3), child_loc(f"radius_hand_{s}"), 0.025)]
        vis[f"radius_{s}"] = [("capsule", np.zeros(3), child_loc(f"radius_hand_{s}"), 0.02)]
        vis[f"hand_{s}"] = [
            ("ellipsoid", np.array([0.0, -0.07, 0.0]), np.array([0.025, 0.075, 0.045]))
        ]
    vis["pelvis"] = [("ellipsoid", np.array([-0.07, -0.01, 0.0]), np.array([0.09, 0.08, 0.14]))]
    sh = child_loc("acromial_r")
    vis["torso"] = [
        ("ellipsoid", np.array([-0.03, 0.22, 0.0]), np.array([0.11, 0.22, 0.15])),
        ("capsule", np.array([-0.03, sh[1], -sh[2]]), np.array([-0.03, sh[1], sh[2]]), 0.05),
        ("sphere", np.array([0.0, sh[1] + 0.2, 0.0]), 0.1),
    ]
    return vis


def _visual_xml(body: str, shapes: list[tuple]) -> list[str]:
    out = []
    for i, sh in enumerate(shapes):
        if sh[0] == "capsule":
            _, a, b, r = sh
            d = b - a
            length = float(np.linalg.norm(d))
            pose = _pose((a + b) / 2.0, _align_z(d))
            geom = f"<capsule><radius>{_fmt(r)}</radius><length>{_fmt(length)}</length></capsule>"
        elif sh[0] == "sphere":
            _, c, r = sh
            pose = _pose(c)
            geom = f"<sphere><radius>{_fmt(r)}</radius></sphere>"
        else:
            _, c, radii = sh
            pose = _pose(c)
            geom = f"<ellipsoid><radii>{_vec(radii)}</radii></ellipsoid>"
        out += [
            f'      <visual name="{body}_visual{i}">',
            f"        <pose>{pose}</pose>",
            f"        <geometry>{geom}</geometry>",
            "        <material><diffuse>0.8 0.65 0.55 1</diffuse></material>",
            "      </visual>",
        ]
    return out


def _inertial_xml(mass: float, com: np.ndarray, inertia: np.ndarray) -> list[str]:
    i = inertia
    return [
        "      <inertial>",
        f"        <pose>{_pose(com)}</pose>",
        f"        <mass>{_fmt(mass)}</mass>",
        "        <inertia>",
        f"          <ixx>{_fmt(i[0, 0])}</ixx><ixy>{_fmt(i[0, 1])}</ixy><ixz>{_fmt(i[0, 2])}</ixz>",
        f"          <iyy>{_fmt(i[1, 1])}</iyy><iyz>{_fmt(i[1, 2])}</iyz><izz>{_fmt(i[2, 2])}</izz>",
        "        </inertia>",
        "      </inertial>",
    ]


def build_sdf(model: OsimModel, knee_x0: dict, knee_y0: dict) -> tuple[str, dict]:
    """SDFormat 1.9 text of the Drake model and the ``drake_joints`` sidecar record."""
    lines = [
        '<?xml version="1.0"?>',
        "<!-- Generated by python -m runmad_drake.model.convert from gait3d_pelvis213.osim",
        "     (runMaD, BioMAC-Sim-Toolbox, Apache-2.0; see models/NOTICE). Do not edit. -->",
        '<sdf version="1.9">',
        '  <model name="runmad">',
    ]
    vis = _visuals(model, knee_x0, knee_y0)
    drake_joints: dict = {"dofs": {}, "knee_translations": {}, "welds": [], "chains": {}}
    zero3 = np.zeros((3, 3))
    for body in model.bodies:
        joint = body.joint
        if joint is None:
            continue
        parent = "world" if joint.parent == "ground" else joint.parent
        parent_frame = "__model__" if parent == "world" else parent
        R_PF = euler_xyz_body_fixed(joint.orientation_in_parent)
        R_BM = euler_xyz_body_fixed(joint.orientation)
        # X_MB = inverse(X_BM)
        R_MB = R_BM.T
        p_MB = -R_BM.T @ joint.location
        prims = _joint_primitives(joint)
        chain = []
        prev = parent
        prev_frame = parent_frame
        if not prims:
            # weld (locked wrist at its default value 0)
            for c in joint.coordinates:
                assert c.locked and c.default_value == 0.0
            jn = joint.name
            lines += [
                f'    <joint name="{jn}" type="fixed">',
                f'      <pose relative_to="{parent_frame}">'
                f"{_pose(joint.location_in_parent, R_PF)}</pose>",
                f"      <parent>{parent}</parent><child>{body.name}</child>",
                "    </joint>",
            ]
            drake_joints["welds"].append(jn)
            link_pose = f'<pose relative_to="{jn}">{_pose(p_MB, R_MB)}</pose>'
        for k, pr in enumerate(prims):
            last = k == len(prims) - 1
            child = body.name if last else f"{joint.name}_link{k + 1}"
            jpose = _pose(joint.location_in_parent, R_PF) if k == 0 else _pose(np.zeros(3))
            lines += [
                f'    <joint name="{pr["name"]}" type="{pr["type"]}">',
                f'      <pose relative_to="{prev_frame}">{jpose}</pose>',
                f"      <parent>{prev}</parent><child>{child}</child>",
                f"      <axis><xyz>{_vec(pr['axis'])}</xyz></axis>",
                "    </joint>",
            ]
            if not last:
                lines += [
                    f'    <link name="{child}">',
                    f'      <pose relative_to="{pr["name"]}">{_pose(np.zeros(3))}</pose>',
                    *_inertial_xml(0.0, np.zeros(3), zero3),
                    "    </link>",
                ]
            else:
                link_pose = f'<pose relative_to="{pr["name"]}">{_pose(p_MB, R_MB)}</pose>'
            chain.append(pr["name"])
            if pr["role"] == "dof":
                drake_joints["dofs"][pr["coordinate"]] = {"joint": pr["name"], "type": pr["type"]}
            else:
                drake_joints["knee_translations"].setdefault(pr["coordinate"], []).append(
                    pr["name"]
                )
            prev = child
            prev_frame = child
        drake_joints["chains"][joint.name] = chain
        massless = body.name in MASSLESS_BODIES
        lines += [
            f'    <link name="{body.name}">',
            f"      {link_pose}",
            *_inertial_xml(
                0.0 if massless else body.mass,
                body.mass_center,
                zero3 if massless else body.inertia,
            ),
            *_visual_xml(body.name, vis.get(body.name, [])),
            "    </link>",
        ]
    for mk in model.markers:
        if not mk.name.startswith("CP_"):
            continue
        lines += [
            f'    <frame name="{mk.name}" attached_to="{mk.body}">',
            f"      <pose>{_pose(mk.location)}</pose>",
            "    </frame>",
        ]
    lines += ["  </model>", "</sdf>", ""]
    return "\n".join(lines), drake_joints


# ----------------------------------------------------------------------------------------
def build_sidecar(model: OsimModel, shared: Path, osim_sha: str, drake_joints: dict) -> dict:
    """The sidecar dict (see docs/ARCHITECTURE.md, ``format_version`` 1)."""
    dofs = _read_csv(shared / "dofs.csv")
    muscles_csv = _read_csv(shared / "muscles.csv")
    contacts = _read_csv(shared / "contact_points.csv")
    poly = json.loads((shared / "muscle_polynomials.json").read_text())
    kc = json.loads((shared / "knee_coupling.json").read_text())
    contact_model = json.loads((shared / "contact_model.json").read_text())

    osim_unlocked = [c.name for c in model.coordinates if not c.locked]
    if [d["name"] for d in dofs] != osim_unlocked:
        raise ValueError("dofs.csv order differs from the .osim unlocked coordinates")
    if [m["name"] for m in muscles_csv] != model.muscle_names:
        raise ValueError("muscles.csv order differs from the .osim muscles")

    for d, (partner, sign) in zip(dofs, coordinate_mirror_signs(model).values(), strict=True):
        d["mirror_partner"], d["mirror_sign"] = partner, sign  # dynamics.mirror.mirror_map

    muscles = []
    for row, pm in zip(muscles_csv, poly["muscles"], strict=True):
        assert pm["name"] == row["name"]
        rec = dict(row)
        rec["dof_names"] = str(row["dof_names"]).split(";") if row["dof_names"] else []
        if rec["dof_names"] != pm["dof_names"]:
            raise ValueError(f"dof_names mismatch for {row['name']}")
        rec["path"] = {
            "dof_names": pm["dof_names"],
            "exponents": pm["exponents"],
            "coefficients_m": pm["coefficients_m"],
        }
        muscles.append(rec)

    fit_range = {}
    for d in dofs:
        r = poly["range_muscleMoment_rad"][d["name"]]
        fit_range[d["name"]] = None if r[0] is None else [float(r[0]), float(r[1])]

    knee: dict = {}
    for f in kc["custom_joint_functions"]:
        side = f["joint"][-1]
        axis = "x" if f["transform_axis"] == "translation1" else "y"
        j = next(jj for jj in model.joints if jj.name == f["joint"])
        knee.setdefault(
            f["joint"], {"coordinate": f["coordinates"][0], "side": side, "parent": j.parent}
        )
        knee[f["joint"]][axis] = {
            "axis": f["axis"],
            "drake_joint": f"knee_t{axis}_{side}",
            "spline_x": f["function"]["x"],
            "spline_y": f["function"]["y"],
            "offset_m": float(j.location_in_parent[0 if axis == "x" else 1]),
            "polyfit4_coefs_highest_first": f["toolbox_polyfit4_coefs_highest_first"],
        }

    masses = {b.name: (0.0 if b.name in MASSLESS_BODIES else b.mass) for b in model.bodies[1:]}
    total_plant = float(sum(masses.values()))
    if abs(total_plant - BODY_MASS) > 1e-9:
        raise ValueError(f"plant mass {total_plant} != BODY_MASS {BODY_MASS}")
    return {
        "format_version": FORMAT_VERSION,
        "generator": "python -m runmad_drake.model.convert",
        "source": {
            "osim_file": OSIM_NAME,
            "osim_sha256": osim_sha,
            "toolbox_repository": "https://github.com/mad-lab-fau/BioMAC-Sim-Toolbox",
            "toolbox_commit": TOOLBOX_COMMIT,
            "license": "Apache-2.0, see models/NOTICE",
        },
        "gravity": [0.0, -GRAVITY, 0.0],
        "body_mass_kg": masses,
        "osim_body_mass_kg": {b.name: b.mass for b in model.bodies[1:]},
        "massless_bodies": list(MASSLESS_BODIES),
        "total_mass_kg": total_plant,
        "osim_total_mass_kg": float(sum(b.mass for b in model.bodies[1:])),
        "body_weight_N": total_plant * GRAVITY,
        "dof_names": [d["name"] for d in dofs],
        "dofs": dofs,
        "locked_coordinates": [c.name for c in model.coordinates if c.locked],
        "muscle_names": [m["name"] for m in muscles],
        "muscles": muscles,
        "muscle_path_rule": poly["evaluation_rule"],
        "muscle_fit_settings": poly["fit_settings"],
        "fit_range_rad": fit_range,
        "worked_examples": poly["worked_examples"],
        "contact_points": [
            {
                "name": c["osim_marker"],
                "toolbox_name": c["toolbox_CP_name"],
                "body": c["body"],
                "position_m": [float(c["x_m"]), float(c["y_m"]), float(c["z_m"])],
            }
            for c in contacts
        ],
        "knee_coupling": knee,
        "drake_joints": drake_joints,
        "contact_model": contact_model,
    }


def write_opensim_model(source: Path, dofs: list[dict], out: Path) -> dict:
    """The OpenSim model that matches the plant, written by OpenSim itself (own process).

    From the runMaD ``.osim`` ``source``: the current file format, the name ``runmad``, the
    :data:`MASSLESS_BODIES` massless as in the plant, and one ``CoordinateActuator`` per
    torque-actuated DOF named :data:`~runmad_drake.constants.ARM_ACTUATOR_NAME` (the
    ``controls.sto`` column), optimal force 1 N·m (its control is the torque in N·m),
    controls within ±ARM_CONTROL_LIMIT·ARM_TORQUE_SCALE = ±50 N·m.

    Args:
        source: the runMaD ``.osim``.
        dofs: the sidecar's 33 DOF records (``torque_actuated``).
        out: the file to write (``models/runmad.osim``).

    Returns:
        What the script reports (total mass [kg], actuators, number of states).
    """
    limit = ARM_CONTROL_LIMIT * ARM_TORQUE_SCALE
    actuators = [
        f"{ARM_ACTUATOR_NAME.format(dof=d['name'])}:{d['name']}:{limit:g}"
        for d in dofs
        if d.get("torque_actuated")
    ]
    args = ["--source", str(source), "--out", str(out), "--name", "runmad"]
    args += ["--massless", *MASSLESS_BODIES]
    for a in actuators:
        args += ["--actuator", a]
    return osim_scripts.run("make_model", args)


def refit_muscle_paths(sidecar: dict, osim_model: Path, work: Path) -> None:
    """Replace the sidecar's muscle path polynomials by fits to OpenSim over the widened
    ranges (:mod:`runmad_drake.model.muscle_fit`), in place: every muscle's ``path``
    (the toolbox's stays as ``path_toolbox``), ``fit_range_rad`` (the toolbox's as
    ``fit_range_toolbox_rad``) and ``muscle_refit`` (settings, ranges, fit errors).

    Args:
        sidecar: from :func:`build_sidecar`.
        osim_model: the OpenSim model to sample (``models/runmad.osim``).
        work: a folder for the sample files.
    """
    toolbox = sidecar["fit_range_rad"]
    files = [BUNDLED_TRACKING_DIR / f for f in muscle_fit.TRACKING_FILES]
    negated = [d["name"] for d in sidecar["dofs"] if d["mirror_partner"] == d["name"]
               and d["mirror_sign"] < 0]  # fmt: skip
    data = muscle_fit.data_angle_ranges(files)
    ranges = muscle_fit.widened_fit_ranges(toolbox, data, symmetric=negated)
    groups: dict[tuple[str, ...], list[dict]] = {}
    for rec in sidecar["muscles"]:
        groups.setdefault(tuple(rec["path"]["dof_names"]), []).append(rec)
    keys = list(groups)
    poses = [muscle_fit.grid([ranges[d] for d in key]) for key in keys]
    request = [
        {"coordinates": list(key), "values": pose.tolist(),
         "muscles": [r["name"] for r in groups[key]]}
        for key, pose in zip(keys, poses, strict=True)
    ]  # fmt: skip
    (work / "poses.json").write_text(json.dumps(request))
    osim_scripts.run("sample_paths", ["--model", str(osim_model), "--poses",
                     str(work / "poses.json"), "--out", str(work / "samples.json")])  # fmt: skip
    samples = json.loads((work / "samples.json").read_text())
    fits = {}
    for key, pose, sample in zip(keys, poses, samples, strict=True):
        lengths, arms = np.array(sample["lengths"]), np.array(sample["moment_arms"])
        for i, rec in enumerate(groups[key]):
            exps, coefs, fit = muscle_fit.fit_path(pose, lengths[:, i], arms[:, i, :])
            rec["path_toolbox"] = rec["path"]
            rec["path"] = {"dof_names": list(key), "exponents": exps, "coefficients_m": coefs}
            fits[rec["name"]] = {k: round(v, 9) for k, v in fit.items()}
    sidecar["fit_range_toolbox_rad"] = toolbox
    sidecar["fit_range_rad"] = ranges
    sidecar["muscle_refit"] = {
        "source": f"OpenSim {OPENSIM_MODEL_PATH.name}: Muscle.getLength, computeMomentArm",
        "grid_steps": muscle_fit.GRID_STEPS,
        "max_order": muscle_fit.MAX_ORDER,
        "max_terms": muscle_fit.MAX_TERMS,
        "min_improvement": muscle_fit.MIN_IMPROVEMENT,
        "ranges_from": [f.name for f in files],
        "fit_rms_m": fits,
    }


def convert(shared: Path = SHARED_RUNMAD_DIR, out: Path = MODELS_DIR) -> tuple[Path, Path]:
    """Read ``shared``/gait3d_pelvis213.osim and its tables; write ``out``/runmad.sdf,
    ``out``/runmad.json (with the muscle paths refitted to OpenSim,
    :func:`refit_muscle_paths`), a byte copy of the .osim and the matching OpenSim model
    ``out``/runmad.osim (:func:`write_opensim_model`). Needs OpenSim (own process).
    Returns the (sdf, json) paths."""
    shared = Path(shared)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    osim_path = shared / OSIM_NAME
    osim_bytes = osim_path.read_bytes()
    model = parse_osim(osim_path)
    kc = json.loads((shared / "knee_coupling.json").read_text())
    x0: dict = {}
    y0: dict = {}
    for f in kc["custom_joint_functions"]:
        s = f["joint"][-1]
        val = float(SimmSpline(f["function"]["x"], f["function"]["y"])(0.0))
        (x0 if f["transform_axis"] == "translation1" else y0)[s] = val
        # sanity: the toolbox polynomial is a close fit of the spline
        assert abs(float(Polynomial(f["toolbox_polyfit4_coefs_highest_first"])(0.0)) - val) < 2e-3
    sdf, drake_joints = build_sdf(model, x0, y0)
    sidecar = build_sidecar(model, shared, hashlib.sha256(osim_bytes).hexdigest(), drake_joints)
    sdf_path = out / "runmad.sdf"
    json_path = out / "runmad.json"
    if not osim_scripts.opensim_installed():
        raise osim_scripts.OpenSimUnavailable(
            "the converter fits the muscle paths to OpenSim: pip install 'runmad_drake[validate]'"
        )
    write_opensim_model(osim_path, sidecar["dofs"], out / OPENSIM_MODEL_PATH.name)
    with tempfile.TemporaryDirectory() as work:
        refit_muscle_paths(sidecar, out / OPENSIM_MODEL_PATH.name, Path(work))
    sdf_path.write_text(sdf)
    json_path.write_text(json.dumps(sidecar, indent=1, ensure_ascii=False) + "\n")
    if (out / OSIM_NAME).resolve() != osim_path.resolve():
        shutil.copyfile(osim_path, out / OSIM_NAME)
    return sdf_path, json_path


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=SHARED_RUNMAD_DIR, help="reference data dir")
    ap.add_argument("--out", type=Path, default=MODELS_DIR, help="output dir (models/)")
    args = ap.parse_args(argv)
    sdf, js = convert(args.shared, args.out)
    print(f"wrote {sdf} and {js}")


if __name__ == "__main__":
    main()
