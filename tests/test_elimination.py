"""Substituted velocities (``SolverOptions.eliminate_velocities``, ``ReducedNLP``).

Independent paths: the reduced Jacobian against the program's Jacobian times ``∂x/∂z``
built here from the definitions with scipy (a second formula); Jacobian and gradient
against central differences (step 1e-6); solves with and without the substitution, and
with Drake's IPOPT, reaching the same optimum of a pendulum swing-up; a warm-started
N = 10 straight-running solve converging to the optimum it converges to without it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from pydrake.solvers import MathematicalProgram

from runmad_drake.data.tracking import load_bundled
from runmad_drake.dynamics import layout
from runmad_drake.io.results import Result
from runmad_drake.pipeline import JobSettings, initial_guess, solve_problem
from runmad_drake.problems.running import RunningSettings, build_running
from runmad_drake.solvers import FunctionSparseEvaluator, SolverOptions, add_sparse_constraint
from runmad_drake.solvers import solve as solve_program
from runmad_drake.solvers.elimination import ReducedNLP, collect_definitions
from runmad_drake.solvers.ipopt_mumps import AssembledNLP
from runmad_drake.solvers.sparse import registered_evaluator
from runmad_drake.transcription.collocation import (
    InputDefinitions,
    IntervalDynamicsEvaluator,
    StaticDynamicsEvaluator,
)

WARM_START = Path(__file__).parent / "data" / "straight_N10.npz"
FD_STEP = 1e-6
#: relative tolerance of a central difference of these smooth functions at step 1e-6
FD_REL_TOL = 1e-6
G_OVER_L = 9.81  # 1/s², pendulum of length 1 m


class PendulumInterval(FunctionSparseEvaluator):
    """Backward Euler of one interval, ``z = [q_i, v_i, q_{i+1}, v_{i+1}, u_{i+1}]``:
    rows ``[v_{i+1} − (q_{i+1} − q_i)/h, (v_{i+1} − v_i)/h − u_{i+1} + g/l sin q_{i+1}]``;
    row 0 defines ``v_{i+1}`` (rad/s)."""

    def __init__(self, T: float, N: int) -> None:
        h = T / N
        self.T, self.N = T, N

        def fun(z):
            q0, v0, q1, v1, u1 = z
            val = [v1 - (q1 - q0) / h, (v1 - v0) / h - u1 + G_OVER_L * np.sin(q1)]
            jac = [1 / h, -1 / h, 1.0, -1 / h, 1 / h, -1.0, G_OVER_L * np.cos(q1)]
            return np.array(val), np.array(jac)

        super().__init__(
            fun, 5, 2, np.array([0, 0, 0, 1, 1, 1, 1]), np.array([0, 2, 3, 1, 3, 4, 2])
        )

    def input_definitions(self) -> InputDefinitions:
        one = np.array([0])
        return InputDefinitions(one, one + 3, one + 2, one * 0, None, self.T, self.N)


def pendulum(N: int = 20, T: float = 3.0, v_limit: float = 2.5) -> MathematicalProgram:
    """Swing-up from hanging to upright at rest, min h Σu², |u| ≤ 8, |v| ≤ ``v_limit``."""
    prog = MathematicalProgram()
    q = prog.NewContinuousVariables(N + 1, "q")
    v = prog.NewContinuousVariables(N + 1, "v")
    u = prog.NewContinuousVariables(N + 1, "u")
    ev = PendulumInterval(T, N)
    for i in range(N):
        add_sparse_constraint(prog, ev, 0.0, 0.0, [q[i], v[i], q[i + 1], v[i + 1], u[i + 1]])
    prog.AddBoundingBoxConstraint(-8.0, 8.0, u)
    prog.AddBoundingBoxConstraint(-v_limit, v_limit, v)
    prog.AddBoundingBoxConstraint([0.0, 0.0], [0.0, 0.0], [q[0], v[0]])
    prog.AddBoundingBoxConstraint([np.pi, 0.0], [np.pi, 0.0], [q[N], v[N]])
    h = T / N
    prog.AddQuadraticCost(2 * h * np.eye(N), np.zeros(N), u[1:], is_convex=True)
    prog.SetInitialGuess(q, np.linspace(0, np.pi, N + 1))
    prog.SetInitialGuess(v, np.zeros(N + 1))
    prog.SetInitialGuess(u, np.zeros(N + 1))
    return prog


def chain_matrix(red: ReducedNLP, x: np.ndarray) -> sp.csr_matrix:
    """``∂x/∂z`` (nlp.n, red.n) from the definitions, written out entry by entry."""
    defs = collect_definitions(red.nlp)
    pos = {int(c): k for k, c in enumerate(red.kept)}
    rows, cols, vals = [], [], []
    for c in red.kept:
        rows.append(int(c)), cols.append(pos[int(c)]), vals.append(1.0)
    for j in range(defs["defined"].size):
        d, p, m, t = (int(defs[k][j]) for k in ("defined", "plus", "minus", "duration_index"))
        T = x[t] if t >= 0 else float(defs["duration"][j])
        N = float(defs["n_intervals"][j])
        rows += [d, d]
        cols += [pos[p], pos[m]]
        vals += [N / T, -N / T]
        if t >= 0:
            rows.append(d), cols.append(pos[t]), vals.append(-(x[p] - x[m]) * N / T**2)
    return sp.csr_matrix((vals, (rows, cols)), shape=(red.nlp.n, red.n))


def reference_rows(red: ReducedNLP, x: np.ndarray) -> tuple[np.ndarray, sp.csr_matrix]:
    """IPOPT's rows of the reduced problem and their Jacobian, by the second formula."""
    nlp = red.nlp
    g = nlp.evaluate(x)[2]
    jac = nlp.jacobian(x).tocsr()
    defs = collect_definitions(nlp)
    keep = np.setdiff1d(nlp.ipopt_rows, defs["rows"])
    bounded = np.isfinite(nlp.lbx[defs["defined"]]) | np.isfinite(nlp.ubx[defs["defined"]])
    sel = sp.csr_matrix(
        (np.ones(bounded.sum()), (np.arange(bounded.sum()), defs["defined"][bounded])),
        shape=(int(bounded.sum()), nlp.n),
    )
    J = sp.vstack([jac[keep], sel]) @ chain_matrix(red, x)
    return np.concatenate([g[keep], x[defs["defined"][bounded]]]), J.tocsr()


