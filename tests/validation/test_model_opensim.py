"""runMaD in Drake vs OpenSim 4.6 (run in a subprocess: tests/opensim_scripts/opensim_eval.py).

Norms: positions — max absolute error over all components [m]; mass matrix — spectral
norm ‖M − M_os‖₂ / ‖M_os‖₂ per pose; inverse dynamics — ‖τ − τ_os‖₂ / ‖τ_os‖₂ per pose.
OpenSim's generalized coordinates are the 33 minimal ones (its knee CustomJoint is one
mobility), so Drake's quantities are projected with G: M = Gᵀ M_full G etc.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from runmad_drake.dynamics.mirror import mirror_map
from runmad_drake.model import load_runmad
from runmad_drake.model.paths import OSIM_COPY_PATH

pytestmark = pytest.mark.opensim

SCRIPT = Path(__file__).parent / "opensim_scripts" / "opensim_eval.py"
N_POSES = 20


def run_opensim(inp: dict, tmp: Path) -> dict:
    """Run the OpenSim script on ``inp``; skip the test if opensim is not importable."""
    fin, fout = tmp / "in.json", tmp / "out.json"
    fin.write_text(json.dumps(inp))
    r = subprocess.run(
        [sys.executable, str(SCRIPT), str(fin), str(fout)], capture_output=True, text=True
    )
    if r.returncode == 3:
        pytest.skip("opensim not importable: " + r.stderr.strip())
    assert r.returncode == 0, r.stderr
    return json.loads(fout.read_text())


@pytest.fixture(scope="module")
def poses(model):
    """20 random (q, q̇, q̈) inside the paper's running bounds (Table S2; pelvis
    translations: the .osim range)."""
    rng = np.random.default_rng(2020)
    lo, hi = model.dofs.bounds["running"].T
    q = rng.uniform(lo, hi, size=(N_POSES, 33))
    qd = rng.uniform(-5.0, 5.0, size=(N_POSES, 33))
    qdd = rng.uniform(-50.0, 50.0, size=(N_POSES, 33))
    return q, qd, qdd


@pytest.fixture(scope="module")
def osim_out(model, poses, tmp_path_factory):
    """OpenSim at the poses and, after them, at their mirror images (dynamics.mirror)."""
    q, qd, qdd = poses
    mirror = mirror_map(model)
    q, qd, qdd = (np.vstack([v, mirror.coordinates(v)]) for v in (q, qd, qdd))
    inp = {
        "osim": str(OSIM_COPY_PATH),
        "talus_massless": True,
        "strip_forces": True,
        "dof_names": model.dof_names,
        "q": q.tolist(),
        "qdot": qd.tolist(),
        "qddot": qdd.tolist(),
        "want": ["info", "kinematics", "mass_matrix", "inverse_dynamics", "spline"],
        "spline_theta": np.linspace(-2.9, 2.3, 53).tolist(),
    }
    return run_opensim(inp, tmp_path_factory.mktemp("osim"))


def test_coordinates_vs_opensim(model, osim_out):
    coords = osim_out["coordinates"]
    unlocked = [c for c in coords if not c["locked"]]
    assert [c["name"] for c in unlocked] == model.dof_names
    np.testing.assert_array_equal([c["default_value"] for c in unlocked], model.dofs.default)
    np.testing.assert_array_equal([c["range"] for c in unlocked], model.dofs.osim_range)
    np.testing.assert_array_equal(osim_out["gravity"], model.plant.gravity_field().gravity_vector())
    assert osim_out["total_mass"] == pytest.approx(model.total_mass, abs=1e-12)


def test_knee_spline_vs_opensim(model, osim_out):
    th = np.linspace(-2.9, 2.3, 53)
    q = np.zeros((th.size, 33))
    q[:, model.knee_dof_index] = th[:, None]
    f, d1, d2 = model.knee_translations(q)
    for i, key in enumerate(("knee_r_x", "knee_r_y", "knee_l_x", "knee_l_y")):
        ref = osim_out["spline"][key]
        np.testing.assert_allclose(f[:, i], ref["value"], rtol=0, atol=1e-15)
        np.testing.assert_allclose(d1[:, i], ref["d1"], rtol=0, atol=1e-14)
        np.testing.assert_allclose(d2[:, i], ref["d2"], rtol=0, atol=1e-13)


def test_kinematics_vs_opensim(model, poses, osim_out):
    q = poses[0]
    worst_body = worst_cp = 0.0
    for p in range(N_POSES):
        ours = model.body_origins_in_world(q[p])
        ref = osim_out["body_origins"][p]
        names = [n for n in ref if n != "ground"]
        assert set(names) <= set(ours) and len(names) == 20
        for n in names:
            worst_body = max(worst_body, np.abs(ours[n] - ref[n]).max())
        cp = model.contact_points_in_world(q[p])
        for i, n in enumerate(model.contact_points.names):
            worst_cp = max(worst_cp, np.abs(cp[i] - ref_m(osim_out, p, n)).max())
    print(f"body origins max err {worst_body:.3e} m, contact points {worst_cp:.3e} m")
    assert worst_body < 1e-6 and worst_cp < 1e-6


def test_mirrored_pose_vs_opensim(model, osim_out):
    """OpenSim puts the mirrored pose's contact points at the mirror images of the original
    pose's partners: the mirror map's signs agree with the .osim's kinematics."""
    mirror = mirror_map(model)
    names = model.contact_points.names
    worst = 0.0
    for p in range(N_POSES):
        original = np.array([ref_m(osim_out, p, n) for n in names])
        mirrored = np.array([ref_m(osim_out, N_POSES + p, n) for n in names])
        worst = max(worst, np.abs(mirrored - mirror.contact_points(original)).max())
    print(f"mirrored contact points max err {worst:.3e} m")
    assert worst < 1e-9


