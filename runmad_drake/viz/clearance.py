"""Pictures of the leg clearance spheres at one pose (worst frame of interpenetration).

:func:`plot_leg_clearance_frame` draws, in three orthographic views (side, back, top),
the stick figure of the skeleton (body origins joined along the kinematic tree) and the
clearance spheres of :mod:`runmad_drake.transcription.clearance` (a sphere projects to a
circle of its radius in every orthographic view), right leg red, left leg blue, other
spheres grey; the closest pair is outlined in black, joined by a line between the
centres, and its surface distance ``‖p_i − p_j‖ − ρ_i − ρ_j`` (negative: overlap) is in
the title. :func:`worst_frame_figure` picks the node of a result with the smallest leg
distance (:func:`~runmad_drake.analysis.clearance.min_leg_distance`) and draws it.

Frame of the views: with ``heading_frame=True`` (default) the points are expressed
relative to the pelvis origin in the pelvis heading frame, i.e. rotated about the
vertical by ``R_y(−pelvis_rotation)``, so that "forward" is the runner's facing
direction (x), "up" is y and "right" is the runner's right (z), also on a curve where
the world x axis is not the running direction; otherwise world coordinates [m].
Side view: forward → right, up ↑ (runner's right side towards the viewer); back view
(from behind): right → right, up ↑; top view: forward → right, right ↓ (as
:func:`runmad_drake.viz.plots.plot_pelvis_path`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from numpy.typing import ArrayLike, NDArray
from pydrake.multibody.tree import JointIndex

from runmad_drake import layout
from runmad_drake.analysis.clearance import min_leg_distance, surface_distances
from runmad_drake.model.runmad import RunmadModel
from runmad_drake.transcription.clearance import (
    DEFAULT_SPHERES,
    Sphere,
    SphereKinematics,
    default_pairs,
)
from runmad_drake.viz.plots import COLOR_CENTRAL, COLOR_LEFT, COLOR_RIGHT

__all__ = ["plot_leg_clearance_frame", "skeleton_points", "worst_frame_figure"]

#: (title, horizontal axis, vertical axis, invert vertical) of the three views.
_VIEWS = (
    ("side view", 0, 1, False),
    ("back view", 2, 1, False),
    ("top view", 0, 2, True),
)
_AXIS_LABEL = {0: "forward (x) [m]", 1: "up (y) [m]", 2: "right (z) [m]"}


def skeleton_points(
    model: RunmadModel, q: ArrayLike
) -> tuple[list[str], NDArray[np.float64], list[tuple[int, int]]]:
    """Body origins of the skeleton at one pose and the segments joining them.

    The massless chain of the pelvis' floating joints (world → ``ground_pelvis_link*`` →
    pelvis) is left out; every other joint gives a segment from its parent body's origin
    to its child body's origin (zero-length segments dropped).

    Args:
        model: the loaded model.
        q: (33,) minimal coordinates [rad | m].

    Returns:
        ``(body names (b,), origins (b, 3) [m, world], segments [(i, j), ...])``.
    """
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    model.set_state(ctx, np.asarray(q, dtype=float))
    joints = [plant.get_joint(JointIndex(i)) for i in range(plant.num_joints())]
    parent_of = {j.child_body().name(): j.parent_body().name() for j in joints}
    floating = set()
    b = "pelvis"
    while b in parent_of:
        b = parent_of[b]
        floating.add(b)
    names: list[str] = []
    index: dict[str, int] = {}
    pts: list[NDArray[np.float64]] = []
    segments: list[tuple[int, int]] = []

    def point(name: str) -> int:
        if name not in index:
            index[name] = len(names)
            names.append(name)
            X = plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName(name))
            pts.append(np.asarray(X.translation(), dtype=float))
        return index[name]

    for j in joints:
        parent, child = j.parent_body().name(), j.child_body().name()
        if parent in floating:
            continue
        a, c = point(parent), point(child)
        if np.linalg.norm(pts[a] - pts[c]) > 1e-9:
            segments.append((a, c))
    return names, np.array(pts), segments


def _to_view_frame(p: NDArray[np.float64], q: NDArray[np.float64], heading: bool) -> NDArray:
    """World points (k, 3) -> pelvis heading frame (relative to the pelvis origin)."""
    if not heading:
        return p
    psi = float(q[layout.I_ROT])
    c, s = math.cos(psi), math.sin(psi)
    d = p - q[[layout.I_TX, layout.I_TY, layout.I_TZ]] * np.array([1.0, 0.0, 1.0])
    out = d.copy()
    out[:, 0] = c * d[:, 0] - s * d[:, 2]
    out[:, 2] = s * d[:, 0] + c * d[:, 2]
    return out


def _body_color(name: str) -> str:
    """Right-side bodies (``femur_r``, ``hip_r_link1``, ...) red, left blue, others black."""
    if re.search(r"_r(_|$)", name):
        return COLOR_RIGHT
    if re.search(r"_l(_|$)", name):
        return COLOR_LEFT
    return COLOR_CENTRAL


def _sphere_color(s: Sphere) -> str:
    if s.side == "r" and s.group in ("thigh", "shank", "foot"):
        return COLOR_RIGHT
    if s.side == "l" and s.group in ("thigh", "shank", "foot"):
        return COLOR_LEFT
    return "0.55"


def _resolve_pair(
    spheres: Sequence[Sphere], pair: tuple[int, int] | tuple[str, str]
) -> tuple[int, int]:
    names = [s.name for s in spheres]
    out = []
    for p in pair:
        if isinstance(p, str):
            if p not in names:
                raise ValueError(f"unknown sphere {p!r}; spheres: {', '.join(names)}")
            out.append(names.index(p))
        else:
            out.append(int(p))
    return out[0], out[1]


def plot_leg_clearance_frame(
    model: RunmadModel,
    q: ArrayLike,
    *,
    spheres: Sequence[Sphere] = DEFAULT_SPHERES,
    pairs: Sequence[tuple[int, int]] | None = None,
    pair: tuple[int, int] | tuple[str, str] | None = None,
    heading_frame: bool = True,
    title: str | None = None,
    kinematics: SphereKinematics | None = None,
) -> Figure:
    """The clearance spheres and the skeleton at one pose, closest pair highlighted.

    Args:
        model: the loaded model.
        q: (33,) minimal coordinates [rad | m] (or a (250,) state).
        spheres: the sphere set (default :data:`DEFAULT_SPHERES`).
        pairs: the pairs considered (indices into ``spheres``); default right leg × left
            leg (``default_pairs(spheres, arms=False)``). Only the spheres of these pairs
            are drawn.
        pair: the pair to highlight, as indices into ``spheres`` or sphere names; default
            the pair of ``pairs`` with the smallest surface distance at ``q``.
        heading_frame: draw in the pelvis heading frame (module docstring), else world.
        title: first title line (default ``"Leg clearance"``); the closest pair and its
            surface distance [cm] are appended.
        kinematics: a :class:`SphereKinematics` of ``spheres`` to reuse (optional).

    Returns:
        The figure: 3 axes (side, back and top view), equal aspect.
    """
    qq = np.asarray(q, dtype=float).reshape(-1)[: layout.N_DOF]
    if qq.size != layout.N_DOF:
        raise ValueError(f"q must have {layout.N_DOF} coordinates, got {qq.size}")
    kin = kinematics if kinematics is not None else SphereKinematics(model, spheres)
    sph = kin.spheres
    prs = default_pairs(sph, legs=True, arms=False) if pairs is None else list(pairs)
    if not prs:
        raise ValueError("no sphere pairs to draw")
    if pair is None:
        dist = surface_distances(kin, qq, prs)
        k = int(np.argmin(dist))
        ia, ib = prs[k]
        d_min = float(dist[k])
    else:
        ia, ib = _resolve_pair(sph, pair)
        d_min = float(surface_distances(kin, qq, [(ia, ib)])[0])
    drawn = sorted({i for pr in prs for i in pr} | {ia, ib})
    centres = _to_view_frame(kin.positions(qq), qq, heading_frame)
    body_names, origins, segments = skeleton_points(model, qq)
    origins = _to_view_frame(origins, qq, heading_frame)

    fig = Figure(figsize=(13.0, 5.0), layout="constrained")
    axes: list[Axes] = fig.subplots(1, 3).tolist()
    for ax, (vname, h, v, invert) in zip(axes, _VIEWS, strict=True):
        for i in drawn:
            s = sph[i]
            color = _sphere_color(s)
            hi = i in (ia, ib)
            ax.add_patch(
                Circle(
                    (centres[i, h], centres[i, v]),
                    s.radius,
                    facecolor=color,
                    alpha=0.35 if hi else 0.2,
                    edgecolor="black" if hi else color,
                    lw=1.6 if hi else 0.6,
                    zorder=3 if hi else 2,
                )
            )
        for a, b in segments:
            ax.plot(
                origins[[a, b], h],
                origins[[a, b], v],
                color=_body_color(body_names[b]),
                lw=1.5,
                zorder=4,
            )
        ax.plot(origins[:, h], origins[:, v], "o", color="0.2", ms=2.5, zorder=5)
        ax.plot(centres[[ia, ib], h], centres[[ia, ib], v], "-", color="black", lw=1.2, zorder=6)
        ax.plot(centres[[ia, ib], h], centres[[ia, ib], v], "x", color="black", ms=5, zorder=6)
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        if invert:
            ax.invert_yaxis()
        ax.set_xlabel(_AXIS_LABEL[h], fontsize=8)
        ax.set_ylabel(_AXIS_LABEL[v], fontsize=8)
        ax.set_title(vname, fontsize=9)
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3)
    word = "overlap" if d_min < 0 else "gap"
    head = title if title is not None else "Leg clearance"
    fig.suptitle(
        f"{head}\nclosest pair {sph[ia].name} – {sph[ib].name}: "
        f"surface distance {100.0 * d_min:.2f} cm ({word})",
        fontsize=10,
    )
    return fig


def worst_frame_figure(
    model: RunmadModel,
    result: Any,
    *,
    spheres: Sequence[Sphere] = DEFAULT_SPHERES,
    pairs: Sequence[tuple[int, int]] | None = None,
    heading_frame: bool = True,
) -> Figure:
    """The node of a trajectory where the legs come closest, drawn by
    :func:`plot_leg_clearance_frame`.

    Args:
        model: the loaded model.
        result: an object with ``x`` (n, 250) (or ``q`` columns first), ``time`` (n,)
            [s] and ``duration`` [s] (e.g. :class:`runmad_drake.io.results.Result`); all
            n nodes are searched (the first one wins a tie).
        spheres, pairs: as in :func:`min_leg_distance` (default: right leg × left leg).
        heading_frame: as in :func:`plot_leg_clearance_frame`.

    Returns:
        The figure; its title names the node ``k`` (0-based), its % of the cycle, the
        closest pair and the minimum surface distance [cm].
    """
    x = np.atleast_2d(np.asarray(result.x, dtype=float))
    info = min_leg_distance(model, x, spheres, pairs)
    k = info["node"]
    t = np.asarray(getattr(result, "time", np.arange(x.shape[0])), dtype=float).reshape(-1)
    T = float(getattr(result, "duration", 0.0) or 0.0)
    pct = f", {100.0 * (t[k] - t[0]) / T:.0f} % of the cycle" if T > 0 else ""
    return plot_leg_clearance_frame(
        model,
        x[k, layout.Q],
        spheres=spheres,
        pairs=pairs,
        pair=info["pair"],
        heading_frame=heading_frame,
        title=f"Worst frame of leg clearance: node {k}{pct}",
    )
