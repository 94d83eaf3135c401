"""Tests of runmad_drake.dynamics.muscles against independent paths.

Independent references: the toolbox export's worked examples (path lengths, moment arms),
hand-written scalar formulas, central finite differences (step 1e-6), scipy brentq.

Data: the sidecar ``models/runmad.json`` when it exists, otherwise the reference data in
``../shared/runmad``; the data-dependent tests are skipped when neither is present.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import FD_STEP, sidecar_records
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff
from scipy.optimize import brentq

from runmad_drake.dynamics import muscles as mus
from runmad_drake.dynamics.muscles import MuscleParameters, MusclePaths
from runmad_drake.model.paths import SHARED_RUNMAD_DIR, SIDECAR_PATH


def fit_ranges(dofs: list[dict]) -> dict:
    out = {}
    for d in dofs:
        lo, hi = d.get("range_muscleMoment_lower"), d.get("range_muscleMoment_upper")
        ok = lo is not None and hi is not None and np.isfinite(lo) and np.isfinite(hi)
        out[d["name"]] = [lo, hi] if ok else None
    return out


@pytest.fixture(scope="module")
def model():
    """The toolbox's polynomials over the toolbox's fit ranges (its worked examples are the
    C code's values for them); the model's own fits to OpenSim: :func:`fitted`."""
    dofs, muscles = sidecar_records()
    names = [d["name"] for d in dofs]
    toolbox = [{**m, "path": m.get("path_toolbox", m["path"])} for m in muscles]
    paths = MusclePaths(names, toolbox, fit_ranges(dofs))
    params = MuscleParameters.from_records(muscles)
    return names, dofs, toolbox, paths, params


@pytest.fixture(scope="module")
def fitted():
    """The model's polynomials (fitted to OpenSim over the running range) and ranges."""
    if not SIDECAR_PATH.exists():
        pytest.skip("models/runmad.json not available")
    data = json.loads(SIDECAR_PATH.read_text())
    names = [d["name"] for d in data["dofs"]]
    paths = MusclePaths(names, data["muscles"], data["fit_range_rad"])
    return names, data["dofs"], data["muscles"], paths, None


def _pose(names, deg: dict) -> np.ndarray:
    q = np.zeros(len(names))
    for k, v in deg.items():
        for side in ("",) if k.startswith("lumbar") else ("_r", "_l"):
            q[names.index(k + side)] = math.radians(v)
    return q


# Poses of ../shared/README.md (degrees; legs: both sides).
POSE_A = {
    "hip_flexion": 30,
    "hip_adduction": 5,
    "hip_rotation": 10,
    "knee_angle": -60,
    "ankle_angle": 10,
    "subtalar_angle": 5,
    "mtp_angle": 20,
    "lumbar_extension": -10,
    "lumbar_bending": 5,
    "lumbar_rotation": 5,
}
POSE_B = dict(POSE_A, hip_flexion=100, knee_angle=-140)

# Worked examples from the toolbox export (muscle_polynomials.json), lengths [m].
WORKED_L = {
    "glut_med1_r": (0.12127547155134051, 0.1224738155287218, 0.10814332179557681),
    "semimem_r": (0.4145721758111474, 0.40290068822214414, 0.4262742278591172),
    "rect_fem_r": (0.41032374886355993, 0.43174857949532575, 0.4102416330050909),
    "vas_lat_r": (0.20018487713473693, 0.24454470356062988, 0.28088963817129275),
    "med_gas_r": (0.4507072309249723, 0.4367411833982304, 0.41889874974302627),
    "ercspn_r": (0.14970804921579867, 0.1522485465219898, 0.1522485465219898),
}
# Moment arms -dL/dq at pose A [m].
WORKED_MA = {
    "glut_med1_r": {
        "hip_flexion_r": 0.0032902369717646707,
        "hip_adduction_r": -0.03597790912412968,
        "hip_rotation_r": 0.0393583766966632,
    },
    "rect_fem_r": {
        "knee_angle_r": 0.038883089803487536,
        "hip_flexion_r": 0.052317070398100185,
        "hip_adduction_r": -0.012203536792210201,
    },
    "vas_lat_r": {"knee_angle_r": 0.03736841447388173},
    "med_gas_r": {"ankle_angle_r": -0.04360857119856121, "knee_angle_r": -0.01856876485906156},
}


def _ad_gradient(y: np.ndarray, n_deriv: int) -> np.ndarray:
    """Gradients of an object array (floats count as constants): shape y.shape + (n,)."""
    out = np.zeros(y.shape + (n_deriv,))
    for idx, v in np.ndenumerate(y):
        if isinstance(v, AutoDiffXd) and v.derivatives().size:
            out[idx] = v.derivatives()
    return out


def _ad_value(y: np.ndarray) -> np.ndarray:
    return np.vectorize(lambda v: v.value() if isinstance(v, AutoDiffXd) else v, otypes=[float])(y)


# ------------------------------------------------------------------------------------------
# Paths
# ------------------------------------------------------------------------------------------


def test_worked_examples(model):
    names, _, muscles, paths, _ = model
    mnames = [m["name"] for m in muscles]
    L0 = paths.lengths(np.zeros(33))
    LA = paths.lengths(_pose(names, POSE_A))
    LB = paths.lengths(_pose(names, POSE_B))
    for m, (l0, la, lb) in WORKED_L.items():
        i = mnames.index(m)
        assert L0[i] == pytest.approx(l0, abs=1e-12)
        assert LA[i] == pytest.approx(la, abs=1e-12)
        assert LB[i] == pytest.approx(lb, abs=1e-12)  # outside the fit range
    ma = paths.moment_arms(_pose(names, POSE_A))
    for m, arms in WORKED_MA.items():
        for dof, val in arms.items():
            # the exported moment arms carry ~1e-10 m of numerical-differentiation noise
            assert ma[mnames.index(m), names.index(dof)] == pytest.approx(val, abs=1e-9)


def test_all_worked_examples_in_export(model):
    names, _, muscles, paths, _ = model
    mnames = [m["name"] for m in muscles]
    if SIDECAR_PATH.exists():
        we = json.loads(SIDECAR_PATH.read_text())["worked_examples"]
    elif (SHARED_RUNMAD_DIR / "muscle_polynomials.json").exists():
        we = json.loads((SHARED_RUNMAD_DIR / "muscle_polynomials.json").read_text())[
            "worked_examples"
        ]
    else:
        pytest.skip("no worked examples available")

    def pose(d):
        q = np.zeros(33)
        for k, v in d.items():
            q[names.index(k)] = v
        return q

    qa, qb = pose(we["pose_A_rad"]), pose(we["pose_B_rad"])
    L = paths.lengths(np.stack([np.zeros(33), qa, qb]))
    ma = paths.moment_arms(qa)
    for v in we["values"]:
        i = mnames.index(v["muscle"])
        np.testing.assert_allclose(
            L[:, i],
            [v["l_mtu_m_at_q0"], v["l_mtu_m_at_pose_A"], v["l_mtu_m_at_pose_B_extrapolated"]],
            rtol=0,
            atol=1e-12,
        )
        for dof, val in v["moment_arm_m_at_pose_A(-dL/dq)"].items():
            assert ma[i, names.index(dof)] == pytest.approx(val, abs=1e-9)


def _random_poses(paths: MusclePaths, n: int, seed: int) -> np.ndarray:
    """Poses spread to 1.5x the fit ranges (so many coordinates are extrapolated)."""
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(paths.fit_lower), paths.fit_lower, -0.5)
    hi = np.where(np.isfinite(paths.fit_upper), paths.fit_upper, 0.5)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    return mid + 1.5 * half * rng.uniform(-1, 1, size=(n, lo.size))


