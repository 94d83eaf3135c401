"""Random starts with consistent kinematics (``JobSettings.init = "random-smooth"``).

Checked against independent paths: the signals' spectrum (a trigonometric polynomial of
the stated degree), the program's own constraints (periodicity, curve constraint,
bounds, the collocation rows that define the velocities) and the contact kinematics of
the grounded nodes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from runmad_drake.data.tracking import load_bundled
from runmad_drake.dynamics import layout
from runmad_drake.pipeline import (
    NAMED_INITS,
    RANDOM_INITS,
    JobSettings,
    initial_guess,
    smooth_random_guess,
)
from runmad_drake.problems.curved import CurvedSettings, build_curved
from runmad_drake.problems.running import RunningSettings, build_running
from runmad_drake.solvers.result import constraint_violations
from runmad_drake.transcription.initial_guess import smooth_periodic_signals, variable_bounds

N = 12


@pytest.fixture(scope="module")
def straight(model, dyn):
    return build_running(model, dyn, load_bundled("straight"), RunningSettings(N))


@pytest.fixture(scope="module")
def curved(model, dyn):
    return build_curved(model, dyn, None, CurvedSettings(n_intervals=N))


def test_signals_are_trigonometric_polynomials_within_bounds():
    """Each column is a trigonometric polynomial of degree ``harmonics`` over the period
    (its DFT over the distinct nodes has no energy above that harmonic), within the bounds,
    the last node equal to the first; one seed gives one set of signals."""
    lower = np.array([-1.0, 0.0, 2.0, -0.3])
    upper = np.array([1.0, 5.0, 2.5, -0.3])  # the last one is a point
    n = 41
    for harmonics in (1, 3):
        out = smooth_periodic_signals(np.random.default_rng(5), lower, upper, n, harmonics)
        assert out.shape == (n, 4)
        assert np.all(out >= lower) and np.all(out <= upper)
        np.testing.assert_array_equal(out[-1], out[0])
        spectrum = np.abs(np.fft.rfft(out[:-1], axis=0))
        assert np.all(spectrum[harmonics + 1 :] <= 1e-9 * (1 + spectrum.max())), harmonics
        assert np.all(spectrum[1 : harmonics + 1, :3].max(axis=0) > 1e-6)  # not constant
        np.testing.assert_allclose(out[:, 3], -0.3)
        again = smooth_periodic_signals(np.random.default_rng(5), lower, upper, n, harmonics)
        np.testing.assert_array_equal(out, again)
    other = smooth_periodic_signals(np.random.default_rng(6), lower, upper, n)
    assert not np.allclose(other, out)
    one = smooth_periodic_signals(np.random.default_rng(5), lower, upper, 1)
    assert one.shape == (1, 4) and np.all(one >= lower) and np.all(one <= upper)


def test_signals_reject_bad_arguments():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="n_nodes"):
        smooth_periodic_signals(rng, np.zeros(2), np.ones(2), 0)
    with pytest.raises(ValueError, match="harmonics"):
        smooth_periodic_signals(rng, np.zeros(2), np.ones(2), 5, 0)
    with pytest.raises(ValueError, match="lower <= upper"):
        smooth_periodic_signals(rng, np.ones(2), np.zeros(2), 5)


def _violations(problem, z) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, v in constraint_violations(problem.prog, z):
        out[name] = max(out.get(name, 0.0), v)
    return out


def _kinematic_rows(problem, z) -> np.ndarray:
    """The collocation rows that define the velocities (``q̇_k − Δq / h``), every interval,
    evaluated by the program's own dynamics bindings."""
    traj = problem.traj
    rows = traj.interval_evaluator.input_definitions().rows
    values = []
    for b in traj.dynamics_bindings:
        idx = problem.prog.FindDecisionVariableIndices(b.variables())
        values.append(b.evaluator().Eval(z[idx])[rows])
    return np.concatenate(values)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("name", ["straight", "curved"])
def test_smooth_guess_keeps_kinematics_and_periodicity(name, seed, request, dyn):
    """The smooth guess satisfies the bounds, the periodicity (straight) or the curve
    constraint (curved), and the rows that define the velocities, to rounding; the uniform
    guess of the same seed violates them (so the checks can fail). The pelvis moves at the
    running speed (straight) and every node's lowest contact point is 1 mm below ground.
    Seeds 0-5 draw straight running's free duration from 0.35 to 1.23 s (pelvis and
    velocity bounds both matter there)."""
    problem = request.getfixturevalue(name)
    smooth = initial_guess(problem, JobSettings(init="random-smooth", seed=seed))
    uniform = initial_guess(problem, JobSettings(init="random", seed=seed))
    lo, hi = variable_bounds(problem.prog)
    assert np.all(smooth >= lo) and np.all(smooth <= hi)
    periodic = "curve" if name == "curved" else "LinearEqualityConstraint"
    v_smooth, v_uniform = _violations(problem, smooth), _violations(problem, uniform)
    assert v_smooth[periodic] < 1e-9 and v_uniform[periodic] > 1.0
    assert np.abs(_kinematic_rows(problem, smooth)).max() < 1e-9
    assert np.abs(_kinematic_rows(problem, uniform)).max() > 10.0
    traj = problem.traj
    x = smooth[traj.var_index(traj.x)]
    T = traj.duration_value(smooth)
    names = dyn.dof_names
    tx, tz = (x[:, names.index(c)] for c in ("pelvis_tx", "pelvis_tz"))
    if name == "straight":
        np.testing.assert_allclose(tx, problem.speed[0] * T * np.arange(N + 1) / N, atol=1e-12)
        np.testing.assert_allclose(tz, 0.0, atol=1e-12)
    else:
        np.testing.assert_allclose(np.hypot(tx, tz), problem.radius, rtol=1e-12)
    for k in range(N + 1):
        q = x[k, layout.Q]
        lowest = dyn.contact_kinematics(q, np.zeros_like(q)).p[:, 1].min()
        assert lowest == pytest.approx(-1e-3, abs=1e-9)
    # controls stay neutral; the smooth states differ from node to node far less than
    # the uniform guess's
    np.testing.assert_array_equal(smooth[traj.var_index(traj.u)], 0.0)
    xu = uniform[traj.var_index(traj.x)]
    step = np.abs(np.diff(x[:, layout.S], axis=0)).mean()
    assert step < 0.5 * np.abs(np.diff(xu[:, layout.S], axis=0)).mean()


