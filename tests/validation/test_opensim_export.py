"""Our OpenSim exports, read by the real OpenSim 4.6 in a subprocess.

OpenSim is never imported in this process (opensim and casadi cannot share one); the
standalone script tests/opensim_scripts/check_export.py loads the files and prints JSON.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from osim_checks import REQUIRES_OPENSIM, run_check

from runmad_drake.data import DOF_NAMES, ROTATIONAL_MASK
from runmad_drake.io import (
    write_external_loads_xml,
    write_grf_mot,
    write_kinematics_mot,
    write_sto,
)

pytestmark = REQUIRES_OPENSIM

ROOT = Path(__file__).resolve().parents[2]
OSIM_CANDIDATES = [
    ROOT / "models" / "gait3d_pelvis213.osim",
    Path("/work/shared/runmad/gait3d_pelvis213.osim"),
]


def test_opensim_reads_our_files(tmp_path: Path) -> None:
    n = 7
    t = np.linspace(0.0, 0.6, n)
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.5, 0.5, (n, 33))
    write_kinematics_mot(tmp_path / "kinematics.mot", t, q, DOF_NAMES, ROTATIONAL_MASK)
    act = rng.uniform(0, 1, n)
    states = {
        "/forceset/soleus_r/activation": act,
        "/forceset/soleus_r/normalized_fiber_length": act + 1,
    }
    write_sto(tmp_path / "states.sto", t, states)
    fr = np.c_[rng.normal(0, 50, n), rng.uniform(0, 1500, n), rng.normal(0, 20, n)]
    pr = np.c_[rng.normal(0, 1, n), np.zeros(n), rng.normal(0, 0.1, n)]
    mr = np.c_[np.zeros(n), rng.normal(0, 5, n), np.zeros(n)]
    write_grf_mot(tmp_path / "grf.mot", t, {"r": (fr, pr, mr), "l": (0.5 * fr, pr + 1, -mr)})
    write_external_loads_xml(tmp_path / "grf.xml", "grf.mot", {"r": "calcn_r", "l": "calcn_l"})
    files = [tmp_path / f for f in ("kinematics.mot", "states.sto", "grf.mot")]
    out = run_check(
        *[a for f in files for a in ("--table", str(f))],
        "--external-loads",
        str(tmp_path / "grf.xml"),
    )
    assert out["opensim_version"].startswith("4.6")

    kin = out["tables"][str(files[0])]
    assert kin["labels"] == list(DOF_NAMES)  # TimeSeriesTable: time is the independent column
    assert kin["nrows"] == n and kin["ncols"] == 33
    assert kin["metadata"]["inDegrees"] == "yes"
    assert kin["storage_in_degrees"] is True
    assert kin["storage_labels"] == ["time", *DOF_NAMES]
    np.testing.assert_allclose(kin["time"], t, atol=1e-12)
    expected = np.where(ROTATIONAL_MASK, np.rad2deg(q), q)
    np.testing.assert_allclose(np.array(kin["data"]), expected, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(
        kin["storage_first_row"], [0.0, *expected[0]], rtol=1e-10, atol=1e-10
    )

    sto = out["tables"][str(files[1])]
    assert sto["labels"] == list(states) and sto["metadata"]["inDegrees"] == "no"
    assert sto["storage_in_degrees"] is False and sto["storage_nrows"] == n
    np.testing.assert_allclose(np.array(sto["data"])[:, 0], act, rtol=1e-11)

    grf = out["tables"][str(files[2])]
    assert grf["ncols"] == 18 and grf["labels"][0] == "ground_force_r_vx"
    np.testing.assert_allclose(np.array(grf["data"])[:, 0:3], fr, rtol=1e-11)

    el = out["external_loads"]
    assert el["datafile"] == "grf.mot" and el["n_forces"] == 2
    k = el["eval_row"]
    right, left = el["forces"]
    assert right["applied_to_body"] == "calcn_r" and left["applied_to_body"] == "calcn_l"
    np.testing.assert_allclose(right["force"], fr[k], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(right["point"], pr[k], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(right["torque"], mr[k], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(left["force"], 0.5 * fr[k], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(left["point"], pr[k] + 1, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(left["torque"], -mr[k], rtol=1e-9, atol=1e-9)


def test_opensim_contact_points_match_drake(tmp_path: Path) -> None:
    """Set the .osim model's coordinates from our .mot: the CP_* markers must coincide with
    our Drake model's contact points to 1e-6 m."""
    try:
        from runmad_drake.model import load_runmad
    except Exception as exc:  # the model loader is developed separately
        pytest.skip(f"runmad_drake.model.load_runmad not importable: {exc}")
    osim = next((p for p in OSIM_CANDIDATES if p.is_file()), None)
    if osim is None:
        pytest.skip(f"OpenSim model not found at {[str(p) for p in OSIM_CANDIDATES]}")
    model = load_runmad(knee="spline")
    rng = np.random.default_rng(7)
    n = 5
    q = np.tile(np.asarray(model.dofs.default, dtype=float), (n, 1))
    q[1:] += rng.uniform(-0.4, 0.4, (n - 1, 33))
    ik = DOF_NAMES.index("knee_angle_r"), DOF_NAMES.index("knee_angle_l")
    q[1:, list(ik)] = rng.uniform(-1.8, -0.1, (n - 1, 2))
    q[1:, 4] = rng.uniform(0.9, 1.1, n - 1)  # pelvis_ty
    assert list(model.dof_names) == list(DOF_NAMES)
    write_kinematics_mot(tmp_path / "k.mot", np.arange(n) * 0.1, q, DOF_NAMES, ROTATIONAL_MASK)
    out = run_check("--model", str(osim), "--kinematics", str(tmp_path / "k.mot"))["markers"]
    assert "error" not in out, out.get("error")
    names = model.contact_points.names
    assert sorted(out["marker_names"]) == sorted(names)
    idx = [out["marker_names"].index(nm) for nm in names]
    pos = np.array(out["positions"])[:, idx]
    drake = np.array([model.contact_points_in_world(qi) for qi in q])
    np.testing.assert_allclose(pos, drake, rtol=0, atol=1e-6)
