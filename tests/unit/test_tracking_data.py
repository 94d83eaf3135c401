"""Bundled tracking data, resampling and the user-data loaders (hand-written small files)."""

from __future__ import annotations

import csv
import gzip
import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from runmad_drake import constants
from runmad_drake.data import (
    DEFAULT_SD,
    DOF_NAMES,
    GRF_NAMES,
    TRACKED_ANGLE_NAMES,
    bundled_path,
    load_bundled,
    load_grf,
    load_kinematics,
    load_tracking_csv,
    load_user_tracking,
)

SHARED = Path("/work/shared/tracking")


# ----------------------------------------------------------------------------- bundled
@pytest.mark.parametrize(
    "which, stem", [("straight", "running_3D"), ("curved", "curvedRunning_3D")]
)
def test_bundled_csv_is_byte_identical_to_source(which: str, stem: str) -> None:
    path = bundled_path(which)
    raw = gzip.decompress(path.read_bytes()) if path.suffix == ".gz" else path.read_bytes()
    notice = (path.parent / "NOTICE").read_text()
    assert hashlib.sha256(raw).hexdigest() in notice
    assert "Apache" in notice and "BioMAC-Sim-Toolbox" in notice
    src = SHARED / f"{stem}.csv"
    if src.is_file():
        assert raw == src.read_bytes()


def test_bundled_values_match_independent_csv_parse() -> None:
    """Parse the gzip CSV with the csv module and compare with the loader."""
    d = load_bundled("straight")
    with gzip.open(bundled_path("straight"), "rt", newline="") as f:
        rows = list(csv.DictReader(f))
    knee = [r for r in rows if r["type"] == "angle" and r["name"] == "knee_angle_r"]
    knee.sort(key=lambda r: int(r["sample_index"]))
    np.testing.assert_array_equal(d["angle", "knee_angle_r"].mean, [float(r["mean"]) for r in knee])
    np.testing.assert_array_equal(d["angle", "knee_angle_r"].var, [float(r["var"]) for r in knee])
    grf = [r for r in rows if r["name"] == "GRF_y_l"]
    grf.sort(key=lambda r: int(r["sample_index"]))
    np.testing.assert_array_equal(d["GRF", "GRF_y_l"].mean, [float(r["mean"]) for r in grf])


def test_bundled_straight_contents() -> None:
    d = load_bundled("straight")
    assert d.n_samples == 150
    assert len(d.variables) == 84  # + 7 scalars = the file's 91 variables
    assert d.duration == pytest.approx(0.77125)
    assert d.speed is not None and d.speed[0] == pytest.approx(4.0011, abs=1e-4)
    assert d.speed[2] == pytest.approx(-0.0078, abs=1e-4)
    assert d.traveled_speed is not None
    assert d.circular_segment is None
    np.testing.assert_allclose(d.time[:2], [0.0, 0.77125 / 150])
    assert d["angle", "hip_flexion_r"].unit == "rad"
    ang = d.angles()
    assert ang.mean.shape == (150, 30) and ang.names == TRACKED_ANGLE_NAMES
    assert "pelvis_tx" not in ang.names
    # radians, not degrees
    assert np.abs(ang.mean).max() < 3.2
    knee = d.angles(["knee_angle_r"]).mean[:, 0]
    assert -2.5 < knee.min() < -1.0 and knee.max() < 0.2
    g = d.grf()
    assert g.names == GRF_NAMES and g.mean.shape == (150, 6) and set(g.units) == {"BW"}
    # mean vertical GRF over a cycle is about one body weight
    assert 0.85 < g.mean[:, [1, 4]].sum(axis=1).mean() < 1.1
    assert d.grf(["l"]).names == ("GRF_x_l", "GRF_y_l", "GRF_z_l")


