"""Model tests that need no OpenSim: tables vs the committed .osim, maps by finite
differences, massless-talus dynamics, converter determinism, caching."""

from __future__ import annotations

import filecmp
import json
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from helpers import FD_STEP
from pydrake.multibody.tree import JointIndex
from pydrake.systems.analysis import Simulator

from runmad_drake import osim_scripts
from runmad_drake.constants import BODY_MASS, BODY_WEIGHT, GRAVITY
from runmad_drake.data.names import DOF_NAMES
from runmad_drake.model import load_runmad
from runmad_drake.model.paths import (
    OPENSIM_MODEL_PATH,
    OSIM_COPY_PATH,
    REPO_ROOT,
    SDF_PATH,
    SHARED_RUNMAD_DIR,
    SIDECAR_PATH,
)

FD_TOL = 1e-7  # central differences with h = 1e-6: truncation O(h²·f''') + round-off O(eps/h)


def _osim_coordinates():
    """(name, default, lo, hi, locked) of every coordinate, read directly from the XML."""
    root = ET.parse(OSIM_COPY_PATH).getroot()
    out = []
    for c in root.iter("Coordinate"):
        if c.get("name") in (None, "default"):
            continue
        lo, hi = (float(v) for v in c.find("range").text.split())
        out.append(
            (
                c.get("name"),
                float(c.find("default_value").text),
                lo,
                hi,
                c.find("locked").text.strip() == "true",
            )
        )
    return out


def _random_running_poses(model, n, seed):
    rng = np.random.default_rng(seed)
    lo, hi = model.dofs.bounds["running"].T
    return rng.uniform(lo, hi, size=(n, 33))


def test_dofs_match_osim(model):
    coords = _osim_coordinates()
    unlocked = [c for c in coords if not c[4]]
    assert len(coords) == 37 and len(unlocked) == 33
    assert model.dof_names == [c[0] for c in unlocked]
    np.testing.assert_array_equal(model.dofs.default, [c[1] for c in unlocked])
    np.testing.assert_array_equal(model.dofs.osim_range, [[c[2], c[3]] for c in unlocked])
    assert [c[0] for c in coords if c[4]] == model.sidecar["locked_coordinates"]
    d = {n: i for i, n in enumerate(model.dof_names)}
    # the toolbox state order that the data and the file formats use (pelvis first)
    assert model.dof_names == list(DOF_NAMES)
    # facts from the paper
    from runmad_drake import layout

    for name, index in (("pelvis_rotation", layout.I_ROT), ("pelvis_tx", layout.I_TX),
                        ("pelvis_ty", layout.I_TY), ("pelvis_tz", layout.I_TZ)):  # fmt: skip
        assert model.dof_names[index] == name
    for s in "rl":
        assert np.degrees(model.dofs.osim_range[d[f"knee_angle_{s}"], 0]) == pytest.approx(-160)
        assert np.degrees(model.dofs.osim_range[d[f"pro_sup_{s}"]]) == pytest.approx(
            [0, 150], abs=1e-3
        )
        assert np.degrees(model.dofs.default[d[f"pro_sup_{s}"]]) == pytest.approx(90, abs=1e-3)
        # .osim default 0.1 rad (= 5.73 deg; the paper's "5 deg" is rounded)
        assert model.dofs.default[d[f"elbow_flex_{s}"]] == 0.1
    assert model.dofs.torque_actuated.sum() == 10


def test_plant_structure(model):
    plant = model.plant
    assert plant.num_positions() == 37 and plant.num_velocities() == 37
    for i in range(plant.num_joints()):
        j = plant.get_joint(JointIndex(i))
        assert j.num_positions() in (0, 1)
    np.testing.assert_array_equal(plant.gravity_field().gravity_vector(), [0, -GRAVITY, 0])
    ctx = plant.CreateDefaultContext()
    assert plant.CalcTotalMass(ctx) == pytest.approx(BODY_MASS, abs=1e-12)
    assert model.total_mass == pytest.approx(BODY_MASS, abs=1e-12)
    assert model.body_weight == pytest.approx(BODY_WEIGHT, abs=1e-9)
    for s in "rl":
        assert plant.GetBodyByName(f"talus_{s}").default_mass() == 0.0
    # everything else keeps the .osim mass
    root = ET.parse(OSIM_COPY_PATH).getroot()
    for b in root.iter("Body"):
        if b.get("name") in ("ground", None) or b.get("name").startswith("talus"):
            continue
        assert plant.GetBodyByName(b.get("name")).default_mass() == float(b.find("mass").text)
    # oblique axes are taken over unchanged
    ax = plant.GetJointByName("ankle_angle_r").revolute_axis()
    np.testing.assert_allclose(
        ax,
        np.array([-0.10501355, -0.17402245, 0.97912632])
        / np.linalg.norm([-0.10501355, -0.17402245, 0.97912632]),
    )
    # 16 contact-point frames on calcn/toes
    cp = model.contact_points
    assert len(cp.names) == 16 and all(n.startswith("CP_") for n in cp.names)
    assert {f.body().name() for f in cp.frames} == {"calcn_r", "calcn_l", "toes_r", "toes_l"}
    for f, b, p in zip(cp.frames, cp.bodies, cp.positions, strict=True):
        assert f.body().name() == b
        np.testing.assert_allclose(f.GetFixedPoseInBodyFrame().translation(), p, atol=1e-15)
    # default pose of the plant is φ(neutral)
    np.testing.assert_array_equal(plant.GetPositions(ctx), model.full_positions(model.dofs.default))


