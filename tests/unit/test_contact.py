"""Tests of runmad_drake.dynamics.contact: hand-computed forces, FD derivatives, AutoDiffXd."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import FD_STEP
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff

from runmad_drake.dynamics.contact import (
    contact_forces,
    contact_forces_and_derivatives,
    penetration_depth,
)

BW = 74.9646 * 9.80665  # toolbox body weight [N] (tali massless)


def _random_points(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    p = rng.uniform(-1.0, 1.0, size=(n, 16, 3))
    p[..., 1] = rng.uniform(-0.02, 0.02, size=(n, 16))  # around the ground
    pdot = rng.uniform(-2.0, 2.0, size=(n, 16, 3))
    pdot[..., 0] *= rng.choice([1.0, 0.01], size=(n, 16))  # include slow sliding (|v| ~ v0)
    return p, pdot


def test_force_at_given_penetration():
    # 1 cm penetration, sinking at 0.2 m/s, sliding forward at 0.5 m/s, sideways -0.01 m/s
    p = np.zeros((16, 3))
    pdot = np.zeros((16, 3))
    p[3] = [0.3, -0.01, 0.1]
    pdot[3] = [0.5, -0.2, -0.01]
    F = contact_forces(p, pdot)
    d = 0.5 * (math.sqrt(0.01**2 + 0.001**2) + 0.01)  # = 0.0100249378 m
    assert d == pytest.approx(0.010024937810560445, rel=1e-14)
    fy = 100.0 * BW * d * (1 + 0.75 * 0.2)  # [N]
    fx = -fy * 0.5 / math.sqrt(0.25 + 1e-4)
    fz = -fy * (-0.01) / math.sqrt(1e-4 + 1e-4)  # = fy / sqrt(2)
    np.testing.assert_allclose(F[3], [fx, fy, fz], rtol=1e-13)
    assert fy == pytest.approx(847.5326, rel=1e-6)  # by hand: 100 * 735.1514 * 0.0100249 * 1.15
    # at rest on the ground surface: d = p0/2
    np.testing.assert_allclose(F[0], [0.0, 100.0 * BW * 0.0005, 0.0], rtol=1e-14)


def test_body_weight_parameter():
    p = np.zeros((16, 3))
    p[:, 1] = -0.005
    F1 = contact_forces(p, np.zeros((16, 3)), body_weight=1.0)
    F2 = contact_forces(p, np.zeros((16, 3)), body_weight=700.0)
    np.testing.assert_allclose(F2, 700.0 * F1, rtol=1e-15)
    np.testing.assert_allclose(F1[:, 1], 100 * 0.5 * (math.sqrt(25e-6 + 1e-6) + 0.005))


def test_far_above_ground_is_force_free():
    p = np.zeros((16, 3))
    p[:, 1] = 1.0
    pdot = np.full((16, 3), 3.0)
    F = contact_forces(p, pdot)
    # d ~ p0^2/(4y) = 2.5e-7 m -> |F| < 1e-4 BW
    assert np.all(np.abs(F) < 1e-4 * BW)
    assert penetration_depth(1.0) == pytest.approx(0.25e-6, rel=1e-5)


def test_shapes_and_batching():
    p, pdot = _random_points(3, seed=0)
    F, dp, dv = contact_forces_and_derivatives(p, pdot)
    assert F.shape == (3, 16, 3) and dp.shape == (3, 16, 3, 3) and dv.shape == (3, 16, 3, 3)
    F1, dp1, dv1 = contact_forces_and_derivatives(p[1], pdot[1])
    np.testing.assert_array_equal(F1, F[1])
    np.testing.assert_array_equal(dp1, dp[1])
    np.testing.assert_array_equal(dv1, dv[1])


def test_derivatives_central_differences():
    p, pdot = _random_points(2, seed=1)
    F, dp, dv = contact_forces_and_derivatives(p, pdot)
    for c in range(3):
        e = np.zeros(3)
        e[c] = FD_STEP
        num_p = (contact_forces(p + e, pdot) - contact_forces(p - e, pdot)) / (2 * FD_STEP)
        num_v = (contact_forces(p, pdot + e) - contact_forces(p, pdot - e)) / (2 * FD_STEP)
        # forces up to ~1e3 N, stiffness up to ~7e4 N/m: rounding ~ eps*F/h ~ 1e-7
        np.testing.assert_allclose(dp[..., c], num_p, rtol=1e-6, atol=1e-5)
        np.testing.assert_allclose(dv[..., c], num_v, rtol=1e-6, atol=1e-5)
    # documented structure
    assert np.all(dp[..., [0, 2]] == 0.0)
    assert np.all(dv[..., 0, 2] == 0) and np.all(dv[..., 1, [0, 2]] == 0)
    assert np.all(dv[..., 2, 0] == 0)


def test_autodiff_matches_analytic():
    p, pdot = _random_points(1, seed=2)
    p, pdot = p[0], pdot[0]
    z = InitializeAutoDiff(np.concatenate([p.ravel(), pdot.ravel()])).ravel()
    F_ad = contact_forces(z[:48].reshape(16, 3), z[48:].reshape(16, 3))
    F, dp, dv = contact_forces_and_derivatives(p, pdot)
    val = np.vectorize(lambda v: v.value(), otypes=[float])(F_ad)
    np.testing.assert_allclose(val, F, rtol=1e-15)
    grad = np.stack([v.derivatives() for v in F_ad.ravel()]).reshape(16, 3, 96)
    for i in range(16):
        np.testing.assert_allclose(grad[i, :, 3 * i : 3 * i + 3], dp[i], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(
            grad[i, :, 48 + 3 * i : 48 + 3 * i + 3], dv[i], rtol=1e-12, atol=1e-9
        )
    assert isinstance(F_ad[0, 0], AutoDiffXd)