def test_bundled_curved_contents() -> None:
    d = load_bundled("curved")
    assert d.n_samples == 139
    assert len(d.variables) == 84
    assert d.duration == pytest.approx(0.73292, abs=1e-5)
    assert d.circular_segment is not None
    assert d.circular_segment.radius == pytest.approx(3.7343, abs=1e-4)
    assert d.circular_segment.theta == pytest.approx(0.56192, abs=1e-5)
    assert d.speed is not None and d.speed[2] == pytest.approx(0.3879, abs=1e-4)
    assert "pelvis_rotation" in d.cycle_shifts


def test_unknown_names_give_clear_errors() -> None:
    with pytest.raises(ValueError, match="unknown bundled data set 'round'"):
        load_bundled("round")
    d = load_bundled("straight")
    with pytest.raises(KeyError, match="no angle variable 'knee_r'.*knee_angle_r"):
        d.angles(["knee_r"])
    with pytest.raises(ValueError, match="feet"):
        d.grf(["x"])


# ----------------------------------------------------------------------------- resampling
def test_resample_periodic_end_node_equals_first() -> None:
    d = load_bundled("straight")
    r = d.resample(50, include_end=True)
    assert r.n_samples == 51 and r.includes_end
    np.testing.assert_allclose(r.phase, np.arange(51) / 50)
    a, g = r.angles().mean, r.grf().mean
    np.testing.assert_array_equal(a[-1], a[0])
    np.testing.assert_array_equal(g[-1], g[0])
    tx = r["translation", "pelvis_tx"].mean
    assert tx[-1] - tx[0] == pytest.approx(d.speed[0] * d.duration)
    assert np.all(r.grf().var >= 0)
    # without the end node: N samples at j/N
    r2 = d.resample(50)
    assert r2.n_samples == 50
    np.testing.assert_array_equal(r2.angles().mean, a[:-1])


@pytest.mark.parametrize("method", ["linear", "spline"])
def test_resample_to_same_grid_reproduces_samples(method: str) -> None:
    d = load_bundled("straight")
    r = d.resample(150, method=method)
    for key in [("angle", "knee_angle_l"), ("GRF", "GRF_y_r"), ("translation", "pelvis_tx")]:
        np.testing.assert_allclose(r[key].mean, d[key].mean, atol=1e-12)
        np.testing.assert_allclose(r[key].var, d[key].var, atol=1e-15)


def test_resample_linear_matches_plain_interpolation_inside_range() -> None:
    d = load_bundled("straight")
    r = d.resample(40)
    ph = r.phase
    inside = ph <= (d.n_samples - 1) / d.n_samples
    ref = np.interp(ph[inside], d.phase, d["angle", "hip_flexion_l"].mean)
    np.testing.assert_allclose(r["angle", "hip_flexion_l"].mean[inside], ref, atol=1e-14)
    # the wrap interval interpolates between the last and the first sample
    last = d["angle", "hip_flexion_l"].mean[-1]
    first = d["angle", "hip_flexion_l"].mean[0]
    w = (ph[~inside] - (d.n_samples - 1) / d.n_samples) * d.n_samples
    np.testing.assert_allclose(r["angle", "hip_flexion_l"].mean[~inside], last + w * (first - last))


def test_resample_rejects_bad_arguments() -> None:
    d = load_bundled("straight")
    with pytest.raises(ValueError, match="n_nodes must be an integer >= 2"):
        d.resample(1)
    with pytest.raises(ValueError, match="method"):
        d.resample(10, method="cubic")


def test_resample_of_resampled_with_end() -> None:
    d = load_bundled("curved").resample(30, include_end=True)
    r = d.resample(30, include_end=True)
    np.testing.assert_allclose(r.angles().mean, d.angles().mean, atol=1e-12)


def test_min_variance_and_csv_roundtrip(tmp_path: Path) -> None:
    d = load_bundled("curved").resample(20)
    f = d.with_min_variance("GRF", 1e-4)
    assert f.grf().var.min() >= 1e-4
    assert np.array_equal(f.angles().var, d.angles().var)
    out = tmp_path / "t.csv.gz"
    d.to_csv(out)
    back = load_tracking_csv(out)
    assert back.n_samples == 20
    assert back.duration == d.duration
    assert back.circular_segment == d.circular_segment
    for key, v in d.variables.items():
        np.testing.assert_array_equal(back[key].mean, v.mean)
        np.testing.assert_array_equal(back[key].var, v.var)