@pytest.mark.parametrize("which", ["model", "fitted"])
def test_jacobian_matches_central_differences(which, request):
    _, _, _, paths, _ = request.getfixturevalue(which)
    q = _random_poses(paths, 4, seed=1)
    outside = (q < paths.fit_lower) | (q > paths.fit_upper)
    assert outside[:, np.isfinite(paths.fit_lower)].sum() > 10  # extrapolation is exercised
    L, J, data = paths.lengths_and_jacobian(q)
    np.testing.assert_allclose(L, paths.lengths(q), rtol=0, atol=1e-15)
    fd = np.zeros_like(J)
    for j in range(33):
        dq = np.zeros(33)
        dq[j] = FD_STEP
        fd[:, :, j] = (paths.lengths(q + dq) - paths.lengths(q - dq)) / (2 * FD_STEP)
    # tolerance: rounding eps*L/h ~ 1e-10 m/rad, truncation ~ h^2 ~ 1e-12
    np.testing.assert_allclose(J, fd, rtol=0, atol=1e-8)
    rows, cols = paths.sparsity
    np.testing.assert_array_equal(J[:, rows, cols], data)
    mask = np.zeros((92, 33), bool)
    mask[rows, cols] = True
    assert np.all(fd[:, ~mask] == 0.0)  # FD entries outside the pattern are exactly 0
    np.testing.assert_allclose(paths.moment_arms(q), -J, rtol=0, atol=0)