def ref_m(osim_out: dict, p: int, name: str) -> np.ndarray:
    return np.asarray(osim_out["markers"][p][name])


def test_mass_matrix_vs_opensim(model, poses, osim_out):
    q = poses[0]
    errs = []
    for p in range(N_POSES):
        M = model.mass_matrix(q[p])
        Mo = np.asarray(osim_out["mass_matrix"][p])
        errs.append(np.linalg.norm(M - Mo, 2) / np.linalg.norm(Mo, 2))
    print(f"mass matrix max rel err (2-norm) {max(errs):.3e}")
    assert max(errs) < 1e-6


def test_inverse_dynamics_vs_opensim(model, poses, osim_out):
    q, qd, qdd = poses
    errs = []
    for p in range(N_POSES):
        tau = model.inverse_dynamics(q[p], qd[p], qdd[p])
        to = np.asarray(osim_out["inverse_dynamics"][p])
        errs.append(np.linalg.norm(tau - to) / np.linalg.norm(to))
    print(f"inverse dynamics max rel err (2-norm) {max(errs):.3e}")
    assert max(errs) < 1e-6


def test_polynomial_knee_vs_opensim(poses, osim_out):
    """Quantify (not hide) the error of the toolbox's polynomial knee vs OpenSim."""
    mp = load_runmad("polynomial")
    q = poses[0]
    worst = max(
        np.abs(
            mp.body_origins_in_world(q[p])["tibia_r"] - osim_out["body_origins"][p]["tibia_r"]
        ).max()
        for p in range(N_POSES)
    )
    print(f"polynomial knee: tibia origin max err {worst:.3e} m")
    assert worst < 0.02  # ≤ 18.6 mm at −160° (outside the spline knots), < 0.9 mm inside


# ------------------------------------------------------------------------------ muscles
def _reference_lengths_and_arms(model, q, path="path", ranges="fit_range_rad"):
    """Muscle lengths (n, 92) and dL/dq (n, 92, 33) of the polynomials ``path`` of the
    muscle records over the sidecar's fit ranges ``ranges``, by a small evaluator of the rule
    in shared/README written here (independent of runmad_drake.dynamics.muscles)."""
    fr = model.sidecar[ranges]

    def P(x, p, rng):
        if p <= 1 or rng is None:
            return x**p, p * x ** max(p - 1, 0)
        lo, hi = rng
        if x < lo:
            return lo ** (p - 1) * (p * x - (p - 1) * lo), p * lo ** (p - 1)
        if x >= hi:
            return hi ** (p - 1) * (p * x - (p - 1) * hi), p * hi ** (p - 1)
        return x**p, p * x ** (p - 1)

    n = q.shape[0]
    L = np.zeros((n, 92))
    J = np.zeros((n, 92, 33))
    for k in range(n):
        for i, m in enumerate(model.muscle_records):
            idx = [model.dof_names.index(d) for d in m[path]["dof_names"]]
            for e, c in zip(m[path]["exponents"], m[path]["coefficients_m"], strict=True):
                vals = [
                    P(q[k, j], ej, fr[model.dof_names[j]]) for j, ej in zip(idx, e, strict=True)
                ]
                L[k, i] += c * np.prod([v[0] for v in vals])
                for a, j in enumerate(idx):
                    J[k, i, j] += (
                        c * vals[a][1] * np.prod([v[0] for b, v in enumerate(vals) if b != a])
                    )
    return L, J


