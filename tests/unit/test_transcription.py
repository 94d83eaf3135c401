"""Collocation and cost terms, checked by central finite differences and by solving a
pendulum swing-up whose solution satisfies the discretised equations independently."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import central_differences, declared_jacobian

from runmad_drake.solvers import SolverOptions, solve
from runmad_drake.transcription.collocation import (
    IntervalDynamicsEvaluator,
    build_trajectory,
)
from runmad_drake.transcription.costs import (
    PowerSumCost,
    RegularizationCost,
    TrackingCost,
    add_power_sum_cost,
    add_regularization_cost,
)
from runmad_drake.transcription.initial_guess import random_guess, resample_nodes
from runmad_drake.transcription.static import StaticEquilibriumEvaluator

FD_RTOL = 1e-6  # relative to max(1, |J|) per entry


class Pendulum:
    """Damped pendulum, implicit: x = [theta, omega], u = [torque].

    f0 = omega - dtheta/dt;  f1 = m l^2 domega/dt + b omega + m g l sin(theta) - torque.
    """

    n_states = 2
    n_controls = 1
    m, length, b, g = 1.0, 0.5, 0.1, 9.81

    @property
    def jacobian_sparsity(self):
        # columns [x0 x1 | xd0 xd1 | u0]
        rows = np.array([0, 0, 1, 1, 1, 1])
        cols = np.array([1, 2, 0, 1, 3, 4])
        return rows, cols

    def residual(self, x, xdot, u):
        return self.residual_and_jacobian(x, xdot, u)[0]

    def residual_and_jacobian(self, x, xdot, u):
        x, xdot, u = (np.atleast_2d(a) for a in (x, xdot, u))
        ml2 = self.m * self.length**2
        mgl = self.m * self.g * self.length
        f = np.empty_like(x)
        f[:, 0] = x[:, 1] - xdot[:, 0]
        f[:, 1] = ml2 * xdot[:, 1] + self.b * x[:, 1] + mgl * np.sin(x[:, 0]) - u[:, 0]
        n = x.shape[0]
        jac = np.column_stack(
            [
                np.ones(n),
                -np.ones(n),
                mgl * np.cos(x[:, 0]),
                np.full(n, self.b),
                np.full(n, ml2),
                -np.ones(n),
            ]
        )
        return f, jac


def assert_fd(ev, z):
    J = declared_jacobian(ev, z)
    Jfd = central_differences(ev.value, z)
    np.testing.assert_allclose(J, Jfd, rtol=0, atol=FD_RTOL * max(1.0, np.abs(Jfd).max()))
    # entries outside the declared pattern are zero
    mask = np.zeros_like(J, dtype=bool)
    r, c = ev.sparsity
    mask[r, c] = True
    assert np.all(np.abs(Jfd[~mask]) < 1e-9)


@pytest.mark.parametrize("scheme", ["backward_euler", "midpoint"])
@pytest.mark.parametrize("duration", [None, 0.8])
def test_interval_jacobian_matches_finite_differences(scheme, duration):
    ev = IntervalDynamicsEvaluator(Pendulum(), 10, scheme, duration)
    rng = np.random.default_rng(1)
    z = rng.normal(size=ev.num_inputs)
    if duration is None:
        z[-1] = 0.7
    assert_fd(ev, z)


def test_interval_value_is_the_scheme():
    pend = Pendulum()
    ev = IntervalDynamicsEvaluator(pend, 4, "midpoint", 2.0)
    xp, xn, up, un = np.array([0.1, 0.2]), np.array([0.3, -0.1]), [0.5], [1.5]
    z = np.concatenate([xp, xn, up, un])
    h = 0.5
    expected = pend.residual((xp + xn) / 2, (xn - xp) / h, [1.0])[0]
    np.testing.assert_allclose(ev.value(z), expected)
    ev = IntervalDynamicsEvaluator(pend, 4, "backward_euler", None)
    z = np.concatenate([xp, xn, un, [2.0]])
    expected = pend.residual(xn, (xn - xp) / h, un)[0]
    np.testing.assert_allclose(ev.value(z), expected)


def test_static_evaluator_with_no_fixed_velocities_is_the_whole_residual():
    ev = StaticEquilibriumEvaluator(Pendulum(), np.array([], int), np.array([], int))
    z = np.array([0.3, 0.0, 0.2])
    assert_fd(ev, z)
    # static pendulum: torque balances gravity
    p = Pendulum()
    np.testing.assert_allclose(ev.value(z)[1], p.m * p.g * p.length * np.sin(0.3) - 0.2)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="scheme"):
        IntervalDynamicsEvaluator(Pendulum(), 3, "rk4")
    with pytest.raises(ValueError, match="n_intervals"):
        IntervalDynamicsEvaluator(Pendulum(), 0)
    with pytest.raises(ValueError, match="duration"):
        IntervalDynamicsEvaluator(Pendulum(), 3, duration=-1.0)


def test_cost_gradients_match_finite_differences():
    rng = np.random.default_rng(2)
    ev = PowerSumCost(rng.random(5), 3.0, 0.7)
    assert_fd(ev, rng.normal(size=5))
    ev = RegularizationCost(4, 10, 0.3, None)
    z = rng.normal(size=9)
    z[-1] = 0.9
    assert_fd(ev, z)
    # value: scale * mean(((w1 - w0)/h)^2), h = T/N
    h = z[-1] / 10
    np.testing.assert_allclose(ev.value(z)[0], 0.3 * np.mean(((z[4:8] - z[:4]) / h) ** 2))
    A = rng.normal(size=(3, 6))

    def signal(zz, derivatives=True):
        return np.sin(A @ zz), (np.cos(A @ zz)[:, None] * A if derivatives else None)

    ev = TrackingCost(signal, 6, rng.normal(size=3), rng.random(3) + 0.1, 2.0)
    assert_fd(ev, rng.normal(size=6))
    with pytest.raises(ValueError, match="variance"):
        TrackingCost(signal, 6, np.zeros(3), np.array([1.0, 0.0, 1.0]), 1.0)


def test_resample_keeps_end_nodes():
    v = np.column_stack([np.linspace(0, 2, 11), np.sin(np.linspace(0, 1, 11))])
    out = resample_nodes(v, 21)
    np.testing.assert_allclose(out[[0, -1]], v[[0, -1]])
    np.testing.assert_allclose(out[::2], v, atol=1e-12)


def swing_up(solver: str):
    """Swing a pendulum from hanging to upright in a fixed 2 s with minimal torque
    (N = 20); returns the trajectory and the solver result."""
    traj = build_trajectory(Pendulum(), 20, duration=2.0)
    prog = traj.prog
    prog.AddBoundingBoxConstraint([0, 0], [0, 0], traj.x[0])
    prog.AddBoundingBoxConstraint([np.pi, 0], [np.pi, 0], traj.x[-1])
    prog.AddBoundingBoxConstraint(-10, 10, traj.u.reshape(-1))
    add_power_sum_cost(prog, traj.u[1:], np.ones(1), 2.0, 1.0, description="torque")
    add_regularization_cost(traj, 1e-4)
    z0 = random_guess(prog, seed=3, unbounded_range=1.0)
    if traj.duration is not None:
        z0[traj.var_index(np.array([traj.duration]))] = 2.0
    return traj, solve(prog, solver, initial_guess=z0, options=SolverOptions(tol=1e-8))


@pytest.mark.parametrize("solver", ["ipopt-mumps", "ipopt"])
def test_pendulum_swing_up(solver):
    """Swing a pendulum from hanging to upright in 2 s with minimal torque."""
    N = 20
    pend = Pendulum()
    traj, res = swing_up(solver)
    assert res.success, res.status
    x = res.x[traj.var_index(traj.x)]
    u = res.x[traj.var_index(traj.u)]
    h = 2.0 / N
    # independent check of the backward-Euler equations on the solution
    for i in range(N):
        f = pend.residual(x[i + 1], (x[i + 1] - x[i]) / h, u[i + 1])[0]
        assert np.abs(f).max() < 1e-6
    assert abs(x[-1, 0] - np.pi) < 1e-8


def test_a_fixed_duration_is_a_constant_of_the_rows():
    """A fixed duration adds no ``T`` variable; the solution's duration is exactly it; bad
    durations and a static request are refused naming the argument."""
    const, res = swing_up("ipopt-mumps")
    assert res.success, res.status
    assert const.duration is None and const.constant_duration == 2.0
    assert const.duration_value(res.x) == 2.0
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="duration"):
            build_trajectory(Pendulum(), 3, duration=bad)
    with pytest.raises(ValueError, match="n_intervals"):
        build_trajectory(Pendulum(), 0)
