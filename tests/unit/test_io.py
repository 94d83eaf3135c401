"""OpenSim file writers/readers (checked against hand-written expectations) and Result files."""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from runmad_drake.constants import N_CONTROLS, N_STATES
from runmad_drake.data import DOF_NAMES, ROTATIONAL_MASK
from runmad_drake.io import (
    FORMAT_VERSION,
    Result,
    ResultFileError,
    SolverInfo,
    atomic_open,
    read_grf_mot,
    read_kinematics_mot,
    read_opensim_table,
    write_external_loads_xml,
    write_grf_mot,
    write_kinematics_mot,
    write_sto,
)
from runmad_drake.io import results as results_mod


def leftovers(d: Path) -> list[str]:
    return [p.name for p in d.iterdir() if p.name.endswith(".tmp")]


# ----------------------------------------------------------------------------- OpenSim files
def test_kinematics_mot_header_and_degrees(tmp_path: Path) -> None:
    t = np.array([0.0, 0.01, 0.02])
    q = np.zeros((3, 33))
    q[:, DOF_NAMES.index("knee_angle_r")] = [-np.pi / 2, -np.pi / 4, 0.0]
    q[:, DOF_NAMES.index("pelvis_ty")] = [1.0, 1.01, 1.02]
    p = tmp_path / "kin.mot"
    write_kinematics_mot(p, t, q, DOF_NAMES, ROTATIONAL_MASK)
    lines = p.read_text().splitlines()
    assert lines[:6] == [
        "Coordinates",
        "version=1",
        "nRows=3",
        "nColumns=34",
        "inDegrees=yes",
        "endheader",
    ]
    assert lines[6].split("\t") == ["time", *DOF_NAMES]
    row0 = [float(v) for v in lines[7].split("\t")]
    assert row0[1 + DOF_NAMES.index("knee_angle_r")] == pytest.approx(-90.0)
    assert row0[1 + DOF_NAMES.index("pelvis_ty")] == 1.0  # m, not converted
    t2, q2, names = read_kinematics_mot(p)
    assert names == list(DOF_NAMES)
    np.testing.assert_allclose(t2, t)
    np.testing.assert_allclose(q2, q, atol=1e-12)
    assert leftovers(tmp_path) == []


def test_sto_and_grf_roundtrip(tmp_path: Path) -> None:
    t = np.linspace(0, 1, 5)
    cols = {"/forceset/soleus_r/activation": np.linspace(0, 1, 5), "soleus_r_excitation": t**2}
    write_sto(tmp_path / "s.sto", t, cols, name="states")
    tab = read_opensim_table(tmp_path / "s.sto")
    assert tab.name == "states" and tab.in_degrees is False
    assert tab.labels == ["time", *cols]
    np.testing.assert_allclose(tab.column("soleus_r_excitation"), t**2)
    rng = np.random.default_rng(1)
    arrs = [rng.normal(size=(5, 3)) for _ in range(9)]
    loads = {"r": arrs[0:3], "l": arrs[3:6], "toes_r": arrs[6:9]}
    write_grf_mot(tmp_path / "g.mot", t, loads)
    lab = read_opensim_table(tmp_path / "g.mot").labels
    assert len(lab) == 1 + 27 and lab[19:22] == [f"ground_force_toes_r_v{c}" for c in "xyz"]
    assert lab[:10] == [
        "time",
        "ground_force_r_vx",
        "ground_force_r_vy",
        "ground_force_r_vz",
        "ground_force_r_px",
        "ground_force_r_py",
        "ground_force_r_pz",
        "ground_torque_r_x",
        "ground_torque_r_y",
        "ground_torque_r_z",
    ]
    back = read_grf_mot(tmp_path / "g.mot")
    assert sorted(back) == sorted(
        ["time"] + [f"{k}_{lab}" for lab in loads for k in ("force", "point", "torque")]
    )
    for lab, (f, p, m) in loads.items():
        for key, a in (("force", f), ("point", p), ("torque", m)):
            np.testing.assert_allclose(back[f"{key}_{lab}"], a, rtol=1e-11, atol=1e-13)
    with pytest.raises(ValueError, match="identifier"):
        write_grf_mot(tmp_path / "g.mot", t, {"toes r": arrs[0:3]})


def test_external_loads_xml(tmp_path: Path) -> None:
    write_external_loads_xml(tmp_path / "el.xml", "grf.mot", {"r": "calcn_r", "toes_l": "toes_l"})
    root = ET.parse(tmp_path / "el.xml").getroot()
    el = root.find("ExternalLoads")
    assert el is not None and el.findtext("datafile") == "grf.mot"
    forces = el.findall("objects/ExternalForce")
    assert [f.findtext("applied_to_body") for f in forces] == ["calcn_r", "toes_l"]
    assert [f.findtext("force_identifier") for f in forces] == [
        "ground_force_r_v",
        "ground_force_toes_l_v",
    ]
    assert [f.findtext("torque_identifier") for f in forces] == [
        "ground_torque_r_",
        "ground_torque_toes_l_",
    ]