def _path_errors(model, q, tmp_path):
    """OpenSim's muscle lengths and moment arms at the poses ``q`` (n, 33), and a function
    ``errors(path, ranges)`` of a polynomial set: ``(length errors (n, 92) [m], per muscle
    (moment-arm RMS error, max error, OpenSim's RMS moment arm) (92, 3) [m])``."""
    spans = {m["name"]: m["path"]["dof_names"] for m in model.muscle_records}
    out = run_opensim(
        {
            "osim": str(OSIM_COPY_PATH),
            "dof_names": model.dof_names,
            "q": q.tolist(),
            "want": ["muscles"],
            "muscle_dofs": spans,
        },
        tmp_path,
    )
    assert out["muscle_names"] == model.muscle_names
    Lo = np.asarray(out["lengths"])
    n = q.shape[0]
    arms_os = [np.array([out["moment_arms"][p][i] for p in range(n)]) for i in range(92)]

    def errors(path, ranges):
        L, J = _reference_lengths_and_arms(model, q, path, ranges)
        rows = []
        for i, name in enumerate(model.muscle_names):
            cols = [model.dof_names.index(d) for d in spans[name]]
            e = -J[:, i, cols] - arms_os[i]
            rows.append(
                (np.sqrt((e**2).mean()), np.abs(e).max(), np.sqrt((arms_os[i] ** 2).mean()))
            )
        return L - Lo, np.array(rows)

    return errors


def test_muscle_paths_inside_the_toolbox_ranges_vs_opensim(model, tmp_path):
    """Where the toolbox's polynomials were fitted (20 random poses inside its ranges), the
    model's fits are at least as close to OpenSim's lengths and moment arms (measured:
    lengths 0.39 against 1.02 mm RMS, moment arms 1.09 against 2.21 mm)."""
    rng = np.random.default_rng(23)
    fr = model.sidecar["fit_range_toolbox_rad"]
    q = np.tile(np.asarray(model.dofs.default, dtype=float), (N_POSES, 1))
    for j, name in enumerate(model.dof_names):
        if fr[name] is not None:
            q[:, j] = rng.uniform(*fr[name], size=N_POSES)
    errors = _path_errors(model, q, tmp_path)
    (err, rows), (old_err, old_rows) = (
        errors("path", "fit_range_rad"),
        errors("path_toolbox", "fit_range_toolbox_rad"),
    )
    rms_l, old_rms_l = np.sqrt((err**2).mean()), np.sqrt((old_err**2).mean())
    arm, old_arm = np.sqrt((rows[:, 0] ** 2).mean()), np.sqrt((old_rows[:, 0] ** 2).mean())
    print(
        f"inside the toolbox's ranges: L rms {1e3 * rms_l:.3f} mm (toolbox "
        f"{1e3 * old_rms_l:.3f}), moment arms {1e3 * arm:.3f} mm ({1e3 * old_arm:.3f})"
    )
    assert rms_l <= old_rms_l and arm <= old_arm


def test_muscle_paths_vs_opensim(model, tmp_path):
    """l_MTU and moment arms of all 92 muscles vs OpenSim's geometric path at 20 random
    poses inside the fit ranges (DOFs without a fit range: running bounds), the model's
    polynomials (fitted to OpenSim over the running range) against the toolbox's at the
    same poses."""
    rng = np.random.default_rng(17)
    fr = model.dofs.fit_range
    run = model.dofs.bounds["running"]
    lo = np.where(np.isnan(fr[:, 0]), run[:, 0], fr[:, 0])
    hi = np.where(np.isnan(fr[:, 1]), run[:, 1], fr[:, 1])
    q = rng.uniform(lo, hi, size=(N_POSES, 33))
    errors = _path_errors(model, q, tmp_path)
    err, rows = errors("path", "fit_range_rad")
    old_err, old_rows = errors("path_toolbox", "fit_range_toolbox_rad")
    rms_l, max_l = np.sqrt((err**2).mean(0)), np.abs(err).max(0)
    print("muscle            L_rms[mm] L_max[mm] r_rms[mm] r_max[mm] r_rel_rms")
    for i, name in enumerate(model.muscle_names):
        print(
            f"{name:16s} {1e3 * rms_l[i]:9.3f} {1e3 * max_l[i]:9.3f} {1e3 * rows[i, 0]:9.3f} "
            f"{1e3 * rows[i, 1]:9.3f} {rows[i, 0] / rows[i, 2]:9.3f}"
        )
    total, old_total = np.sqrt((err**2).mean()), np.sqrt((old_err**2).mean())
    arm, old_arm = np.sqrt((rows[:, 0] ** 2).mean()), np.sqrt((old_rows[:, 0] ** 2).mean())
    print(f"all muscles: L rms {1e3 * total:.3f} mm (toolbox {1e3 * old_total:.3f}), "
          f"moment arms rms {1e3 * arm:.3f} mm (toolbox {1e3 * old_arm:.3f})")  # fmt: skip
    # Measured (seed 17): L 0.48 mm RMS, 4.3 mm max; moment arms at most 5.5 mm RMS
    # (glut_max3_l) and 23 % relative (per_brev_l, whose path wraps round the malleolus:
    # no polynomial of order 4 follows it); the toolbox's polynomials several times worse.
    assert total < 0.75e-3 and total < 0.5 * old_total and arm < 0.5 * old_arm
    assert np.all(rms_l < 2e-3) and np.all(max_l < 6e-3)
    assert np.all(rows[:, 0] < np.maximum(0.3 * rows[:, 2], 1e-3))
    assert np.all(rows[:, 0] < 7e-3)
