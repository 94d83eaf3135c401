"""runmad_drake: trajectory optimization of human standing and running with the runMaD
3D musculoskeletal model (33 DOFs, 92 muscles, 16 contact points) on Drake.

Importing the package is cheap: submodules are imported on use. It never imports
``opensim`` (OpenSim is only used in separate processes for validation).
"""

from __future__ import annotations

__version__ = "0.1.0"
