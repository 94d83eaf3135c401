"""The CasADi Newton–Euler path of the multibody rows against Drake's own computations.

Independent paths: Drake's float ``CalcInverseDynamics`` / ``CalcMassMatrix`` and its
``AutoDiffXd`` plant (``RunmadDynamics(multibody="drake")``), central differences of the
symbolic values, and a static equilibrium (weight carried by the pelvis height DOF).
"""

from __future__ import annotations

import numpy as np
import pytest

from runmad_drake import constants
from runmad_drake.dynamics.multibody import SymbolicMultibody
from runmad_drake.dynamics.residual import N_Q, RunmadDynamics

#: Agreement with Drake, relative to the largest entry of the compared array.
REL_TOL = 1e-11


@pytest.fixture(scope="module")
def paths(model):
    return RunmadDynamics(model, "symbolic"), RunmadDynamics(model, "drake")


def _states(dyn, seed: int, n: int):
    """Random states within the running bounds, feet near the ground (forces nonzero)."""
    rng = np.random.default_rng(seed)
    lo = np.array([d["paper_bound_running_lower"] for d in dyn.dof_records])
    hi = np.array([d["paper_bound_running_upper"] for d in dyn.dof_records])
    q = lo + (hi - lo) * rng.random((n, N_Q))
    q[:, dyn.dof_names.index("pelvis_ty")] = rng.uniform(0.6, 0.8, n)
    return q, rng.uniform(-3, 3, (n, N_Q)), rng.uniform(-10, 10, (n, N_Q))


def _close(a, b):
    scale = max(np.abs(b).max(), 1.0)
    assert np.abs(a - b).max() <= REL_TOL * scale, (np.abs(a - b).max(), scale)


def test_values_match_drake_inverse_dynamics(paths):
    sym, drake = paths
    q, qd, qdd = _states(drake, 0, 12)
    kn = drake._knee_terms(q)
    qf, vf, af = drake._full_state_batch(q, qd, qdd, kn)
    _close(sym._multibody_float_batch(qf, vf, af, kn), drake._multibody_float_batch(qf, vf, af, kn))
    # contact forces are nonzero at these states (the comparison covers them)
    _, F = sym.symbolic_multibody.values(qf, vf, af)
    assert np.abs(F).max() > 10.0


def test_derivatives_match_drake_autodiff(paths):
    sym, drake = paths
    q, qd, qdd = _states(drake, 1, 8)
    for a, b in zip(
        sym.multibody_symbolic_batch(q, qd, qdd),
        drake.multibody_drake_batch(q, qd, qdd),
        strict=True,
    ):
        _close(a, b)


def test_mass_matrix_matches_drake(paths):
    sym, drake = paths
    q, qd, qdd = _states(drake, 2, 3)
    qf, vf, af = drake._full_state_batch(q, qd, qdd, drake._knee_terms(q))
    _, _, M, _, _ = sym.symbolic_multibody.derivatives(qf, vf, af)
    for k in range(3):
        drake.plant.SetPositions(drake.context, qf[k])
        _close(M[k], drake.plant.CalcMassMatrix(drake.context))


def test_full_coordinate_jacobian_matches_central_differences(paths):
    """``d tau/d[q, v]`` and ``dF/d[q, v]`` of the compiled function, central differences
    (step 1e-6) of its own values, every column. Tolerance: 1e-6 of the column's scale
    plus the differences' rounding floor, 1e-8 of the largest value (≈ 100 eps / step).
    The lowest contact point is put 1 cm into the ground, so contact terms are active."""
    sym, drake = paths
    q, qd, qdd = _states(drake, 3, 1)
    iy = drake.dof_names.index("pelvis_ty")
    q[0, iy] -= drake.contact_kinematics(q[0], qd[0]).p[:, 1].min() + 0.01
    qf, vf, af = drake._full_state_batch(q, qd, qdd, drake._knee_terms(q))
    sm = sym.symbolic_multibody
    _, J, _, _, JF = sm.derivatives(qf, vf, af)
    x = np.concatenate([qf, vf], axis=1)[0]
    h, nq = 1e-6, sm.nq
    for j in range(2 * nq):
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        tp, Fp = sm.values(xp[None, :nq], xp[None, nq:], af)
        tm, Fm = sm.values(xm[None, :nq], xm[None, nq:], af)
        fd_tau = (tp - tm)[0] / (2 * h)
        fd_F = (Fp - Fm)[0].reshape(-1) / (2 * h)
        floor_tau = 1e-8 * max(np.abs(tp).max(), 1.0)
        floor_F = 1e-8 * max(np.abs(Fp).max(), 1.0)
        err_tau = np.abs(J[0, :, j] - fd_tau).max()
        assert err_tau <= 1e-6 * max(1.0, np.abs(fd_tau).max()) + floor_tau, (j, err_tau)
        err_F = np.abs(JF[0].reshape(-1, 2 * nq)[:, j] - fd_F).max()
        assert err_F <= 1e-6 * max(1.0, np.abs(fd_F).max()) + floor_F, (j, err_F)
    assert np.abs(JF).max() > 1e3  # contact derivatives were part of the check [N/m]