def check_against_references(
    red: ReducedNLP, z: np.ndarray, seed: int = 0, fd_rel_tol: float = FD_REL_TOL
) -> None:
    x = red.expand(z)
    f, grad, g, data = red.evaluate(z)
    g_ref, J_ref = reference_rows(red, x)
    np.testing.assert_allclose(g, g_ref, rtol=0, atol=1e-12)
    J = red.jacobian(z)
    assert abs(J - J_ref).max() <= 1e-10 * max(1.0, abs(J_ref).max())
    grad_ref = chain_matrix(red, x).T @ red.nlp.evaluate(x)[1]
    np.testing.assert_allclose(grad, grad_ref, rtol=1e-12, atol=1e-10)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        v = rng.standard_normal(red.n)
        fp, gp = red.evaluate_values(z + FD_STEP * v)
        fm, gm = red.evaluate_values(z - FD_STEP * v)
        dg, df = (gp - gm) / (2 * FD_STEP), (fp - fm) / (2 * FD_STEP)
        assert np.abs(J @ v - dg).max() <= fd_rel_tol * max(1.0, np.abs(dg).max())
        assert abs(grad @ v - df) <= fd_rel_tol * max(1.0, abs(df))


def test_pendulum_definitions_and_derivatives():
    N = 20
    nlp = AssembledNLP(pendulum(N))
    red = ReducedNLP(nlp)
    # v_1 .. v_{N-1}: v_N is fixed, so its row stays
    assert red.num_substituted == N - 1
    assert red.num_bound_rows == N - 1
    assert red.n == nlp.n - (N - 1)
    # N - 1 defining rows dropped, N - 1 bound rows added, in that order
    assert red.ipopt_m == nlp.ipopt_m
    np.testing.assert_array_equal(red.ipopt_lbg[-(N - 1) :], -2.5)
    np.testing.assert_array_equal(red.ipopt_ubg[-(N - 1) :], 2.5)
    z = red.reduce(np.random.default_rng(1).uniform(-1, 1, nlp.n))
    x = red.expand(z)
    g = nlp.evaluate_values(x)[1]
    assert np.all(g[collect_definitions(nlp)["rows"]] == 0.0)
    check_against_references(red, z)


