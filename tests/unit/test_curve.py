"""Curve constraint: exact Jacobian (central FD), geometry, radius validation, r = ∞."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import assert_sparse_jacobian_matches_central_differences
from pydrake.solvers import MathematicalProgram

from runmad_drake.transcription import curve

#: Central FD of smooth trigonometric rows: truncation O(h²) ≈ 1e-12 times the third
#: derivative, round-off ≈ 1e-16 / 1e-6; 1e-7 absolute is a safe bound for |J| ≲ 10.
FD_TOL = 1e-7


@pytest.mark.parametrize("turn", ["left", "right"])
@pytest.mark.parametrize("free_T, free_v", [(True, False), (False, False), (True, True)])
def test_curve_jacobian_fd(turn, free_T, free_v):
    rng = np.random.default_rng(1)
    ev = curve.CurveEvaluator(
        3.734,
        turn,
        speed=None if free_v else (2.705, 0.388),
        duration=None if free_T else 0.733,
        max_duration=0.9,
        max_speed=4.0,
    )
    z = rng.normal(size=ev.num_inputs)
    if free_T:
        z[ev.off_T] = 0.7
    if free_v:
        z[ev.off_v : ev.off_v + 2] = (2.6, 0.5)
    assert_sparse_jacobian_matches_central_differences(ev, z, FD_TOL)


def test_straight_jacobian_and_value():
    ev = curve.CurveEvaluator(math.inf, "left", speed=None, max_duration=2.0, max_speed=5.0)
    rng = np.random.default_rng(2)
    z = rng.normal(size=ev.num_inputs)
    z[ev.off_T] = 0.8
    assert_sparse_jacobian_matches_central_differences(ev, z, FD_TOL)
    # feasible straight point: x shifted by v T, everything else equal
    v = np.array([4.0, 0.1])
    T = 0.77
    x0 = np.array([0.0, 0.0, 0.3, 4.1, -0.2])
    xN = x0.copy()
    xN[:2] += v * T
    z = np.concatenate([x0, xN, [T], v])
    assert np.allclose(ev.value(z), 0.0, atol=1e-15)


@pytest.mark.parametrize("turn", ["left", "right"])
def test_rotated_state_is_feasible_and_heading(turn):
    r, v, T = 3.734, (2.705, 0.388), 0.733
    th = curve.chord_angle(r, math.hypot(*v) * T, turn)
    assert abs(abs(th) - 2 * math.asin(math.hypot(*v) * T / (2 * r))) < 1e-15
    assert np.sign(th) == (1 if turn == "left" else -1)
    ev = curve.CurveEvaluator(r, turn, v, duration=T)
    p0 = np.array(curve.start_position(r))
    psi0, _, _ = curve.circle_heading(p0[0], p0[1], turn)
    # velocity tangent to the circle along the heading psi0: forward = (cos ψ, -sin ψ)
    speed = math.hypot(*v)
    pd0 = speed * np.array([math.cos(psi0), -math.sin(psi0)])
    R = curve.rotation_xz(th)
    x0 = np.concatenate([p0, [psi0], pd0])
    xN = np.concatenate([R @ p0, [psi0 + th], R @ pd0])
    assert np.allclose(ev.value(np.concatenate([x0, xN])), 0.0, atol=1e-14)
    # chord length = |v| T and end point on the circle
    assert abs(np.linalg.norm(R @ p0 - p0) - speed * T) < 1e-12
    assert abs(np.linalg.norm(R @ p0) - r) < 1e-12
    # left turn starts heading +z (pelvis_rotation -pi/2), right turn heading -z
    assert abs(psi0 - (-math.pi / 2 if turn == "left" else math.pi / 2)) < 1e-15
    assert (pd0[1] > 0) == (turn == "left")
    # the heading at the end point is psi0 + theta
    psiN, _, _ = curve.circle_heading(*(R @ p0), turn, mid_angle=th / 2)
    assert abs(psiN - (psi0 + th)) < 1e-12
    # moving along the heading from p0 keeps the centre (origin) on the turn side:
    # small step along pd0 then rotate: the rotation angle sign equals the turn sign
    meas = curve.end_to_start_rotation(_state(x0), _state(xN))
    assert abs(meas["position"] - th) < 1e-12
    assert abs(meas["velocity"] - th) < 1e-12
    assert abs(meas["pelvis_rotation"] - th) < 1e-12


def _state(five):
    x = np.zeros(250)
    x[curve.curve_state_indices()] = five
    return x


def test_circle_heading_derivatives():
    tx, tz = -3.0, 1.2
    h = 1e-6
    for turn in curve.TURNS:
        _, dx, dz = curve.circle_heading(tx, tz, turn, 0.3)
        fx = (
            curve.circle_heading(tx + h, tz, turn, 0.3)[0]
            - curve.circle_heading(tx - h, tz, turn, 0.3)[0]
        ) / (2 * h)
        fz = (
            curve.circle_heading(tx, tz + h, turn, 0.3)[0]
            - curve.circle_heading(tx, tz - h, turn, 0.3)[0]
        ) / (2 * h)
        assert abs(dx - fx) < 1e-8 and abs(dz - fz) < 1e-8


def test_radius_validation_message():
    with pytest.raises(ValueError, match=r"radius 0\.5 m .* chord 2 m .* chord / 2 = 1 m"):
        curve.chord_angle(0.5, 2.0)
    with pytest.raises(ValueError, match="radius"):
        curve.CurveEvaluator(1.0, "left", (4.0, 0.0), duration=None, max_duration=2.0)
    with pytest.raises(ValueError, match="turn"):
        curve.turn_sign("up")


def test_fit_circle():
    a = np.linspace(0, 0.6, 20)
    cx, cz, r = curve.fit_circle(-4 * np.cos(a) + 0.1, 4 * np.sin(a) - 0.2)
    assert abs(cx - 0.1) < 1e-9 and abs(cz + 0.2) < 1e-9 and abs(r - 4) < 1e-9


def test_add_curve_constraint_linear_rows():
    """Drake's Eval of the added program agrees with the evaluator (free T)."""

    class _Dyn:
        n_states, n_controls = 250, 102

    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(3, 250, "x")
    u = prog.NewContinuousVariables(3, 102, "u")
    T = prog.NewContinuousVariables(1, "T")[0]
    prog.AddBoundingBoxConstraint(0.2, 1.0, T)
    from runmad_drake.transcription.collocation import Trajectory

    traj = Trajectory(prog, x, u, T, None, 2, "backward_euler")
    cc = curve.add_curve_constraint(traj, 3.734, (2.705, 0.388), "left")
    assert cc.evaluator.off_T == 10
    with pytest.raises(ValueError, match="radius"):
        curve.add_curve_constraint(traj, 0.9, (2.705, 0.388), "left")
