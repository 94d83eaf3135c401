"""Figures (axes/lines on synthetic data, PNG + PDF files) and meshcat playback frames
(forward kinematics vs an independent CalcPointsPositions; HTML export with animation)."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.collections import PolyCollection, QuadMesh
from matplotlib.image import imread

from runmad_drake import layout
from runmad_drake.constants import N_CONTROLS, N_STATES
from runmad_drake.data.names import DOF_NAMES, GRF_NAMES
from runmad_drake.model import load_runmad
from runmad_drake.viz import plots
from runmad_drake.viz.plots import DataBand

N = 41
T = 0.8


# ----------------------------------------------------------------------------- synthetic gait
def synthetic_gait(n: int = N, duration: float = T, speed: float = 3.0):
    """Sinusoidal 'gait' around the default pose: knees flexing in antiphase, hips
    swinging, pelvis_tx advancing at ``speed``; q (n, 33) [rad | m]."""
    m = load_runmad()
    t = np.linspace(0.0, duration, n)
    w = 2.0 * np.pi * t / duration
    q = np.tile(m.dofs.default, (n, 1))
    q[:, m.dofs.index("knee_angle_r")] = -0.5 * (1.0 - np.cos(w))
    q[:, m.dofs.index("knee_angle_l")] = -0.5 * (1.0 + np.cos(w))
    q[:, m.dofs.index("hip_flexion_r")] = 0.4 * np.sin(w)
    q[:, m.dofs.index("hip_flexion_l")] = -0.4 * np.sin(w)
    q[:, m.dofs.index("pelvis_tx")] = speed * t
    return t, q


def band(values_fn, k: int = 60, sd: float = 0.05, include_end: bool = False) -> DataBand:
    ph = np.arange(k + int(include_end)) / k
    return DataBand(ph, values_fn(ph), np.full(ph.size, sd))


def sim_lines(ax) -> list:
    """The simulation lines of a panel (solid; not the light-grey zero line)."""
    return [ln for ln in ax.get_lines() if ln.get_linestyle() == "-" and ln.get_color() != "0.8"]


def n_bands(ax) -> int:
    return sum(isinstance(c, PolyCollection) for c in ax.collections)


# ----------------------------------------------------------------------------- plots
def test_joint_angles_axes_lines_and_degrees() -> None:
    t, q = synthetic_gait()
    fig = plots.plot_joint_angles(t, q, duration=T)
    axes = fig.axes
    assert len(axes) == 18  # 3 pelvis + 3 lumbar + 7 leg joints + 5 arm joints
    titles = [ax.get_title() for ax in axes]
    assert titles[:3] == ["pelvis tilt", "pelvis obliquity", "pelvis rotation"]
    knee = axes[titles.index("knee")]
    sim = sim_lines(knee)
    assert len(sim) == 2  # right + left
    colors = {ln.get_color() for ln in sim}
    assert colors == {plots.COLOR_RIGHT, plots.COLOR_LEFT}
    right = next(ln for ln in sim if ln.get_color() == plots.COLOR_RIGHT)
    np.testing.assert_allclose(right.get_ydata(), np.degrees(q[:, DOF_NAMES.index("knee_angle_r")]))
    np.testing.assert_allclose(right.get_xdata(), 100 * t / T)
    assert [ln.get_color() for ln in sim_lines(axes[0])] == [plots.COLOR_CENTRAL]
    assert all(n_bands(ax) == 0 for ax in axes)  # no data: simulation only


def test_joint_angles_with_data_bands_partial() -> None:
    t, q = synthetic_gait()
    data = {
        "knee_angle_r": band(lambda p: -0.5 * (1 - np.cos(2 * np.pi * p))),
        "knee_angle_l": band(lambda p: -0.5 * (1 + np.cos(2 * np.pi * p)), include_end=True),
        "pelvis_rotation": DataBand([0.0, 0.5], [0.0, 0.1], [0.01, 0.01], cycle_shift=0.2),
    }
    fig = plots.plot_joint_angles(t, q, duration=T, data=data)
    titles = [ax.get_title() for ax in fig.axes]
    knee = fig.axes[titles.index("knee")]
    assert n_bands(knee) == 2
    dashed = [ln for ln in knee.get_lines() if ln.get_linestyle() == "--"]
    assert len(dashed) == 2
    # periodic closure of a band that stops before phase 1 (+ cycle shift)
    mean, sd = data["pelvis_rotation"].resampled([0.0, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(mean, [0.0, 0.1, 0.15, 0.2])
    assert n_bands(fig.axes[titles.index("hip flexion")]) == 0  # missing data: sim only


def test_joint_moments_with_residual_forces_and_data() -> None:
    t, _ = synthetic_gait()
    mom = 20.0 * np.sin(2 * np.pi * t / T)[:, None] * np.ones((1, 33))
    data = {
        "pelvis_ty_force": band(lambda p: 50 * np.sin(2 * np.pi * p), sd=5.0),
        "hip_flexion_r": band(lambda p: 100 * np.sin(2 * np.pi * p), sd=10.0),
    }
    fig = plots.plot_joint_moments(t, mom, duration=T, data=data)
    assert len(fig.axes) == 21
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[:3] == ["pelvis tx force", "pelvis ty force", "pelvis tz force"]
    assert fig.axes[0].get_ylabel() == "force [N]"
    assert fig.axes[3].get_ylabel() == "moment [N m]"
    assert n_bands(fig.axes[1]) == 1 and n_bands(fig.axes[0]) == 0
    assert n_bands(fig.axes[titles.index("hip flexion")]) == 1
    fig2 = plots.plot_joint_moments(t, mom, duration=T, residual_forces=False)
    assert len(fig2.axes) == 18


def test_grf_three_components_two_feet() -> None:
    t, _ = synthetic_gait()
    g = np.zeros((N, 6))
    g[:, 1] = np.clip(2.5 * np.sin(2 * np.pi * t / T), 0, None)
    g[:, 4] = np.clip(-2.5 * np.sin(2 * np.pi * t / T), 0, None)
    data = {"GRF_y_r": band(lambda p: np.clip(2.5 * np.sin(2 * np.pi * p), 0, None))}
    fig = plots.plot_grf(t, g, duration=T, data=data)
    assert len(fig.axes) == 3
    for ax in fig.axes:
        sim = sim_lines(ax)
        assert [ln.get_color() for ln in sim] == [plots.COLOR_RIGHT, plots.COLOR_LEFT]
    np.testing.assert_allclose(sim_lines(fig.axes[1])[0].get_ydata(), g[:, 1])
    assert n_bands(fig.axes[1]) == 1
    # (n, 2, 3) input gives the same figure content
    fig3 = plots.plot_grf(t, g.reshape(N, 2, 3), duration=T)
    np.testing.assert_allclose(sim_lines(fig3.axes[2])[1].get_ydata(), g[:, 5])
    with pytest.raises(ValueError, match="grf must have shape"):
        plots.plot_grf(t, g[:, :5])


def test_activation_heat_map(model) -> None:
    t, _ = synthetic_gait()
    a = 0.5 + 0.5 * np.sin(2 * np.pi * t[:, None] / T + np.arange(92)[None, :] * 0.2)
    fig = plots.plot_activations(t, a, muscle_names=model.muscle_names, duration=T)
    assert len(fig.axes) == 2  # heat map + colour bar
    ax = fig.axes[0]
    meshes = [c for c in ax.collections if isinstance(c, QuadMesh)]
    assert len(meshes) == 1
    assert meshes[0].get_array().shape == (92, N)
    labels = [lab.get_text() for lab in ax.get_yticklabels()]
    assert labels == model.muscle_names
    assert ax.get_yticklabels()[0].get_fontsize() < 6
    with pytest.raises(ValueError, match="muscle_names"):
        plots.plot_activations(t, a, muscle_names=["x"])


def test_pelvis_path_with_circle() -> None:
    R, th = 3.7, np.linspace(0.0, 0.56, 30)
    x, z = R * np.sin(th), -R * (1 - np.cos(th))
    fig = plots.plot_pelvis_path(x, z, radius=R, centre=(0.0, -R), data_x=x, data_z=z + 0.01)
    (ax,) = fig.axes
    lines = ax.get_lines()
    assert len(lines) == 5  # circle, centre, data, simulation, start marker
    circle = lines[0]
    r = np.hypot(circle.get_xdata() - 0.0, circle.get_ydata() + R)
    np.testing.assert_allclose(r, R)
    assert ax.get_aspect() == 1.0
    assert ax.yaxis_inverted()  # z (right) points down in the top view
    fig2 = plots.plot_pelvis_path(x, np.zeros_like(x))
    assert len(fig2.axes[0].get_lines()) == 2
    with pytest.raises(ValueError, match="radius"):
        plots.plot_pelvis_path(x, z, radius=-1.0)


def test_convergence_log_axes() -> None:
    k = np.arange(40)
    fig = plots.plot_convergence(100 * np.exp(-k / 10) + 1, 10 * np.exp(-k / 4))
    assert len(fig.axes) == 2
    assert [ax.get_yscale() for ax in fig.axes] == ["log", "log"]
    assert len(fig.axes[0].get_lines()) == 1 and len(fig.axes[1].get_lines()) == 1
    fig2 = plots.plot_convergence(-k - 1.0, np.exp(-k), dual_infeasibility=np.exp(-k / 2))
    assert fig2.axes[0].get_ylabel() == "|objective| [-]"
    assert len(fig2.axes[1].get_lines()) == 2


def test_save_figure_png_pdf_atomic(tmp_path: Path) -> None:
    t, q = synthetic_gait(n=11)
    fig = plots.plot_grf(t, np.zeros((11, 6)))
    out = plots.save_figure(fig, tmp_path / "figs" / "grf", dpi=60)
    assert [p.name for p in out] == ["grf.png", "grf.pdf"]
    png, pdf = out
    assert png.stat().st_size > 1000 and pdf.read_bytes()[:5] == b"%PDF-"
    img = imread(png)
    w, h = fig.get_size_inches() * 60
    assert img.shape[:2] == (round(h), round(w))
    assert img.std() > 0.01  # not a blank image
    assert not [p for p in png.parent.iterdir() if p.name.endswith(".tmp")]
    # a failing write leaves the previous file untouched and no temporary files
    before = png.read_bytes()
    with pytest.raises(ValueError):
        plots.save_figure(fig, tmp_path / "figs" / "grf", formats=("nosuchformat",))
    assert png.read_bytes() == before
    assert not (png.parent / "grf.nosuchformat").exists()
    assert not [p for p in png.parent.iterdir() if p.name.endswith(".tmp")]


def test_figures_for_result_and_tracking_bands(model) -> None:
    from runmad_drake.data.tracking import load_bundled

    td = load_bundled("straight")
    t, q = synthetic_gait()
    x = np.zeros((N, N_STATES))
    x[:, layout.Q] = q
    x[:, layout.A] = 0.3
    res = SimpleNamespace(
        time=t,
        x=x,
        u=np.zeros((N, N_CONTROLS)),
        duration=T,
        history={"objective": np.linspace(10, 1, 5), "inf_pr": np.logspace(0, -6, 5)},
    )
    figs = plots.figures_for_result(
        res,
        tracking=td,
        muscle_names=model.muscle_names,
        grf=np.zeros((N, 6)),
        circle=(3.7, None),
    )
    assert set(figs) == {"joint_angles", "activations", "pelvis_path", "grf", "convergence"}
    angle_bands = plots.bands_from_tracking(td, "angle")
    assert len(angle_bands) == 30
    grf_bands = plots.bands_from_tracking(td, "GRF")
    assert set(grf_bands) == set(GRF_NAMES)
    assert plots.bands_from_tracking(None, "angle") == {}
    # every angle panel has its data band(s)
    assert all(n_bands(ax) >= 1 for ax in figs["joint_angles"].axes)


# ----------------------------------------------------------------------------- playback
def test_frames_match_forward_kinematics(model) -> None:
    from runmad_drake.viz.meshcat_playback import compute_frames

    t, q = synthetic_gait(n=21, duration=0.5)
    fr = compute_frames(model, t, q, fps=30.0)
    assert fr.n_frames == 16  # 0, 1/30, ..., 15/30 = 0.5
    np.testing.assert_allclose(fr.time, np.arange(16) / 30.0)
    # q interpolated linearly
    np.testing.assert_allclose(fr.q[:, 3], 3.0 * fr.time, atol=1e-12)
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    world = plant.world_frame()
    for k in (0, 7, 15):
        plant.SetPositions(ctx, model.full_positions(fr.q[k]))
        for i, (body, p_B) in enumerate(
            zip(model.contact_points.bodies, model.contact_points.positions, strict=True)
        ):
            p_W = plant.CalcPointsPositions(
                ctx, plant.GetBodyByName(body).body_frame(), p_B.reshape(3, 1), world
            ).ravel()
            np.testing.assert_allclose(fr.contact_points[k, i], p_W, atol=1e-12)
    # input nodes as frames
    fr2 = compute_frames(model, t, q, fps=None)
    assert fr2.n_frames == 21 and fr2.grf is None
    np.testing.assert_allclose(fr2.q_full, model.full_positions(q))
    with pytest.raises(ValueError, match="strictly increasing"):
        compute_frames(model, t[::-1], q)
    with pytest.raises(ValueError, match="q must have shape"):
        compute_frames(model, t, q[:, :30])


def test_frames_grf_arrows(model) -> None:
    from runmad_drake.viz.meshcat_playback import compute_frames

    t, q = synthetic_gait(n=11, duration=0.5)
    g = np.zeros((11, 6))
    g[:, 0], g[:, 1] = 0.3, 2.0  # right foot: forward + up
    fr = compute_frames(model, t, q, fps=20.0, grf=g, grf_scale=0.5)
    assert fr.n_frames == 11
    np.testing.assert_allclose(fr.arrow_length[:, 0], 0.5 * np.hypot(0.3, 2.0))
    np.testing.assert_allclose(fr.arrow_length[:, 1], 0.0)
    X = fr.arrow_pose(3, 0)
    np.testing.assert_allclose(X.rotation().col(2), np.array([0.3, 2.0, 0]) / np.hypot(0.3, 2))
    right = [i for i, b in enumerate(model.contact_points.bodies) if b.endswith("_r")]
    expect = fr.contact_points[3, right].mean(axis=0)
    np.testing.assert_allclose(X.translation()[[0, 2]], expect[[0, 2]])
    assert X.translation()[1] == 0.0
    # per-contact-point forces: summed per foot, CoP = vertical-force-weighted mean
    gp = np.zeros((11, 16, 3))
    gp[:, right[0], 1] = 1.0
    gp[:, right[1], 1] = 3.0
    fr2 = compute_frames(model, t, q, fps=None, grf=gp)
    np.testing.assert_allclose(fr2.grf[:, 0], [[0, 4.0, 0]] * 11)
    cop = (fr2.contact_points[:, right[0]] + 3 * fr2.contact_points[:, right[1]]) / 4
    np.testing.assert_allclose(fr2.grf_origin[:, 0, [0, 2]], cop[:, [0, 2]])


def test_frame_index_at() -> None:
    from runmad_drake.viz.meshcat_playback import frame_index_at

    ft = np.arange(10) / 10.0  # period 1.0 s
    assert frame_index_at(0.0, ft, loop=False) == 0
    assert frame_index_at(0.55, ft, loop=False) == 5
    assert frame_index_at(0.99, ft, loop=False) == 9
    assert frame_index_at(1.2, ft, loop=False) is None
    assert frame_index_at(1.25, ft, loop=True) == 2
    assert frame_index_at(3.0, [0.0], loop=True) == 0


def test_export_html_contains_animation(model, tmp_path: Path) -> None:
    from pydrake.geometry import Meshcat

    from runmad_drake.viz.meshcat_playback import OVERLAY_PATH, export_html

    t, q = synthetic_gait(n=11, duration=0.4)
    g = np.zeros((11, 6))
    g[:, 1] = 2.0
    mc = Meshcat()
    path = export_html(model, t, q, tmp_path / "anim.html", grf=g, fps=25.0, meshcat=mc)
    html = path.read_text()
    assert html.lstrip().lower().startswith("<!doctype html") or "<html" in html[:2000]
    assert "set_animation" in html
    # the scene is embedded as JSON/base64 commands; meshcat's JS is inlined
    assert not re.search(r"<script[^>]+src=", html), "StaticHtml should inline its scripts"
    assert mc.HasPath(f"{OVERLAY_PATH}/grf/r/shaft/geom")
    assert mc.HasPath(f"{OVERLAY_PATH}/contact_points/{model.contact_points.names[0]}")
    assert mc.HasPath("/drake/visualizer")
    anim = mc.get_mutable_recording()
    assert anim.frames_per_second() == 25.0
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_play_runs_once_headless(model) -> None:
    from pydrake.geometry import Meshcat

    from runmad_drake.viz.meshcat_playback import play

    t, q = synthetic_gait(n=6, duration=0.1)
    mc = Meshcat()
    out = play(model, t, q, meshcat=mc, loop=False, rate=4.0, grf=np.zeros((6, 6)))
    assert out is mc
    assert mc.GetSliderNames() == []  # controls removed at the end
    with pytest.raises(ValueError, match="rate"):
        play(model, t, q, meshcat=mc, rate=0.0)


def _listening_addresses(port: int) -> list[str]:
    """The local addresses of the TCP sockets listening on ``port`` (Linux ``/proc/net``):
    ``"127.0.0.1"``, ``"0.0.0.0"``, ``"::1"``, ``"::"``, ..."""
    import ipaddress

    out = []
    for table, size in (("/proc/net/tcp", 4), ("/proc/net/tcp6", 16)):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.split(":")
            if state != "0A" or int(hex_port, 16) != port:  # 0A: LISTEN
                continue
            raw = bytes.fromhex(address)
            # the kernel prints each 32-bit word in host (little-endian) order
            raw = b"".join(raw[k : k + 4][::-1] for k in range(0, size, 4))
            out.append(str(ipaddress.ip_address(raw)))
    return out


def test_the_viewer_listens_on_this_machine_only():
    """``start_meshcat`` (``runmad show``, and the HTML export's server) listens on the
    loopback address only: every listening socket of its port is bound to 127.0.0.1."""
    from runmad_drake.viz.meshcat_playback import start_meshcat

    meshcat = start_meshcat()
    assert meshcat.web_url().startswith("http://localhost:")
    addresses = _listening_addresses(meshcat.port())
    assert addresses and all(a in ("127.0.0.1", "::1") for a in addresses), addresses
