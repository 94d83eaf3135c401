"""Figures of the comparison with measured running (paper Fig. S2 style).

:func:`plot_moment_comparison` draws the pelvis translations and the net joint moments of
a simulated cycle over % of the cycle against the measured mean ± 1 SD (right side red,
left side blue, pelvis/trunk black), with the RMS difference in every panel title;
:func:`plot_pelvis_path_comparison` is the top view of the pelvis path with the circle
and the measured path. :func:`comparison_figures` returns both. The numbers come from
:mod:`runmad_drake.analysis.comparison` (conventions, frames and units are documented
there): translations relative to the first node in the chord frame [m], moments in
N·m/kg (``normalize=True``, ÷ ``constants.BODY_MASS``) or N·m.

Built on the private helpers of :mod:`runmad_drake.viz.plots` (same look as the other
cycle figures; no pyplot, nothing shown).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from matplotlib.figure import Figure

from runmad_drake import constants
from runmad_drake.analysis.comparison import (
    PELVIS_DOFS,
    TRANSLATION_NAMES,
    ComparisonSeries,
    moment_unit_factor,
    summarize_comparison,
)
from runmad_drake.viz.plots import (
    COLOR_CENTRAL,
    DataBand,
    _joint_panels,
    _panel_plot,
    bands_from_tracking,
    plot_pelvis_path,
)

__all__ = ["comparison_figures", "plot_moment_comparison", "plot_pelvis_path_comparison"]

_TRANSLATION_TITLES = {
    "pelvis_tx": "pelvis tx (forward)",
    "pelvis_ty": "pelvis ty (vertical)",
    "pelvis_tz": "pelvis tz (lateral, right)",
}


def _rms_title(title: str, members: list, values: Mapping[str, float], fmt: str, unit: str) -> str:
    """``title`` + a line ``RMS r 0.12, l 0.34 unit`` of the members that have a value."""
    parts = []
    for name, _ in members:
        if name in values:
            side = name[-1] + " " if name.endswith(("_r", "_l")) and len(members) > 1 else ""
            parts.append(side + format(values[name], fmt))
    return f"{title}\nRMS {', '.join(parts)} {unit}" if parts else title


def plot_moment_comparison(
    series: ComparisonSeries,
    data: Any,
    summary: Mapping[str, Any] | None = None,
    *,
    normalize: bool = True,
    title: str | None = "Simulation vs measured running: pelvis translations, joint moments",
    ncols: int = 6,
) -> Figure:
    """Fig. S2: pelvis translations and net joint moments vs the measured mean ± 1 SD.

    Args:
        series: from :func:`runmad_drake.analysis.comparison.comparison_series`.
        data: the same ``TrackingData`` (its ``moment`` rows give the bands on the data's
            own phase grid, converted to N·m).
        summary: :func:`~runmad_drake.analysis.comparison.summarize_comparison` of
            ``series`` (computed if None); its RMS values go into the panel titles.
        normalize: moments in N·m/kg (÷ ``constants.BODY_MASS``), else N·m.
        title: figure title (None: none).
        ncols: subplots per row.

    Returns:
        The figure: 3 translation panels [m] (relative to the first node, chord frame),
        then one panel per joint with data (pelvis residual rows left out; the full model
        and bundled data: 15 panels: lumbar 3, hip 3, knee, ankle, subtalar, mtp, arm 5),
        right red / left blue overlaid; every title ends with ``RMS ...`` (cm for the
        translations, N·m/kg or N·m for the moments). x = % of the cycle.
    """
    if summary is None:
        summary = summarize_comparison(series)
    scale_m = 1.0 / constants.BODY_MASS if normalize else 1.0
    unit = "N·m/kg" if normalize else "N·m"
    col = {n: i for i, n in enumerate(series.dof_names)}
    joints = [n for n in series.dof_names if n in series.data_moment_mean and n not in PELVIS_DOFS]
    series_map = {n: series.moments[:, col[n]] for n in joints}
    bands: dict[str, DataBand] = {}
    for n, band in bands_from_tracking(data, "moment").items():
        if n in joints:
            f = moment_unit_factor(data[("moment", n)].unit)
            bands[n] = DataBand(band.phase, f * band.mean, f * band.sd)
    rms_m = {
        n: v["rms_Nm_per_kg" if normalize else "rms_Nm"] for n, v in summary["moments"].items()
    }
    panels = [
        (_rms_title(t, members, rms_m, ".3g", unit), members)
        for t, members in _joint_panels(joints)
    ]
    scale = dict.fromkeys(joints, scale_m)
    ylabel = dict.fromkeys(joints, f"moment [{unit}]")

    tpanels = []
    if series.data_translation_grid_mean is not None:
        assert series.data_translation_grid_sd is not None
        assert series.data_translation_shift is not None
        rms_t = {n: 100.0 * v["rms_m"] for n, v in summary["translations"].items()}
        for i, n in enumerate(TRANSLATION_NAMES):
            series_map[n] = series.translations[:, i]
            bands[n] = DataBand(
                series.data_phase,
                series.data_translation_grid_mean[:, i],
                series.data_translation_grid_sd[:, i],
                float(series.data_translation_shift[i]),
            )
            members = [(n, COLOR_CENTRAL)]
            tpanels.append(
                (_rms_title(_TRANSLATION_TITLES[n], members, rms_t, ".1f", "cm"), members)
            )
            scale[n] = 1.0
            ylabel[n] = "Δ position [m]"
    return _panel_plot(
        tpanels + panels,
        series.percent,
        series_map,
        bands,
        scale=scale,
        ylabel=ylabel,
        ncols=ncols,
        title=title,
    )


def plot_pelvis_path_comparison(
    series: ComparisonSeries,
    summary: Mapping[str, Any] | None = None,
    *,
    circle: tuple[float, tuple[float, float] | None] | None = None,
    title: str | None = "Pelvis path (top view)",
) -> Figure:
    """Top view of the simulated pelvis path (tx, tz) with the circle and the measured path.

    The measured path is drawn in the simulation's world frame: shifted to the
    simulation's start and rotated so that the chords of the two cycles point the same
    way (:class:`~runmad_drake.analysis.comparison.ComparisonSeries` ``data_path_xz``).

    Args:
        series: from :func:`~runmad_drake.analysis.comparison.comparison_series`.
        summary: its summary (for the lateral RMS in the title; computed if None).
        circle: ``(radius [m], centre (x, z) [m] or None)`` of the curve, or None.
        title: figure title (the lateral RMS is appended).

    Returns:
        The figure of :func:`runmad_drake.viz.plots.plot_pelvis_path`.
    """
    if summary is None:
        summary = summarize_comparison(series)
    radius, centre = circle if circle is not None else (None, None)
    path = series.data_path_xz
    lat = summary["translations"].get("pelvis_tz")
    if title is not None and lat is not None:
        title = f"{title}; lateral RMS {100.0 * lat['rms_m']:.1f} cm"
    return plot_pelvis_path(
        series.pelvis_xz[:, 0],
        series.pelvis_xz[:, 1],
        radius=radius,
        centre=centre,
        data_x=None if path is None else path[:, 0],
        data_z=None if path is None else path[:, 1],
        title=title,
    )


def comparison_figures(
    series: ComparisonSeries,
    data: Any,
    summary: Mapping[str, Any] | None = None,
    *,
    circle: tuple[float, tuple[float, float] | None] | None = None,
    normalize: bool = True,
) -> dict[str, Figure]:
    """Both comparison figures, keyed by a file stem.

    Args:
        series, data, summary, normalize: as in :func:`plot_moment_comparison`.
        circle: as in :func:`plot_pelvis_path_comparison`.

    Returns:
        ``{"comparison_moments": Fig. S2 panels, "comparison_pelvis_path": top view}``.
    """
    if summary is None:
        summary = summarize_comparison(series)
    return {
        "comparison_moments": plot_moment_comparison(series, data, summary, normalize=normalize),
        "comparison_pelvis_path": plot_pelvis_path_comparison(series, summary, circle=circle),
    }
