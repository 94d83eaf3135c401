"""What the OpenSim validation tests share: the marks that skip them without OpenSim, and
the runner of the standalone check script (OpenSim in its own process)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = ROOT / "tests" / "validation" / "opensim_scripts"

#: ``pytestmark`` of a test module that needs OpenSim (the [validate] extra).
REQUIRES_OPENSIM = [
    pytest.mark.opensim,
    pytest.mark.skipif(
        importlib.util.find_spec("opensim") is None,
        reason="opensim (the [validate] extra) not installed",
    ),
]


def run_check(*args: str, timeout: float = 300) -> dict:
    """Run ``opensim_scripts/check_export.py`` with ``args``; its JSON (last stdout line)."""
    proc = subprocess.run(
        [sys.executable, str(SCRIPTS / "check_export.py"), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])