def test_sidecar_schema(model):
    sc = json.loads(SIDECAR_PATH.read_text())
    assert sc["format_version"] == 1
    assert len(sc["dofs"]) == 33 and len(sc["muscles"]) == 92
    assert set(sc["fit_range_rad"]) == set(sc["fit_range_toolbox_rad"]) == set(model.dof_names)
    for name, rng in sc["fit_range_rad"].items():  # the fit's range holds the toolbox's
        old = sc["fit_range_toolbox_rad"][name]
        assert (rng is None) == (old is None)
        assert rng is None or (rng[0] <= old[0] and rng[1] >= old[1])
    assert set(sc["muscle_refit"]["fit_rms_m"]) == set(model.muscle_names)
    for m in sc["muscles"]:
        assert isinstance(m["dof_names"], list) and isinstance(m["Fmax_N"], float)
        for path in (m["path"], m["path_toolbox"]):
            assert path["dof_names"] == m["dof_names"]
            assert len(path["exponents"]) == len(path["coefficients_m"])
    if (SHARED_RUNMAD_DIR / "muscles.csv").exists():
        header = (SHARED_RUNMAD_DIR / "muscles.csv").read_text().splitlines()[0].split(",")
        assert list(sc["muscles"][0]) == [*header, "path", "path_toolbox"]
        header = (SHARED_RUNMAD_DIR / "dofs.csv").read_text().splitlines()[0].split(",")
        assert list(sc["dofs"][0]) == [*header, "mirror_partner", "mirror_sign"]
    assert [set(c) for c in sc["contact_points"]] == [
        {"name", "toolbox_name", "body", "position_m"}
    ] * 16


@pytest.mark.parametrize("knee", ["spline", "polynomial"])
def test_knee_derivatives_fd(knee):
    m = load_runmad(knee)
    th = np.linspace(-2.75, 0.15, 57)
    # avoid the spline knots (the third derivative jumps there) by a margin > FD step
    q = np.zeros((th.size, 33))
    q[:, m.knee_dof_index] = th[:, None]
    f, d1, d2 = m.knee_translations(q)
    fp, d1p, _ = m.knee_translations(q + FD_STEP)
    fm, d1m, _ = m.knee_translations(q - FD_STEP)
    np.testing.assert_allclose(d1, (fp - fm) / (2 * FD_STEP), atol=FD_TOL)
    np.testing.assert_allclose(d2, (d1p - d1m) / (2 * FD_STEP), atol=1e-6)
    # the scalar fast path (one pose) equals the vectorised path
    for k in range(0, th.size, 7):
        for a, b in zip(m.knee_translations(q[k]), (f[k], d1[k], d2[k]), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-15, atol=1e-18)


def test_visual_geometry(model):
    """Every non-massless-link body has at least one simple visual shape; no collision."""
    from pydrake.geometry import Role

    inspector = model.scene_graph.model_inspector()
    plant = model.plant
    n_vis = 0
    for name in ["pelvis", "torso", "femur_r", "tibia_l", "calcn_r", "toes_l", "hand_r"]:
        fid = plant.GetBodyFrameIdOrThrow(plant.GetBodyByName(name).index())
        n = len(inspector.GetGeometries(fid, Role.kIllustration))
        assert n >= 1, name
        n_vis += n
        assert len(inspector.GetGeometries(fid, Role.kProximity)) == 0


def test_maps_fd(model):
    rng = np.random.default_rng(3)
    q = _random_running_poses(model, 5, 7)
    for qi in q:
        G = model.position_map_jacobian(qi)
        Gfd = np.empty((37, 33))
        for k in range(33):
            e = np.zeros(33)
            e[k] = FD_STEP
            Gfd[:, k] = (model.full_positions(qi + e) - model.full_positions(qi - e)) / (
                2 * FD_STEP
            )
        np.testing.assert_allclose(G, Gfd, atol=FD_TOL)
        qd = rng.uniform(-5, 5, 33)
        qdd = rng.uniform(-50, 50, 33)
        np.testing.assert_allclose(model.full_velocities(qi, qd), G @ qd, rtol=1e-14, atol=1e-14)
        # d/dt (G q̇) along q(t) = q + t q̇ (so q̈ = 0 there): Ġ q̇ by central differences
        Gdot_v = (
            model.position_map_jacobian(qi + FD_STEP * qd) @ qd
            - model.position_map_jacobian(qi - FD_STEP * qd) @ qd
        ) / (2 * FD_STEP)
        np.testing.assert_allclose(
            model.position_map_jacobian_dot_times_v(qi, qd), Gdot_v, atol=1e-5
        )
        np.testing.assert_allclose(
            model.full_accelerations(qi, qd, qdd), G @ qdd + Gdot_v, atol=1e-5
        )
        tau_full = rng.normal(size=37)
        np.testing.assert_allclose(model.minimal_forces(qi, tau_full), G.T @ tau_full)
    # vectorised over poses
    np.testing.assert_array_equal(
        model.position_map_jacobian(q)[2], model.position_map_jacobian(q[2])
    )