# ----------------------------------------------------------------------------- user files
def write(path: Path, header: list[str], labels: list[str], rows: list[list[float]]) -> Path:
    lines = [*header, "endheader", "\t".join(labels)]
    lines += ["\t".join(repr(float(v)) for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def kin_rows(n: int = 21, deg: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.linspace(1.0, 2.0, n)  # one cycle, end row included
    ph = (t - 1.0) / 1.0
    knee = -0.5 - 0.4 * np.sin(2 * np.pi * ph)  # rad
    tx = 3.0 * ph + 0.2  # 3 m per 1 s cycle
    return t, (np.rad2deg(knee) if deg else knee), tx


def test_kinematics_degrees_and_radians_agree(tmp_path: Path) -> None:
    t, kd, tx = kin_rows(deg=True)
    _, kr, _ = kin_rows(deg=False)
    labels = ["time", "knee_angle_r", "pelvis_tx"]
    f1 = write(tmp_path / "d.mot", ["c", "inDegrees=yes"], labels, np.c_[t, kd, tx].tolist())
    f2 = write(tmp_path / "r.sto", ["c", "inDegrees=no"], labels, np.c_[t, kr, tx].tolist())
    a, b = load_kinematics(f1), load_kinematics(f2)
    assert a.n_samples == 20 and a.duration == pytest.approx(1.0)
    np.testing.assert_allclose(a["angle", "knee_angle_r"].mean, kr[:-1], atol=1e-12)
    np.testing.assert_allclose(b["angle", "knee_angle_r"].mean, kr[:-1], atol=1e-12)
    np.testing.assert_allclose(a["translation", "pelvis_tx"].mean, tx[:-1])  # m, unchanged
    # single trial: default SD 2 deg (in rad), 1 cm
    np.testing.assert_allclose(a["angle", "knee_angle_r"].var, math.radians(2.0) ** 2)
    assert DEFAULT_SD["angle"] == pytest.approx(math.radians(2))
    np.testing.assert_allclose(a["translation", "pelvis_tx"].var, 0.01**2)
    assert a.speed is not None and a.speed[0] == pytest.approx(3.0)
    assert a.cycle_shifts["pelvis_tx"] == pytest.approx(3.0)
    # periodic resampling to N + 1 nodes: knee periodic, pelvis_tx shifted by 3 m
    r = a.resample(8, include_end=True)
    k = r["angle", "knee_angle_r"].mean
    assert k[-1] == k[0]
    assert r["translation", "pelvis_tx"].mean[-1] == pytest.approx(3.2)


def test_kinematics_resampled_to_n_samples(tmp_path: Path) -> None:
    t = 1.2 * np.linspace(0.0, 1.0, 21) ** 1.5  # non-uniform, end row at 1.2
    knee = 0.5 * t  # rad, linear
    f = write(
        tmp_path / "k.mot", ["k", "inDegrees=no"], ["time", "knee_angle_l"], np.c_[t, knee].tolist()
    )
    d = load_kinematics(f, n_samples=12)
    assert d.n_samples == 12 and d.duration == pytest.approx(1.2)
    np.testing.assert_allclose(d["angle", "knee_angle_l"].mean, 0.5 * d.time, atol=1e-12)


def test_kinematics_errors(tmp_path: Path) -> None:
    t, kd, tx = kin_rows()
    rows = np.c_[t, kd, tx].tolist()
    f = write(tmp_path / "u.mot", ["inDegrees=yes"], ["time", "knee_angle_r", "foo_angle"], rows)
    with pytest.raises(ValueError, match="unknown column 'foo_angle'"):
        load_kinematics(f)
    bad = [r[:] for r in rows]
    bad[4][1] = float("nan")
    f = write(tmp_path / "n.mot", ["inDegrees=yes"], ["time", "knee_angle_r", "pelvis_tx"], bad)
    with pytest.raises(ValueError, match=r"NaN.*'knee_angle_r'.*row 5"):
        load_kinematics(f)
    bad = [r[:] for r in rows]
    bad[3][0] = bad[2][0]
    f = write(tmp_path / "t.mot", ["inDegrees=yes"], ["time", "knee_angle_r", "pelvis_tx"], bad)
    with pytest.raises(ValueError, match="time is not strictly increasing at data row 4"):
        load_kinematics(f)
    f = write(tmp_path / "nt.mot", ["inDegrees=yes"], ["t", "knee_angle_r", "pelvis_tx"], rows)
    with pytest.raises(ValueError, match="no 'time' column"):
        load_kinematics(f)
    f = write(tmp_path / "nd.mot", ["x"], ["time", "knee_angle_r", "pelvis_tx"], rows)
    with pytest.raises(ValueError, match="inDegrees"):
        load_kinematics(f)
    assert load_kinematics(f, in_degrees=True).n_samples == 20
    (tmp_path / "noend.mot").write_text("time\tknee_angle_r\n0\t1\n")
    with pytest.raises(ValueError, match="endheader"):
        load_kinematics(tmp_path / "noend.mot")
    with pytest.raises(FileNotFoundError, match="missing.mot"):
        load_kinematics(tmp_path / "missing.mot")


def test_kinematics_mean_sd_table(tmp_path: Path) -> None:
    t = np.linspace(0, 0.8, 21)
    mean = 10.0 + t  # deg
    sd = np.full_like(t, 3.0)  # deg
    var = np.full_like(t, 4.0)  # deg^2
    labels = [
        "time",
        "hip_flexion_r_mean",
        "hip_flexion_r_sd",
        "ankle_angle_l_mean",
        "ankle_angle_l_var",
    ]
    f = write(
        tmp_path / "m.sto", ["m", "inDegrees=yes"], labels, np.c_[t, mean, sd, mean, var].tolist()
    )
    d = load_kinematics(f)
    np.testing.assert_allclose(d["angle", "hip_flexion_r"].mean, np.deg2rad(mean[:-1]))
    np.testing.assert_allclose(d["angle", "hip_flexion_r"].var, math.radians(3.0) ** 2)
    np.testing.assert_allclose(d["angle", "ankle_angle_l"].var, math.radians(2.0) ** 2)
    f = write(
        tmp_path / "m2.sto",
        ["inDegrees=yes"],
        labels[:2] + ["ankle_angle_l_sd"],
        np.c_[t, mean, sd].tolist(),
    )
    with pytest.raises(ValueError, match="hip_flexion_r_mean needs exactly one of"):
        load_kinematics(f)


def grf_rows(n: int = 21, newton: bool = True) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 0.8, n)
    ph = t / 0.8
    fy_r = np.where(ph < 0.4, 2.5 * np.sin(np.pi * ph / 0.4), 0.0)  # BW
    fy_l = np.where((ph >= 0.5) & (ph < 0.9), 2.5 * np.sin(np.pi * (ph - 0.5) / 0.4), 0.0)
    f = np.zeros((n, 6))
    f[:, 1], f[:, 4] = fy_r, fy_l
    f[:, 0] = 0.1 * fy_r
    if newton:
        f = f * constants.BODY_WEIGHT
    return t, f


def test_grf_in_newton_with_header_units(tmp_path: Path) -> None:
    t, f = grf_rows(newton=True)
    labels = ["time"] + [f"ground_force_{s}_v{c}" for s in "rl" for c in "xyz"]
    p = write(tmp_path / "g.mot", ["grf", "units=N", "inDegrees=no"], labels, np.c_[t, f].tolist())
    d = load_grf(p)
    _, fbw = grf_rows(newton=False)
    np.testing.assert_allclose(d.grf().mean, fbw[:-1], atol=1e-12)
    np.testing.assert_allclose(d.grf().var, 0.05**2)
    assert d.metadata["grf_units_in_file"] == "N"
    assert d.duration == pytest.approx(0.8) and d.n_samples == 20


def test_grf_prefix_style_inferred_units_with_cop_and_torque(tmp_path: Path) -> None:
    t, f = grf_rows(newton=True)
    labels = ["time"] + [f"{s}_ground_force_v{c}" for s in "rl" for c in "xyz"]
    labels += [f"{s}_ground_force_p{c}" for s in "rl" for c in "xyz"]
    labels += [f"{s}_ground_torque_{c}" for s in "rl" for c in "xyz"]
    cop = np.full((t.size, 6), 0.1)
    torque = np.full((t.size, 6), 2.0)  # N m
    p = write(tmp_path / "g2.mot", ["grf"], labels, np.c_[t, f, cop, torque].tolist())
    d = load_grf(p)  # no unit in header: inferred N from the ~1800 N peak
    assert d.metadata["grf_units_in_file"] == "N"
    assert d.grf().mean[:, 1].max() == pytest.approx(2.5, rel=0.02)
    np.testing.assert_allclose(d.select("CoP", ["CoP_x_r"]).mean, 0.1)
    np.testing.assert_allclose(d.select("GRM", ["GRM_y_l"]).mean, 2.0 / constants.BODY_WEIGHT)


def test_grf_errors(tmp_path: Path) -> None:
    t, f = grf_rows(newton=True)
    labels = ["time"] + [f"ground_force_{s}_v{c}" for s in "rl" for c in "xyz"]
    p = write(tmp_path / "g.mot", ["grf"], labels, np.c_[t, f].tolist())
    with pytest.raises(ValueError, match=r"peak vertical GRF is .* BW with units BW .*units=N"):
        load_grf(p, units="BW")
    with pytest.raises(ValueError, match="GRF unit 'kg' not supported"):
        load_grf(p, units="kg")
    _, fbw = grf_rows(newton=False)
    p2 = write(tmp_path / "g_bw.mot", ["grf", "units=N"], labels, np.c_[t, fbw].tolist())
    with pytest.raises(ValueError, match="units=BW"):
        load_grf(p2)
    assert load_grf(p2, units="BW").grf().mean[:, 1].max() == pytest.approx(2.5, rel=0.02)
    p3 = write(tmp_path / "g_miss.mot", ["grf"], labels[:-1], np.c_[t, f[:, :-1]].tolist())
    with pytest.raises(ValueError, match="missing GRF column.*ground_force_l_vz"):
        load_grf(p3)
    p4 = write(tmp_path / "g_x.mot", ["grf"], [*labels, "emg_1"], np.c_[t, f, t].tolist())
    with pytest.raises(ValueError, match="unknown column 'emg_1'"):
        load_grf(p4)
    assert load_grf(p4, ignore_unknown=True).n_samples == 20


def test_grf_mean_var_table_and_merge(tmp_path: Path) -> None:
    t, fbw = grf_rows(n=21, newton=False)
    labels = ["time"]
    cols = [t]
    for i, name in enumerate(GRF_NAMES):
        labels += [f"{name}_mean", f"{name}_var"]
        cols += [fbw[:, i], np.full_like(t, 0.01)]
    p = write(tmp_path / "gm.sto", ["grf", "units=BW"], labels, np.column_stack(cols).tolist())
    g = load_grf(p)
    np.testing.assert_allclose(g.grf().var, 0.01)
    tk = np.linspace(0, 0.8, 41)
    k = write(
        tmp_path / "k.mot",
        ["k", "inDegrees=no"],
        ["time", *DOF_NAMES],
        np.c_[tk, np.zeros((41, 3)), 3.0 * tk, np.zeros((41, 29))].tolist(),  # 3 m/s
    )
    both = load_user_tracking(k, p)
    assert both.n_samples == 40
    assert both.angles().mean.shape == (40, 30) and both.grf().mean.shape == (40, 6)
    np.testing.assert_allclose(both.grf().mean[::2], g.grf().mean, atol=1e-12)
    with pytest.raises(ValueError, match="give a kinematics file"):
        load_user_tracking()
