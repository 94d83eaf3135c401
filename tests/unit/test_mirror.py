"""The model's mirror map against independent facts: an involution; the dynamics, the
ground reactions and the kinematics (Drake's plant) commute with it; the signs come from
the .osim's axes (OpenSim's own kinematics: tests/validation/test_model_opensim.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from runmad_drake import layout
from runmad_drake.dynamics.mirror import mirror_map
from runmad_drake.model.mirror import coordinate_mirror_signs, partner_name
from runmad_drake.model.osim import parse_osim
from runmad_drake.model.paths import OSIM_COPY_PATH


@pytest.fixture(scope="module")
def mirror(model):
    return mirror_map(model)


def random_states(model, n: int, seed: int = 0):
    """``n`` random ``(x, ẋ, u)`` within the running bounds (pelvis height near standing)."""
    rng = np.random.default_rng(seed)
    lo, hi = model.dofs.bounds["running"].T
    x = np.zeros((n, layout.N_STATES))
    x[:, layout.Q] = rng.uniform(np.maximum(lo, -1.0), np.minimum(hi, 1.0), (n, layout.N_DOF))
    x[:, layout.Q_OFFSET + layout.I_TY] = rng.uniform(0.85, 1.0, n)  # feet near the ground
    x[:, layout.QDOT] = rng.uniform(-3, 3, (n, layout.N_DOF))
    x[:, layout.S] = rng.uniform(0.6, 1.4, (n, layout.N_MUSCLES))
    x[:, layout.A] = rng.uniform(0, 1, (n, layout.N_MUSCLES))
    xdot = rng.uniform(-5, 5, x.shape)
    u = rng.uniform(-1, 1, (n, layout.N_CONTROLS))
    u[:, layout.E] = rng.uniform(0, 1, (n, layout.N_MUSCLES))
    return x, xdot, u


def test_partner_names():
    assert partner_name("hip_flexion_r") == "hip_flexion_l"
    assert partner_name("glut_med1_l") == "glut_med1_r"
    assert partner_name("CP_RTAL") == "CP_LTAL"
    assert partner_name("lumbar_bending") == "lumbar_bending"


def test_signs_from_the_osim_axes(model, mirror):
    """The reflection z -> -z negates the rotations about in-plane axes of the central
    joints and the lateral translation, and keeps every paired coordinate's sign (the
    .osim defines the left axes as the mirrored right ones)."""
    signs = coordinate_mirror_signs(parse_osim(OSIM_COPY_PATH))
    negated = {n for n, (_, s) in signs.items() if s < 0}
    assert negated == {
        "pelvis_rotation", "pelvis_obliquity", "pelvis_tz", "lumbar_bending", "lumbar_rotation"
    }  # fmt: skip
    assert [signs[n][0] for n in model.dof_names] == [partner_name(n) for n in model.dof_names]
    np.testing.assert_array_equal(mirror.q_sign, [signs[n][1] for n in model.dof_names])


def test_involution(model, mirror):
    x, _, u = random_states(model, 4)
    np.testing.assert_array_equal(mirror.state(mirror.state(x)), x)
    np.testing.assert_array_equal(mirror.control(mirror.control(u)), u)
    g = np.random.default_rng(1).normal(size=(4, 6))
    np.testing.assert_array_equal(mirror.grf(mirror.grf(g)), g)
    np.testing.assert_array_equal(mirror.state_matrix @ x[0], mirror.state(x[0]))
    np.testing.assert_array_equal(mirror.control_matrix @ u[0], mirror.control(u[0]))


def test_dynamics_commute_with_the_map(model, dyn, mirror):
    """f(Mx, Mẋ, Mu) = M f(x, ẋ, u) at random states (rows ordered like the states): every
    sign, partner, muscle path and body of the model takes part."""
    x, xdot, u = random_states(model, 6)
    f = dyn.residual(x, xdot, u)
    g = dyn.residual(mirror.state(x), mirror.state(xdot), mirror.control(u))
    assert np.abs(f).max() > 10  # the states are far from equilibrium: a real comparison
    np.testing.assert_allclose(g, mirror.state(f), rtol=0, atol=1e-10)


def test_a_wrong_sign_breaks_the_commutation(model, dyn, mirror):
    """The test above has power: flipping one sign (hip adduction) breaks it."""
    x, xdot, u = random_states(model, 3)
    sign = mirror.q_sign.copy()
    j = model.dof_names.index("hip_adduction_r")
    sign[j] = -sign[j]
    wrong = replace(mirror, q_sign=sign)
    f = dyn.residual(x, xdot, u)
    g = dyn.residual(wrong.state(x), wrong.state(xdot), wrong.control(u))
    assert np.abs(g - wrong.state(f)).max() > 1e-3


def test_ground_reactions_and_contact_points_commute(model, dyn, mirror):
    x, _, _ = random_states(model, 3, seed=2)
    q, qd = x[:, layout.Q].copy(), x[:, layout.QDOT]
    for k in range(3):  # the lowest contact point 5 mm in the ground: a foot in contact
        q[k, layout.I_TY] = 0.0
        q[k, layout.I_TY] = -model.contact_points_in_world(q[k])[:, 1].min() - 0.005
    mq, mqd = mirror.coordinates(q), mirror.coordinates(qd)
    for k in range(3):
        p = model.contact_points_in_world(q[k])
        np.testing.assert_allclose(
            model.contact_points_in_world(mq[k]), mirror.contact_points(p), rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(
            dyn.grf(mq[k], mqd[k]), mirror.grf(dyn.grf(q[k], qd[k])), rtol=0, atol=1e-9
        )
        assert np.abs(dyn.grf(q[k], qd[k])).max() > 0.05  # [BW]
