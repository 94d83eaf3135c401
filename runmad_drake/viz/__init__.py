"""Figures (matplotlib, no GUI) and 3D playback (Drake meshcat: live viewer, HTML export).

The plotting functions are imported eagerly (matplotlib only); the meshcat functions
(``play``, ``export_html``, ``compute_frames``, ...) are imported on first use so that
making figures never needs pydrake's geometry module.
"""

from __future__ import annotations

from typing import Any

from runmad_drake.viz.plots import (
    DataBand,
    bands_from_tracking,
    figures_for_result,
    plot_activations,
    plot_convergence,
    plot_grf,
    plot_joint_angles,
    plot_joint_moments,
    plot_pelvis_path,
    save_figure,
)

_PLAYBACK = ("PlaybackFrames", "compute_frames", "export_html", "frame_index_at", "play")

__all__ = [
    "DataBand",
    "PlaybackFrames",
    "bands_from_tracking",
    "compute_frames",
    "export_html",
    "figures_for_result",
    "frame_index_at",
    "play",
    "plot_activations",
    "plot_convergence",
    "plot_grf",
    "plot_joint_angles",
    "plot_joint_moments",
    "plot_pelvis_path",
    "save_figure",
]


def __getattr__(name: str) -> Any:
    if name in _PLAYBACK:
        from runmad_drake.viz import meshcat_playback

        return getattr(meshcat_playback, name)
    raise AttributeError(f"module 'runmad_drake.viz' has no attribute {name!r}")
