"""Forward simulation of runMaD with Drake's integrators (runmad_drake.simulation.systems).

Proofs: (a) a passive drop onto the ground integrates without blowing up; (b) energy never
increases without actuation and is conserved once damping and friction are removed
(energies computed independently of the systems: Drake's kinetic/potential energy plus
the analytic contact and passive potentials, whose gradients are checked against the
force formulas); (c) the diagram's accelerations, ṡ and ȧ make the implicit residual
vanish; (d) the knee constraint holds.
"""

from __future__ import annotations

import numpy as np
import pytest

from runmad_drake import constants, layout
from runmad_drake.dynamics import contact, joint_torques
from runmad_drake.dynamics.residual import ROW_ACT, ROW_CON, ROW_MB, RunmadDynamics
from runmad_drake.simulation import systems

PELVIS_TY = "pelvis_ty"


def drop_pose(model, clearance: float) -> np.ndarray:
    """Neutral pose with the lowest contact point ``clearance`` [m] above y = 0."""
    q = model.dofs.default.copy()
    q[model.dof_names.index(PELVIS_TY)] = 1.0
    low = model.contact_points_in_world(q)[:, 1].min()
    q[model.dof_names.index(PELVIS_TY)] += clearance - low
    return q


@pytest.fixture(scope="module")
def passive_drop(model):
    """0.3 s of the passive model (muscles, zero excitation and arm torque) dropped 1 cm."""
    q0 = drop_pose(model, 0.01)
    return q0, systems.simulate(model, q0, np.zeros(layout.N_DOF), 0.3, sample_period=2e-3)


def test_passive_drop_does_not_blow_up(model, passive_drop):
    q0, r = passive_drop
    assert r.time[-1] == pytest.approx(0.3)
    for arr in (r.q, r.qdot, r.s, r.a, r.grf):
        assert np.all(np.isfinite(arr))
    assert np.abs(r.qdot).max() < 50.0
    # activations decay towards the zero excitation, stay in [0, 1]
    assert np.all((r.a >= 0) & (r.a <= 1)) and r.a[-1].max() < r.a[0].max()
    # feet on the ground at the end: the lowest point penetrates by a few mm at most
    y = model.contact_points_in_world(r.q[-1])[:, 1]
    assert -0.01 < y.min() < 0.002
    # pelvis at standing height (the passive muscles and joints may lift it a little)
    ty = r.q[:, model.dof_names.index(PELVIS_TY)]
    assert 0.8 < ty.min() and ty.max() < q0[model.dof_names.index(PELVIS_TY)] + 0.03
    # contact carried load during the run, and the forces stayed bounded
    fy = r.grf[:, 1] + r.grf[:, 4]
    assert fy.max() > 0.3 * model.body_weight
    assert fy.max() < 20 * model.body_weight


def test_knee_constraint_holds(passive_drop):
    _, r = passive_drop
    assert np.abs(r.knee_violation).max() < 1e-6


def test_energy_potentials_match_forces(model):
    """The analytic potentials used in the energy checks: −dU/dy = F_y, −∂U/∂q = τ_pas."""
    y = np.array([-0.02, -0.003, -1e-4, 0.0, 2e-4, 0.004, 0.03])
    h = 1e-7
    dU = (systems.contact_potential_energy(y + h) - systems.contact_potential_energy(y - h)) / (
        2 * h
    )
    k = constants.CONTACT_STIFFNESS_BW_PER_M * constants.BODY_WEIGHT
    d = 0.5 * (np.sqrt(y**2 + constants.CONTACT_TRANSITION_DEPTH**2) - y)
    np.testing.assert_allclose(-dU, k * d, rtol=1e-6, atol=1e-6)
    p = np.zeros((y.size, 3))
    p[:, 1] = y
    np.testing.assert_allclose(-dU, contact.contact_forces(p, np.zeros_like(p))[:, 1], rtol=1e-6)
    passive = joint_torques.PassiveJointMoments.from_records(model.dofs.records)
    rng = np.random.default_rng(1)
    q = model.dofs.default + rng.uniform(-1.5, 1.5, layout.N_DOF)
    grad = np.empty(layout.N_DOF)
    for j in range(layout.N_DOF):
        e = np.zeros(layout.N_DOF)
        e[j] = 1e-6
        grad[j] = (
            systems.passive_potential_energy(passive, q + e)
            - systems.passive_potential_energy(passive, q - e)
        ) / 2e-6
    np.testing.assert_allclose(-grad, passive.moments(q, np.zeros_like(q)), atol=1e-4, rtol=1e-6)


def test_energy_never_increases_without_actuation(model):
    """Muscles off: contact damping, friction and joint damping only dissipate."""
    q0 = drop_pose(model, 0.005)
    r = systems.simulate(model, q0, np.zeros(layout.N_DOF), 0.12, muscles=False)
    E = r.energy["total"]
    assert np.all(np.isfinite(E))
    assert (r.grf[:, 1] + r.grf[:, 4]).max() > 0.5 * model.body_weight  # impact happened
    assert np.diff(E).max() < 1e-3  # [J], integration tolerance
    assert E[-1] < E[0] - 0.5  # and something was dissipated


