"""Locations of the committed model files and of the optional reference data.

``MODELS_DIR`` is ``<repo>/models``, next to the ``runmad_drake`` package directory.
``SHARED_DIR`` is ``<repo>/../shared`` (the reference data; absent on a fresh machine).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

#: Repository root (the directory that contains the ``runmad_drake`` package).
REPO_ROOT: Path = Path(__file__).resolve().parents[2]
#: Directory of the committed model files.
MODELS_DIR: Path = REPO_ROOT / "models"
#: Generated Drake model (SDFormat).
SDF_PATH: Path = MODELS_DIR / "runmad.sdf"
#: Generated sidecar with everything SDF cannot express.
SIDECAR_PATH: Path = MODELS_DIR / "runmad.json"
#: Byte copy of the runMaD OpenSim model (for the OpenSim parity tests).
OSIM_COPY_PATH: Path = MODELS_DIR / "gait3d_pelvis213.osim"
#: The OpenSim model that matches the plant (massless tali, arm actuators; written by the
#: converter with OpenSim, copied into every output folder as ``model.osim``).
OPENSIM_MODEL_PATH: Path = MODELS_DIR / "runmad.osim"
#: The bundled measured running data (the ranges of the muscle path fits).
BUNDLED_TRACKING_DIR: Path = REPO_ROOT / "runmad_drake" / "data" / "tracking"
#: Reference data directory (BioMAC-Sim-Toolbox export); may not exist.
SHARED_DIR: Path = REPO_ROOT.parent / "shared"
#: The runMaD reference data inside ``SHARED_DIR``.
SHARED_RUNMAD_DIR: Path = SHARED_DIR / "runmad"


def model_hash(knee: str = "spline") -> str:
    """SHA-256 (first 16 hex digits) of the committed model files and the knee option: a
    result records it, and loading a result made with another model is refused."""
    h = hashlib.sha256()
    for p in (SDF_PATH, SIDECAR_PATH):
        h.update(Path(p).read_bytes())
    h.update(knee.encode())
    return h.hexdigest()[:16]