def test_smooth_guess_is_reproducible_and_a_one_node_start_is_the_uniform_one(straight, dyn):
    """One seed, one guess; for a one-node problem (standing) ``random-smooth`` is the
    uniform, grounded start."""
    a = initial_guess(straight, JobSettings(init="random-smooth", seed=1))
    b = initial_guess(straight, JobSettings(init="random-smooth", seed=1))
    c = initial_guess(straight, JobSettings(init="random-smooth", seed=2))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    from runmad_drake.problems.standing import build_standing
    from runmad_drake.transcription.initial_guess import random_guess

    standing = build_standing(straight.dynamics.model, dyn)
    z = random_guess(standing.prog, seed=4)
    before = z.copy()
    smooth_random_guess(standing, z, seed=4)
    np.testing.assert_array_equal(z, before)
    smooth = initial_guess(standing, JobSettings(init="random-smooth", seed=4))
    np.testing.assert_array_equal(smooth, initial_guess(standing, JobSettings(seed=4)))
    q = smooth[standing.traj.var_index(standing.traj.x)][0, layout.Q]
    assert dyn.contact_kinematics(q, np.zeros_like(q)).p[:, 1].min() == pytest.approx(-1e-3)


def test_smooth_guess_needs_backward_euler(model, dyn):
    problem = build_running(
        model, dyn, load_bundled("straight"), RunningSettings(4, scheme="midpoint")
    )
    with pytest.raises(ValueError, match="backward_euler"):
        initial_guess(problem, JobSettings(init="random-smooth"))


def test_signals_respect_max_step():
    """``max_step`` caps the change between neighbouring nodes (here well below what the
    bounds alone allow), per column."""
    lower, upper = np.full(3, -2.0), np.full(3, 2.0)
    step = np.array([0.05, 0.1, np.inf])
    free = smooth_periodic_signals(np.random.default_rng(1), lower, upper, 21)
    capped = smooth_periodic_signals(np.random.default_rng(1), lower, upper, 21, max_step=step)
    assert np.all(np.abs(np.diff(free, axis=0)).max(axis=0)[:2] > step[:2])  # cap binds
    assert np.all(np.abs(np.diff(capped, axis=0)).max(axis=0) <= step * (1 + 1e-12))
    np.testing.assert_array_equal(capped[:, 2], free[:, 2])
    with pytest.raises(ValueError, match="max_step"):
        smooth_periodic_signals(np.random.default_rng(1), lower, upper, 21, max_step=-1.0)


def test_unknown_init_is_refused_by_name(straight):
    assert set(RANDOM_INITS) < set(NAMED_INITS)
    with pytest.raises(ValueError, match="JobSettings.init"):
        initial_guess(straight, JobSettings(init="smooth"))


def test_smooth_start_is_a_cold_start(straight):
    """A smooth random start takes the random start's stages: the soft first stage (its
    record in the result's details) and then the exact problem."""
    from runmad_drake.pipeline import solve_problem

    job = JobSettings(
        init="random-smooth", seed=0, max_iter=2, soft_start_max_iter=2, progress=False,
        restart_when_stalled=False, random_attempts=1,
    )  # fmt: skip
    _, sr = solve_problem(straight, job)
    assert sr.details["soft_start"]["iterations"] == 2
    assert sr.iterations == 4
    assert math.isfinite(sr.objective)


def test_periodic_backward_euler_rates_analytic():
    """A ramp at 2 units/s over T = 0.5 s (4 intervals) has the rate 2 on every node; a
    column that comes back to its start gets node N's rate at node 0."""
    from runmad_drake.transcription.initial_guess import periodic_backward_euler_rates

    t = np.linspace(0.0, 0.5, 5)
    q = np.column_stack([2.0 * t, [0.0, 1.0, 1.0, 0.5, 0.0]])
    qd = periodic_backward_euler_rates(q, 0.5)
    np.testing.assert_allclose(qd[:, 0], 2.0, rtol=1e-12)
    np.testing.assert_allclose(qd[:, 1], [-4.0, 8.0, 0.0, -4.0, -4.0], rtol=1e-12)
