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

The map of the implicit model's variables is
:class:`runmad_drake.dynamics.mirror.MirrorMap` (:func:`~runmad_drake.dynamics.mirror.mirror_map`):

* states ``x = [q, q̇, s, a]`` (250): ``q`` and ``q̇`` by partner and sign, ``s`` and ``a``
  by muscle partner (``state``); the dynamics' residual rows are ordered
  like the states and map the same way (kinematic and multibody rows as ``q``,
  activation and contraction rows as the muscles);
* controls ``u = [e, m]`` (102): excitations by muscle partner, arm torques by partner and
  the sign of their coordinate (``control``);
* the ground reaction ``(6,)`` ``[F_r, F_l]`` [N or BW]: feet swapped, lateral ``z``
  negated (``grf``); points and forces in the world: ``S`` (``point``).

The pelvis forward translation ``tx`` keeps its sign: a half cycle's periodicity adds the
forward advance ``v · T / 2`` to the mirrored start (``transcription.symmetry``).
"""

from __future__ import annotations

import numpy as np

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