def test_massless_talus_dynamics(model):
    """CalcMassMatrix, CalcInverseDynamics and a short forward simulation (ABA) work
    with the massless tali."""
    q = _random_running_poses(model, 3, 11)
    for qi in q:
        M = model.mass_matrix(qi)
        assert np.all(np.linalg.eigvalsh(M) > 0)
        tau = model.inverse_dynamics(qi, np.zeros(33), np.zeros(33))
        assert np.all(np.isfinite(tau))
    # static check: the vertical pelvis force holding the model still equals BW
    tau0 = model.inverse_dynamics(model.dofs.default, np.zeros(33), np.zeros(33))
    assert tau0[model.dofs.index("pelvis_ty")] == pytest.approx(BODY_WEIGHT, rel=1e-12)
    sim = Simulator(model.diagram)
    ctx = sim.get_mutable_context()
    pctx = model.plant.GetMyMutableContextFromRoot(ctx)
    model.set_state(pctx, model.dofs.default)
    sim.AdvanceTo(0.05)
    qf = model.plant.GetPositions(pctx)
    assert np.all(np.isfinite(qf))
    # free fall: pelvis_ty drops by g t²/2
    assert qf[model.dof_position_index[4]] == pytest.approx(1.0 - 0.5 * GRAVITY * 0.05**2, rel=1e-6)


def test_polynomial_knee_is_close_to_spline():
    """The toolbox's degree-4 knee polynomial is not OpenSim's spline. Inside the spline
    knots (knee ≥ −120°) they differ by < 0.9 mm; beyond, the spline extrapolates
    linearly and the polynomial diverges (x: 18.6 mm, y: 4.4 mm at −160°)."""
    ms, mp = load_runmad("spline"), load_runmad("polynomial")
    for lo_deg, bound in ((120, 0.9e-3), (160, 19e-3)):
        th = np.linspace(-np.radians(lo_deg), np.radians(10), 400)
        q = np.zeros((th.size, 33))
        q[:, ms.knee_dof_index] = th[:, None]
        diff = np.abs(ms.knee_translations(q)[0] - mp.knee_translations(q)[0]).max()
        assert 1e-5 < diff < bound


def test_load_is_cached_and_opensim_free():
    assert load_runmad() is load_runmad("spline")
    code = (
        "import sys; from runmad_drake.model import load_runmad; m = load_runmad(); "
        "m.mass_matrix(m.dofs.default); assert 'opensim' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO_ROOT)


_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def assert_same_text_and_numbers(produced: str, committed: str, name: str, rtol: float):
    """The two texts are equal outside their numbers, and number by number to ``rtol``
    (relative, with an absolute floor of ``rtol``)."""
    a_text, b_text = _NUMBER.split(produced), _NUMBER.split(committed)
    assert a_text == b_text, f"{name}: the text outside the numbers differs"
    a = np.array([float(v) for v in _NUMBER.findall(produced)])
    b = np.array([float(v) for v in _NUMBER.findall(committed)])
    assert a.shape == b.shape, name
    with np.errstate(invalid="ignore"):
        worst = np.where(a == b, 0.0, np.abs(a - b) / np.maximum(np.abs(b), 1.0))
    assert worst.max(initial=0.0) <= rtol, (name, float(worst.max()))


@pytest.mark.skipif(not SHARED_RUNMAD_DIR.exists(), reason="../shared not present")
@pytest.mark.skipif(not osim_scripts.opensim_installed(), reason="the converter needs OpenSim")
def test_converter_reproduces_the_committed_model(tmp_path):
    """The committed model files are what the converter makes of the reference model:
    the OpenSim copy byte for byte; the SDF and the OpenSim model ``models/runmad.osim`` in
    all text and to 1e-14 in every number (their last digit follows the machine's libm/BLAS:
    a capsule length of 0.395846273754769 on one machine is 0.39584627375476894 on
    another); the sidecar in all text (so the same polynomial terms) and to 1e-9 (its path
    coefficients are least-squares fits kept to 12 digits)."""
    from runmad_drake.model.convert import convert

    convert(SHARED_RUNMAD_DIR, tmp_path)
    assert filecmp.cmp(tmp_path / OSIM_COPY_PATH.name, OSIM_COPY_PATH, shallow=False)
    for p, rtol in ((SDF_PATH, 1e-14), (OPENSIM_MODEL_PATH, 1e-14), (SIDECAR_PATH, 1e-9)):
        produced = (tmp_path / p.name).read_text()
        assert_same_text_and_numbers(produced, p.read_text(), p.name, rtol=rtol)
