"""The implicit runMaD dynamics f(x, xdot, u): Jacobian vs central finite differences,
and the multibody rows vs an independent path through Drake's mass matrix, bias term,
gravity and point Jacobians."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import FD_STEP
from pydrake.multibody.tree import JacobianWrtVariable
from scipy.optimize import brentq

from runmad_drake import constants, layout
from runmad_drake.dynamics import contact, muscles
from runmad_drake.dynamics.residual import ROW_ACT, ROW_CON, ROW_MB

#: Per-entry tolerance of the Jacobian: |J - J_fd| <= REL_TOL * max(1, |J_fd|).
REL_TOL = 1e-5
#: Largest central difference allowed outside the declared pattern, relative to
#: max(1, |f_i|) of the row (rounding only, 50× the expected eps/h).
ROUNDOFF = 1e-8


def random_node(model, rng):
    """A random node inside the running bounds, feet near the ground."""
    lo = np.array([d["paper_bound_running_lower"] for d in model.dofs.records])
    hi = np.array([d["paper_bound_running_upper"] for d in model.dofs.records])
    q = lo + (hi - lo) * rng.random(layout.N_DOF)
    # moderate joint angles so that the feet are not far from the ground
    q = 0.5 * q + 0.5 * model.dofs.default
    q[model.dof_names.index("pelvis_ty")] = 0.9 + 0.1 * rng.random()
    x = np.empty(layout.N_STATES)
    x[layout.Q] = q
    x[layout.QDOT] = rng.uniform(-2, 2, layout.N_DOF)
    x[layout.S] = rng.uniform(0.6, 1.4, layout.N_MUSCLES)
    x[layout.A] = rng.uniform(0.0, 1.0, layout.N_MUSCLES)
    xdot = rng.uniform(-3, 3, layout.N_STATES)
    u = np.empty(layout.N_CONTROLS)
    u[layout.E] = rng.uniform(0, 1, layout.N_MUSCLES)
    u[layout.M] = rng.uniform(-2, 2, layout.N_ARM_TORQUES)
    return x, xdot, u


def test_residual_and_jacobian_value_agree(dyn, model):
    rng = np.random.default_rng(0)
    nodes = [random_node(model, rng) for _ in range(3)]
    X, XD, U = (np.array(a) for a in zip(*nodes, strict=True))
    f1 = dyn.residual(X, XD, U)
    f2, jac = dyn.residual_and_jacobian(X, XD, U)
    np.testing.assert_allclose(f1, f2, rtol=0, atol=1e-12)
    assert jac.shape == (3, dyn.nnz)
    r, c = dyn.jacobian_sparsity
    assert np.unique(r * 1000 + c).size == r.size  # no duplicate entries


@pytest.mark.parametrize("seed", range(10))
def test_jacobian_matches_central_differences(dyn, model, seed):
    rng = np.random.default_rng(100 + seed)
    x, xdot, u = random_node(model, rng)
    w = np.concatenate([x, xdot, u])
    nx = layout.N_STATES

    def f(wv):
        return dyn.residual(wv[None, :nx], wv[None, nx : 2 * nx], wv[None, 2 * nx :])[0]

    _, data = dyn.residual_and_jacobian(x[None], xdot[None], u[None])
    rows, cols = dyn.jacobian_sparsity
    J = np.zeros((nx, w.size))
    J[rows, cols] = data[0]
    Jfd = np.zeros_like(J)
    for j in range(w.size):
        wp, wm = w.copy(), w.copy()
        wp[j] += FD_STEP
        wm[j] -= FD_STEP
        Jfd[:, j] = (f(wp) - f(wm)) / (2 * FD_STEP)
    err = np.abs(J - Jfd) / np.maximum(1.0, np.abs(Jfd))
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() <= REL_TOL, f"max rel. error {err.max():.2e} at (row, col) {worst}"
    mask = np.zeros_like(J, dtype=bool)
    mask[rows, cols] = True
    # Outside the pattern the derivative is structurally zero; central differences then
    # see only the rounding of the row's value, ≈ eps · |f_i| / h ≈ 2e-10 |f_i|.
    row_scale = np.maximum(1.0, np.abs(f(w)))[:, None] * np.ones_like(J)
    outside = (np.abs(Jfd) / row_scale)[~mask].max()
    assert outside <= ROUNDOFF, f"finite differences {outside:.1e} |f| outside the pattern"


def independent_multibody_rows(dyn, model, x, xdot, u):
    """Gᵀ (M v̇ + C − τ_g − Σ J_Qᵀ F_Q) − τ_mus − τ_pas − τ_arm from separate Drake calls."""
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    q, qd, qdd = x[layout.Q], x[layout.QDOT], xdot[layout.QDOT]
    model.set_state(ctx, q, qd)
    vdot = model.full_accelerations(q, qd, qdd)
    M = plant.CalcMassMatrix(ctx)
    C = plant.CalcBiasTerm(ctx)
    tau_g = plant.CalcGravityGeneralizedForces(ctx)
    world = plant.world_frame()
    cp = model.contact_points
    p = np.array(
        [
            plant.CalcPointsPositions(ctx, fr, pos, world)[:, 0]
            for fr, pos in zip(cp.frames, np.zeros((16, 3)), strict=True)
        ]
    )
    Js = [
        plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, fr, np.zeros(3), world, world
        )
        for fr in cp.frames
    ]
    v_full = model.full_velocities(q, qd)
    pdot = np.array([Jq @ v_full for Jq in Js])
    F = contact.contact_forces(p, pdot)
    tau_c = sum(Jq.T @ Fq for Jq, Fq in zip(Js, F, strict=True))
    tau_full = M @ vdot + C - tau_g - tau_c
    G = model.position_map_jacobian(q)
    params = muscles.MuscleParameters.from_records(model.muscle_records)
    L, Jl, _ = dyn.paths.lengths_and_jacobian(q)
    tau_mus = -Jl.T @ muscles.tendon_force(L, x[layout.S], params)
    tau_pas = dyn.passive.moments(q, qd)
    tau_arm = np.zeros(33)
    tau_arm[dyn.arms.dof_indices] = constants.ARM_TORQUE_SCALE * u[layout.M]
    return (G.T @ tau_full - tau_mus - tau_pas - tau_arm) / constants.BODY_WEIGHT, F


def test_multibody_rows_match_independent_path(dyn, model):
    rng = np.random.default_rng(7)
    for _ in range(3):
        x, xdot, u = random_node(model, rng)
        expected, _ = independent_multibody_rows(dyn, model, x, xdot, u)
        f = dyn.residual(x[None], xdot[None], u[None])[0]
        np.testing.assert_allclose(f[ROW_MB:ROW_ACT], expected, rtol=1e-9, atol=1e-10)


def test_activation_and_contraction_rows(dyn, model):
    rng = np.random.default_rng(8)
    x, xdot, u = random_node(model, rng)
    f = dyn.residual(x[None], xdot[None], u[None])[0]
    e, a, adot = u[layout.E], x[layout.A], xdot[layout.A]
    rate = (e / constants.ACTIVATION_TIME + (1 - e) / constants.DEACTIVATION_TIME) * (e - a)
    np.testing.assert_allclose(f[ROW_ACT:ROW_CON], constants.ACTIVATION_TIME * (adot - rate))
    np.testing.assert_allclose(f[: layout.N_DOF], x[layout.QDOT] - xdot[layout.Q])


def standing_still(model, dyn):
    """Default pose, zero velocity, pelvis height such that the GRF carries the weight."""
    q = np.array(model.dofs.default, dtype=float)
    i_ty = model.dof_names.index("pelvis_ty")

    def excess(ty):
        q[i_ty] = ty
        return dyn.contact_forces(q, np.zeros(33))[:, 1].sum() - constants.BODY_WEIGHT

    q[i_ty] = brentq(excess, 0.8, 1.2, xtol=1e-14)
    return q


def test_standing_still_feet_flat(dyn, model):
    q = standing_still(model, dyn)
    F = dyn.contact_forces(q, np.zeros(33))
    assert abs(F[:, 1].sum() / constants.BODY_WEIGHT - 1.0) < 1e-9
    assert np.all(F[:, 1] > 0), "every contact point carries load with flat feet"
    assert np.allclose(F[:, [0, 2]], 0.0), "no friction without sliding"
    x = np.zeros(layout.N_STATES)
    x[layout.Q] = q
    grf, _ = dyn.grf_and_jacobian(q, np.zeros(33))
    np.testing.assert_allclose(grf[1] + grf[4], 1.0, atol=1e-9)
    # Independent: at rest without contact the pelvis_ty row carries the total weight.
    ctx = model.plant.CreateDefaultContext()
    model.set_state(ctx, q, np.zeros(33))
    tau_g = model.minimal_forces(q, model.plant.CalcGravityGeneralizedForces(ctx))
    i_ty = model.dof_names.index("pelvis_ty")
    np.testing.assert_allclose(-tau_g[i_ty], model.total_mass * constants.GRAVITY, rtol=1e-12)
    # With contact, the pelvis translation rows of the multibody residual balance
    # (muscle/passive moments do not act on the pelvis translations).
    x[layout.S] = 1.0
    f = dyn.residual(x[None], np.zeros((1, 250)), np.zeros((1, 102)))[0]
    for name in ("pelvis_tx", "pelvis_ty", "pelvis_tz"):
        assert abs(f[ROW_MB + model.dof_names.index(name)]) < 1e-9, name


def test_grf_jacobian_matches_central_differences(dyn, model):
    rng = np.random.default_rng(9)
    x, _, _ = random_node(model, rng)
    z = np.concatenate([x[layout.Q], x[layout.QDOT]])
    _, J = dyn.grf_and_jacobian(z[:33], z[33:])
    Jfd = np.zeros_like(J)
    for j in range(66):
        zp, zm = z.copy(), z.copy()
        zp[j] += FD_STEP
        zm[j] -= FD_STEP
        Jfd[:, j] = (
            dyn.grf_and_jacobian(zp[:33], zp[33:])[0] - dyn.grf_and_jacobian(zm[:33], zm[33:])[0]
        ) / (2 * FD_STEP)
    assert np.max(np.abs(J - Jfd) / np.maximum(1, np.abs(Jfd))) < REL_TOL


def test_foot_forces_remembered_by_residual_passes_match_a_fresh_computation(model):
    """The foot forces a residual pass remembers (for GRF tracking at the same point) equal
    an independent evaluation: the contact model on contact kinematics from a separate
    dynamics object, and its AutoDiff Jacobian from a cold call."""
    from runmad_drake.dynamics.residual import RunmadDynamics

    warm, cold = RunmadDynamics(model), RunmadDynamics(model)
    rng = np.random.default_rng(3)
    nodes = [random_node(model, rng) for _ in range(3)]
    X, Xd, U = (np.array([nd[i] for nd in nodes]) for i in range(3))
    for k in range(3):  # put every foot on the ground so that contact forces are nonzero
        q = X[k, layout.Q]
        q[model.dof_names.index("pelvis_ty")] -= cold.contact_kinematics(q, 0 * q).p[:, 1].min()
    warm.residual_and_jacobian(X, Xd, U)
    for k in range(3):
        q, qd = X[k, layout.Q], X[k, layout.QDOT]
        assert warm._grf_key(q, qd) in warm._grf_cache
        g_warm, J_warm = warm.grf_and_jacobian(q, qd)
        g_cold, J_cold = cold.grf_and_jacobian(q, qd)
        ck = cold.contact_kinematics(q, qd)
        F = contact.contact_forces(ck.p, ck.pdot) / constants.BODY_WEIGHT
        expected = np.concatenate([F[cold.right_points].sum(0), F[cold.left_points].sum(0)])
        assert np.max(np.abs(expected)) > 0.01
        np.testing.assert_allclose(g_warm, expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(J_warm, J_cold, rtol=0, atol=1e-12)
    # the values-only pass remembers values; the float GRF agrees with them
    warm2 = RunmadDynamics(model)
    warm2.residual(X, Xd, U)
    for k in range(3):
        q, qd = X[k, layout.Q], X[k, layout.QDOT]
        np.testing.assert_allclose(
            warm2.grf(q, qd), cold.grf_and_jacobian(q, qd)[0], rtol=0, atol=1e-12
        )


def test_bad_shapes_are_reported(dyn):
    with pytest.raises(ValueError, match="shape"):
        dyn.residual(np.zeros((1, 249)), np.zeros((1, 249)), np.zeros((1, 102)))
