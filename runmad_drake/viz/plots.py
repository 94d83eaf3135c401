"""Matplotlib figures of a solution: joint angles, moments, GRFs, activations, pelvis path,
convergence history; :func:`save_figure` writes PNG + PDF atomically.

Every function takes plain arrays (SI units: rad, m, N, N m, GRF in body weights) and
returns a :class:`matplotlib.figure.Figure` built without ``pyplot`` (no global state,
no GUI backend, never shown; rendered with Agg when saved). Degrees appear only here, on
the axes. The x axis of the cycle plots is % of the gait cycle: a node at time t is at
``100 · (t − time[0]) / duration``.

Tracking data enter as :class:`DataBand` (mean ± SD sampled on the data's own normalised
phase grid 0..1); :func:`bands_from_tracking` builds them from a ``TrackingData``.
Missing data (``data=None`` or a variable absent from it) simply plots the simulation.

Colours follow the paper's Figs. S1/S2: right side red, left side blue, pelvis and trunk
black; data are shaded bands (± 1 SD) with a dashed mean in the same colour.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import ArrayLike, NDArray

from runmad_drake.data.names import DOF_NAMES, GRF_NAMES
from runmad_drake.io.atomic import atomic_open

__all__ = [
    "COLOR_CENTRAL",
    "COLOR_LEFT",
    "COLOR_RIGHT",
    "DataBand",
    "bands_from_tracking",
    "figures_for_result",
    "plot_activations",
    "plot_convergence",
    "plot_grf",
    "plot_joint_angles",
    "plot_joint_moments",
    "plot_pelvis_path",
    "save_figure",
]

#: Right side colour.
COLOR_RIGHT = "tab:red"
#: Left side colour.
COLOR_LEFT = "tab:blue"
#: Pelvis / trunk colour.
COLOR_CENTRAL = "black"
#: Number of points of the display grid over one cycle (0..100 %).
N_DISPLAY = 201

PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class DataBand:
    """Mean ± SD of one measured variable over one gait cycle.

    Attributes:
        phase: (k,) normalised time of the samples, strictly increasing within [0, 1].
        mean: (k,) mean over trials [SI unit of the variable: rad, m, N m, N or BW].
        sd: (k,) standard deviation over trials [same unit], >= 0.
        cycle_shift: value(phase 1) − value(phase 0) for variables that drift over a
            cycle (e.g. pelvis_rotation on a curve) [same unit]; used to extend the band
            periodically to phase 1 when the data stop before it.
    """

    phase: NDArray[np.float64]
    mean: NDArray[np.float64]
    sd: NDArray[np.float64]
    cycle_shift: float = 0.0

    def __post_init__(self) -> None:
        for name in ("phase", "mean", "sd"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        if self.phase.ndim != 1 or self.mean.shape != self.phase.shape:
            raise ValueError(
                f"DataBand: phase and mean must have the same shape (k,), got "
                f"{self.phase.shape} and {self.mean.shape}"
            )
        if self.sd.shape != self.phase.shape:
            raise ValueError(f"DataBand: sd must have shape {self.phase.shape}")
        if self.phase.size < 2 or np.any(np.diff(self.phase) <= 0):
            raise ValueError("DataBand: phase must have >= 2 strictly increasing samples")

    def resampled(self, phase: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(mean, sd)`` at the normalised times ``phase`` (m,), linear interpolation;
        a cycle that stops before phase 1 is closed periodically (first sample +
        ``cycle_shift`` at phase 1)."""
        ph, mean, sd = self.phase, self.mean, self.sd
        if ph[-1] < 1.0 and ph[0] <= 0.0:
            ph = np.append(ph, 1.0)
            mean = np.append(mean, mean[0] + self.cycle_shift)
            sd = np.append(sd, sd[0])
        p = np.asarray(phase, dtype=float)
        return np.interp(p, ph, mean), np.interp(p, ph, sd)


