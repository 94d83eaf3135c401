"""Batched evaluation in the ipopt-mumps backend: bindings that share an evaluator with
``batch_value_and_jacobian`` are evaluated in one call, with the same numbers as the
per-binding path; values-only evaluations compute no Jacobians."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.solvers import MathematicalProgram

from runmad_drake.dynamics import layout
from runmad_drake.dynamics.residual import RunmadDynamics
from runmad_drake.model import load_runmad
from runmad_drake.solvers import add_sparse_constraint
from runmad_drake.solvers.ipopt_mumps import AssembledNLP
from runmad_drake.transcription.collocation import build_trajectory


class CountingSquare:
    """g(z) = z**2 - c elementwise (3 inputs), counting its calls."""

    num_inputs = num_outputs = 3
    sparsity = (np.arange(3), np.arange(3))

    def __init__(self) -> None:
        self.calls = {"value": 0, "value_and_jacobian": 0, "batch_value": 0, "batch_jac": 0}

    def value(self, z):
        self.calls["value"] += 1
        return z**2

    def value_and_jacobian(self, z):
        self.calls["value_and_jacobian"] += 1
        return z**2, 2 * z

    def batch_value(self, Z):
        self.calls["batch_value"] += 1
        return Z**2

    def batch_value_and_jacobian(self, Z):
        self.calls["batch_jac"] += 1
        return Z**2, 2 * Z


def counting_program(n_bindings: int = 4):
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(3 * n_bindings + 1, "x")
    ev = CountingSquare()
    for i in range(n_bindings):
        add_sparse_constraint(prog, ev, 0.0, 1.0, x[3 * i + 1 : 3 * i + 4], f"sq[{i}]")
    prog.AddLinearConstraint(x[0] + x[-1] <= 2.0)
    return prog, ev


def test_one_call_per_point_and_lazy_jacobian():
    prog, ev = counting_program()
    nlp = AssembledNLP(prog)
    assert len(nlp.groups) == 1 and len(nlp.groups[0].blocks) == 4
    x = np.linspace(-1, 1, prog.num_vars())
    f, g = nlp.evaluate_values(x)
    assert ev.calls == {"value": 0, "value_and_jacobian": 0, "batch_value": 1, "batch_jac": 0}
    nlp.evaluate_values(x)  # cached
    _, _, g2, jac = nlp.evaluate(x)
    assert ev.calls["batch_jac"] == 1 and ev.calls["value_and_jacobian"] == 0
    np.testing.assert_array_equal(g, g2)
    assert (nlp.num_evaluations, nlp.num_jacobian_evaluations) == (1, 1)
    ref = AssembledNLP(prog, batch=False, lazy_jacobian=False)
    _, _, g3, jac3 = ref.evaluate(x)
    np.testing.assert_array_equal(g3, g2)
    np.testing.assert_array_equal(jac3, jac)
    assert ev.calls["value_and_jacobian"] == 4  # per binding without batching


def test_wrong_batch_shape_is_reported():
    prog, ev = counting_program(2)
    ev.batch_value = lambda Z: Z[:1] ** 2
    nlp = AssembledNLP(prog)
    with pytest.raises(ValueError, match="batched constraint"):
        nlp.evaluate_values(np.ones(prog.num_vars()))


@pytest.fixture(scope="module")
def dyn():
    return RunmadDynamics(load_runmad())


@pytest.mark.parametrize("scheme", ["backward_euler", "midpoint"])
def test_collocation_batched_equals_per_binding(dyn, scheme):
    traj = build_trajectory(dyn, 3, scheme=scheme)
    prog = traj.prog
    rng = np.random.default_rng(3)
    z = np.zeros(prog.num_vars())
    z[traj.var_index(traj.x)] = rng.uniform(0.4, 1.0, traj.x.shape)
    z[traj.var_index(traj.u)] = rng.uniform(0.0, 1.0, traj.u.shape)
    z[traj.var_index(np.array([traj.duration]))] = 0.7
    batched = AssembledNLP(prog)
    single = AssembledNLP(prog, batch=False)
    assert len(batched.groups) == 1 and not single.groups
    fb, gradb, gb, jb = batched.evaluate(z)
    fs, grads, gs, js = single.evaluate(z)
    np.testing.assert_allclose(gb, gs, rtol=0, atol=1e-12)
    np.testing.assert_allclose(jb, js, rtol=0, atol=1e-12)
    batched._cache_x = None
    np.testing.assert_allclose(batched.evaluate_values(z)[1], gb, rtol=0, atol=1e-12)
    # the evaluator's batch_value rows equal its per-binding value
    ev = traj.interval_evaluator
    Z = np.stack([z[batched._idx(b)] for b in traj.dynamics_bindings])
    V = ev.batch_value(Z)
    assert V.shape == (3, layout.N_STATES)
    for i in range(3):
        np.testing.assert_allclose(V[i], ev.value(Z[i]), rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- costs
@pytest.mark.parametrize("exponent", [2.0, 3.0])
def test_power_sum_cost_batch_rows_equal_single_bit_for_bit(exponent):
    from runmad_drake.transcription.costs import PowerSumCost

    rng = np.random.default_rng(5)
    for m in (1, 10, 92, 351):
        ev = PowerSumCost(rng.uniform(0, 1, m), exponent, 0.37)
        Z = rng.normal(size=(51, m))
        V, D = ev.batch_value_and_jacobian(Z)
        assert V.shape == (51, 1) and D.shape == (51, m)
        np.testing.assert_array_equal(ev.batch_value(Z), V)
        for i in range(Z.shape[0]):
            v, d = ev.value_and_jacobian(Z[i])
            assert V[i, 0] == v[0] == ev.value(Z[i])[0]
            np.testing.assert_array_equal(D[i], d)


@pytest.mark.parametrize("duration", [None, 0.733])
def test_regularization_cost_batch_rows_equal_single_bit_for_bit(duration):
    from runmad_drake.transcription.costs import RegularizationCost

    rng = np.random.default_rng(6)
    for m in (3, 352):
        ev = RegularizationCost(m, 50, 0.02, duration)
        Z = rng.normal(size=(50, ev.num_inputs))
        if duration is None:
            Z[:, -1] = rng.uniform(0.2, 2.0, 50)
        V, D = ev.batch_value_and_jacobian(Z)
        assert V.shape == (50, 1) and D.shape == (50, ev.num_inputs)
        np.testing.assert_array_equal(ev.batch_value(Z), V)
        for i in range(Z.shape[0]):
            v, d = ev.value_and_jacobian(Z[i])
            assert V[i, 0] == v[0] == ev.value(Z[i])[0]
            np.testing.assert_array_equal(D[i], d)


def test_running_objective_batched_equals_per_binding_bit_for_bit(dyn):
    """The whole straight-running objective: batched cost bindings give the same f and
    gradient to the last bit as block-by-block evaluation (so IPOPT's iterates do not
    change), in both the values-only and the derivative path."""
    from runmad_drake.data.tracking import load_bundled
    from runmad_drake.problems.running import RunningSettings, build_running

    settings = RunningSettings(n_intervals=6, vertical_impulse_band=(0.98, 1.02))
    problem = build_running(dyn.model, dyn, load_bundled("straight"), settings)
    prog = problem.prog
    batched = AssembledNLP(prog)
    single = AssembledNLP(prog, batch=False)
    table = batched._cost_table
    assert len(table.groups) >= 3  # muscle effort, torque effort, regularisation
    assert not single._cost_table.groups
    grouped = sum(pos.size for _, _, pos, _ in table.groups)
    assert grouped + len(table.singles) == len(batched.gen_costs)
    lb, ub = batched.lbx.copy(), batched.ubx.copy()
    lb[~np.isfinite(lb)], ub[~np.isfinite(ub)] = -1.0, 1.0
    rng = np.random.default_rng(7)
    for _ in range(3):
        x = lb + (ub - lb) * rng.uniform(0.2, 0.8, lb.size)
        fb, gb = batched.evaluate_values(x)
        fs, gs = single.evaluate_values(x)
        assert fb == fs
        np.testing.assert_array_equal(gb, gs)
        fb, gradb, _, jb = batched.evaluate(x)
        fs, grads, _, js = single.evaluate(x)
        assert fb == fs
        np.testing.assert_array_equal(gradb, grads)
        np.testing.assert_array_equal(jb, js)
