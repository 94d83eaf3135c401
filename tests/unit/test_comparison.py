"""Comparison with measured running (Fig. S2) and the worst-frame clearance picture."""

from __future__ import annotations

import io
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from runmad_drake import constants, layout
from runmad_drake.analysis.clearance import surface_distances
from runmad_drake.analysis.comparison import (
    PELVIS_DOFS,
    chord_frame,
    comparison_series,
    moment_unit_factor,
    summarize_comparison,
)
from runmad_drake.analysis.loads import joint_moments
from runmad_drake.data.tracking import TrackingData, load_bundled, variables_from_arrays
from runmad_drake.io.results import Result
from runmad_drake.transcription.clearance import SphereKinematics, default_pairs
from runmad_drake.viz.clearance import plot_leg_clearance_frame, worst_frame_figure
from runmad_drake.viz.comparison import (
    comparison_figures,
    plot_moment_comparison,
    plot_pelvis_path_comparison,
)

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def result() -> Result:
    """The small converged curved result (9 nodes, the last one = cycle end)."""
    return Result.load(DATA / "curved_predict_N8.npz")


@pytest.fixture(scope="module")
def curved():
    return load_bundled("curved")


def _synthetic_data(result: Result, model, offsets: dict[str, float], delta: float, beta: float):
    """Data on the result's own N-node grid with known differences to the simulation.

    Moments: sim + offset (offset c_j: RMS = |c_j|), SD = 1.5 |c| on even and 0.5 |c| on
    odd samples (within 1 SD: exactly half); ``knee_angle_r`` stored in N·m/kg. Pelvis:
    the simulated path rotated by ``beta`` about the vertical and shifted in the lab,
    plus ``delta · sin(π φ)`` to the right of the chord (vanishes at both ends, so the
    chord is unchanged): RMS tz = δ · rms(sin π φ_j), tx = ty = 0.
    """
    N = result.n_nodes - 1
    phase = np.arange(N) / N
    tau = joint_moments(model, result.x, result.u).total
    entries = []
    for name, c in offsets.items():
        j = model.dof_names.index(name)
        mean = tau[:N, j] + c
        sd = np.where(np.arange(N) % 2 == 0, 1.5, 0.5) * abs(c)
        unit = "Nm"
        if name == "knee_angle_r":
            mean, sd, unit = mean / constants.BODY_MASS, sd / constants.BODY_MASS, "Nm/kg"
        dname = f"{name}_force" if name in ("pelvis_tx", "pelvis_ty", "pelvis_tz") else name
        entries.append(("moment", dname, unit, mean, sd**2))
    q = result.x[:, layout.Q]
    p = q[:, [3, 4, 5]]
    chord = p[-1, [0, 2]] - p[0, [0, 2]]
    L = float(np.hypot(*chord))
    right = np.array([-chord[1], chord[0]]) / L  # unit vector right of the chord (x, z)
    d = p[:N] - p[0]
    d[:, [0, 2]] += delta * np.sin(np.pi * phase)[:, None] * right
    c, s = math.cos(beta), math.sin(beta)
    lab = np.empty_like(d)
    lab[:, 0] = c * d[:, 0] + s * d[:, 2] + 5.0
    lab[:, 1] = d[:, 1] + 0.9
    lab[:, 2] = -s * d[:, 0] + c * d[:, 2] - 2.0
    shift = np.array([c * chord[0] + s * chord[1], -s * chord[0] + c * chord[1]])
    for i, name in enumerate(("pelvis_tx", "pelvis_ty", "pelvis_tz")):
        entries.append(("translation", name, "m", lab[:, i], np.full(N, (2 * delta) ** 2)))
    return TrackingData(
        variables=variables_from_arrays(entries),
        duration=result.duration,
        phase=phase,
        cycle_shifts={"pelvis_tx": float(shift[0]), "pelvis_tz": float(shift[1])},
    )


OFFSETS = {"knee_angle_r": 12.0, "ankle_angle_l": -7.0, "hip_flexion_r": 3.0, "pelvis_tx": 40.0}


