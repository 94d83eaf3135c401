"""runMaD model: OpenSim → SDF converter, ``load_runmad()`` and the 33-DOF coordinate maps.

See :mod:`runmad_drake.model.runmad` for the maps between the 33 minimal coordinates
and Drake's 37 positions. Importing this package never imports OpenSim.
"""

from runmad_drake.model.paths import MODELS_DIR, SDF_PATH, SIDECAR_PATH
from runmad_drake.model.runmad import (
    N_FULL,
    ContactPoints,
    DofTable,
    RunmadModel,
    add_runmad_to_builder,
    load_runmad,
    load_sidecar,
)

__all__ = [
    "MODELS_DIR",
    "N_FULL",
    "SDF_PATH",
    "SIDECAR_PATH",
    "ContactPoints",
    "DofTable",
    "RunmadModel",
    "add_runmad_to_builder",
    "load_runmad",
    "load_sidecar",
]