def test_reader_hand_written_file(tmp_path: Path) -> None:
    p = tmp_path / "h.sto"
    p.write_text("my table\nversion=1\ninDegrees=no\nendheader\ntime a b\n0 1 2\n0.5 3 4\n")
    tab = read_opensim_table(p)
    assert tab.name == "my table" and tab.labels == ["time", "a", "b"]
    np.testing.assert_array_equal(tab.data, [[0, 1, 2], [0.5, 3, 4]])
    p.write_text("x\nendheader\ntime\ta\n0\t1\n1\n")
    with pytest.raises(ValueError, match="line 5 has 1 values, expected 2"):
        read_opensim_table(p)
    p.write_text("x\nendheader\ntime\ta\n0\tabc\n")
    with pytest.raises(ValueError, match="column 'a': not a number: 'abc'"):
        read_opensim_table(p)


def test_writer_errors(tmp_path: Path) -> None:
    t = np.array([0.0, 0.1])
    with pytest.raises(ValueError, match="column 'a' has shape"):
        write_sto(tmp_path / "x.sto", t, {"a": np.zeros(3)})
    with pytest.raises(ValueError, match="non-finite value in column 'a', row 1"):
        write_sto(tmp_path / "x.sto", t, {"a": np.array([0.0, np.nan])})
    with pytest.raises(ValueError, match="strictly increasing"):
        write_sto(tmp_path / "x.sto", np.array([0.0, 0.0]), {"a": np.zeros(2)})
    with pytest.raises(ValueError, match="force of 'l' must have shape"):
        z = np.zeros((2, 3))
        write_grf_mot(tmp_path / "g.mot", t, {"r": (z, z, z), "l": (np.zeros((2, 2)), z, z)})
    assert not (tmp_path / "x.sto").exists()
    assert leftovers(tmp_path) == []


def test_atomic_open_keeps_old_file_on_failure(tmp_path: Path) -> None:
    p = tmp_path / "a.txt"
    p.write_text("good")
    with pytest.raises(RuntimeError), atomic_open(p) as f:
        f.write("partial")
        raise RuntimeError("disk full")
    assert p.read_text() == "good"
    assert leftovers(tmp_path) == []


# ----------------------------------------------------------------------------- Result
def make_result(n: int = 11, success: bool = True, duration: float = 0.5) -> Result:
    t = np.linspace(0, duration, n)
    x = np.zeros((n, N_STATES))
    x[:, 3] = 4.0 * t  # pelvis_tx
    x[:, 9] = np.sin(2 * np.pi * t / duration)  # knee_angle_r, periodic
    u = np.full((n, N_CONTROLS), 0.1)
    return Result(
        time=t,
        x=x,
        u=u,
        duration=duration,
        speed=4.0,
        problem={"name": "running", "n_nodes": n - 1, "weights": np.array([1.0, 5.0])},
        model_hash="abc123",
        solver=SolverInfo(
            status="Solve_Succeeded" if success else "Maximum_Iterations_Exceeded",
            success=success,
            iterations=42,
            wall_time=12.5,
            constraint_violation=1e-7,
            objective=3.25,
            objective_terms={"effort": 1.0, "tracking": 2.25},
            solver="ipopt-mumps",
        ),
        history={"objective": np.linspace(10, 3.25, 42), "inf_pr": np.logspace(0, -7, 42)},
    )


def test_result_roundtrip(tmp_path: Path) -> None:
    r = make_result()
    path = r.save(tmp_path / "result.npz")
    assert path == tmp_path / "result.npz"
    b = Result.load(path, expected_model_hash="abc123")
    np.testing.assert_array_equal(b.x, r.x)
    np.testing.assert_array_equal(b.u, r.u)
    np.testing.assert_array_equal(b.time, r.time)
    assert b.duration == 0.5 and b.speed == 4.0
    assert b.solver == r.solver
    assert b.problem["weights"] == [1.0, 5.0]
    np.testing.assert_array_equal(b.history["inf_pr"], r.history["inf_pr"])
    assert b.package_version == r.package_version
    assert b.q.shape == (11, 33) and b.a.shape == (11, 92) and b.m.shape == (11, 10)
    # metadata is plain JSON in the npz, readable without runmad_drake
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["metadata"][()]))
    assert meta["format_version"] == FORMAT_VERSION
    assert meta["solver"]["objective_terms"] == {"effort": 1.0, "tracking": 2.25}
    assert leftovers(tmp_path) == []