@pytest.mark.parametrize("which", ["model", "fitted"])
def test_sparsity_pattern(which, request):
    names, _, muscles, paths, _ = request.getfixturevalue(which)
    rows, cols = paths.sparsity
    assert paths.nnz == sum(len(m["path"]["dof_names"]) for m in muscles)
    assert np.bincount(rows, minlength=92).max() <= 4
    assert len(set(zip(rows.tolist(), cols.tolist(), strict=True))) == paths.nnz
    # pattern is q-independent: at q = 0 entries may vanish numerically but stay in data
    _, _, d0 = paths.lengths_and_jacobian(np.zeros(33), dense=False)
    assert d0.shape == (paths.nnz,)
    for i, m in enumerate(muscles):
        assert set(cols[rows == i]) == {names.index(d) for d in m["path"]["dof_names"]}


def test_single_and_batch_agree(model):
    _, _, _, paths, _ = model
    q = _random_poses(paths, 3, seed=2)
    L, J, data = paths.lengths_and_jacobian(q)
    for k in range(3):
        l1, j1, d1 = paths.lengths_and_jacobian(q[k])
        np.testing.assert_array_equal(l1, L[k])
        np.testing.assert_array_equal(j1, J[k])
        np.testing.assert_array_equal(d1, data[k])


def test_paths_autodiff(model):
    _, _, _, paths, _ = model
    q = _random_poses(paths, 1, seed=3)[0]
    q_ad = InitializeAutoDiff(q).ravel()
    L_ad = paths.lengths(q_ad)
    _, J, _ = paths.lengths_and_jacobian(q)
    np.testing.assert_allclose(_ad_value(L_ad), paths.lengths(q), rtol=0, atol=1e-15)
    np.testing.assert_allclose(_ad_gradient(L_ad, 33), J, rtol=0, atol=1e-14)
    L2, J2, d2 = paths.lengths_and_jacobian(q_ad)
    np.testing.assert_allclose(_ad_value(J2).astype(float), J, rtol=0, atol=1e-14)


# ------------------------------------------------------------------------------------------
# Hill muscle
# ------------------------------------------------------------------------------------------


