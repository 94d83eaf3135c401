"""Bundled tracking data, loaders for user ``.mot``/``.sto`` files, resampling.

See :mod:`runmad_drake.data.tracking` (units, sample convention, CSV format) and
:mod:`runmad_drake.data.user` (accepted user file layouts, default SDs).
"""

from runmad_drake.data.names import (
    COP_NAMES,
    DOF_NAMES,
    GRF_NAMES,
    GRM_NAMES,
    ROTATIONAL_MASK,
    TRACKED_ANGLE_NAMES,
    TRANSLATION_DOFS,
)
from runmad_drake.data.tracking import (
    CircularSegment,
    TrackingData,
    TrackingSelection,
    TrackingVariable,
    bundled_path,
    load_bundled,
    load_tracking_csv,
)
from runmad_drake.data.user import (
    DEFAULT_SD,
    load_grf,
    load_kinematics,
    load_user_tracking,
)

__all__ = [
    "COP_NAMES",
    "DEFAULT_SD",
    "DOF_NAMES",
    "GRF_NAMES",
    "GRM_NAMES",
    "ROTATIONAL_MASK",
    "TRACKED_ANGLE_NAMES",
    "TRANSLATION_DOFS",
    "CircularSegment",
    "TrackingData",
    "TrackingSelection",
    "TrackingVariable",
    "bundled_path",
    "load_bundled",
    "load_grf",
    "load_kinematics",
    "load_tracking_csv",
    "load_user_tracking",
]