@pytest.mark.parametrize("reference", ["ipopt-mumps", "ipopt"])
def test_pendulum_same_optimum_with_and_without(reference):
    """The substituted solve against the plain one of either IPOPT backend (Drake's
    IPOPT, with SPRAL, is an independent reference)."""
    opts = SolverOptions(tol=1e-9, constr_viol_tol=1e-9)
    ref = solve_program(pendulum(), solver=reference, options=opts)
    sub = solve_program(
        pendulum(), solver="ipopt-mumps", options=opts.replace(eliminate_velocities=True)
    )
    assert ref.success and sub.success, (ref.status, sub.status)
    assert sub.objective == pytest.approx(ref.objective, rel=1e-6)
    np.testing.assert_allclose(sub.x, ref.x, atol=1e-5)
    assert sub.constraint_violation <= 1e-8
    # the velocity bound is active at the optimum, so the bound rows matter
    assert np.max(np.abs(ref.x[21:42])) == pytest.approx(2.5, abs=1e-6)
    assert sub.details["substituted_variables"] == 19
    if reference == "ipopt-mumps":
        assert ref.details["substituted_variables"] == 0


class Defines(FunctionSparseEvaluator):
    """``z = [a, b, c]``, one row ``a − (b − c) / (1 / 2)`` that defines ``a``
    (``T = 1``, ``N = 2``)."""

    def __init__(self) -> None:
        def fun(z):
            return np.array([z[0] - 2.0 * (z[1] - z[2])]), np.array([1.0, -2.0, 2.0])

        super().__init__(fun, 3, 1, np.zeros(3, int), np.arange(3))

    def input_definitions(self) -> InputDefinitions:
        row, a, b, c = np.array([0]), np.array([0]), np.array([1]), np.array([2])
        return InputDefinitions(row, a, b, c, duration_input=None, duration=1.0, n_intervals=2)


def test_only_usable_definitions_are_substituted():
    """A definition is used only if its row is an equality = 0, its variable is free,
    defined once (the first definition wins, the second stays a row) and not an input of
    another definition."""
    prog = MathematicalProgram()
    v = prog.NewContinuousVariables(9, "v")
    ev = Defines()
    add_sparse_constraint(prog, ev, 0.0, 0.0, v[[0, 1, 2]])  # defines v0
    add_sparse_constraint(prog, ev, 0.0, 0.0, v[[0, 3, 4]])  # v0 again: stays a row
    add_sparse_constraint(prog, ev, -1.0, 1.0, v[[5, 1, 2]])  # not an equality
    add_sparse_constraint(prog, ev, 0.0, 0.0, v[[6, 7, 8]])  # would define v6, but ...
    add_sparse_constraint(prog, ev, 0.0, 0.0, v[[3, 6, 1]])  # ... v6 is an input of v3's
    nlp = AssembledNLP(prog)
    defs = collect_definitions(nlp)
    np.testing.assert_array_equal(defs["defined"], [0, 3])
    np.testing.assert_array_equal(defs["rows"], [0, 4])
    red = ReducedNLP(nlp)
    assert red.n == 7 and red.ipopt_m == 3 and red.num_bound_rows == 0
    z = red.reduce(np.random.default_rng(4).uniform(-1, 1, 9))
    x = red.expand(z)
    assert x[0] == (x[1] - x[2]) / 0.5 and x[3] == (x[6] - x[1]) / 0.5
    check_against_references(red, z)


def test_option_is_validated():
    with pytest.raises(ValueError, match="eliminate_velocities"):
        SolverOptions(eliminate_velocities="yes")


def test_midpoint_static_and_plain_evaluators_define_nothing(dynamics):
    ev = IntervalDynamicsEvaluator(dynamics, 10, scheme="midpoint")
    assert ev.input_definitions() is None
    assert not hasattr(StaticDynamicsEvaluator(dynamics), "input_definitions")
    # a program whose evaluators declare nothing is handed to IPOPT as it is
    prog = pendulum()
    for b in prog.generic_constraints():
        registered_evaluator(prog, b).input_definitions = lambda: None
    red = ReducedNLP(AssembledNLP(prog))
    assert red.num_substituted == 0 and red.n == prog.num_vars()
    be = IntervalDynamicsEvaluator(dynamics, 10).input_definitions()
    assert be is not None and be.rows.size == layout.N_DOF


@pytest.fixture(scope="module")
def straight_n10(model, dyn):
    return build_running(model, dyn, load_bundled("straight"), RunningSettings(n_intervals=10))