def _hand_residual(rec: dict, l_mtu: float, s: float, sdot: float, a: float) -> float:
    """Scalar transcription of gait3d_pelvis213.c MuscleDynamics from the csv columns."""
    lopt, fmax = rec["lopt_m"], rec["Fmax_N"]
    popt = rec["pennation_at_lopt_rad"]
    if popt < 0.01:
        cosp, lce = 1.0, s
    else:
        b = math.sin(popt)
        lce = math.sqrt(s * s + b * b)
        cosp = s / lce
    v = sdot * cosp
    f1 = math.exp(-(((lce - 1) / rec["width_rel_lopt"]) ** 2))
    lam = 0.5025 + 0.5341 * a
    vmax, A, gmax = rec["vmax_lopt_per_s"], rec["HillA"], rec["gmax_ecc_force_rel_Fmax"]
    if v < 0:
        f2 = (lam * vmax + v) / (lam * vmax - v / A)
    else:
        c = lam * rec["c3_ecc_continuity_lopt_per_s"]
        f2 = (gmax * v + c) / (v + c)
    x = lce - rec["PEEslack_rel_lopt"]
    f3 = lopt / fmax * x + (rec["kPEE_Fmax_per_lopt2"] * x * x if x > 0 else 0.0)
    x = l_mtu - s * lopt - rec["lslack_m"]
    f4 = x / fmax + (rec["kSEE_Fmax_per_m2"] * x * x if x > 0 else 0.0)
    return f4 - (a * f1 * f2 + f3) * cosp - 0.001 * sdot


def _random_muscle_states(params: MuscleParameters, n: int, seed: int):
    rng = np.random.default_rng(seed)
    s = rng.uniform(0.4, 1.6, size=(n, 92))
    sdot = rng.uniform(-8.0, 8.0, size=(n, 92))
    a = rng.uniform(0.0, 1.0, size=(n, 92))
    # tendon from slack (-2 %) to 6 % strain
    strain = rng.uniform(-0.02, 0.06, size=(n, 92))
    l_mtu = s * params.lopt + params.lslack * (1 + strain)
    return l_mtu, s, sdot, a


def test_parameters(model):
    _, _, muscles, _, params = model
    assert params.n_muscles == 92
    i = [m["name"] for m in muscles].index("glut_med1_r")
    assert params.fmax[i] == 819.0 and params.lopt[i] == 0.0535
    assert params.pennated[i] and params.thickness[i] == pytest.approx(math.sin(0.13962634))
    assert params.k1_pee[i] == pytest.approx(0.0535 / 819.0)
    with pytest.raises(ValueError):
        params.fmax[0] = 1.0


def test_residual_matches_hand_formula(model):
    _, _, muscles, _, params = model
    l_mtu, s, sdot, a = _random_muscle_states(params, 2, seed=4)
    f = mus.contraction_residual(l_mtu, s, sdot, a, params)
    assert f.shape == (2, 92)
    for k in range(2):
        for i, rec in enumerate(muscles):
            ref = _hand_residual(rec, l_mtu[k, i], s[k, i], sdot[k, i], a[k, i])
            assert f[k, i] == pytest.approx(ref, rel=1e-12, abs=1e-12)
    f1 = mus.contraction_residual(l_mtu[0], s[0], sdot[0], a[0], params)
    np.testing.assert_array_equal(f1, f[0])


