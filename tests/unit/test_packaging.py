"""The installed distribution's licence metadata (PEP 639): the package is Apache-2.0 and
ships the BioMAC-Sim-Toolbox attribution (its licence and the two NOTICE files of the
data taken from it) in every wheel."""

from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: The attribution the brief requires for the data copied from the BioMAC-Sim-Toolbox.
ATTRIBUTION = {
    "LICENSE",
    "LICENSE-BioMAC-Sim-Toolbox",
    "models/NOTICE",
    "runmad_drake/data/tracking/NOTICE",
}


def test_licence_expression_and_files():
    meta = metadata.metadata("runmad_drake")
    assert meta["License-Expression"] == "Apache-2.0"
    assert meta.get("License") is None  # the deprecated free-text field is gone
    files = set(meta.get_all("License-File") or [])
    assert files == ATTRIBUTION
    for name in files:  # and each names a file of this checkout
        assert (ROOT / name).is_file(), name
