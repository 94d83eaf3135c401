"""Batched evaluation in the ipopt-mumps backend: bindings that share an evaluator with
``batch_value_and_jacobian`` are evaluated in one call, with the same numbers as the
per-binding path; values-only evaluations compute no Jacobians."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.solvers import MathematicalProgram

from runmad_drake import constants, layout
from runmad_drake.dynamics.residual import RunmadDynamics
from runmad_drake.model import load_runmad
from runmad_drake.solvers import add_sparse_constraint
from runmad_drake.solvers.nlp import AssembledNLP
from runmad_drake.solvers.sparse import registered_evaluator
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


def _tracking_terms(rng, num_inputs, k):
    """An identity term (k = num_inputs) and a nonlinear one with a matrix signal."""
    from runmad_drake.transcription.costs import IDENTITY, TrackingTerm

    n = 50
    targets, variances = rng.normal(size=(n, k)), rng.uniform(0.01, 2.0, (n, k))
    eye = np.eye(k)
    identity = TrackingTerm(
        lambda z, d=True: (z, eye), None, k, targets, variances, 0.3, jacobian=IDENTITY
    )
    A = rng.normal(size=(k, num_inputs))

    def signal(z, derivatives=True):
        y = np.sin(A @ z)
        return y, (np.cos(A @ z)[:, None] * A if derivatives else None)

    def batch_signal(Z, derivatives=True):
        rows = [signal(z, derivatives) for z in Z]
        Y = np.stack([r[0] for r in rows])
        return Y, (np.stack([r[1] for r in rows]) if derivatives else None)

    nonlinear = TrackingTerm(signal, batch_signal, num_inputs, targets, variances, 0.02)
    return identity, nonlinear


@pytest.mark.parametrize("k", [1, 6, 31])
def test_tracking_term_batch_rows_equal_per_node_costs_bit_for_bit(k):
    """Each batched row equals that node's TrackingCost (values and gradients, both the
    identity signal and a signal with a Jacobian), for any subset and order of rows."""
    rng = np.random.default_rng(11)
    identity, nonlinear = _tracking_terms(rng, 66, k)
    rows = np.array([3, 0, 49, 17, 17, 8])
    for term in (identity, nonlinear):
        assert len(term.nodes) == 50
        for ev in term.nodes[:3]:
            assert ev.batch_term is term
        Z = rng.normal(size=(rows.size, term.num_inputs))
        V, G = term.batch_value_and_jacobian(Z, rows)
        assert V.shape == (rows.size, 1) and G.shape == (rows.size, term.num_inputs)
        Vv = term.batch_value(Z, rows)
        for b, r in enumerate(rows):
            node = term.nodes[r]
            v, g = node.value_and_jacobian(Z[b])
            assert V[b, 0] == v[0]
            assert Vv[b, 0] == node.value(Z[b])[0]
            np.testing.assert_array_equal(G[b], g)
        # and the definition, scale * mean((y - target)^2 / variance), to the rounding
        Y = Z if term is identity else np.stack([term.signal(z, False)[0] for z in Z])
        expected = 0.3 if term is identity else 0.02
        expected *= np.mean((Y - term.targets[rows]) ** 2 / term.variances[rows], axis=1)
        np.testing.assert_allclose(V[:, 0], expected, rtol=1e-14)


def test_tracking_term_checks_its_inputs():
    from runmad_drake.transcription.costs import IDENTITY, TrackingTerm

    sig = lambda z, d=True: (z, None)  # noqa: E731
    with pytest.raises(ValueError, match="same shape"):
        TrackingTerm(sig, None, 3, np.zeros((4, 3)), np.ones((4, 2)), 1.0, jacobian=IDENTITY)
    with pytest.raises(ValueError, match="k == num_inputs"):
        TrackingTerm(sig, None, 5, np.zeros((4, 3)), np.ones((4, 3)), 1.0, jacobian=IDENTITY)
    with pytest.raises(ValueError, match="batch_signal"):
        TrackingTerm(sig, None, 3, np.zeros((4, 3)), np.ones((4, 3)), 1.0)
    with pytest.raises(ValueError, match="variance"):
        TrackingTerm(sig, None, 3, np.zeros((4, 3)), np.zeros((4, 3)), 1.0, jacobian=IDENTITY)


def test_grf_batch_rows_equal_per_node_grf(dyn):
    """grf_batch returns what grf / grf_and_jacobian return node by node, bit for bit,
    whether the nodes are in the foot-force cache (after a residual pass) or not; and the
    forces agree with the contact model's point forces summed per foot."""
    rng = np.random.default_rng(12)
    n = 5
    x = np.tile(rng.uniform(0.4, 0.6, layout.N_STATES), (n, 1))
    x[:, layout.Q] = rng.uniform(-0.2, 0.2, (n, layout.N_DOF))
    x[:, layout.Q.start + dyn.model.dof_names.index("pelvis_ty")] = rng.uniform(0.9, 0.95, n)
    x[:, layout.QDOT] = rng.normal(scale=0.5, size=(n, layout.N_DOF))
    q, qd = x[:, layout.Q], x[:, layout.QDOT]
    fresh = RunmadDynamics(dyn.model)
    for derivatives in (False, True):
        fresh.clear_grf_cache()
        G, dG = fresh.grf_batch(q, qd, derivatives)  # cache misses: computed per node
        assert G.shape == (n, 6) and (dG is None) == (not derivatives)
        fresh.clear_grf_cache()
        fresh.residual_and_jacobian(x, np.zeros_like(x), np.zeros((n, layout.N_CONTROLS)))
        Gc, dGc = fresh.grf_batch(q, qd, derivatives)  # hits from the residual pass
        for k in range(n):
            if derivatives:
                g, dg = fresh.grf_and_jacobian(q[k], qd[k])
                np.testing.assert_array_equal(dGc[k], dg)
                np.testing.assert_allclose(dG[k], dg, rtol=1e-9, atol=1e-9)
            else:
                g = fresh.grf(q[k], qd[k])
            np.testing.assert_array_equal(Gc[k], g)
            np.testing.assert_allclose(G[k], g, rtol=1e-9, atol=1e-9)
            F = fresh.contact_forces(q[k], qd[k])  # (16, 3) [N]
            foot = fresh._foot_sum  # (2, 16) 0/1 rows: right, left
            np.testing.assert_allclose(
                G[k], (foot @ F).reshape(-1) / constants.BODY_WEIGHT, rtol=1e-9, atol=1e-9
            )