def test_jacobian_has_no_entries_outside_the_drake_pattern(paths):
    """The residual's multibody pattern comes from Drake's AutoDiff; the symbolic path must
    not have structural nonzeros outside it (they would be dropped)."""
    sym, _ = paths
    q, qd, qdd = _states(sym, 4, 4)
    _, D, _, _ = sym.multibody_symbolic_batch(q, qd, qdd)
    from runmad_drake import layout

    mask = sym._multibody_structure()
    cols = np.r_[
        layout.Q_OFFSET : layout.Q_OFFSET + N_Q,
        layout.QDOT_OFFSET : layout.QDOT_OFFSET + N_Q,
        sym.n_states + layout.QDOT_OFFSET : sym.n_states + layout.QDOT_OFFSET + N_Q,
    ]
    outside = ~mask[:, cols]
    assert np.abs(D[:, outside]).max() <= 1e-9 * np.abs(D).max()


def test_standing_still_in_the_air_the_pelvis_height_dof_carries_the_weight(paths):
    """Static equilibrium: no motion, feet 9 m above the ground (contact forces ~1e-3 N),
    so the generalized force on pelvis_ty is the total weight m g less the far-field
    contact force, and pelvis_tx, tz carry none."""
    sym, _ = paths
    q = np.zeros((1, N_Q))
    iy = sym.dof_names.index("pelvis_ty")
    q[0, iy] = 10.0
    z = np.zeros((1, N_Q))
    tau, _, grf, _ = sym.multibody_symbolic_batch(q, z, z)
    mass = sym.plant.CalcTotalMass(sym.plant.CreateDefaultContext())
    lift = (grf[0, 1] + grf[0, 4]) * constants.BODY_WEIGHT  # the contact model's far field
    assert tau[0, iy] == pytest.approx(mass * 9.80665 - lift, rel=1e-12)
    assert abs(tau[0, sym.dof_names.index("pelvis_tx")]) < 1e-9
    assert abs(tau[0, sym.dof_names.index("pelvis_tz")]) < 1e-9
    assert np.abs(grf).max() < 1e-3  # [BW]
    assert mass * 9.80665 == pytest.approx(constants.BODY_WEIGHT, rel=1e-3)


def test_virtual_machine_and_compiled_code_agree(model, paths):
    sym, drake = paths
    if not sym.symbolic_multibody.compiled:
        pytest.skip("no C compiler: only the virtual machine is available")
    cp = model.contact_points
    bodies = [int(model.plant.GetBodyByName(b).index()) for b in cp.bodies]
    vm = SymbolicMultibody(model.plant, (bodies, cp.positions), compile=False)
    q, qd, qdd = _states(drake, 5, 3)
    qf, vf, af = drake._full_state_batch(q, qd, qdd, drake._knee_terms(q))
    for a, b in zip(vm.derivatives(qf, vf, af), sym.symbolic_multibody.derivatives(qf, vf, af),
                    strict=True):  # fmt: skip
        _close(a, b)


def test_unknown_path_is_refused(model):
    with pytest.raises(ValueError, match="multibody must be one of"):
        RunmadDynamics(model, "pinocchio")
    assert RunmadDynamics(model).multibody == "symbolic"


def test_unusable_cache_falls_back_to_the_virtual_machine(model, paths, tmp_path, monkeypatch):
    """A cache folder that cannot be created (its parent is a file) gives a warning that
    names the fix, and the virtual machine's (identical) numbers."""
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("RUNMAD_DRAKE_CACHE", str(blocker / "cache"))
    cp = model.contact_points
    bodies = [int(model.plant.GetBodyByName(b).index()) for b in cp.bodies]
    with pytest.warns(RuntimeWarning, match="RUNMAD_DRAKE_CACHE"):
        sm = SymbolicMultibody(model.plant, (bodies, cp.positions))
    assert not sm.compiled
    sym, drake = paths
    q, qd, qdd = _states(drake, 6, 2)
    qf, vf, af = drake._full_state_batch(q, qd, qdd, drake._knee_terms(q))
    _close(sm.values(qf, vf, af)[0], sym.symbolic_multibody.values(qf, vf, af)[0])
