"""Standing (the paper's first problem): transcription checks and a real solve from a
random initial guess (the CI's end-to-end solve)."""

from __future__ import annotations

import numpy as np
import pytest

from runmad_drake import constants
from runmad_drake.dynamics import layout
from runmad_drake.pipeline import JobSettings, physical_checks, solve_problem
from runmad_drake.problems.standing import DEFAULT_SEED, build_standing
from runmad_drake.solvers import SolverOptions, solve
from runmad_drake.solvers.result import parse_ipopt_output
from runmad_drake.transcription.initial_guess import random_guess, variable_bounds


@pytest.fixture(scope="module")
def problem(model, dyn):
    return build_standing(model, dyn)


def expected_equality_nonzeros(prog) -> int:
    """Nonzeros IPOPT should see in the equality Jacobian: every declared entry of every
    equality constraint whose variable is not fixed by its bounds (IPOPT removes fixed
    variables)."""
    lo, hi = variable_bounds(prog)
    free = lo < hi
    total = 0
    for b in prog.generic_constraints():
        ev = b.evaluator()
        assert np.array_equal(ev.lower_bound(), ev.upper_bound())
        idx = np.asarray(prog.FindDecisionVariableIndices(b.variables()))
        cols = np.array([c for _, c in ev.gradient_sparsity_pattern()], dtype=np.int64)
        total += int(np.sum(free[idx[cols]]))
    for b in prog.linear_equality_constraints():
        idx = np.asarray(prog.FindDecisionVariableIndices(b.variables()))
        _, cols = np.nonzero(b.evaluator().GetDenseA())
        total += int(np.sum(free[idx[cols]]))
    return total


@pytest.mark.parametrize("solver", ["ipopt-mumps", "ipopt"])
def test_ipopt_sees_the_declared_jacobian_nonzeros(problem, solver):
    prog = problem.prog
    z0 = random_guess(prog, seed=1)
    res = solve(prog, solver, initial_guess=z0, options=SolverOptions(max_iter=1))
    report = res.ipopt_report
    assert report is not None and report.nnz_jac_eq is not None
    assert report.nnz_jac_eq == expected_equality_nonzeros(prog)
    assert report.nnz_jac_eq == parse_ipopt_output(res.log).nnz_jac_eq


def test_ipopt_sees_the_collocation_nonzeros(model, dyn):
    """The same for a 3-interval running collocation (dynamics bindings, periodicity)."""
    from runmad_drake.data.tracking import load_bundled
    from runmad_drake.problems.running import RunningSettings, build_running

    pb = build_running(model, dyn, load_bundled("straight"), RunningSettings(n_intervals=3))
    prog = pb.prog
    res = solve(
        prog, "ipopt-mumps", initial_guess=random_guess(prog, 1), options=SolverOptions(max_iter=1)
    )
    assert res.ipopt_report.nnz_jac_eq == expected_equality_nonzeros(prog)
    # per interval: the residual's pattern chained through backward Euler and dT
    ev = pb.traj.interval_evaluator
    assert ev.nnz == len(set(zip(*ev.sparsity, strict=True)))


def test_standing_from_random_guess(model, dyn, problem):
    """IPOPT+MUMPS solves standing from the default random guess; the physics holds."""
    result, sr = solve_problem(problem, JobSettings(seed=DEFAULT_SEED, progress=False))
    assert sr.success, sr.status
    assert sr.constraint_violation <= 1e-6
    x = result.x[0]
    z = np.concatenate([x[problem.traj.interval_evaluator.kept_states], result.u[0]])
    assert np.abs(problem.traj.interval_evaluator.value(z)).max() <= 1e-6
    checks = physical_checks(result, model, dyn)
    assert abs(checks["vertical_grf_bw"] - 1.0) <= 0.005
    # upright: pelvis well above the ground, trunk and pelvis nearly vertical
    assert 0.85 <= checks["pelvis_height_m"] <= 1.05
    q = x[layout.Q]
    for name in ("pelvis_obliquity", "pelvis_tilt", "lumbar_extension", "lumbar_bending"):
        assert abs(np.rad2deg(q[model.dof_names.index(name)])) <= 30.0, name
    # both feet carry load on heel and toes (flat feet)
    split = checks["load_split_bw"]
    for body in ("calcn_r", "calcn_l", "toes_r", "toes_l"):
        assert split[body] >= 0.02, (body, split)
    assert abs(sum(split.values()) - 1.0) < 0.005
    np.testing.assert_allclose(x[layout.QDOT], 0.0)
    assert constants.BODY_WEIGHT > 0