def test_moment_comparison_known_offsets(model, result):
    delta, beta = 0.05, 0.7
    data = _synthetic_data(result, model, OFFSETS, delta, beta)
    out = summarize_comparison(comparison_series(result, model, data))
    assert set(out["moments"]) == {"knee_angle_r", "ankle_angle_l", "hip_flexion_r"}
    for name, c in OFFSETS.items():
        if name in PELVIS_DOFS:
            continue
        m = out["moments"][name]
        assert m["rms_Nm"] == pytest.approx(abs(c), rel=1e-9)
        assert m["rms_Nm_per_kg"] == pytest.approx(abs(c) / constants.BODY_MASS, rel=1e-9)
        assert m["within_1sd"] == pytest.approx(0.5)
    # the pelvis residual force is reported apart, in N (simulated: no actuator, 0 N)
    res = out["pelvis_residuals"]["pelvis_tx_force"]
    assert res["unit"] == "N"
    assert res["rms"] == pytest.approx(40.0, rel=1e-9)
    assert out["moments_within_1sd"] == pytest.approx(0.5)
    N = result.n_nodes - 1
    expected_tz = delta * np.sqrt(np.mean(np.sin(np.pi * np.arange(N) / N) ** 2))
    tr = out["translations"]
    assert tr["pelvis_tz"]["rms_m"] == pytest.approx(expected_tz, rel=1e-9)
    assert tr["pelvis_tx"]["rms_m"] < 1e-12
    assert tr["pelvis_ty"]["rms_m"] < 1e-12
    assert out["translations_within_1sd"] == 1.0
    h0 = result.x[0, layout.Q][4]
    assert out["pelvis_height_rms_m"] == pytest.approx(abs(0.9 - h0), rel=1e-9)
    # the lab rotation beta is undone by the chord frames
    assert out["data_heading_rad"] - out["sim_heading_rad"] == pytest.approx(beta)
    # without alignment the rotated lab path does not match
    raw = summarize_comparison(comparison_series(result, model, data, align_heading=False))
    assert raw["translations"]["pelvis_tx"]["rms_m"] > 0.1
    json.dumps(out)  # JSON-serialisable


def test_moment_comparison_against_direct_computation(model, result, curved):
    """Real curved data: RMS from np.interp of the raw table and joint_moments().total."""
    out = summarize_comparison(comparison_series(result, model, curved))
    N = result.n_nodes - 1
    tau = joint_moments(model, result.x, result.u).total[:N]
    ph = np.append(curved.phase, 1.0)
    nodes = np.arange(N) / N
    for name in ("knee_angle_r", "ankle_angle_l", "hip_adduction_r", "lumbar_extension"):
        v = curved[("moment", name)]
        mean = np.interp(nodes, ph, np.append(v.mean, v.mean[0]))
        sd = np.sqrt(np.interp(nodes, ph, np.append(v.var, v.var[0])))
        err = tau[:, model.dof_names.index(name)] - mean
        assert out["moments"][name]["rms_Nm"] == pytest.approx(np.sqrt(np.mean(err**2)))
        assert out["moments"][name]["within_1sd"] == pytest.approx(np.mean(np.abs(err) <= sd))
    # 27 joint DOFs (all but the pelvis) and the 6 pelvis residual rows
    assert len(out["moments"]) == 27
    assert set(out["pelvis_residuals"]) == {
        "pelvis_rotation",
        "pelvis_obliquity",
        "pelvis_tilt",
        "pelvis_tx_force",
        "pelvis_ty_force",
        "pelvis_tz_force",
    }
    # same sign convention: stance-phase knee extensor / ankle plantarflexor moments
    a = model.dof_names.index("ankle_angle_r")
    assert tau[1:3, a].max() < 0 and curved[("moment", "ankle_angle_r")].mean[10:40].max() < 0


def test_chord_frame_maps_chord_to_x():
    p = np.array([[1.0, 0.9, 2.0], [1.5, 1.0, 3.0], [2.0, 0.9, 2.0 + math.sqrt(3.0)]])
    chord = p[-1, [0, 2]] - p[0, [0, 2]]
    rel, var, psi = chord_frame(p, chord, np.ones_like(p))
    assert rel[-1] == pytest.approx([2.0, 0.0, 0.0])
    assert rel[:, 1] == pytest.approx(p[:, 1] - 0.9)
    assert psi == pytest.approx(-math.pi / 3)
    assert var == pytest.approx(np.ones_like(p))


def test_moment_unit_factor():
    assert moment_unit_factor("Nm") == 1.0
    assert moment_unit_factor("Nm/kg") == constants.BODY_MASS
    with pytest.raises(ValueError, match="not supported"):
        moment_unit_factor("lbf ft")