def test_result_load_errors(tmp_path: Path) -> None:
    r = make_result()
    path = r.save(tmp_path / "r.npz")
    with pytest.raises(ResultFileError, match="model hash 'abc123'.*has hash 'zzz'"):
        Result.load(path, expected_model_hash="zzz")
    for ver, word in ((FORMAT_VERSION + 1, "newer"), (0, "older")):
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(str(arrays["metadata"][()]))
        meta["format_version"] = ver
        arrays["metadata"] = np.array(json.dumps(meta))
        np.savez(tmp_path / "v.npz", **arrays)
        with pytest.raises(
            ResultFileError,
            match=f"format_version {ver} \\({word}\\).*reads format_version {FORMAT_VERSION}",
        ):
            Result.load(tmp_path / "v.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(2))
    with pytest.raises(ResultFileError, match="not a runmad_drake result file"):
        Result.load(tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_text("junk")
    with pytest.raises(ResultFileError, match="not a runmad_drake result file .not an .npz"):
        Result.load(tmp_path / "junk.npz")
    (tmp_path / "broken.npz").write_bytes(b"PK\x03\x04 and then nothing")
    with pytest.raises(ResultFileError, match="not a runmad_drake result file .unreadable"):
        Result.load(tmp_path / "broken.npz")
    with pytest.raises(FileNotFoundError):
        Result.load(tmp_path / "none.npz")


def test_failed_write_never_overwrites_good_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    good = make_result()
    path = good.save(tmp_path / "r.npz")
    before = path.read_bytes()

    def broken_savez(f, **arrays):  # writes part of the file, then fails
        f.write(b"PK\x03\x04 partial")
        raise OSError("No space left on device")

    monkeypatch.setattr(results_mod.np, "savez_compressed", broken_savez)
    other = make_result(n=5)
    with pytest.raises(OSError, match="No space left"):
        other.save(path)
    assert path.read_bytes() == before
    assert leftovers(tmp_path) == []
    monkeypatch.undo()
    assert Result.load(path).n_nodes == 11


def test_failed_solve_does_not_replace_successful_result(tmp_path: Path) -> None:
    path = make_result().save(tmp_path / "r.npz")
    before = path.read_bytes()
    out = make_result(n=5, success=False).save(path)
    assert out == tmp_path / "r.failed.npz"
    assert path.read_bytes() == before
    assert Result.load(out).solver.success is False
    # explicit override
    make_result(n=5, success=False).save(path, protect_success=False)
    assert Result.load(path).n_nodes == 5


def test_result_validation_errors() -> None:
    r = make_result()
    with pytest.raises(ValueError, match=r"x must have shape \(11, 250\)"):
        Result(time=r.time, x=r.x[:, :-1], u=r.u, duration=0.5)
    with pytest.raises(ValueError, match=r"u must have shape \(11, 102\)"):
        Result(time=r.time, x=r.x, u=r.u[:-1], duration=0.5)
    with pytest.raises(ValueError, match="exceeds duration"):
        Result(time=r.time, x=r.x, u=r.u, duration=0.4)
    with pytest.raises(TypeError, match="problem.obj"):
        Result(time=r.time, x=r.x, u=r.u, duration=0.5, problem={"obj": object()}).metadata()


def test_result_resample_periodic(tmp_path: Path) -> None:
    r = make_result(n=11)
    assert r.includes_end
    r2 = r.resample(20)
    assert r2.n_nodes == 21 and r2.includes_end
    np.testing.assert_allclose(r2.time, np.linspace(0, 0.5, 21))
    np.testing.assert_allclose(r2.x[:, 3], 4.0 * r2.time, atol=1e-12)  # linear exact
    np.testing.assert_allclose(r2.x[::2], r.x, atol=1e-12)  # old nodes kept
    np.testing.assert_allclose(r2.x[-1, 9], r2.x[0, 9], atol=1e-12)
    assert r2.problem["resampled_from"] == 11
    # without the end node: wraps to node 0, pelvis_tx continued
    no_end = Result(time=r.time[:-1], x=r.x[:-1], u=r.u[:-1], duration=0.5, periodic=True)
    r3 = no_end.resample(20)
    np.testing.assert_allclose(r3.time, np.arange(20) * 0.025)
    np.testing.assert_allclose(r3.x[:, 3], 4.0 * r3.time, atol=1e-12)
    assert r.resample(20, include_end=False).n_nodes == 20
    mid = r3.x[-1, 9]  # halfway between node 9 and the wrapped node 0
    assert mid == pytest.approx(0.5 * (r.x[9, 9] + r.x[0, 9]))
    with pytest.raises(ValueError, match="n_nodes must be an integer >= 2"):
        r.resample(1)
    r2.save(tmp_path / "r2.npz")
    assert Result.load(tmp_path / "r2.npz").n_nodes == 21
    assert os.path.getsize(tmp_path / "r2.npz") > 0


def test_io_and_data_never_import_opensim() -> None:
    import subprocess
    import sys

    code = (
        "import sys, runmad_drake.io, runmad_drake.data; "
        "assert 'opensim' not in sys.modules, 'opensim imported'"
    )
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
