"""Standalone OpenSim scripts, each run in its own process, and :func:`run` to run one.

The scripts import only ``opensim``, ``numpy`` and the standard library, never
``runmad_drake`` (opensim and casadi cannot share one process), and print one JSON
object as the last line of stdout:

* ``make_model.py`` — the OpenSim model that matches the Drake plant (the converter's
  last step, ``models/runmad.osim``);
* ``inverse_dynamics.py`` — OpenSim's inverse dynamics of an exported result, fed the
  way that agrees with the transcription (``runmad export --opensim-id``);
* ``sample_paths.py`` — muscle–tendon lengths and moment arms at given poses (the
  converter's muscle path fit, the benchmark of the fits).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

SCRIPTS_DIR = Path(__file__).resolve().parent


class OpenSimUnavailable(RuntimeError):
    """OpenSim is not installed in this Python environment."""


def opensim_installed() -> bool:
    """True if ``import opensim`` would find the package (it is not imported here)."""
    return importlib.util.find_spec("opensim") is not None


def run(script: str, args: list[str], timeout: float | None = 600.0) -> dict:
    """Run ``<script>.py`` of this folder with this Python in a new process.

    Args:
        script: the script's name without ``.py`` (e.g. ``"inverse_dynamics"``).
        args: its command-line arguments.
        timeout: [s], None for no limit.

    Returns:
        The JSON object the script printed last.

    Raises:
        OpenSimUnavailable: opensim is not installed (the ``[validate]`` extra).
        RuntimeError: the script failed (with the end of its error output).
    """
    if not opensim_installed():
        raise OpenSimUnavailable(
            "OpenSim is not installed here: pip install 'runmad_drake[validate]' (opensim 4.6)"
        )
    path = SCRIPTS_DIR / f"{script}.py"
    proc = subprocess.run(
        [sys.executable, str(path), *args], capture_output=True, text=True, timeout=timeout
    )
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        tail = "\n".join(proc.stderr.strip().splitlines()[-5:])
        raise RuntimeError(f"OpenSim ({script}.py) failed with exit {proc.returncode}: {tail}")
    return json.loads(lines[-1])
