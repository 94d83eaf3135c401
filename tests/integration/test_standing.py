"""Standing (the paper's first problem): transcription checks and a real solve from a
random initial guess (the CI's end-to-end solve)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from runmad_drake import constants, layout
from runmad_drake.analysis.checks import physical_checks
from runmad_drake.pipeline import JobSettings, solve_problem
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
    # both feet carry load on heel and toes (flat feet) -- unless no attempt of the
    # multi-start stood flat on this machine; then it kept the best converged attempt
    split = checks["load_split_bw"]
    attempts = sr.details["random_attempts"]
    if any(a["accepted"] for a in attempts):
        for body in ("calcn_r", "calcn_l", "toes_r", "toes_l"):
            assert split[body] >= 0.02, (body, split)
    else:
        converged = [a for a in attempts if a["success"]]
        assert converged, attempts  # (sr.success above: at least the kept one converged)
        assert sr.objective == pytest.approx(min(a["objective"] for a in converged))
    assert abs(sum(split.values()) - 1.0) < 0.005
    np.testing.assert_allclose(x[layout.QDOT], 0.0)
    assert constants.BODY_WEIGHT > 0


def test_flat_feet_check_agrees_with_the_load_split(model, dyn, problem):
    """The per-body loads add up to the total vertical GRF of the export path
    (``ground_reactions``, an independent sum over the contact points);
    ``stands_on_flat_feet`` compares them with 2 % BW; a pose lifted 5 cm off the ground
    (no load anywhere) does not stand flat."""
    from runmad_drake.analysis.loads import ground_reactions
    from runmad_drake.problems.standing import FLAT_FOOT_MIN_LOAD_BW, stands_on_flat_feet

    result, sr = solve_problem(problem, JobSettings(seed=DEFAULT_SEED, progress=False))
    split = physical_checks(result, model, dyn)["load_split_bw"]
    x = result.x[0]
    total = ground_reactions(model, x[None]).grf_bw[0, [1, 4]]
    assert sum(split.values()) == pytest.approx(total.sum(), rel=1e-9)
    assert split["calcn_r"] + split["toes_r"] == pytest.approx(total[0], rel=1e-9)
    assert split["calcn_l"] + split["toes_l"] == pytest.approx(total[1], rel=1e-9)
    assert stands_on_flat_feet(problem, result) == (min(split.values()) >= FLAT_FOOT_MIN_LOAD_BW)
    x = result.x.copy()
    x[0, model.dof_names.index("pelvis_ty")] += 0.05
    lifted = dataclasses.replace(result, x=x)
    loads = physical_checks(lifted, model, dyn)["load_split_bw"]
    assert max(loads.values()) < FLAT_FOOT_MIN_LOAD_BW, loads
    assert not stands_on_flat_feet(problem, lifted)


def test_random_attempts_keep_the_best_and_count_every_attempt(problem):
    """Three random starts capped at 40 iterations (none converges): the kept one has the
    smallest violation, the reported iterations are all 120, the seeds are recorded."""
    job = JobSettings(seed=3, max_iter=40, random_attempts=3, progress=False)
    with pytest.warns(UserWarning, match="none of 3 random starts"):
        result, sr = solve_problem(problem, job)
    attempts = sr.details["random_attempts"]
    assert [a["seed"] for a in attempts] == [3, 4, 5]
    assert sr.iterations == sum(a["iterations"] for a in attempts) == 120
    assert not any(a["accepted"] for a in attempts)
    best = min(attempts, key=lambda a: a["constraint_violation"])
    assert sr.details["seed"] == best["seed"]
    assert sr.constraint_violation == pytest.approx(best["constraint_violation"])
    assert result.problem["random_start"]["seed"] == best["seed"]


def test_random_attempts_say_why_they_try_the_next_seed(problem, caplog):
    """Each rejected attempt but the last names its seed, why it was not kept, and the next
    seed, in the ``runmad_drake`` log (two starts capped at 20 iterations: neither
    converges)."""
    import logging

    job = JobSettings(seed=3, max_iter=20, random_attempts=2, progress=False)
    with caplog.at_level(logging.INFO, logger="runmad_drake"):
        with pytest.warns(UserWarning, match="none of 2 random starts"):
            solve_problem(problem, job)
    lines = [r.getMessage() for r in caplog.records if "random start from" in r.getMessage()]
    assert len(lines) == 1
    assert "seed 3: Maximum_Iterations_Exceeded, but did not converge" in lines[0]
    assert lines[0].endswith("trying seed 4 (start 2 of 2)")


def test_choose_attempt_prefers_accepted_then_converged_then_feasible():
    from runmad_drake.pipeline import choose_attempt

    def o(success, accepted, objective, violation):
        return {
            "success": success,
            "accepted": accepted,
            "objective": objective,
            "constraint_violation": violation,
        }

    assert choose_attempt([o(True, False, 1e-4, 0), o(True, True, 5e-3, 0)]) == 1
    assert (
        choose_attempt([o(True, False, 3e-3, 0), o(False, False, 1e-9, 0), o(True, False, 5e-4, 0)])
        == 2
    )
    assert choose_attempt([o(False, False, 1.0, 1e-2), o(False, False, 2.0, 1e-5)]) == 1


@pytest.mark.parametrize("bad", [0, -1, 2.5, True, "many"])
def test_random_attempts_must_be_a_positive_integer(problem, bad):
    with pytest.raises(ValueError, match="random_attempts"):
        solve_problem(problem, JobSettings(random_attempts=bad, progress=False))