def bands_from_tracking(tracking: Any, type: str) -> dict[str, DataBand]:
    """Data bands of every variable of one ``type`` in a ``TrackingData``.

    Args:
        tracking: a :class:`runmad_drake.data.tracking.TrackingData` (duck-typed: uses
            ``variables``, ``phase`` and ``cycle_shifts``), or None (returns ``{}``).
        type: ``"angle"`` (rad), ``"translation"`` (m), ``"moment"`` (N m; N for
            ``pelvis_t*_force``), ``"GRF"`` (BW), ...

    Returns:
        ``name -> DataBand`` (names as in the data: DOF names, ``GRF_x_r``, ...).
    """
    if tracking is None:
        return {}
    shifts = getattr(tracking, "cycle_shifts", {}) if type in ("angle", "translation") else {}
    out: dict[str, DataBand] = {}
    for (t, name), v in tracking.variables.items():
        if t == type:
            out[name] = DataBand(
                tracking.phase, v.mean, np.sqrt(v.var), float(shifts.get(name, 0.0))
            )
    return out


# ------------------------------------------------------------------------- helpers
def _cycle_percent(time: ArrayLike, duration: float | None) -> NDArray[np.float64]:
    """% of the cycle (n,) of the node times (n,) [s]."""
    t = np.asarray(time, dtype=float).reshape(-1)
    if t.size == 0:
        raise ValueError("time must not be empty")
    span = (t[-1] - t[0]) if duration is None else float(duration)
    if not span > 0:
        return np.zeros_like(t)
    return 100.0 * (t - t[0]) / span


def _check_2d(name: str, values: ArrayLike, n: int, m: int | None = None) -> NDArray:
    v = np.asarray(values, dtype=float)
    if v.ndim != 2 or v.shape[0] != n or (m is not None and v.shape[1] != m):
        want = f"({n}, {m if m is not None else 'k'})"
        raise ValueError(f"{name} must have shape {want}, got {v.shape}")
    return v


def _side_color(name: str) -> str:
    if name.endswith("_r"):
        return COLOR_RIGHT
    if name.endswith("_l"):
        return COLOR_LEFT
    return COLOR_CENTRAL


def _draw_band(ax: Axes, band: DataBand, color: str, scale: float) -> None:
    pct = np.linspace(0.0, 100.0, N_DISPLAY)
    mean, sd = band.resampled(pct / 100.0)
    ax.fill_between(pct, scale * (mean - sd), scale * (mean + sd), color=color, alpha=0.18, lw=0)
    ax.plot(pct, scale * mean, color=color, lw=0.8, ls="--", alpha=0.8)