def test_running_rows_derivatives_and_bounds(straight_n10):
    nlp = AssembledNLP(straight_n10.prog)
    red = ReducedNLP(nlp)
    # the velocities of nodes 1..N, each with its |q̇| <= 30 bound as a row
    assert red.num_substituted == 10 * layout.N_DOF
    assert red.num_bound_rows == 10 * layout.N_DOF
    traj = straight_n10.traj
    qd = traj.var_index(traj.x[1:, layout.QDOT]).ravel()
    np.testing.assert_array_equal(np.sort(collect_definitions(nlp)["defined"]), np.sort(qd))
    x = initial_guess(straight_n10, JobSettings(), Result.load(WARM_START))
    # the solution satisfies its kinematic rows, so substituting keeps it
    np.testing.assert_allclose(red.expand(red.reduce(x)), x, rtol=0, atol=1e-5)
    rng = np.random.default_rng(2)
    z = red.reduce(x) + 1e-3 * rng.standard_normal(red.n)
    g = nlp.evaluate_values(red.expand(z))[1]
    assert np.all(g[collect_definitions(nlp)["rows"]] == 0.0)
    # A unit step in z moves the substituted velocities by up to N/T ≈ 14 times as much,
    # so the central difference's truncation error (∝ step²) is ~100x the program's own
    # (measured: 8e-6 relative at step 1e-6, against 1.5e-7 for the program): tolerance
    # 1e-4, and the error must shrink by step² (a derivative error would not).
    check_against_references(red, z, fd_rel_tol=1e-4)
    v = np.random.default_rng(3).standard_normal(red.n)
    J = red.jacobian(z)
    errors = []
    for step in (1e-5, 1e-6):
        dg = (red.evaluate_values(z + step * v)[1] - red.evaluate_values(z - step * v)[1]) / (
            2 * step
        )
        errors.append(np.abs(J @ v - dg).max())
    assert errors[1] < errors[0] / 30, errors


@pytest.mark.skipif(not WARM_START.is_file(), reason="warm start not generated")
def test_running_warm_start_converges_to_the_same_optimum(straight_n10):
    warm = Result.load(WARM_START)
    results = {}
    for on in (False, True):
        job = JobSettings(max_iter=1500, progress=False, options={"eliminate_velocities": on})
        result, sr = solve_problem(straight_n10, job, initial_result=warm)
        assert sr.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"), (on, sr.status)
        assert sr.constraint_violation <= 1e-5
        results[on] = (result, sr)
    (r0, s0), (r1, s1) = results[False], results[True]
    assert s1.details["substituted_variables"] == 10 * layout.N_DOF
    # both are optima of the same program from the same start, reached along different
    # iterates (measured: objectives 8.598 without, 8.625 with the substitution)
    assert s1.objective == pytest.approx(s0.objective, rel=1e-2)
    # the same gait: coordinates within 0.6° RMS (measured: one of the 363 differs by
    # 2.5°, a weakly determined foot coordinate)
    dq = r1.x[:, layout.Q] - r0.x[:, layout.Q]
    assert np.sqrt(np.mean(dq**2)) < 0.01 and np.abs(dq).max() < 0.1


def test_random_start_substitutes_in_the_warm_started_stage_only(model, dyn, monkeypatch):
    """A random start's soft stage keeps the velocities as variables (its guess's
    velocities are not difference quotients of its coordinates); the exact stage, warm
    started from it, substitutes them: read off the options each solve receives."""
    from runmad_drake import pipeline

    seen = []
    real_solve = pipeline.solve

    def spy(prog, solver, initial_guess=None, options=None, **kwargs):
        seen.append(options.eliminate_velocities)
        return real_solve(prog, solver, initial_guess, options.replace(max_iter=1), **kwargs)

    monkeypatch.setattr(pipeline, "solve", spy)
    problem = build_running(model, dyn, load_bundled("straight"), RunningSettings(n_intervals=3))
    job = JobSettings(
        progress=False,
        restart_when_stalled=False,
        random_attempts=1,
        options={"eliminate_velocities": True},
    )
    _, sr = solve_problem(problem, job)
    assert seen == [False, True]
    assert sr.details["soft_start"]["eliminate_velocities"] is False
    assert sr.details["substituted_variables"] == 3 * layout.N_DOF
