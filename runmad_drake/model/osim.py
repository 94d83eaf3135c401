"""Minimal parser of the OpenSim 3.x ``.osim`` format used by runMaD (gait3d_pelvis213).

Only what the converter needs: bodies (mass, centre of mass, inertia), their joints
(CustomJoint spatial transforms, joint frames), coordinates and markers. Pure
``xml.etree``; OpenSim itself is never imported by the package.

Joint-frame convention (OpenSim 3.x, verified against OpenSim 4.6 by the parity tests):
the joint frame F on the parent P is at ``location_in_parent`` with orientation
``orientation_in_parent`` (body-fixed X-Y-Z Euler angles, rad); the joint frame M on the
child B is at ``location`` with ``orientation``. ``X_GB = X_GP · X_PF · X_FM(q) · X_BM⁻¹``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class TransformAxis:
    """One axis of an OpenSim ``SpatialTransform``.

    ``kind`` is ``"rotation"`` or ``"translation"``; ``axis`` (3,) unit vector in the
    joint's parent frame F (its interpretation for rotations 2, 3 is body-fixed, see
    :mod:`runmad_drake.model.convert`); ``coordinate`` the driving coordinate name or
    ``None``; ``function`` a dict: ``{"type": "LinearFunction", "coefficients": [a, b]}``,
    ``{"type": "Constant", "value": c}`` or ``{"type": "SimmSpline", "x": [...], "y": [...]}``.
    """

    name: str
    kind: str
    axis: np.ndarray
    coordinate: str | None
    function: dict


@dataclass
class Coordinate:
    """An OpenSim coordinate: name, default value, range [rad or m], locked/clamped flags."""

    name: str
    default_value: float
    range: tuple[float, float]
    locked: bool
    clamped: bool


@dataclass
class Joint:
    """A CustomJoint (or WeldJoint) of the .osim, attached to its child body.

    Frames: ``location_in_parent`` (3,) [m] and ``orientation_in_parent`` (3,) [rad, XYZ
    body-fixed] give F in the parent body; ``location``/``orientation`` give M in the child.
    """

    name: str
    type: str
    parent: str
    child: str
    location_in_parent: np.ndarray
    orientation_in_parent: np.ndarray
    location: np.ndarray
    orientation: np.ndarray
    coordinates: list[Coordinate] = field(default_factory=list)
    axes: list[TransformAxis] = field(default_factory=list)


@dataclass
class Body:
    """An OpenSim body: mass [kg], centre of mass (3,) [m, body frame], inertia (3, 3)
    [kg m², about the centre of mass, body axes], and its parent joint (``None`` for ground)."""

    name: str
    mass: float
    mass_center: np.ndarray
    inertia: np.ndarray
    joint: Joint | None


@dataclass
class Marker:
    """An OpenSim marker: name, body and location (3,) [m] in the body frame."""

    name: str
    body: str
    location: np.ndarray


@dataclass
class OsimModel:
    """Parsed .osim: bodies in file order, coordinates in file order, markers, muscle names,
    gravity (3,) [m/s²]."""

    name: str
    gravity: np.ndarray
    bodies: list[Body]
    markers: list[Marker]
    muscle_names: list[str]

    @property
    def joints(self) -> list[Joint]:
        """All joints in body order (ground excluded)."""
        return [b.joint for b in self.bodies if b.joint is not None]

    @property
    def coordinates(self) -> list[Coordinate]:
        """All 37 coordinates in file order (locked ones included)."""
        return [c for j in self.joints for c in j.coordinates]

    def body(self, name: str) -> Body:
        """The body called ``name``."""
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(name)


def euler_xyz_body_fixed(angles) -> np.ndarray:
    """Rotation matrix (3, 3) of OpenSim body-fixed X-Y-Z Euler angles ``(3,)`` [rad]."""
    out = np.eye(3)
    for (i, j), t in zip(((1, 2), (2, 0), (0, 1)), angles, strict=True):
        c, s = math.cos(t), math.sin(t)
        r = np.eye(3)
        r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
        out = out @ r
    return out


def _vec(text: str | None) -> np.ndarray:
    return np.array([float(t) for t in (text or "").split()], dtype=float)


def _text(el: ET.Element, tag: str, default: str = "") -> str:
    sub = el.find(tag)
    return default if sub is None or sub.text is None else sub.text.strip()


def _function(el: ET.Element | None) -> dict:
    if el is None:
        return {"type": "Constant", "value": 0.0}
    fn = list(el)[0]
    if fn.tag == "LinearFunction":
        return {"type": "LinearFunction", "coefficients": _vec(_text(fn, "coefficients")).tolist()}
    if fn.tag == "Constant":
        return {"type": "Constant", "value": float(_text(fn, "value", "0"))}
    if fn.tag == "SimmSpline":
        return {
            "type": "SimmSpline",
            "x": _vec(_text(fn, "x")).tolist(),
            "y": _vec(_text(fn, "y")).tolist(),
        }
    raise ValueError(f"unsupported OpenSim function {fn.tag}")


def parse_osim(path: str | Path) -> OsimModel:
    """Parse an OpenSim 3.x model file into plain Python/numpy data (no OpenSim needed)."""
    root = ET.parse(str(path)).getroot()
    model = root.find("Model")
    assert model is not None
    gravity = _vec(_text(model, "gravity"))
    bodies: list[Body] = []
    for bel in model.find("BodySet/objects").findall("Body"):
        ixx, iyy, izz, ixy, ixz, iyz = (
            float(_text(bel, f"inertia_{k}", "0")) for k in ("xx", "yy", "zz", "xy", "xz", "yz")
        )
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        joint = None
        jwrap = bel.find("Joint")
        if jwrap is not None and len(list(jwrap)) > 0:
            jel = list(jwrap)[0]
            joint = Joint(
                name=jel.get("name"),
                type=jel.tag,
                parent=_text(jel, "parent_body"),
                child=bel.get("name"),
                location_in_parent=_vec(_text(jel, "location_in_parent", "0 0 0")),
                orientation_in_parent=_vec(_text(jel, "orientation_in_parent", "0 0 0")),
                location=_vec(_text(jel, "location", "0 0 0")),
                orientation=_vec(_text(jel, "orientation", "0 0 0")),
            )
            cs = jel.find("CoordinateSet/objects")
            for cel in [] if cs is None else cs.findall("Coordinate"):
                rng = _vec(_text(cel, "range"))
                joint.coordinates.append(
                    Coordinate(
                        name=cel.get("name"),
                        default_value=float(_text(cel, "default_value", "0")),
                        range=(float(rng[0]), float(rng[1])),
                        locked=_text(cel, "locked", "false").lower() == "true",
                        clamped=_text(cel, "clamped", "false").lower() == "true",
                    )
                )
            st = jel.find("SpatialTransform")
            for tel in [] if st is None else st.findall("TransformAxis"):
                coords = _text(tel, "coordinates").split()
                joint.axes.append(
                    TransformAxis(
                        name=tel.get("name"),
                        kind="rotation"
                        if tel.get("name").startswith("rotation")
                        else "translation",
                        axis=_vec(_text(tel, "axis")),
                        coordinate=coords[0] if coords else None,
                        function=_function(tel.find("function")),
                    )
                )
        bodies.append(
            Body(
                name=bel.get("name"),
                mass=float(_text(bel, "mass", "0")),
                mass_center=_vec(_text(bel, "mass_center", "0 0 0")),
                inertia=inertia,
                joint=joint,
            )
        )
    markers = [
        Marker(mel.get("name"), _text(mel, "body"), _vec(_text(mel, "location")))
        for mel in model.findall("MarkerSet/objects/Marker")
    ]
    muscle_names = [m.get("name") for m in model.find("ForceSet/objects") if m.get("name")]
    return OsimModel(model.get("name"), gravity, bodies, markers, muscle_names)


@dataclass(frozen=True)
class OpenSimStateNames:
    """State and actuator names of an OpenSim 4 model file (as OpenSim names them).

    Attributes:
        coordinates: coordinate name -> its path ``/jointset/<joint>/<coordinate>`` (its
            states are ``<path>/value`` and ``<path>/speed``), in the file's joint order.
        locked: the coordinates locked in the file.
        muscles: muscle names (states ``/forceset/<muscle>/activation`` and
            ``/forceset/<muscle>/fiber_length``), in the file's order.
        actuators: the other actuators of the force set (no states).
    """

    coordinates: dict[str, str]
    locked: tuple[str, ...]
    muscles: tuple[str, ...]
    actuators: tuple[str, ...]


def opensim_state_names(path: str | Path) -> OpenSimStateNames:
    """The state names of an OpenSim 4 ``.osim`` (``models/runmad.osim``), read with
    ``xml.etree`` (no OpenSim needed).

    Raises:
        ValueError: the file is not in the OpenSim 4 format (no ``JointSet``).
    """
    root = ET.parse(path).getroot()
    model = root.find("Model")
    joints = None if model is None else model.find("JointSet/objects")
    if joints is None:
        raise ValueError(f"{path}: no JointSet (not an OpenSim 4 model file)")
    coordinates: dict[str, str] = {}
    locked = []
    for joint in joints:
        for coord in joint.findall("coordinates/Coordinate"):
            name = coord.get("name", "")
            coordinates[name] = f"/jointset/{joint.get('name')}/{name}"
            if _text(coord, "locked").lower() == "true":
                locked.append(name)
    muscles, actuators = [], []
    forces = model.find("ForceSet/objects")
    for force in forces if forces is not None else ():
        (muscles if force.tag.endswith("Muscle") else actuators).append(force.get("name", ""))
    return OpenSimStateNames(coordinates, tuple(locked), tuple(muscles), tuple(actuators))
