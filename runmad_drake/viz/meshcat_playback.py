"""3D playback of a motion in Drake's meshcat: live viewer and self-contained HTML export.

Frames
------
The model's world frame is x forward, y up, z right (metres); meshcat's is z up. All our
geometry lives under ``/drake``, which gets the fixed rotation ``R_x(+90°)`` (model y →
meshcat z, model z → meshcat −y), so everything below ``/drake`` (the bodies drawn by
Drake's :class:`~pydrake.geometry.MeshcatVisualizer` under ``/drake/visualizer`` and our
overlays under :data:`OVERLAY_PATH`) is expressed in the model's world frame. Camera
positions (``SetCameraPose``) are in meshcat's z-up frame.

Overlays
--------
* contact points: small dark spheres at the 16 contact points (``OVERLAY_PATH/contact_points``);
* ground reaction force per foot: an arrow (cylinder + cone; right red, left blue) from the
  centre of pressure along the force, ``grf_scale`` metres per body weight;
* a light ground slab at y = 0 under meshcat's grid.

:func:`compute_frames` is the pure (browser-free) part: it resamples the motion to the
display rate and evaluates the forward kinematics and arrow poses; :func:`play` and
:func:`export_html` only send those frames to meshcat.
"""

from __future__ import annotations

import logging
import math
import os
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydrake.geometry import (
    Box,
    Cylinder,
    Meshcat,
    MeshcatAnimation,
    MeshcatCone,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from runmad_drake.io.atomic import atomic_open
from runmad_drake.model.runmad import N_FULL, RunmadModel, add_runmad_to_builder

__all__ = [
    "GRF_SCALE_M_PER_BW",
    "OVERLAY_PATH",
    "ROOT_PATH",
    "PlaybackFrames",
    "compute_frames",
    "export_html",
    "frame_index_at",
    "play",
    "side_camera",
]

#: Meshcat path that carries the y-up → z-up rotation (parent of everything we draw).
ROOT_PATH = "/drake"
#: Meshcat path of our overlays (contact points, GRF arrows, ground), model world frame.
OVERLAY_PATH = "/drake/runmad"
#: Prefix of Drake's MeshcatVisualizer (bodies' illustration geometry).
VISUALIZER_PREFIX = "visualizer"
#: Default length of a GRF arrow [m per body weight].
GRF_SCALE_M_PER_BW = 0.4
#: Rotation from the model's world (y up) to meshcat's world (z up).
R_MESHCAT_MODEL = RotationMatrix.MakeXRotation(math.pi / 2)

_CONTACT_RADIUS = 0.012
_CONTACT_RGBA = Rgba(0.15, 0.15, 0.15, 1.0)
_ARROW_RADIUS = 0.012
_HEAD_LENGTH = 0.06
_HEAD_RADIUS = 0.03
_ARROW_RGBA = {"r": Rgba(0.84, 0.15, 0.16, 1.0), "l": Rgba(0.12, 0.47, 0.71, 1.0)}
_GROUND_RGBA = Rgba(0.82, 0.84, 0.86, 1.0)
_MIN_ARROW = 1e-3  # arrows shorter than this [m] are hidden


@dataclass(frozen=True)
class PlaybackFrames:
    """The frames of an animation (m frames), everything in the model's world frame.

    Attributes:
        time: (m,) frame times [s] (uniform at ``fps`` from the first input time, or the
            input times when ``fps`` is None).
        q: (m, 33) minimal coordinates [rad | m] (linearly interpolated).
        q_full: (m, 37) Drake plant positions φ(q).
        contact_points: (m, 16, 3) contact-point positions [m, world] (model order).
        contact_point_names: the 16 names (meshcat path leaves).
        grf: (m, 2, 3) ground reaction force per foot (r, l) [BW, world], or None.
        grf_origin: (m, 2, 3) arrow origins (centre of pressure) [m, world], or None.
        arrow_rotation: (m, 2, 3, 3) rotations R_WA whose z column is the force
            direction (identity for zero force), or None.
        arrow_length: (m, 2) arrow lengths [m] = grf_scale · |GRF| [BW], or None.
    """

    time: NDArray[np.float64]
    q: NDArray[np.float64]
    q_full: NDArray[np.float64]
    contact_points: NDArray[np.float64]
    contact_point_names: tuple[str, ...]
    grf: NDArray[np.float64] | None = None
    grf_origin: NDArray[np.float64] | None = None
    arrow_rotation: NDArray[np.float64] | None = None
    arrow_length: NDArray[np.float64] | None = None

    @property
    def n_frames(self) -> int:
        """Number of frames m."""
        return int(self.time.size)

    def arrow_pose(self, k: int, foot: int) -> RigidTransform:
        """Pose X_WA (model world) of the GRF arrow of ``foot`` (0 = r, 1 = l) at frame k;
        its +z axis points along the force, origin at the centre of pressure."""
        if self.arrow_rotation is None or self.grf_origin is None:
            raise ValueError("these frames have no GRF")
        return RigidTransform(
            RotationMatrix(self.arrow_rotation[k, foot]), self.grf_origin[k, foot]
        )


def _resample(t_src: NDArray, values: NDArray, t_new: NDArray) -> NDArray:
    """Linear interpolation of values (n, ...) from t_src (n,) to t_new (m,)."""
    if t_src.size == 1:
        return np.repeat(values[:1], t_new.size, axis=0)
    flat = values.reshape(values.shape[0], -1)
    out = np.empty((t_new.size, flat.shape[1]))
    for j in range(flat.shape[1]):
        out[:, j] = np.interp(t_new, t_src, flat[:, j])
    return out.reshape((t_new.size, *values.shape[1:]))


def _foot_of_points(model: RunmadModel) -> NDArray[np.int_]:
    """(16,) 0 for right-foot contact points, 1 for left (from the body names)."""
    feet = []
    for body in model.contact_points.bodies:
        if body.endswith("_r"):
            feet.append(0)
        elif body.endswith("_l"):
            feet.append(1)
        else:
            raise ValueError(f"contact point body {body!r} is neither right (_r) nor left (_l)")
    return np.array(feet)


def compute_frames(
    model: RunmadModel,
    time: ArrayLike,
    q: ArrayLike,
    *,
    fps: float | None = 30.0,
    grf: ArrayLike | None = None,
    cop: ArrayLike | None = None,
    grf_scale: float = GRF_SCALE_M_PER_BW,
) -> PlaybackFrames:
    """Resample a motion to the display rate and evaluate what the viewer draws.

    Pure function (no meshcat): forward kinematics of the 16 contact points on
    ``model.plant`` (own context) and the GRF arrow poses.

    Args:
        model: the loaded model (``load_runmad()``).
        time: (n,) strictly increasing node times [s] (n = 1 for a single pose).
        q: (n, 33) minimal coordinates [rad | m], toolbox DOF order.
        fps: display rate [frames/s]: frames at ``time[0] + k / fps`` up to ``time[-1]``
            (inclusive when it falls on the grid); None: use the input nodes as frames.
        grf: optional ground reaction forces [BW, world]: (n, 6) in ``GRF_NAMES`` order
            (x, y, z right foot, then left), (n, 2, 3) per foot, or (n, 16, 3) per contact
            point (summed per foot; the centre of pressure is then the vertical-force
            weighted mean of the points).
        cop: optional centres of pressure (n, 6) or (n, 2, 3) [m, world]; default: as
            above for per-point forces, else the mean of the foot's contact points
            projected onto the ground (y = 0).
        grf_scale: arrow length per body weight [m/BW].

    Returns:
        :class:`PlaybackFrames`.
    """
    t = np.asarray(time, dtype=float).reshape(-1)
    qq = np.asarray(q, dtype=float)
    if qq.ndim == 1:
        qq = qq[None, :]
    if qq.shape != (t.size, model.dofs.default.size):
        raise ValueError(f"q must have shape ({t.size}, 33), got {qq.shape}")
    if t.size == 0 or (t.size > 1 and np.any(np.diff(t) <= 0)):
        raise ValueError("time must be non-empty and strictly increasing")
    if not np.all(np.isfinite(qq)) or not np.all(np.isfinite(t)):
        raise ValueError("time and q must be finite (no NaN/inf)")
    if fps is None or t.size == 1:
        tf = t.copy()
    else:
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        m = int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
        tf = t[0] + np.arange(m) / fps
    qf = _resample(t, qq, tf)
    q_full = model.full_positions(qf)
    assert q_full.shape == (tf.size, N_FULL)

    plant = model.plant
    ctx = plant.CreateDefaultContext()
    frames = model.contact_points.frames
    cps = np.empty((tf.size, len(frames), 3))
    for k in range(tf.size):
        plant.SetPositions(ctx, q_full[k])
        for i, fr in enumerate(frames):
            cps[k, i] = fr.CalcPoseInWorld(ctx).translation()
    names = tuple(model.contact_points.names)
    if grf is None:
        return PlaybackFrames(tf, qf, q_full, cps, names)

    g = np.asarray(grf, dtype=float)
    foot = _foot_of_points(model)
    if g.ndim == 2 and g.shape == (t.size, 6):
        g = g.reshape(t.size, 2, 3)
    if g.ndim != 3 or g.shape[0] != t.size or g.shape[2] != 3 or g.shape[1] not in (2, 16):
        raise ValueError(
            f"grf must have shape ({t.size}, 6), ({t.size}, 2, 3) or "
            f"({t.size}, 16, 3), got {np.shape(grf)}"
        )
    per_point = g.shape[1] == 16
    gf = _resample(t, g, tf)
    if per_point:
        g_foot = np.stack([gf[:, foot == s].sum(axis=1) for s in (0, 1)], axis=1)
    else:
        g_foot = gf
    if cop is not None:
        c = np.asarray(cop, dtype=float).reshape(t.size, 2, 3)
        origin = _resample(t, c, tf)
    else:
        origin = np.empty((tf.size, 2, 3))
        for s in (0, 1):
            pts = cps[:, foot == s]
            mean = pts.mean(axis=1)
            if per_point:
                w = np.clip(gf[:, foot == s, 1], 0.0, None)
                wsum = w.sum(axis=1)
                ok = wsum > 1e-9
                mean[ok] = (w[ok, :, None] * pts[ok]).sum(axis=1) / wsum[ok, None]
            mean[:, 1] = 0.0
            origin[:, s] = mean
    length = grf_scale * np.linalg.norm(g_foot, axis=2)
    rot = np.tile(np.eye(3), (tf.size, 2, 1, 1))
    for k in range(tf.size):
        for s in (0, 1):
            if np.linalg.norm(g_foot[k, s]) > 1e-9:
                rot[k, s] = RotationMatrix.MakeFromOneVector(g_foot[k, s], 2).matrix()
    return PlaybackFrames(tf, qf, q_full, cps, names, g_foot, origin, rot, length)


def frame_index_at(elapsed: float, frame_times: ArrayLike, loop: bool) -> int | None:
    """Index of the frame to show ``elapsed`` seconds of motion time after the start.

    Args:
        elapsed: motion time since the first frame [s] (wall time × rate), >= 0.
        frame_times: (m,) increasing frame times [s].
        loop: wrap around after the last frame (period = last − first frame time + one
            frame interval); else return None once past the last frame.

    Returns:
        The index of the last frame whose time is <= the current time, or None when the
        animation is over (``loop=False``).
    """
    ft = np.asarray(frame_times, dtype=float).reshape(-1)
    rel = ft - ft[0]
    if ft.size == 1:
        return 0 if loop or elapsed <= 0 else None
    period = rel[-1] + (rel[-1] - rel[-2])
    if loop:
        elapsed = elapsed % period
    elif elapsed > period:
        return None
    return int(np.clip(np.searchsorted(rel, elapsed, side="right") - 1, 0, ft.size - 1))


def side_camera(
    frames: PlaybackFrames, distance: float | None = None, aspect: float = 16 / 9
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Camera and target positions (3,), (3,) [m, meshcat's z-up world] for a view from
    the runner's right side (model +z), slightly from above, at a distance that keeps
    the whole pelvis path (plus 0.8 m) in the default 75° vertical field of view for a
    window of the given aspect ratio (width / height)."""
    tx, tz = frames.q[:, 3], frames.q[:, 5]
    xc = 0.5 * (tx.min() + tx.max())
    half_width = 0.5 * (tx.max() - tx.min()) + 0.8
    tan_half = math.tan(math.radians(37.5))
    d = distance if distance is not None else max(2.4, half_width / (tan_half * aspect))
    zc = float(tz.mean())
    # model (x, y, z) -> meshcat (x, -z, y)
    target = np.array([xc, -zc, 0.85])
    camera = np.array([xc, -zc - d, 1.15])
    return camera, target


# --------------------------------------------------------------------------- viewer
class _Viewer:
    """A diagram with its own runMaD plant + MeshcatVisualizer on ``meshcat``."""

    def __init__(self, meshcat: Meshcat) -> None:
        self.meshcat = meshcat
        builder = DiagramBuilder()
        self.plant, scene_graph = add_runmad_to_builder(builder)
        params = MeshcatVisualizerParams()
        params.role = Role.kIllustration
        params.prefix = VISUALIZER_PREFIX
        params.delete_on_initialization_event = False
        self.visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)

    def publish(self, q_full: NDArray, t: float = 0.0) -> None:
        """Draw the bodies at q_full (37,); ``t`` is the context time (recording time)."""
        self.context.SetTime(t)
        self.plant.SetPositions(self.plant_context, q_full)
        self.diagram.ForcedPublish(self.context)


def _setup_scene(meshcat: Meshcat, frames: PlaybackFrames, contact_points: bool) -> None:
    """Root rotation, ground, contact-point spheres and GRF arrow objects."""
    meshcat.SetTransform(ROOT_PATH, RigidTransform(R_MESHCAT_MODEL, np.zeros(3)))
    meshcat.SetProperty("/Axes", "visible", False)
    meshcat.Delete(OVERLAY_PATH)
    tx, tz = frames.q[:, 3], frames.q[:, 5]
    length = float(tx.max() - tx.min()) + 4.0
    width = float(tz.max() - tz.min()) + 3.0
    meshcat.SetObject(f"{OVERLAY_PATH}/ground", Box(length, 0.004, width), _GROUND_RGBA)
    meshcat.SetTransform(
        f"{OVERLAY_PATH}/ground",
        RigidTransform([0.5 * (tx.max() + tx.min()), -0.003, 0.5 * (tz.max() + tz.min())]),
    )
    if contact_points:
        for name in frames.contact_point_names:
            meshcat.SetObject(
                f"{OVERLAY_PATH}/contact_points/{name}", Sphere(_CONTACT_RADIUS), _CONTACT_RGBA
            )
    if frames.grf is not None:
        for side in ("r", "l"):
            base = f"{OVERLAY_PATH}/grf/{side}"
            meshcat.SetObject(f"{base}/shaft/geom", Cylinder(_ARROW_RADIUS, 1.0), _ARROW_RGBA[side])
            meshcat.SetTransform(f"{base}/shaft/geom", RigidTransform([0.0, 0.0, 0.5]))
            meshcat.SetObject(
                f"{base}/head",
                MeshcatCone(_HEAD_LENGTH, _HEAD_RADIUS, _HEAD_RADIUS),
                _ARROW_RGBA[side],
            )


def _draw_overlays(
    meshcat: Meshcat,
    frames: PlaybackFrames,
    k: int,
    contact_points: bool,
    t_rec: float | None = None,
) -> None:
    """Send frame k's overlay transforms (recorded at ``t_rec`` when recording)."""
    if contact_points:
        for i, name in enumerate(frames.contact_point_names):
            meshcat.SetTransform(
                f"{OVERLAY_PATH}/contact_points/{name}",
                RigidTransform(frames.contact_points[k, i]),
                t_rec,
            )
    if frames.grf is not None:
        assert frames.arrow_length is not None
        for s, side in enumerate(("r", "l")):
            base = f"{OVERLAY_PATH}/grf/{side}"
            L = float(frames.arrow_length[k, s])
            visible = L >= _MIN_ARROW
            meshcat.SetProperty(base, "visible", visible, t_rec)
            meshcat.SetTransform(base, frames.arrow_pose(k, s), t_rec)
            meshcat.SetProperty(f"{base}/shaft", "scale", [1.0, 1.0, max(L, 1e-6)], t_rec)
            head = RigidTransform(RotationMatrix.MakeXRotation(math.pi), [0.0, 0.0, L])
            meshcat.SetTransform(f"{base}/head", head, t_rec)


def _show_frame(
    viewer: _Viewer,
    frames: PlaybackFrames,
    k: int,
    contact_points: bool,
    t_rec: float | None = None,
) -> None:
    viewer.publish(frames.q_full[k], 0.0 if t_rec is None else t_rec)
    _draw_overlays(viewer.meshcat, frames, k, contact_points, t_rec)


#: Where a viewer listens unless told otherwise: this machine only (``runmad show --host``
#: to share it on purpose).
DEFAULT_HOST = "localhost"


def start_meshcat(host: str = DEFAULT_HOST, port: int | None = None) -> Meshcat:
    """A Meshcat server listening on ``host`` only (default: this machine), with its URL
    printed (Drake's own ``StartMeshcat`` listens on every interface)."""
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.WARNING)  # its own "listening" line would say it twice
    try:
        meshcat = Meshcat(MeshcatParams(host=host, port=port))
    finally:
        drake_log.setLevel(level)
    print(f"meshcat listening at {meshcat.web_url()}", flush=True)
    return meshcat


def _open_scene(meshcat: Meshcat, frames: PlaybackFrames, contact_points: bool) -> _Viewer:
    """A viewer on ``meshcat`` with the scene set up, the first frame shown and the camera
    at the runner's right side."""
    viewer = _Viewer(meshcat)
    viewer.publish(frames.q_full[0])
    _setup_scene(meshcat, frames, contact_points)
    _show_frame(viewer, frames, 0, contact_points)
    camera, target = side_camera(frames)
    meshcat.SetCameraPose(camera, target)
    return viewer


# --------------------------------------------------------------------------- public API
def play(
    model: RunmadModel,
    time: ArrayLike,
    q: ArrayLike,
    *,
    meshcat: Meshcat | None = None,
    loop: bool = True,
    rate: float = 1.0,
    grf: ArrayLike | None = None,
    cop: ArrayLike | None = None,
    contact_points: bool = True,
    fps: float = 30.0,
    grf_scale: float = GRF_SCALE_M_PER_BW,
    max_loops: int | None = None,
    controls: bool = True,
) -> Meshcat:
    """Play a motion in the live meshcat viewer (blocks until done or Ctrl-C).

    The bodies are drawn from the plant's illustration geometry by a MeshcatVisualizer in
    a diagram of our own (``add_runmad_to_builder``); contact points and GRF arrows are
    updated per frame. With ``controls`` the viewer gets a "playback rate" slider (speed
    factor, read every frame) and a "Stop playback" button.

    Args:
        model: the loaded model (its tables; the viewer has its own plant).
        time: (n,) node times [s]; q: (n, 33) coordinates [rad | m].
        meshcat: viewer to use (default: :func:`start_meshcat`, on this machine only).
        loop: repeat the motion (until Ctrl-C, the Stop button or ``max_loops``).
        rate: playback speed factor (1 = real time, 0.5 = half speed), > 0.
        grf, cop: ground reaction forces [BW] / centres of pressure [m], see
            :func:`compute_frames`.
        contact_points: draw the 16 contact points.
        fps: display rate [frames/s]; grf_scale: arrow length [m/BW].
        max_loops: stop after this many passes (None: unlimited when ``loop``).
        controls: add the rate slider and stop button (removed again at the end).

    Returns:
        The meshcat instance (keeps the last frame on screen while it lives).
    """
    if not (rate > 0 and math.isfinite(rate)):
        raise ValueError(f"rate must be a positive finite number, got {rate}")
    frames = compute_frames(model, time, q, fps=fps, grf=grf, cop=cop, grf_scale=grf_scale)
    if meshcat is None:
        meshcat = start_meshcat()
    viewer = _open_scene(meshcat, frames, contact_points)
    slider, button = "playback rate", "Stop playback"
    if controls:
        meshcat.AddSlider(slider, 0.05, 3.0, 0.05, float(np.clip(rate, 0.05, 3.0)))
        meshcat.AddButton(button)
    rel = frames.time - frames.time[0]
    period = rel[-1] + (rel[-1] - rel[-2]) if rel.size > 1 else 0.0
    try:
        elapsed, last_k = 0.0, 0
        t_prev = _time.perf_counter()
        while period > 0:
            _time.sleep(0.25 / fps)
            now = _time.perf_counter()
            r = meshcat.GetSliderValue(slider) if controls else rate
            elapsed += (now - t_prev) * r
            t_prev = now
            if controls and meshcat.GetButtonClicks(button) > 0:
                break
            passes = int(elapsed // period)
            if (not loop and passes >= 1) or (max_loops is not None and passes >= max_loops):
                _show_frame(viewer, frames, frames.n_frames - 1, contact_points)
                break
            k = frame_index_at(elapsed, frames.time, loop=True)
            if k is not None and k != last_k:
                _show_frame(viewer, frames, k, contact_points)
                last_k = k
    except KeyboardInterrupt:
        pass
    finally:
        if controls:
            meshcat.DeleteAddedControls()
    return meshcat


def export_html(
    model: RunmadModel,
    time: ArrayLike,
    q: ArrayLike,
    path: str | os.PathLike[str],
    *,
    grf: ArrayLike | None = None,
    cop: ArrayLike | None = None,
    fps: float = 30.0,
    contact_points: bool = True,
    grf_scale: float = GRF_SCALE_M_PER_BW,
    loop: bool = True,
    meshcat: Meshcat | None = None,
) -> Path:
    """Write a self-contained HTML animation of the motion (opens offline).

    Records the frames with Drake's meshcat recording (``StartRecording`` → one publish
    per frame at its time → ``StopRecording`` → ``PublishRecording``) and writes
    ``meshcat.StaticHtml()`` atomically (temporary file + ``os.replace``). StaticHtml
    inlines meshcat's JavaScript and the scene; the only external URL in it is the
    WebXR controller-model CDN of three.js, used only in VR sessions. The camera looks
    at the runner from the right side; ground slab + meshcat grid.

    Args:
        model: the loaded model; time: (n,) [s]; q: (n, 33) [rad | m].
        path: output ``.html`` file (its directory is created).
        grf, cop: GRF [BW] / centres of pressure [m] as in :func:`compute_frames`.
        fps: animation frame rate [frames/s].
        contact_points: draw the contact points; grf_scale: arrow length [m/BW].
        loop: the animation repeats (else plays once and stays at the last frame).
        meshcat: a Meshcat to record in (it is cleared); default: a new one.

    Returns:
        The path written.
    """
    frames = compute_frames(model, time, q, fps=fps, grf=grf, cop=cop, grf_scale=grf_scale)
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    # recorded and written to a file; the server only listens on this machine meanwhile,
    # and nobody is told to connect to it (Drake logs its address at INFO)
    if meshcat is None:
        drake_log = logging.getLogger("drake")
        level = drake_log.level
        drake_log.setLevel(logging.WARNING)
        try:
            mc = Meshcat(MeshcatParams(host=DEFAULT_HOST))
        finally:
            drake_log.setLevel(level)
    else:
        mc = meshcat
    mc.Delete()
    mc.DeleteRecording()
    viewer = _open_scene(mc, frames, contact_points)
    mc.StartRecording(frames_per_second=fps, set_visualizations_while_recording=False)
    t0 = frames.time[0]
    for k in range(frames.n_frames):
        t_rec = (frames.time[k] - t0) if frames.n_frames > 1 else 0.0
        _show_frame(viewer, frames, k, contact_points, t_rec)
    mc.StopRecording()
    anim: MeshcatAnimation = mc.get_mutable_recording()
    if loop:
        anim.set_loop_mode(MeshcatAnimation.LoopMode.kLoopRepeat)
        anim.set_repetitions(1_000_000)
    else:
        anim.set_loop_mode(MeshcatAnimation.LoopMode.kLoopOnce)
        anim.set_clamp_when_finished(True)
    anim.set_autoplay(True)
    mc.PublishRecording()
    html = mc.StaticHtml()
    with atomic_open(target, "w") as f:
        f.write(html)
    return target
