"""Tests of runmad_drake.dynamics.joint_torques: hand formulas, FD, AutoDiffXd."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import FD_STEP, sidecar_records
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff

from runmad_drake.dynamics.joint_torques import ArmTorques, PassiveJointMoments


def load_dofs() -> list[dict]:
    """DOF records in the sidecar format."""
    return sidecar_records()[0]


@pytest.fixture(scope="module")
def dofs():
    return load_dofs()


def test_passive_ranges_from_records(dofs):
    pm = PassiveJointMoments.from_records(dofs)
    assert pm.active.tolist() == [False] * 6 + [True] * 27
    names = [d["name"] for d in dofs]
    # seed values of ../shared/README.md
    i = names.index("elbow_flex_r")
    assert pm.neutral[i] == 0.1
    assert math.degrees(pm.lower[i]) == pytest.approx(2.0)
    assert math.degrees(pm.upper[i]) == pytest.approx(148.0, abs=1e-3)
    assert pm.neutral[names.index("pro_sup_l")] == 1.5708
    i = names.index("knee_angle_r")
    assert math.degrees(pm.lower[i]) == pytest.approx(-118.0)


def test_passive_moment_hand_values(dofs):
    pm = PassiveJointMoments.from_records(dofs)
    names = [d["name"] for d in dofs]
    q = np.zeros(33)
    qdot = np.zeros(33)
    k = names.index("knee_angle_r")  # passive range [-118, 8] deg
    q[k] = math.radians(10.0)  # 2 deg above
    qdot[k] = 2.0
    h = names.index("hip_flexion_l")  # [-28, 78] deg
    q[h] = math.radians(-30.0)  # 2 deg below
    e = names.index("elbow_flex_l")  # inside, neutral 0.1
    q[e] = 1.0
    qdot[e] = -0.5
    q[:6] = 0.3  # pelvis: no passive moment
    qdot[:6] = 1.0
    others = np.setdiff1d(np.arange(6, 33), [k, h, e])
    q[others] = pm.neutral[others] + 0.01  # inside every passive range
    M = pm.moments(q, qdot)
    two_deg = math.radians(2.0)
    assert M[k] == pytest.approx(-q[k] - 2.0 - 5000 * two_deg**2, rel=1e-12)
    assert M[h] == pytest.approx(-q[h] + 5000 * two_deg**2, rel=1e-12)
    assert M[e] == pytest.approx(-(1.0 - 0.1) + 0.5, rel=1e-12)
    assert np.all(M[:6] == 0.0)
    np.testing.assert_allclose(M[others], -0.01, rtol=1e-12)


def test_passive_derivatives_fd_and_autodiff(dofs):
    pm = PassiveJointMoments.from_records(dofs)
    rng = np.random.default_rng(0)
    q = rng.uniform(-2.5, 2.5, size=(4, 33))  # many outside the passive ranges
    qdot = rng.uniform(-10, 10, size=(4, 33))
    M, dq, dqd = pm.moments_and_derivatives(q, qdot)
    assert M.shape == dq.shape == dqd.shape == (4, 33)
    fd_q = (pm.moments(q + FD_STEP, qdot) - pm.moments(q - FD_STEP, qdot)) / (2 * FD_STEP)
    fd_qd = (pm.moments(q, qdot + FD_STEP) - pm.moments(q, qdot - FD_STEP)) / (2 * FD_STEP)
    # M is elementwise in q (diagonal Jacobian), so a uniform shift probes the diagonal;
    # moments up to ~3e4 N m: rounding eps*M/h ~ 1e-5
    np.testing.assert_allclose(dq, fd_q, rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(dqd, fd_qd, rtol=1e-6, atol=1e-4)
    z = InitializeAutoDiff(np.concatenate([q[0], qdot[0]])).ravel()
    M_ad = pm.moments(z[:33], z[33:])
    g = np.zeros((33, 66))
    for i, v in enumerate(M_ad):
        if isinstance(v, AutoDiffXd) and v.derivatives().size:
            g[i] = v.derivatives()
    np.testing.assert_allclose(g[:, :33], np.diag(dq[0]), rtol=1e-14, atol=0)
    np.testing.assert_allclose(g[:, 33:], np.diag(dqd[0]), rtol=1e-14, atol=0)


def test_arm_torques(dofs):
    arm = ArmTorques.from_records(dofs)
    names = [d["name"] for d in dofs]
    expected = [n for n in names if n.startswith(("arm_", "elbow_", "pro_sup"))]
    assert [names[i] for i in arm.dof_indices] == expected and arm.n_controls == 10
    m = np.linspace(-5, 5, 10)
    tau = arm.torques(m)
    assert tau.shape == (33,)
    np.testing.assert_allclose(tau[arm.dof_indices], 10.0 * m)
    assert np.all(np.delete(tau, arm.dof_indices) == 0.0)
    np.testing.assert_allclose(arm.jacobian @ m, tau)
    rows, cols, data = arm.sparsity
    J = np.zeros((33, 10))
    J[rows, cols] = data
    np.testing.assert_array_equal(J, arm.jacobian)
    assert arm.torques(np.ones((5, 10))).shape == (5, 33)
    m_ad = InitializeAutoDiff(m).ravel()
    tau_ad = arm.torques(m_ad)
    g = np.zeros((33, 10))
    for i, v in enumerate(tau_ad):
        if isinstance(v, AutoDiffXd) and v.derivatives().size:
            g[i] = v.derivatives()
    np.testing.assert_array_equal(g, arm.jacobian)
