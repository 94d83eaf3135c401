"""The model's left–right mirror map: the reflection through the sagittal plane (world
``z ↦ −z``, ``S = diag(1, 1, −1)``) written in the model's own variables.

One source of truth, built from the model's tables:

* **partners** by name: ``…_r`` ↔ ``…_l`` (coordinates, muscles, arm torques, contact
  points ``CP_R…`` ↔ ``CP_L…``); a name without a side is its own partner;
* **signs** of the coordinates from the .osim's joint axes (:func:`coordinate_mirror_signs`,
  run by the converter, stored in the sidecar as each DOF's ``mirror_partner`` and
  ``mirror_sign``): a coordinate turning about axis ``a`` (world, at the default pose)
  and its partner turning about ``a'`` have sign ``a' · (−S a)`` (an angular velocity
  is an axial vector: it reflects as ``−S ω``), a translation along ``a`` has
  ``a' · (S a)``; a sign that is not ±1 means the model is not mirror-symmetric there,
  and the converter refuses it. For this model: the pelvis rotation (heading), obliquity
  (list) and lateral translation ``tz`` and the lumbar bending and rotation change
  sign; tilt, ``tx``, ``ty``, lumbar extension and every leg and arm coordinate keep
  their sign and swap sides.

What maps how (each method takes any leading shape):

* states ``x = [q, q̇, s, a]`` (250): ``q`` and ``q̇`` by partner and sign, ``s`` and ``a``
  by muscle partner (:meth:`MirrorMap.state`); the dynamics' residual rows are ordered
  like the states and map the same way (kinematic and multibody rows as ``q``,
  activation and contraction rows as the muscles);
* controls ``u = [e, m]`` (102): excitations by muscle partner, arm torques by partner and
  the sign of their coordinate (:meth:`MirrorMap.control`);
* the ground reaction ``(6,)`` ``[F_r, F_l]`` [N or BW]: feet swapped, lateral ``z``
  negated (:meth:`MirrorMap.grf`); points and forces in the world: ``S`` (:meth:`point`).

The pelvis forward translation ``tx`` keeps its sign: a half cycle's periodicity adds the
forward advance ``v · T / 2`` to the mirrored start (``transcription.symmetry``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from runmad_drake import layout
from runmad_drake.model.osim import euler_xyz_body_fixed

#: The reflection through the sagittal plane (world axes: x forward, y up, z right).
REFLECTION = np.diag([1.0, 1.0, -1.0])
#: How far a mirrored axis may be from ± the partner's for the model to count as symmetric.
AXIS_TOLERANCE = 1e-9


def partner_name(name: str) -> str:
    """The left–right partner of a model name: ``…_r`` ↔ ``…_l``, a contact point
    ``CP_R…`` ↔ ``CP_L…``; any other name is its own partner."""
    if name.endswith("_r"):
        return name[:-2] + "_l"
    if name.endswith("_l"):
        return name[:-2] + "_r"
    if name.startswith("CP_R"):
        return "CP_L" + name[4:]
    if name.startswith("CP_L"):
        return "CP_R" + name[4:]
    return name


def partner_indices(names: list[str], what: str) -> np.ndarray:
    """Index of each name's partner in ``names``; ``ValueError`` naming ``what`` when a
    partner is missing."""
    index = {n: i for i, n in enumerate(names)}
    out = []
    for n in names:
        p = partner_name(n)
        if p not in index:
            raise ValueError(f"{what} {n!r} has no mirror partner {p!r}")
        out.append(index[p])
    return np.asarray(out, dtype=np.intp)


def coordinate_mirror_signs(osim) -> dict[str, tuple[str, float]]:
    """Each unlocked coordinate's mirror partner and sign from the .osim's joint axes.

    The axis of a coordinate is the first ``LinearFunction`` transform axis it drives
    (its coefficient's sign included), turned into the world by the orientations of the
    joint frames at the default pose (every rotation at its default value, 0 here).

    Args:
        osim: :class:`~runmad_drake.model.osim.OsimModel`.

    Returns:
        ``{coordinate: (partner, sign)}``, sign ±1.

    Raises:
        ValueError: a coordinate whose partner's axis is not ± the mirrored axis.
    """
    rot_world = {"ground": np.eye(3)}
    axes: dict[str, tuple[str, np.ndarray]] = {}
    for body in osim.bodies:
        joint = body.joint
        if joint is None:
            continue
        frame = rot_world[joint.parent] @ euler_xyz_body_fixed(joint.orientation_in_parent)
        turned = frame
        for ax in joint.axes:
            fn = ax.function
            a = turned @ (np.asarray(ax.axis, dtype=float) / np.linalg.norm(ax.axis))
            if ax.coordinate and fn["type"] == "LinearFunction" and ax.coordinate not in axes:
                axes[ax.coordinate] = (ax.kind, a * float(fn["coefficients"][0]))
        # the child's body frame at the default pose (rotations at their default 0)
        rot_world[body.name] = frame @ euler_xyz_body_fixed(joint.orientation).T
    out = {}
    for c in osim.coordinates:
        if c.locked:
            continue
        kind, a = axes[c.name]
        partner = partner_name(c.name)
        kind_p, a_p = axes[partner]
        mirrored = REFLECTION @ a if kind == "translation" else -REFLECTION @ a
        sign = float(a_p @ mirrored)
        if kind_p != kind or abs(abs(sign) - 1.0) > AXIS_TOLERANCE:
            raise ValueError(
                f"coordinate {c.name!r}: its mirrored axis {mirrored.round(6).tolist()} is "
                f"not ± the axis of {partner!r} {a_p.round(6).tolist()}"
            )
        out[c.name] = (partner, float(np.sign(sign)))
    return out


@dataclass(frozen=True)
class MirrorMap:
    """The mirror map of the model's variables (see the module docstring).

    Attributes:
        q_partner, q_sign: ``(33,)``: ``M(q)[i] = q_sign[i] · q[q_partner[i]]``.
        muscle_partner: ``(92,)``.
        arm_partner, arm_sign: ``(10,)`` for the arm torque controls.
        contact_partner: ``(16,)`` for the contact points.
    """

    q_partner: np.ndarray
    q_sign: np.ndarray
    muscle_partner: np.ndarray
    arm_partner: np.ndarray
    arm_sign: np.ndarray
    contact_partner: np.ndarray

    def coordinates(self, q: np.ndarray) -> np.ndarray:
        """Mirrored coordinates (or their rates) ``(..., 33)``."""
        q = np.asarray(q, dtype=float)
        return q[..., self.q_partner] * self.q_sign

    def state(self, x: np.ndarray) -> np.ndarray:
        """Mirrored states ``(..., 250)`` (or residual rows, ordered like the states)."""
        x = np.asarray(x, dtype=float)
        out = np.empty_like(x)
        out[..., layout.Q] = self.coordinates(x[..., layout.Q])
        out[..., layout.QDOT] = self.coordinates(x[..., layout.QDOT])
        out[..., layout.S] = x[..., layout.S][..., self.muscle_partner]
        out[..., layout.A] = x[..., layout.A][..., self.muscle_partner]
        return out

    def control(self, u: np.ndarray) -> np.ndarray:
        """Mirrored controls ``(..., 102)``."""
        u = np.asarray(u, dtype=float)
        out = np.empty_like(u)
        out[..., layout.E] = u[..., layout.E][..., self.muscle_partner]
        out[..., layout.M] = u[..., layout.M][..., self.arm_partner] * self.arm_sign
        return out

    def grf(self, g: np.ndarray) -> np.ndarray:
        """Mirrored ground reaction ``(..., 6)`` ``[F_r (3), F_l (3)]``: feet swapped, the
        lateral component negated."""
        g = np.asarray(g, dtype=float)
        return np.concatenate([self.point(g[..., 3:6]), self.point(g[..., 0:3])], axis=-1)

    @staticmethod
    def point(p: np.ndarray) -> np.ndarray:
        """A mirrored world point or force ``(..., 3)``."""
        return np.asarray(p, dtype=float) @ REFLECTION

    def contact_points(self, p: np.ndarray) -> np.ndarray:
        """The 16 contact points ``(..., 16, 3)`` [world] as their partners' mirror images."""
        return self.point(np.asarray(p, dtype=float)[..., self.contact_partner, :])

    @cached_property
    def state_matrix(self) -> sp.csr_matrix:
        """``(250, 250)`` signed permutation ``P`` with ``P x = state(x)``."""
        return _matrix(self.state, layout.N_STATES)

    @cached_property
    def control_matrix(self) -> sp.csr_matrix:
        """``(102, 102)`` signed permutation with ``P u = control(u)``."""
        return _matrix(self.control, layout.N_CONTROLS)


def _matrix(fun, n: int) -> sp.csr_matrix:
    return sp.csr_matrix(fun(np.eye(n)).T)


def mirror_map(model) -> MirrorMap:
    """The mirror map of ``model``
    (:class:`~runmad_drake.model.runmad.RunmadModel`), from its DOF records'
    ``mirror_partner`` / ``mirror_sign``, its muscle, arm and contact point names.

    Raises:
        ValueError: a name without its partner, or records without mirror signs (a model
        converted before they were recorded).
    """
    names = list(model.dof_names)
    recs = model.dofs.records
    if any("mirror_sign" not in r for r in recs):
        raise ValueError("the model's DOF records have no mirror signs: re-run the converter")
    q_partner = partner_indices(names, "coordinate")
    for i, r in enumerate(recs):
        if names[q_partner[i]] != r["mirror_partner"]:
            raise ValueError(f"coordinate {names[i]!r}: partner {r['mirror_partner']!r} by axes")
    q_sign = np.array([float(r["mirror_sign"]) for r in recs])
    arm_idx = np.flatnonzero(model.dofs.torque_actuated)
    arm = [names[i] for i in arm_idx]
    return MirrorMap(
        q_partner=q_partner,
        q_sign=q_sign,
        muscle_partner=partner_indices(list(model.muscle_names), "muscle"),
        arm_partner=partner_indices(arm, "arm torque"),
        arm_sign=q_sign[arm_idx],
        contact_partner=partner_indices(list(model.contact_points.names), "contact point"),
    )