def test_grf_batch_repeated_call_follows_the_cache(dyn):
    """A repeated grf_batch at the same nodes answers from its memo only while the foot-
    force cache is unchanged: after a residual pass replaces the entries (values-only
    entries by ones with Jacobians), it returns the new entries, as grf() does."""
    rng = np.random.default_rng(14)
    n = 4
    x = np.tile(rng.uniform(0.4, 0.6, layout.N_STATES), (n, 1))
    x[:, layout.Q] = rng.uniform(-0.2, 0.2, (n, layout.N_DOF))
    x[:, layout.Q.start + dyn.model.dof_names.index("pelvis_ty")] = 0.93
    q, qd = x[:, layout.Q], x[:, layout.QDOT]
    fresh = RunmadDynamics(dyn.model)
    G1, _ = fresh.grf_batch(q, qd)  # values by the float kinematics, per node
    G2, _ = fresh.grf_batch(q, qd)
    np.testing.assert_array_equal(G1, G2)
    G2[:] = 0.0  # answers are copies
    np.testing.assert_array_equal(fresh.grf_batch(q, qd)[0], G1)
    fresh.residual_and_jacobian(x, np.zeros_like(x), np.zeros((n, layout.N_CONTROLS)))
    G3, dG3 = fresh.grf_batch(q, qd, True)
    for k in range(n):
        g, dg = fresh.grf_and_jacobian(q[k], qd[k])
        np.testing.assert_array_equal(G3[k], g)
        np.testing.assert_array_equal(dG3[k], dg)
        np.testing.assert_array_equal(fresh.grf_batch(q, qd)[0][k], fresh.grf(q[k], qd[k]))


def test_impulse_band_rows_equal_the_node_by_node_sum_bit_for_bit(dyn):
    """The impulse bands' value and Jacobian equal the node-by-node sums of grf /
    grf_and_jacobian (the formula before batching) bit for bit."""
    from runmad_drake.transcription.constraints import _VERTICAL_GRF_ROWS, add_vertical_impulse_band

    traj = build_trajectory(dyn, 4)
    rng = np.random.default_rng(13)
    n, nq = 4, layout.N_DOF
    for foot in (None, "r", "l"):
        binding = add_vertical_impulse_band(traj, dyn, 0.4, 0.6, foot=foot)
        vertical = np.array(_VERTICAL_GRF_ROWS[foot])
        z = rng.normal(scale=0.3, size=n * 2 * nq)
        zs = z.reshape(n, 2 * nq)
        zs[:, dyn.model.dof_names.index("pelvis_ty")] = 0.93
        total, jac = 0.0, np.empty((n, 2 * nq))
        for k, zk in enumerate(zs):
            g, dg = dyn.grf_and_jacobian(zk[:nq], zk[nq:])
            total += g[vertical].sum()
            jac[k] = dg[vertical].sum(axis=0)
        sparse = registered_evaluator(traj.prog, binding)
        v, d = sparse.value_and_jacobian(z)
        assert v[0] == total / n
        np.testing.assert_array_equal(d, jac.reshape(-1) / n)
        assert sparse.value(z)[0] == sum(dyn.grf(zk[:nq], zk[nq:])[vertical].sum() for zk in zs) / n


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
    grouped = sum(grp.positions.size for grp in table.groups)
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