def test_static_result_rejected(model, result, curved):
    static = Result(time=[0.0], x=result.x[:1], u=result.u[:1], duration=0.0)
    with pytest.raises(ValueError, match="cycle"):
        summarize_comparison(comparison_series(static, model, curved))


def test_figures(model, result, curved):
    series = comparison_series(result, model, curved)
    summary = summarize_comparison(series)
    figs = comparison_figures(series, curved, summary, circle=(result.problem["radius"], None))
    assert set(figs) == {"comparison_moments", "comparison_pelvis_path"}
    fig = figs["comparison_moments"]
    assert isinstance(fig, Figure)
    # 3 translations + lumbar 3, hip 3, knee, ankle, subtalar, mtp, arm 5
    assert len(fig.axes) == 18
    titles = [ax.get_title() for ax in fig.axes]
    assert all("RMS" in t for t in titles)
    knee = next(t for t in titles if t.startswith("knee"))
    r = summary["moments"]["knee_angle_r"]["rms_Nm_per_kg"]
    assert f"r {r:.3g}" in knee and "N·m/kg" in knee
    tz = next(t for t in titles if t.startswith("pelvis tz"))
    assert f"{100 * summary['translations']['pelvis_tz']['rms_m']:.1f} cm" in tz
    fig.savefig(io.BytesIO(), format="png", dpi=40)  # renders
    path = figs["comparison_pelvis_path"]
    assert len(path.axes) == 1 and "RMS" in path.axes[0].get_title()
    # N·m, and data with moments only: no translation panels
    fig2 = plot_moment_comparison(series, curved, summary, normalize=False)
    t4 = fig2.axes[4].get_title()
    assert t4.endswith(" N·m") and "N·m/kg" not in t4
    data = _synthetic_data(result, model, OFFSETS, 0.05, 0.3)
    only = replace(data, variables={k: v for k, v in data.variables.items() if k[0] == "moment"})
    s2 = comparison_series(result, model, only)
    fig3 = plot_moment_comparison(s2, only)
    assert len(fig3.axes) == 3  # hip flexion, knee, ankle (pelvis residual left out)
    assert all("RMS" in ax.get_title() for ax in fig3.axes)
    assert len(plot_pelvis_path_comparison(s2).axes) == 1


def _brute_force_worst(model, x):
    kin = SphereKinematics(model)
    pairs = default_pairs(kin.spheres, legs=True, arms=False)
    dist = np.array([surface_distances(kin, xk[layout.Q], pairs) for xk in x])
    k, j = np.unravel_index(np.argmin(dist), dist.shape)
    return int(k), float(dist[k, j]), kin.spheres[pairs[j][0]].name, kin.spheres[pairs[j][1]].name


def test_worst_frame_figure_picks_minimum(model, result):
    x = result.x.copy()
    # cross the legs at node 5: strong adduction of both hips overlaps the spheres
    for name in ("hip_adduction_r", "hip_adduction_l"):
        x[5, model.dof_names.index(name)] = np.deg2rad(25.0)
    crossed = replace(result, x=x)
    for res in (result, crossed):
        k, d, a, b = _brute_force_worst(model, res.x)
        fig = worst_frame_figure(model, res)
        assert isinstance(fig, Figure) and len(fig.axes) == 3
        title = fig.get_suptitle()
        assert f"node {k}," in title
        assert f"{a} – {b}" in title
        assert f"{100 * d:.2f} cm" in title
    assert k == 5 and d < 0 and "overlap" in title


def test_leg_clearance_frame_given_pair(model, result):
    q = result.x[3, layout.Q]
    fig = plot_leg_clearance_frame(model, q, pair=("thigh_r_0", "thigh_l_0"))
    kin = SphereKinematics(model)
    names = [s.name for s in kin.spheres]
    d = surface_distances(kin, q, [(names.index("thigh_r_0"), names.index("thigh_l_0"))])[0]
    assert f"thigh_r_0 – thigh_l_0: surface distance {100 * d:.2f} cm" in fig.get_suptitle()
    assert [ax.get_title() for ax in fig.axes] == ["side view", "back view", "top view"]
    # 18 leg spheres drawn in each view
    assert all(len(ax.patches) == 18 for ax in fig.axes)
    with pytest.raises(ValueError, match="unknown sphere"):
        plot_leg_clearance_frame(model, q, pair=("thigh_r_0", "nope"))