def test_ce_force_at_optimum(model):
    _, _, _, _, params = model
    # l_CE = l_CE,opt: s = cos(phi_opt) (constant thickness) resp. s = 1 when unpennated
    s = np.sqrt(1 - params.thickness**2)
    lce, cosp = mus.fiber_length_and_pennation(s, params)
    np.testing.assert_allclose(lce, 1.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(cosp[~params.pennated], 1.0)
    F = mus.ce_force(s, np.zeros(92), np.ones(92), params)
    np.testing.assert_allclose(F, params.fmax, rtol=1e-14)
    assert (~params.pennated).sum() > 0  # unpennated muscles are included


def test_force_velocity_continuity_and_slopes(model):
    _, _, _, _, params = model
    A, vmax, gmax = params.hill_a, params.vmax, params.gmax
    for a_val in (0.0, 0.3, 1.0):
        a = np.full(92, a_val)
        lam = 0.5025 + 0.5341 * a_val
        # slopes at v = 0 by differentiating the two formulas by hand:
        # concentric d/dv (lam V + v)/(lam V - v/A) = lam V (1 + 1/A)/(lam V)^2
        slope_conc = (1 + 1 / A) / (lam * vmax)
        # eccentric d/dv (g v + c)/(v + c) = c (g - 1)/c^2, c = lam * V A (g-1)/(A+1)
        c = lam * vmax * A * (gmax - 1) / (A + 1)
        slope_ecc = (gmax - 1) / c
        np.testing.assert_allclose(slope_conc, slope_ecc, rtol=1e-12)  # C1 at v = 0
        f0, d0, _ = mus.force_velocity(np.zeros(92), a, params)
        np.testing.assert_allclose(f0, 1.0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(d0, slope_ecc, rtol=1e-12)
        h = 1e-7
        fp, dp, _ = mus.force_velocity(np.full(92, h), a, params)
        fm, dm, _ = mus.force_velocity(np.full(92, -h), a, params)
        np.testing.assert_allclose(fp, 1.0, atol=1e-5)
        np.testing.assert_allclose(fm, 1.0, atol=1e-5)
        np.testing.assert_allclose((fp - 1.0) / h, slope_ecc, rtol=1e-5)
        np.testing.assert_allclose((1.0 - fm) / h, slope_conc, rtol=1e-5)
        np.testing.assert_allclose(dm, slope_conc, rtol=1e-5)
        np.testing.assert_allclose(dp, slope_ecc, rtol=1e-5)
        # values far from 0 by the hand formulas
        f, _, _ = mus.force_velocity(np.full(92, -3.0), a, params)
        np.testing.assert_allclose(f, (lam * vmax - 3.0) / (lam * vmax + 3.0 / A), rtol=1e-14)
        f, _, _ = mus.force_velocity(np.full(92, 2.0), a, params)
        np.testing.assert_allclose(f, (gmax * 2.0 + c) / (2.0 + c), rtol=1e-14)


def test_residual_derivatives_central_differences(model):
    _, _, _, _, params = model
    l_mtu, s, sdot, a = _random_muscle_states(params, 3, seed=5)
    f, dl, ds, dsd, da = mus.contraction_residual_derivatives(l_mtu, s, sdot, a, params)

    def fd(fun, x):
        return (fun(x + FD_STEP) - fun(x - FD_STEP)) / (2 * FD_STEP)

    r = mus.contraction_residual
    checks = [
        (dl, fd(lambda x: r(x, s, sdot, a, params), l_mtu)),
        (ds, fd(lambda x: r(l_mtu, x, sdot, a, params), s)),
        (dsd, fd(lambda x: r(l_mtu, s, x, a, params), sdot)),
        (da, fd(lambda x: r(l_mtu, s, sdot, x, params), a)),
    ]
    # tolerance: rounding ~ eps |f| / h ~ 1e-9 plus truncation; relative to 1 + |analytic|
    for analytic, numeric in checks:
        np.testing.assert_allclose(analytic, numeric, rtol=1e-6, atol=1e-6)


def test_residual_autodiff_equals_analytic(model):
    _, _, _, _, params = model
    l_mtu, s, sdot, a = (x[0] for x in _random_muscle_states(params, 1, seed=6))
    f, dl, ds, dsd, da = mus.contraction_residual_derivatives(l_mtu, s, sdot, a, params)
    z = InitializeAutoDiff(np.concatenate([l_mtu, s, sdot, a])).ravel()
    f_ad = mus.contraction_residual(z[:92], z[92:184], z[184:276], z[276:], params)
    g = _ad_gradient(f_ad, 4 * 92)
    np.testing.assert_allclose(_ad_value(f_ad), f, rtol=0, atol=1e-13)
    idx = np.arange(92)
    for k, d in enumerate((dl, ds, dsd, da)):
        np.testing.assert_allclose(g[idx, k * 92 + idx], d, rtol=1e-12, atol=1e-12)
    # and nothing else (elementwise)
    g[idx[:, None], idx[:, None] + 92 * np.arange(4)] = 0
    assert np.all(g == 0)


def test_isometric_equilibrium(model):
    _, _, _, _, params = model
    rng = np.random.default_rng(7)
    for i in rng.choice(92, size=6, replace=False):
        a = rng.uniform(0.1, 1.0)
        # MTU slightly longer than lopt + lslack so the tendon is loaded
        l_mtu = params.lopt[i] * rng.uniform(0.9, 1.2) + params.lslack[i] * 1.02

        def f(si, i=i, a=a, l_mtu=l_mtu):
            ss = np.full(92, 1.0)
            ss[i] = si
            aa = np.full(92, a)
            ll = np.full(92, l_mtu)
            return mus.contraction_residual(ll, ss, np.zeros(92), aa, params)[i]

        s_eq = brentq(f, 0.2, (l_mtu - params.lslack[i]) / params.lopt[i] + 1e-9, xtol=1e-14)
        ss = np.full(92, s_eq)
        Ft = mus.tendon_force(np.full(92, l_mtu), ss, params)[i]
        # independent CE + PEE along the fibre, projected with cos(phi)
        b = math.sin(params.pennation_at_lopt[i]) if params.pennated[i] else 0.0
        lce = math.hypot(s_eq, b) if params.pennated[i] else s_eq
        cosp = s_eq / lce if params.pennated[i] else 1.0
        fl = math.exp(-(((lce - 1) / params.width[i]) ** 2))
        x = lce - params.pee_slack[i]
        pee = params.lopt[i] * x + (params.kpee[i] * params.fmax[i] * x * x if x > 0 else 0.0)
        expected = (a * fl * params.fmax[i] + pee) * cosp
        assert Ft == pytest.approx(expected, rel=1e-9, abs=1e-9)
        assert Ft > 0


def _states_with_velocity(params: MuscleParameters, seed: int):
    """Random (s, a, target sdot) and the l_mtu for which sdot is the equilibrium velocity.

    l_mtu is constructed by hand: the required tendon force F4 = (a F1 F2 + F3) cos + F5 is
    positive here, and F4 = x/Fmax + kSEE x^2 (x > 0) is inverted with the quadratic formula.
    """
    rng = np.random.default_rng(seed)
    s = rng.uniform(0.8, 1.2, 92)
    a = rng.uniform(0.3, 1.0, 92)
    sdot = rng.uniform(-3.0, 3.0, 92)
    b = np.where(params.pennated, params.thickness, 0.0)
    lce = np.where(params.pennated, np.sqrt(s**2 + b**2), s)
    cosp = np.where(params.pennated, s / lce, 1.0)
    v = sdot * cosp
    lam = 0.5025 + 0.5341 * a
    c = lam * params.c3
    f2 = np.where(
        v < 0,
        (lam * params.vmax + v) / (lam * params.vmax - v / params.hill_a),
        (params.gmax * v + c) / (v + c),
    )
    f1 = np.exp(-(((lce - 1) / params.width) ** 2))
    xp = lce - params.pee_slack
    f3 = params.lopt / params.fmax * xp + np.where(xp > 0, params.kpee * xp**2, 0.0)
    F4 = (a * f1 * f2 + f3) * cosp + 0.001 * sdot
    assert np.all(F4 > 0)
    k1 = 1.0 / params.fmax
    x = (-k1 + np.sqrt(k1**2 + 4 * params.ksee * F4)) / (2 * params.ksee)
    l_mtu = s * params.lopt + params.lslack + x
    return l_mtu, s, a, sdot


def test_contraction_velocity_inverse(model):
    _, _, _, _, params = model
    l_mtu, s, a, target = _states_with_velocity(params, seed=8)
    sdot = mus.contraction_velocity(l_mtu, s, a, params)
    np.testing.assert_allclose(sdot, target, rtol=0, atol=1e-8)
    # random, far-from-equilibrium states (sdot up to ~1e3 /s): residual still solved
    l_mtu, s, _, a = _random_muscle_states(params, 4, seed=18)
    sdot = mus.contraction_velocity(l_mtu, s, a, params)
    f = mus.contraction_residual(l_mtu, s, sdot, a, params)
    assert np.max(np.abs(f)) < 1e-10
    assert np.all(mus.contraction_residual(l_mtu, s, sdot - 1e-3, a, params) > 0)
    assert np.all(mus.contraction_residual(l_mtu, s, sdot + 1e-3, a, params) < 0)
    # extreme: passive muscle with a taut tendon -> fast lengthening, still solved
    l_mtu = params.lslack * 1.05 + params.lopt
    sd = mus.contraction_velocity(l_mtu, np.ones(92), np.zeros(92), params)
    assert np.all(sd > 0)
    f = mus.contraction_residual(l_mtu, 1.0, sd, 0.0, params)
    assert np.max(np.abs(f)) < 1e-10


def test_contraction_velocity_full_state_range(model, monkeypatch):
    """Toolbox bounds s in [-1, 3] (incl. s = 0 and cos(phi) < 0), a in [0, 5]."""
    _, _, _, _, params = model
    rng = np.random.default_rng(11)
    s = rng.uniform(-1, 3, (8, 92))
    s[0] = 0.0
    a = rng.uniform(0, 5, (8, 92))
    a[1] = 0.0
    l_mtu = params.lslack * (1 + rng.uniform(-0.05, 0.08, (8, 92)))
    l_mtu = l_mtu + params.lopt * rng.uniform(-1, 3, (8, 92))
    scale = 1 + np.abs(mus.tendon_force(l_mtu, s, params) / params.fmax)
    sdot = mus.contraction_velocity(l_mtu, s, a, params)
    assert np.all(np.abs(mus.contraction_residual(l_mtu, s, sdot, a, params)) <= 1e-12 * scale)
    # the safeguarded Newton/bisection iteration alone (closed-form start disabled)
    monkeypatch.setattr(mus, "_velocity_closed_form", lambda r, *args: np.zeros_like(r))
    sdot2 = mus.contraction_velocity(l_mtu, s, a, params, max_iter=200)
    assert np.all(np.abs(mus.contraction_residual(l_mtu, s, sdot2, a, params)) <= 1e-12 * scale)
    np.testing.assert_allclose(sdot2, sdot, rtol=1e-9, atol=1e-9)


def test_contraction_velocity_autodiff(model):
    _, _, _, _, params = model
    l_mtu, s, a, _ = _states_with_velocity(params, seed=9)
    z = InitializeAutoDiff(np.concatenate([l_mtu, s, a])).ravel()
    sd_ad = mus.contraction_velocity(z[:92], z[92:184], z[184:], params)
    g = _ad_gradient(sd_ad, 3 * 92)
    idx = np.arange(92)
    for k, x in enumerate((l_mtu, s, a)):
        args = [l_mtu, s, a]
        args[k] = x + FD_STEP
        up = mus.contraction_velocity(*args, params)
        args[k] = x - FD_STEP
        dn = mus.contraction_velocity(*args, params)
        num = (up - dn) / (2 * FD_STEP)
        # sdot(l_mtu) is strongly curved for stiff tendons (d sdot/d l_mtu ~ 1e4..1e5 /m):
        # the measured O(h^2) truncation error of this FD is <= 6e-4 relative at h = 1e-6
        # (5e-6 at h = 1e-7), hence rtol = 2e-3
        np.testing.assert_allclose(g[idx, k * 92 + idx], num, rtol=2e-3, atol=1e-6)
    # exact: implicit-function theorem with the analytic partials at the root
    sdot = mus.contraction_velocity(l_mtu, s, a, params)
    _, dl, ds, dsd, da = mus.contraction_residual_derivatives(l_mtu, s, sdot, a, params)
    for k, d in enumerate((dl, ds, da)):
        np.testing.assert_allclose(g[idx, k * 92 + idx], -d / dsd, rtol=1e-9)


def test_tendon_force(model):
    _, _, _, _, params = model
    s = np.ones(92)
    x = np.where(np.arange(92) % 2 == 0, 0.002, -0.003)  # taut and slack tendons [m]
    l_mtu = params.lopt + params.lslack + x
    F, dl, ds = mus.tendon_force_derivatives(l_mtu, s, params)
    expected = x + np.where(x > 0, params.ksee * params.fmax * x * x, 0.0)  # 1 N/m + quad
    np.testing.assert_allclose(F, expected, rtol=1e-12)
    np.testing.assert_allclose(mus.tendon_force(l_mtu, s, params), F)
    fd_l = (
        mus.tendon_force(l_mtu + FD_STEP, s, params) - mus.tendon_force(l_mtu - FD_STEP, s, params)
    ) / (2 * FD_STEP)
    fd_s = (
        mus.tendon_force(l_mtu, s + FD_STEP, params) - mus.tendon_force(l_mtu, s - FD_STEP, params)
    ) / (2 * FD_STEP)
    np.testing.assert_allclose(dl, fd_l, rtol=1e-6)
    np.testing.assert_allclose(ds, fd_s, rtol=1e-6)
    # tendon strain 4 % -> force ~ F_max (kSEE = 1/(0.04 lslack)^2)
    F = mus.tendon_force(params.lopt + 1.04 * params.lslack, s, params)
    np.testing.assert_allclose(F, params.fmax + 0.04 * params.lslack, rtol=1e-10)


def test_ce_power_sign(model):
    _, _, _, _, params = model
    s = np.ones(92)
    p_conc = mus.ce_power(s, np.full(92, -1.0), np.ones(92), params)
    p_ecc = mus.ce_power(s, np.full(92, 1.0), np.ones(92), params)
    assert np.all(p_conc > 0) and np.all(p_ecc < 0)
    F = mus.ce_force(s, np.full(92, -1.0), np.ones(92), params)
    _, cosp = mus.fiber_length_and_pennation(s, params)
    np.testing.assert_allclose(p_conc, F * cosp * params.lopt, rtol=1e-14)


def test_activation(model):
    _, _, _, _, params = model
    rng = np.random.default_rng(10)
    adot, a, e = rng.uniform(-50, 50, 92), rng.uniform(0, 1, 92), rng.uniform(0, 1, 92)
    res, d_adot, d_a, d_e = mus.activation_residual_derivatives(adot, a, e, params)
    expected = adot - (e / 0.01 + (1 - e) / 0.04) * (e - a)
    np.testing.assert_allclose(res, expected, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(mus.activation_residual(adot, a, e, params), res)
    np.testing.assert_allclose(mus.activation_rate(a, e, params), adot - res, rtol=1e-13)

    def r(x, y, z):
        return mus.activation_residual(x, y, z, params)

    h = FD_STEP
    np.testing.assert_allclose(d_adot, 1.0)
    np.testing.assert_allclose(d_a, (r(adot, a + h, e) - r(adot, a - h, e)) / (2 * h), rtol=1e-6)
    np.testing.assert_allclose(d_e, (r(adot, a, e + h) - r(adot, a, e - h)) / (2 * h), rtol=1e-6)
    z = InitializeAutoDiff(np.concatenate([adot, a, e])).ravel()
    g = _ad_gradient(mus.activation_residual(z[:92], z[92:184], z[184:], params), 276)
    idx = np.arange(92)
    np.testing.assert_allclose(g[idx, idx], 1.0)
    np.testing.assert_allclose(g[idx, 92 + idx], d_a, rtol=1e-13)
    np.testing.assert_allclose(g[idx, 184 + idx], d_e, rtol=1e-13)
