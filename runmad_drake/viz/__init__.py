"""Figures (matplotlib, no GUI) and 3D playback (Drake meshcat: live viewer, HTML export).

The plotting functions are imported eagerly (matplotlib only): the names of
:mod:`runmad_drake.viz.plots`' ``__all__``. The meshcat functions (``play``,
``export_html``, ``compute_frames``, ...) are imported on first use so that making figures
never needs pydrake's geometry module.
"""

from __future__ import annotations

from typing import Any

from runmad_drake.viz import plots
from runmad_drake.viz.plots import *  # noqa: F403 (the plotting API, listed in plots.__all__)

_PLAYBACK = ("PlaybackFrames", "compute_frames", "export_html", "frame_index_at", "play")

__all__ = [*plots.__all__, *_PLAYBACK]


def __getattr__(name: str) -> Any:
    if name in _PLAYBACK:
        from runmad_drake.viz import meshcat_playback

        return getattr(meshcat_playback, name)
    raise AttributeError(f"module 'runmad_drake.viz' has no attribute {name!r}")