def _grid_figure(
    n_panels: int, ncols: int, panel_size: tuple[float, float]
) -> tuple[Figure, list[Axes]]:
    nrows = int(np.ceil(n_panels / ncols))
    fig = Figure(figsize=(panel_size[0] * ncols, panel_size[1] * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel().tolist()
    for ax in axes[n_panels:]:
        fig.delaxes(ax)
    return fig, axes[:n_panels]


def _panel_plot(
    panels: Sequence[tuple[str, Sequence[tuple[str, str]]]],
    pct: NDArray[np.float64],
    series: Mapping[str, NDArray[np.float64]],
    data: Mapping[str, DataBand] | None,
    *,
    scale: Mapping[str, float],
    ylabel: Mapping[str, str],
    ncols: int,
    title: str | None,
    data_key: Mapping[str, str] | None = None,
) -> Figure:
    """One subplot per panel ``(title, [(series name, colour), ...])``; the simulation
    as solid lines, the data (if any) as bands underneath."""
    fig, axes = _grid_figure(len(panels), ncols, (2.3, 1.8))
    data = data or {}
    data_key = data_key or {}
    for ax, (ptitle, members) in zip(axes, panels, strict=True):
        for name, color in members:
            band = data.get(data_key.get(name, name))
            if band is not None:
                _draw_band(ax, band, color, scale[name])
        for name, color in members:
            ax.plot(pct, scale[name] * series[name], color=color, lw=1.4)
        ax.set_title(ptitle, fontsize=8)
        ax.set_xlim(0, 100)
        ax.tick_params(labelsize=7)
        ax.axhline(0.0, color="0.8", lw=0.5, zorder=0)
        ax.set_ylabel(ylabel[members[0][0]], fontsize=7)
    for ax in axes[-ncols:]:
        ax.set_xlabel("gait cycle [%]", fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    colors = {c for _, members in panels for _, c in members}
    handles = [
        Line2D([], [], color=c, lw=1.4, label=lab)
        for c, lab in (
            (COLOR_RIGHT, "right"),
            (COLOR_LEFT, "left"),
            (COLOR_CENTRAL, "pelvis/trunk"),
        )
        if c in colors
    ]
    if data:
        handles.append(Line2D([], [], color="0.4", lw=0.8, ls="--", label="data mean ± SD"))
    fig.legend(
        handles=handles, loc="outside lower center", ncols=len(handles), fontsize=7, frameon=False
    )
    return fig


def _pretty(name: str) -> str:
    return name.replace("_angle", "").replace("_", " ")


def _joint_panels(dof_names: Sequence[str], extra_first: Sequence[str] = ()) -> list:
    """Panels in the paper's order: pelvis, lumbar, hip, knee, ankle, subtalar, mtp, arm,
    with right/left DOFs of the same joint overlaid in one panel."""
    order = [
        *extra_first,
        "pelvis_tilt",
        "pelvis_obliquity",
        "pelvis_rotation",
        "lumbar_extension",
        "lumbar_bending",
        "lumbar_rotation",
        "hip_flexion",
        "hip_adduction",
        "hip_rotation",
        "knee_angle",
        "ankle_angle",
        "subtalar_angle",
        "mtp_angle",
        "arm_flex",
        "arm_add",
        "arm_rot",
        "elbow_flex",
        "pro_sup",
    ]
    present = set(dof_names) | set(extra_first)
    panels = []
    for base in order:
        if base in present:
            panels.append((_pretty(base), [(base, COLOR_CENTRAL)]))
            continue
        members = [(f"{base}_{s}", c) for s, c in (("r", COLOR_RIGHT), ("l", COLOR_LEFT))]
        members = [m for m in members if m[0] in present]
        if members:
            panels.append((_pretty(base), members))
    return panels


# ------------------------------------------------------------------------- public plots
def plot_joint_angles(
    time: ArrayLike,
    q: ArrayLike,
    *,
    dof_names: Sequence[str] = DOF_NAMES,
    duration: float | None = None,
    data: Mapping[str, DataBand] | None = None,
    title: str | None = "Joint angles",
    ncols: int = 6,
) -> Figure:
    """Joint angles [deg] over the gait cycle vs data mean ± SD (paper Figs. S1/S2 style).

    Args:
        time: (n,) node times [s].
        q: (n, len(dof_names)) generalized coordinates [rad for angles; the pelvis
            translations pelvis_tx/ty/tz are not plotted].
        dof_names: names of q's columns (default: the 33 model DOFs in toolbox order).
        duration: cycle duration [s] for the % axis (default ``time[-1] − time[0]``).
        data: ``name -> DataBand`` (angles in rad), e.g. ``bands_from_tracking(td,
            "angle")``; None or missing names: simulation only.
        title: figure title (None: none).
        ncols: subplots per row.

    Returns:
        The figure: one subplot per joint (18 for the full model: 3 pelvis, 3 lumbar,
        7 leg joints with right red / left blue overlaid, 5 arm joints), x = % cycle.
    """
    t = np.asarray(time, dtype=float).reshape(-1)
    qq = _check_2d("q", q, t.size, len(dof_names))
    names = [n for n in dof_names if n not in ("pelvis_tx", "pelvis_ty", "pelvis_tz")]
    series = {n: qq[:, list(dof_names).index(n)] for n in names}
    panels = _joint_panels(names)
    deg = 180.0 / np.pi
    return _panel_plot(
        panels,
        _cycle_percent(t, duration),
        series,
        data,
        scale=dict.fromkeys(names, deg),
        ylabel=dict.fromkeys(names, "angle [deg]"),
        ncols=ncols,
        title=title,
    )


def plot_joint_moments(
    time: ArrayLike,
    moments: ArrayLike,
    *,
    dof_names: Sequence[str] = DOF_NAMES,
    duration: float | None = None,
    data: Mapping[str, DataBand] | None = None,
    residual_forces: bool = True,
    title: str | None = "Joint moments",
    ncols: int = 6,
) -> Figure:
    """Joint moments [N m] (and the pelvis residual forces [N]) vs data mean ± SD.

    Args:
        time: (n,) node times [s].
        moments: (n, len(dof_names)) generalized forces per DOF: N m for rotational DOFs,
            N for the pelvis translations (residual forces).
        dof_names: names of the columns (default: the 33 model DOFs).
        duration: cycle duration [s] for the % axis (default ``time[-1] − time[0]``).
        data: ``name -> DataBand`` (N m / N), e.g. ``bands_from_tracking(td, "moment")``;
            pelvis forces are looked up as ``pelvis_tx_force`` (or ``pelvis_tx``).
        residual_forces: include the three pelvis residual force panels (first).
        title, ncols: as in :func:`plot_joint_angles`.

    Returns:
        The figure: one subplot per joint (+3 pelvis force panels), right red, left blue.
    """
    t = np.asarray(time, dtype=float).reshape(-1)
    mm = _check_2d("moments", moments, t.size, len(dof_names))
    trans = [n for n in ("pelvis_tx", "pelvis_ty", "pelvis_tz") if n in dof_names]
    rot = [n for n in dof_names if n not in trans]
    names = rot + (trans if residual_forces else [])
    series = {n: mm[:, list(dof_names).index(n)] for n in names}
    panels = _joint_panels(rot, extra_first=trans if residual_forces else ())
    panels = [(p[0] + (" force" if p[1][0][0] in trans else ""), p[1]) for p in panels]
    data = dict(data or {})
    key = {}
    for n in trans:
        key[n] = f"{n}_force" if f"{n}_force" in data else n
    return _panel_plot(
        panels,
        _cycle_percent(t, duration),
        series,
        data,
        scale=dict.fromkeys(names, 1.0),
        ylabel={n: ("force [N]" if n in trans else "moment [N m]") for n in names},
        ncols=ncols,
        title=title,
        data_key=key,
    )


def plot_grf(
    time: ArrayLike,
    grf: ArrayLike,
    *,
    duration: float | None = None,
    data: Mapping[str, DataBand] | None = None,
    title: str | None = "Ground reaction forces",
) -> Figure:
    """Ground reaction forces [BW] per component (x forward, y up, z right; world frame),
    right foot red and left foot blue overlaid, vs data mean ± SD.

    Args:
        time: (n,) node times [s].
        grf: (n, 6) GRF [BW] in ``GRF_NAMES`` order (x, y, z right foot, then left), or
            (n, 2, 3) (foot r/l, component).
        duration: cycle duration [s] for the % axis (default ``time[-1] − time[0]``).
        data: ``GRF_x_r``... ``-> DataBand`` [BW], e.g. ``bands_from_tracking(td, "GRF")``.
        title: figure title.

    Returns:
        The figure: 3 subplots (x, y, z), 2 simulation lines each.
    """
    t = np.asarray(time, dtype=float).reshape(-1)
    g = np.asarray(grf, dtype=float)
    if g.ndim == 3:
        g = g.reshape(g.shape[0], -1)
    g = _check_2d("grf", g, t.size, 6)
    series = {n: g[:, i] for i, n in enumerate(GRF_NAMES)}
    label = {"x": "anterior-posterior (x)", "y": "vertical (y)", "z": "medio-lateral (z)"}
    panels = [(label[c], [(f"GRF_{c}_r", COLOR_RIGHT), (f"GRF_{c}_l", COLOR_LEFT)]) for c in "xyz"]
    return _panel_plot(
        panels,
        _cycle_percent(t, duration),
        series,
        data,
        scale=dict.fromkeys(GRF_NAMES, 1.0),
        ylabel=dict.fromkeys(GRF_NAMES, "GRF [BW]"),
        ncols=3,
        title=title,
    )


def plot_activations(
    time: ArrayLike,
    activations: ArrayLike,
    *,
    muscle_names: Sequence[str] | None = None,
    duration: float | None = None,
    title: str | None = "Muscle activations",
    cmap: str = "viridis",
) -> Figure:
    """Muscle activations [-] as a heat map: muscles (rows, names on the y axis in a small
    font) over % of the gait cycle (columns), colour 0..1.

    Args:
        time: (n,) node times [s].
        activations: (n, m) activations [-] (m = 92 for the model; ``x[:, layout.A]``).
        muscle_names: m names (default ``muscle 0`` ...).
        duration: cycle duration [s] for the % axis (default ``time[-1] − time[0]``).
        title: figure title; cmap: matplotlib colormap name.

    Returns:
        The figure: the heat-map axes and a colour bar axes.
    """
    t = np.asarray(time, dtype=float).reshape(-1)
    a = _check_2d("activations", activations, t.size)
    m = a.shape[1]
    names = list(muscle_names) if muscle_names is not None else [f"muscle {i}" for i in range(m)]
    if len(names) != m:
        raise ValueError(f"muscle_names has {len(names)} names for {m} activation columns")
    pct = _cycle_percent(t, duration)
    fig = Figure(figsize=(7.0, max(3.0, 0.11 * m + 1.0)), layout="constrained")
    ax = fig.subplots()
    if t.size > 1:
        edges = np.concatenate([[pct[0]], 0.5 * (pct[1:] + pct[:-1]), [pct[-1]]])
    else:
        edges = np.array([0.0, 100.0])
    mesh = ax.pcolormesh(
        edges, np.arange(m + 1) - 0.5, a.T, cmap=cmap, vmin=0.0, vmax=1.0, shading="flat"
    )
    ax.set_yticks(np.arange(m), names, fontsize=4.5 if m > 40 else 7)
    ax.set_ylim(m - 0.5, -0.5)
    ax.set_xlabel("gait cycle [%]", fontsize=8)
    ax.tick_params(axis="x", labelsize=7)
    fig.colorbar(mesh, ax=ax, label="activation [-]", shrink=0.5)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def plot_pelvis_path(
    pelvis_x: ArrayLike,
    pelvis_z: ArrayLike,
    *,
    radius: float | None = None,
    centre: tuple[float, float] | None = None,
    data_x: ArrayLike | None = None,
    data_z: ArrayLike | None = None,
    title: str | None = "Pelvis path (top view)",
) -> Figure:
    """The pelvis path seen from above, with the curve's circle for curved running.

    Axes: world x (forward) to the right and world z (right) downwards, so the plot is
    the view from above (y up out of the page); equal aspect.

    Args:
        pelvis_x, pelvis_z: (n,) pelvis_tx, pelvis_tz [m] (world frame).
        radius: circle radius [m] (None: no circle).
        centre: circle centre (x, z) [m]; default (pelvis_x[0], pelvis_z[0] − radius),
            i.e. a circle through the start point curving to the left (−z).
        data_x, data_z: optional measured path (k,) [m], drawn dashed grey.
        title: figure title.

    Returns:
        The figure: one axes with the simulated path (+ circle, + data, + start marker).
    """
    x = np.asarray(pelvis_x, dtype=float).reshape(-1)
    z = np.asarray(pelvis_z, dtype=float).reshape(-1)
    if x.shape != z.shape or x.size == 0:
        raise ValueError(
            f"pelvis_x and pelvis_z must have the same shape (n,), got {x.shape}, {z.shape}"
        )
    fig = Figure(figsize=(6.0, 5.0), layout="constrained")
    ax = fig.subplots()
    if radius is not None:
        if not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"radius must be a positive number of metres, got {radius}")
        cx, cz = centre if centre is not None else (x[0], z[0] - radius)
        th = np.linspace(0.0, 2.0 * np.pi, 361)
        ax.plot(
            cx + radius * np.cos(th),
            cz + radius * np.sin(th),
            color="0.6",
            lw=1.0,
            ls=":",
            label=f"circle r = {radius:.2f} m",
        )
        ax.plot([cx], [cz], "+", color="0.6")
    if data_x is not None and data_z is not None:
        ax.plot(
            np.asarray(data_x, float),
            np.asarray(data_z, float),
            color="0.4",
            lw=1.0,
            ls="--",
            label="data",
        )
    ax.plot(x, z, color=COLOR_CENTRAL, lw=1.6, label="simulation")
    ax.plot(x[:1], z[:1], "o", color=COLOR_CENTRAL, ms=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.invert_yaxis()
    ax.set_xlabel("x (forward) [m]")
    ax.set_ylabel("z (right) [m]")
    ax.legend(fontsize=8, loc="best")
    ax.grid(True, lw=0.3)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def plot_convergence(
    objective: ArrayLike,
    infeasibility: ArrayLike,
    *,
    dual_infeasibility: ArrayLike | None = None,
    title: str | None = "Convergence",
) -> Figure:
    """Convergence history: objective and primal infeasibility per iteration, log y.

    Args:
        objective: (k,) objective per iteration [-] (shown as |objective| if any value
            is <= 0, so that the log axis stays defined).
        infeasibility: (k,) primal infeasibility (max constraint violation) per iteration.
        dual_infeasibility: optional (k,) dual infeasibility, on the same axes.
        title: figure title.

    Returns:
        The figure: 2 axes (objective; infeasibility), shared iteration axis.
    """
    obj = np.asarray(objective, dtype=float).reshape(-1)
    inf = np.asarray(infeasibility, dtype=float).reshape(-1)
    fig = Figure(figsize=(6.0, 4.5), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    it = np.arange(obj.size)
    ylab = "objective [-]"
    if obj.size and np.nanmin(obj) <= 0:
        obj = np.abs(obj)
        ylab = "|objective| [-]"
    ax1.plot(it, obj, color=COLOR_CENTRAL, lw=1.2)
    ax1.set_ylabel(ylab, fontsize=8)
    ax2.plot(np.arange(inf.size), inf, color=COLOR_RIGHT, lw=1.2, label="primal")
    if dual_infeasibility is not None:
        du = np.asarray(dual_infeasibility, dtype=float).reshape(-1)
        ax2.plot(np.arange(du.size), du, color=COLOR_LEFT, lw=1.0, label="dual")
        ax2.legend(fontsize=7)
    ax2.set_ylabel("infeasibility", fontsize=8)
    ax2.set_xlabel("iteration", fontsize=8)
    for ax, v in ((ax1, obj), (ax2, inf)):
        if v.size and np.all(v[np.isfinite(v)] > 0):
            ax.set_yscale("log")
        ax.grid(True, which="both", lw=0.3)
        ax.tick_params(labelsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def figures_for_result(
    result: Any,
    *,
    tracking: Any = None,
    muscle_names: Sequence[str] | None = None,
    moments: ArrayLike | None = None,
    grf: ArrayLike | None = None,
    circle: tuple[float, tuple[float, float] | None] | None = None,
) -> dict[str, Figure]:
    """All standard figures of a solution, keyed by a file stem.

    Args:
        result: an object with ``time`` (n,) [s], ``x`` (n, 250), ``duration`` [s] and
            optionally ``history`` (dict with ``objective`` and ``inf_pr``), e.g.
            :class:`runmad_drake.io.results.Result`.
        tracking: optional ``TrackingData`` for the mean ± SD bands.
        muscle_names: 92 names for the activation heat map.
        moments: optional (n, 33) generalized forces [N m / N] (joint moments figure).
        grf: optional (n, 6) GRF [BW] (GRF figure).
        circle: optional ``(radius [m], centre (x, z) [m] or None)`` for the path figure.

    Returns:
        ``{"joint_angles", "activations", "pelvis_path", ["joint_moments"], ["grf"],
        ["convergence"]: Figure}`` (optional ones only when their inputs exist).
    """
    from runmad_drake import layout

    t = np.asarray(result.time, dtype=float)
    x = np.asarray(result.x, dtype=float)
    T = float(getattr(result, "duration", 0.0)) or None
    q = x[:, layout.Q]
    hist = getattr(result, "history", None) or {}
    if x.shape[0] == 1:  # a static pose (standing)
        figs = {"pose": plot_static_pose(q[0], x[0, layout.A], muscle_names=muscle_names)}
        if "objective" in hist and "inf_pr" in hist:
            figs["convergence"] = plot_convergence(
                hist["objective"], hist["inf_pr"], dual_infeasibility=hist.get("inf_du")
            )
        return figs
    figs = {
        "joint_angles": plot_joint_angles(
            t, q, duration=T, data=bands_from_tracking(tracking, "angle")
        ),
        "activations": plot_activations(t, x[:, layout.A], muscle_names=muscle_names, duration=T),
    }
    ix, iz = DOF_NAMES.index("pelvis_tx"), DOF_NAMES.index("pelvis_tz")
    radius, centre = circle if circle is not None else (None, None)
    figs["pelvis_path"] = plot_pelvis_path(q[:, ix], q[:, iz], radius=radius, centre=centre)
    if moments is not None:
        figs["joint_moments"] = plot_joint_moments(
            t, moments, duration=T, data=bands_from_tracking(tracking, "moment")
        )
    if grf is not None:
        figs["grf"] = plot_grf(t, grf, duration=T, data=bands_from_tracking(tracking, "GRF"))
    if "objective" in hist and "inf_pr" in hist:
        figs["convergence"] = plot_convergence(
            hist["objective"], hist["inf_pr"], dual_infeasibility=hist.get("inf_du")
        )
    return figs


def plot_static_pose(
    q: ArrayLike,
    activations: ArrayLike,
    *,
    muscle_names: Sequence[str] | None = None,
    dof_names: Sequence[str] = DOF_NAMES,
    n_muscles: int = 20,
) -> Figure:
    """A static pose: joint angles [deg] right (red) vs left (blue) vs pelvis/trunk
    (black) as bars, and the ``n_muscles`` most active muscles.

    Args:
        q: (33,) coordinates [rad, m] (pelvis translations are left out).
        activations: (92,) activations [-].
        muscle_names: 92 names.
    """
    q = np.asarray(q, dtype=float).reshape(-1)
    a = np.asarray(activations, dtype=float).reshape(-1)
    names = list(dof_names)
    fig = Figure(figsize=(12.0, 5.0), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2, width_ratios=[1.6, 1.0])
    rot = [i for i, n in enumerate(names) if n not in ("pelvis_tx", "pelvis_ty", "pelvis_tz")]
    vals = np.rad2deg(q[rot])
    ax1.bar(range(len(rot)), vals, color=[_side_color(names[i]) for i in rot])
    ax1.set_xticks(range(len(rot)), [_pretty(names[i]) for i in rot], rotation=90, fontsize=7)
    ax1.set_ylabel("angle [deg]")
    ax1.axhline(0.0, color="0.6", lw=0.8)
    ax1.set_title("joint angles")
    order = np.argsort(a)[::-1][:n_muscles]
    labels = [muscle_names[i] if muscle_names else str(i) for i in order]
    ax2.barh(range(order.size), a[order], color=[_side_color(lab) for lab in labels])
    ax2.set_yticks(range(order.size), labels, fontsize=7)
    ax2.invert_yaxis()
    ax2.set_xlabel("activation [-]")
    ax2.set_title(f"{order.size} most active muscles")
    return fig


# ------------------------------------------------------------------------- saving
def save_figure(
    fig: Figure,
    path_without_suffix: PathLike,
    *,
    formats: Sequence[str] = ("png", "pdf"),
    dpi: int = 150,
) -> list[Path]:
    """Write ``fig`` as ``<path>.png`` and ``<path>.pdf`` (each atomically: temporary
    file in the same directory + ``os.replace``; a failed write leaves old files intact).

    Args:
        fig: the figure.
        path_without_suffix: target path without suffix; its directory is created.
        formats: file formats (suffixes) to write.
        dpi: raster resolution of the PNG [dots per inch].

    Returns:
        The written paths, in ``formats`` order.
    """
    base = Path(path_without_suffix)
    base.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for fmt in formats:
        target = base.with_name(f"{base.name}.{fmt}")
        with atomic_open(target, "wb") as f:
            fig.savefig(f, format=fmt, dpi=dpi)
        out.append(target)
    return out