def test_energy_conserved_without_dissipation(model):
    """Muscles off, b = μ = B = 0 (forces evaluated at zero velocity): E is conserved."""
    q0 = drop_pose(model, 0.005)
    qd0 = np.zeros(layout.N_DOF)
    qd0[model.dof_names.index("pelvis_tx")] = 0.3  # sliding: friction would dissipate
    r = systems.simulate(model, q0, qd0, 0.08, muscles=False, dissipative=False, accuracy=1e-5)
    E = r.energy["total"]
    assert (r.grf[:, 1] + r.grf[:, 4]).max() > 0.5 * model.body_weight  # impact happened
    assert r.energy["contact"].max() > 0.5  # [J] the ground springs were loaded
    assert np.abs(E - E[0]).max() < 2e-3  # [J] of ~720 J


def random_consistent_state(model, rng):
    lo, hi = model.dofs.bounds["running"].T
    q = 0.5 * (lo + (hi - lo) * rng.random(layout.N_DOF)) + 0.5 * model.dofs.default
    q[model.dof_names.index(PELVIS_TY)] = 1.0
    low = model.contact_points_in_world(q)[:, 1].min()
    q[model.dof_names.index(PELVIS_TY)] += -0.004 - low  # some points in contact
    qd = rng.uniform(-1.5, 1.5, layout.N_DOF)
    s = rng.uniform(0.7, 1.3, layout.N_MUSCLES)
    a = rng.uniform(0.05, 0.9, layout.N_MUSCLES)
    e = rng.uniform(0.0, 1.0, layout.N_MUSCLES)
    m = rng.uniform(-2.0, 2.0, layout.N_ARM_TORQUES)
    return q, qd, s, a, e, m


def diagram_derivatives(model, q, qd, s, a, e, m):
    """(v̇_full (37), ṡ (92), ȧ (92)) from the forward Diagram at one state."""
    diagram, h = systems.build_forward_diagram(model, excitation=e, arm_torque=m)
    ctx = diagram.CreateDefaultContext()
    systems.set_initial_state(model, diagram, h, ctx, q, qd, s, a)
    pc = h.plant.GetMyContextFromRoot(ctx)
    vdot = h.plant.get_generalized_acceleration_output_port().Eval(pc)
    md = h.muscles.EvalTimeDerivatives(h.muscles.GetMyContextFromRoot(ctx)).CopyToVector()
    return vdot, md[: layout.N_MUSCLES], md[layout.N_MUSCLES :]


def test_forward_dynamics_satisfy_implicit_residual(model):
    dyn = RunmadDynamics(model)
    rng = np.random.default_rng(7)
    for _ in range(3):
        q, qd, s, a, e, m = random_consistent_state(model, rng)
        vdot, sdot, adot = diagram_derivatives(model, q, qd, s, a, e, m)
        qdd = vdot[model.dof_position_index]
        # knee translations accelerate exactly as the coupling prescribes (c = ċ = 0 here)
        np.testing.assert_allclose(
            vdot, model.full_accelerations(q, qd, qdd), rtol=0, atol=1e-8 * np.abs(vdot).max()
        )
        x = np.concatenate([q, qd, s, a])
        xdot = np.concatenate([qd, qdd, sdot, adot])
        u = np.concatenate([e, m])
        f = dyn.residual(x, xdot, u)[0]
        assert np.abs(f[:ROW_MB]).max() == 0.0
        # multibody rows are in BW (BW·m): the forces are O(1..10) BW here
        assert np.abs(f[ROW_MB:ROW_ACT]).max() < 1e-8
        assert np.abs(f[ROW_ACT:ROW_CON]).max() < 1e-12
        assert np.abs(f[ROW_CON:]).max() < 1e-9
        # and the diagram state is non-trivial (contact, muscles and arms act)
        assert np.abs(qdd).max() > 1.0


def test_baumgarte_removes_drift(model):
    """Starting off the knee constraint, the violation decays (ω = KNEE_BAUMGARTE_RATE)."""
    diagram, h = systems.build_forward_diagram(model, muscles=False, contact=False, log_period=1e-3)
    from pydrake.systems.analysis import Simulator

    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    q0 = model.dofs.default.copy()
    q0[model.dof_names.index("knee_angle_r")] = -0.5
    systems.set_initial_state(model, diagram, h, ctx, q0, np.zeros(layout.N_DOF))
    pc = h.plant.GetMyMutableContextFromRoot(ctx)
    qf = h.plant.GetPositions(pc)
    qf[model.knee_position_index] += 1e-4  # [m] off the constraint
    h.plant.SetPositions(pc, qf)
    sim.get_mutable_integrator().set_target_accuracy(1e-6)
    sim.AdvanceTo(0.08)
    c = h.loggers["knee_violation"].FindLog(ctx).data()[:4]
    assert np.abs(c[:, 0]).max() == pytest.approx(1e-4)
    # critically damped: (1 + ωt) e^{−ωt} at ωt = 8 is 3e-3
    assert np.abs(c[:, -1]).max() < 1e-6
