"""A tiny collocation problem (pendulum swing-up, backward Euler) on all backends.

Also checks the Jacobian nonzero count IPOPT reports against the count we declare.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.solvers import MathematicalProgram, SnoptSolver

from runmad_drake.solvers import (
    FunctionSparseEvaluator,
    SolverOptions,
    add_sparse_constraint,
    expected_ipopt_counts,
    solve,
)

G_OVER_L = 9.81  # 1/s^2, pendulum of length 1 m
HAS_SNOPT = SnoptSolver().available() and SnoptSolver().enabled()


def _dynamics_evaluator(h: float) -> FunctionSparseEvaluator:
    """Backward Euler residual of one interval.

    Inputs z = [q_i, v_i, q_{i+1}, v_{i+1}, u_{i+1}] (rad, rad/s, rad, rad/s, 1/s^2);
    outputs [(q_{i+1}-q_i)/h - v_{i+1}, (v_{i+1}-v_i)/h - u_{i+1} + g/l sin q_{i+1}] (rad/s,
    rad/s^2); 7 Jacobian nonzeros.
    """
    rows = np.array([0, 0, 0, 1, 1, 1, 1])
    cols = np.array([0, 2, 3, 1, 3, 4, 2])

    def fun(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q0, v0, q1, v1, u1 = z
        val = np.array([(q1 - q0) / h - v1, (v1 - v0) / h - u1 + G_OVER_L * np.sin(q1)])
        jac = np.array([-1 / h, 1 / h, -1.0, -1 / h, 1 / h, -1.0, G_OVER_L * np.cos(q1)])
        return val, jac

    return FunctionSparseEvaluator(fun, 5, 2, rows, cols)


def pendulum_program(
    N: int = 20, T: float = 3.0, registered: bool = True
) -> tuple[MathematicalProgram, int]:
    """Swing-up from hanging (q=0) to upright (q=pi) at rest, min h*sum(u^2), |u| <= 8.

    Returns (prog, declared nonzeros of the dynamics Jacobian = 7 N).  IPOPT removes the
    4 fixed boundary variables and their 6 Jacobian entries, so it reports 7 N - 6.
    """
    h = T / N
    prog = MathematicalProgram()
    q = prog.NewContinuousVariables(N + 1, "q")
    v = prog.NewContinuousVariables(N + 1, "v")
    u = prog.NewContinuousVariables(N + 1, "u")
    ev = _dynamics_evaluator(h)
    pattern = list(zip(ev.sparsity[0].tolist(), ev.sparsity[1].tolist(), strict=True))
    for i in range(N):
        z = [q[i], v[i], q[i + 1], v[i + 1], u[i + 1]]
        if registered:
            add_sparse_constraint(prog, ev, 0.0, 0.0, z, f"dyn{i}")
        else:  # plain Drake constraint with declared sparsity: AutoDiffXd path
            b = prog.AddConstraint(lambda zz: ev.value(zz), np.zeros(2), np.zeros(2), z, f"d{i}")
            b.evaluator().SetGradientSparsityPattern(pattern)
    prog.AddBoundingBoxConstraint(-8.0, 8.0, u)
    prog.AddBoundingBoxConstraint([0.0, 0.0], [0.0, 0.0], [q[0], v[0]])
    prog.AddBoundingBoxConstraint([np.pi, 0.0], [np.pi, 0.0], [q[N], v[N]])
    prog.AddQuadraticCost(2 * h * np.eye(N), np.zeros(N), u[1:], is_convex=True)
    prog.SetInitialGuess(q, np.linspace(0, np.pi, N + 1))
    prog.SetInitialGuess(v, np.zeros(N + 1))
    prog.SetInitialGuess(u, np.zeros(N + 1))
    return prog, 7 * N


OPTS = SolverOptions(tol=1e-8, constr_viol_tol=1e-8)


@pytest.fixture(scope="module")
def drake_reference():
    prog, nnz = pendulum_program()
    return prog, nnz, solve(prog, "ipopt", options=OPTS)


def _reported(r):
    rep = r.ipopt_report
    keys = ("n_variables", "n_eq", "n_ineq", "nnz_jac_eq", "nnz_jac_ineq")
    return {k: getattr(rep, k) for k in keys}


def test_expected_counts():
    prog, nnz = pendulum_program()
    c = expected_ipopt_counts(prog)
    assert c == {
        "n_variables": 59,
        "n_eq": 40,
        "n_ineq": 0,
        "nnz_jac_eq": nnz - 6,
        "nnz_jac_ineq": 0,
    }


def test_drake_ipopt_solves_and_reports_declared_nnz(drake_reference):
    prog, _, r = drake_reference
    assert r.success, r.summary()
    assert _reported(r) == expected_ipopt_counts(prog)
    assert r.constraint_violation < 1e-8


@pytest.mark.parametrize("registered", [True, False])
def test_ipopt_mumps_matches_drake_ipopt(drake_reference, registered):
    _, nnz, r_d = drake_reference
    prog, _ = pendulum_program(registered=registered)
    r = solve(prog, "ipopt-mumps", options=OPTS)
    assert r.success and r.status == "Solve_Succeeded", r.summary()
    assert _reported(r) == _reported(r_d) == expected_ipopt_counts(prog)
    assert r.details["jacobian_nnz"] == nnz
    assert r.details["block_kinds"]["sparse" if registered else "autodiff"] == 20
    np.testing.assert_allclose(r.x, r_d.x, atol=1e-5)
    assert abs(r.objective - r_d.objective) < 1e-6 * abs(r_d.objective)
    assert r.constraint_violation < 1e-8
    assert abs(r.iterations - r_d.iterations) <= max(3, r_d.iterations // 10)


def test_max_wall_time_returns_last_iterate():
    prog, _ = pendulum_program()
    r = solve(prog, "ipopt-mumps", options=SolverOptions(max_wall_time_s=1e-9))
    assert r.status == "Maximum_WallTime_Exceeded" and not r.success
    assert r.x.shape == (63,) and np.all(np.isfinite(r.x))
    r = solve(prog, "ipopt", options=SolverOptions(max_wall_time_s=1e-9))
    assert r.status == "Maximum_WallTime_Exceeded" and not r.success


@pytest.mark.skipif(not HAS_SNOPT, reason="SNOPT not available in this drake")
def test_snopt_collocation(drake_reference):
    _, _, r_d = drake_reference
    prog, _ = pendulum_program()
    r = solve(prog, "snopt", options=SolverOptions(tol=1e-8, constr_viol_tol=1e-9))
    assert r.success, r.summary()
    assert abs(r.objective - r_d.objective) < 1e-4 * abs(r_d.objective)
    assert r.constraint_violation < 1e-7
    r = solve(prog, "snopt", options=SolverOptions(max_wall_time_s=1e-9))
    assert r.status == "wall_time_exceeded"
