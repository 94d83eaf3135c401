"""Names used by the tracking data and the file formats.

``DOF_NAMES`` is the runMaD coordinate order (= OpenSim coordinate names of the unlocked
coordinates of gait3d_pelvis213.osim = toolbox state order q[0..32]).
"""

from __future__ import annotations

from runmad_drake import constants

#: The 33 generalized coordinates in toolbox/state order (OpenSim coordinate names).
DOF_NAMES: tuple[str, ...] = (
    "pelvis_rotation",
    "pelvis_obliquity",
    "pelvis_tilt",
    "pelvis_tx",
    "pelvis_ty",
    "pelvis_tz",
    "hip_flexion_r",
    "hip_adduction_r",
    "hip_rotation_r",
    "knee_angle_r",
    "ankle_angle_r",
    "subtalar_angle_r",
    "mtp_angle_r",
    "hip_flexion_l",
    "hip_adduction_l",
    "hip_rotation_l",
    "knee_angle_l",
    "ankle_angle_l",
    "subtalar_angle_l",
    "mtp_angle_l",
    "lumbar_extension",
    "lumbar_bending",
    "lumbar_rotation",
    "arm_flex_r",
    "arm_add_r",
    "arm_rot_r",
    "elbow_flex_r",
    "pro_sup_r",
    "arm_flex_l",
    "arm_add_l",
    "arm_rot_l",
    "elbow_flex_l",
    "pro_sup_l",
)
assert len(DOF_NAMES) == constants.N_DOF

#: The three translational DOFs (pelvis, global frame) [m]; all others are rotations [rad].
TRANSLATION_DOFS: tuple[str, ...] = ("pelvis_tx", "pelvis_ty", "pelvis_tz")

#: ``ROTATIONAL_MASK[i]`` is True when DOF_NAMES[i] is an angle [rad].
ROTATIONAL_MASK: tuple[bool, ...] = tuple(n not in TRANSLATION_DOFS for n in DOF_NAMES)

#: The 30 angles the toolbox's running3D.m tracks (all DOFs except the pelvis translations).
TRACKED_ANGLE_NAMES: tuple[str, ...] = tuple(n for n in DOF_NAMES if n not in TRANSLATION_DOFS)

#: GRF variable names [BW], global frame (x forward, y up, z right): right foot x, y, z,
#: then left foot x, y, z.
GRF_NAMES: tuple[str, ...] = tuple(f"GRF_{c}_{side}" for side in ("r", "l") for c in "xyz")
#: Centre-of-pressure names [m], same order as GRF_NAMES.
COP_NAMES: tuple[str, ...] = tuple(f"CoP_{c}_{side}" for side in ("r", "l") for c in "xyz")
#: Free ground-reaction moment names [BW m], same order as GRF_NAMES.
GRM_NAMES: tuple[str, ...] = tuple(f"GRM_{c}_{side}" for side in ("r", "l") for c in "xyz")
