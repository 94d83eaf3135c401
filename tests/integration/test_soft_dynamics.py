"""Soft multibody dynamics (the first stage of random starts): the penalty's value against
the residual computed directly, its gradient against central differences (step 1e-6),
the relaxed bounds, and the two-stage solve in the pipeline."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers import assert_gradient_matches_central_differences

from runmad_drake import layout
from runmad_drake.data.tracking import load_bundled
from runmad_drake.dynamics.residual import ROW_ACT, ROW_MB
from runmad_drake.pipeline import JobSettings, solve_problem
from runmad_drake.problems.running import RunningSettings, build_running
from runmad_drake.solvers.sparse import registered_evaluator
from runmad_drake.transcription.soft_dynamics import (
    BAND_PENALTY_WEIGHT,
    SOFT_ROWS,
    MultibodyPenalty,
    OutsideBandPenalty,
    soften_multibody_rows,
)


def _dynamics_bindings(problem):
    return [
        b
        for b in problem.prog.GetAllConstraints()
        if b.evaluator().get_description().startswith("dynamics[")
    ]


def test_penalty_value_and_gradient(model, dynamics):
    problem = build_running(model, dynamics, load_bundled("straight"), RunningSettings(3))
    z_all = problem.data_guess(problem)
    b = _dynamics_bindings(problem)[1]
    ev = registered_evaluator(problem.prog, b)
    z = z_all[problem.prog.FindDecisionVariableIndices(b.variables())]
    pen = MultibodyPenalty(ev, 0.7)
    # value: 0.7 Σ f_mb² from the residual evaluated directly by the dynamics
    x, xdot, u, _, _ = ev.split(z)
    f = dynamics.residual(x, xdot, u)[0, ROW_MB + 6 : ROW_ACT]
    assert f @ f > 1e-6
    np.testing.assert_allclose(pen.value(z)[0], 0.7 * f @ f, rtol=1e-12)
    val, grad = pen.value_and_jacobian(z)
    np.testing.assert_allclose(val[0], 0.7 * f @ f, rtol=1e-12)
    rng = np.random.default_rng(0)
    assert_gradient_matches_central_differences(
        pen.value, grad, z, rng.choice(z.size, 40, replace=False)
    )
    with pytest.raises(ValueError, match="scale"):
        MultibodyPenalty(ev, 0.0)


def test_soften_frees_only_the_multibody_rows(model, dynamics):
    problem = build_running(model, dynamics, load_bundled("straight"), RunningSettings(3))
    n_costs = len(problem.prog.GetAllCosts())
    soften_multibody_rows(problem, 10.0)
    assert len(problem.prog.GetAllCosts()) == n_costs + 3
    assert len(problem.costs["multibody_penalty"]) == 3
    for b in _dynamics_bindings(problem):
        lb, ub = b.evaluator().lower_bound(), b.evaluator().upper_bound()
        assert np.all(np.isinf(lb[ROW_MB + 6 : ROW_ACT]))
        assert np.all(np.isinf(ub[ROW_MB + 6 : ROW_ACT]))
        # the pelvis rows (whole-body momentum balance) and all other rows stay exact
        np.testing.assert_array_equal(lb[: ROW_MB + 6], 0.0)
        np.testing.assert_array_equal(ub[: ROW_MB + 6], 0.0)
        np.testing.assert_array_equal(ub[ROW_ACT:], 0.0)
    # the penalty term of the objective split equals weight / N Σ_intervals Σ_rows f²
    z = problem.data_guess(problem)
    expected = 0.0
    for b in _dynamics_bindings(problem):
        zb = z[problem.prog.FindDecisionVariableIndices(b.variables())]
        f = b.evaluator().Eval(zb)[SOFT_ROWS]
        expected += 10.0 / 3 * float(f @ f)
    np.testing.assert_allclose(problem.objective_terms(z)["multibody_penalty"], expected)
    with pytest.raises(ValueError, match="weight"):
        soften_multibody_rows(problem, -1.0)
    with pytest.raises(ValueError, match="rows"):
        soften_multibody_rows(problem, 1.0, rows="pelvis")


def test_soften_all_rows(model, dynamics):
    problem = build_running(model, dynamics, load_bundled("straight"), RunningSettings(2))
    soften_multibody_rows(problem, 5.0, rows="all")
    z = problem.data_guess(problem)
    expected = 0.0
    for b in _dynamics_bindings(problem):
        assert np.all(np.isinf(b.evaluator().lower_bound()[ROW_MB:ROW_ACT]))
        zb = z[problem.prog.FindDecisionVariableIndices(b.variables())]
        f = b.evaluator().Eval(zb)[ROW_MB:ROW_ACT]
        expected += 5.0 / 2 * float(f @ f)
    np.testing.assert_allclose(problem.objective_terms(z)["multibody_penalty"], expected)


def test_soft_stage_penalises_the_impulse_band(model, dynamics):
    """The band constrains the exact problem only: softening replaces it by
    ``100 · d(mean vertical GRF, [0.98, 1.02])²``, whose value is checked against the
    mean recomputed node by node with ``dynamics.grf`` and whose gradient against central
    differences (step 1e-6); nothing else but the softened rows changes."""

    def descriptions(problem):
        return [b.evaluator().get_description() for b in problem.prog.GetAllConstraints()]

    settings = RunningSettings(3, vertical_impulse_band=(0.98, 1.02), foot_impulse_band=(0.4, 0.6))
    problem = build_running(model, dynamics, load_bundled("straight"), settings)
    bands = ("vertical_impulse_band", "vertical_impulse_band_r", "vertical_impulse_band_l")
    before = descriptions(problem)
    assert all(before.count(b) == 1 for b in bands)
    costs_before = len(problem.prog.GetAllCosts())
    soften_multibody_rows(problem, 10.0)
    after = descriptions(problem)
    assert not set(bands) & set(after)
    assert sorted(after) == sorted(d for d in before if d not in bands)
    # 3 interval penalties + 3 band penalties added, nothing else
    assert len(problem.prog.GetAllCosts()) == costs_before + 3 + 3
    assert all(len(problem.costs[b]) == 1 for b in bands)
    (cost,) = problem.costs["vertical_impulse_band"]
    assert BAND_PENALTY_WEIGHT == 100.0
    z = problem.data_guess(problem)
    nq = layout.N_DOF
    X = z[problem.traj.var_index(problem.traj.x)]
    X[:, model.dof_names.index("pelvis_ty")] -= 0.03  # lower the guess: some contact
    z[problem.traj.var_index(problem.traj.x)] = X
    mean = np.mean([dynamics.grf(x[:nq], x[nq : 2 * nq])[[1, 4]].sum() for x in X[:3]])
    assert 0.0 < mean < 0.5  # outside the band: a nonzero penalty and gradient
    value = problem.objective_terms(z)["vertical_impulse_band"]
    np.testing.assert_allclose(value, 100.0 * (0.98 - mean) ** 2, rtol=1e-10)
    ev = registered_evaluator(problem.prog, cost)
    zc = z[problem.prog.FindDecisionVariableIndices(cost.variables())]
    _, grad = ev.value_and_jacobian(zc)
    rng = np.random.default_rng(1)
    assert_gradient_matches_central_differences(
        ev.value, grad, zc, rng.choice(zc.size, 20, replace=False)
    )
    assert np.abs(grad).max() > 1e-6


def test_outside_band_penalty_of_a_linear_row():
    """``g(z) = a·z``: zero inside the band, ``w (g − bound)²`` outside, gradient
    ``2 w (g − bound) a`` (analytic)."""
    from runmad_drake.solvers.sparse import FunctionSparseEvaluator

    a = np.array([1.0, -2.0, 0.5])
    # the Jacobian's columns in another order than the inputs: the scatter must follow them
    cols = [2, 0, 1]
    row = FunctionSparseEvaluator(lambda z: (np.array([a @ z]), a[cols]), 3, 1, [0] * 3, cols)
    pen = OutsideBandPenalty(row, 0.5, 1.5, 7.0)
    for z, bound in (
        (np.array([1.0, 0.0, 0.0]), None),  # g = 1: inside
        (np.array([0.0, 0.5, 0.0]), 0.5),  # g = -1: below
        (np.array([3.0, 0.0, 2.0]), 1.5),  # g = 4: above
    ):
        g = a @ z
        val, grad = pen.value_and_jacobian(z)
        expected = 0.0 if bound is None else 7.0 * (g - bound) ** 2
        np.testing.assert_allclose(val[0], expected, rtol=1e-14)
        np.testing.assert_allclose(pen.value(z)[0], expected, rtol=1e-14)
        slope = 0.0 if bound is None else 2 * 7.0 * (g - bound)
        np.testing.assert_allclose(grad, slope * a, rtol=1e-14)
    with pytest.raises(ValueError, match="weight"):
        OutsideBandPenalty(row, 0.9, 1.1, 0.0)
    with pytest.raises(ValueError, match="lower <= upper"):
        OutsideBandPenalty(row, 1.1, 0.9, 1.0)


def test_random_start_solves_the_soft_problem_first(model, dynamics):
    problem = build_running(model, dynamics, load_bundled("straight"), RunningSettings(3))
    job = JobSettings(
        seed=2, max_iter=4, soft_start_max_iter=3, progress=False, restart_when_stalled=False,
        random_attempts=1, options={"print_timing_statistics": True},
    )  # fmt: skip
    result, sr = solve_problem(problem, job)
    first = sr.details["soft_start"]
    assert first["weight"] == 100.0 and first["iterations"] == 3  # straight running's own
    assert sr.iterations == 3 + 4
    assert result.n_nodes == 4
    # switched off: one stage from the same random guess
    _, sr_off = solve_problem(
        problem,
        JobSettings(
            seed=2,
            max_iter=4,
            soft_start_weight=None,
            progress=False,
            restart_when_stalled=False,
            random_attempts=1,
        ),
    )
    assert "soft_start" not in (sr_off.details or {}) and sr_off.iterations == 4
    # the staged solve's counters cover both stages: more evaluations than one stage of
    # the same length (sr_off), and IPOPT's iteration timing summed over both
    n_off = sr_off.details["num_evaluations"]
    assert sr.details["num_evaluations"] > n_off + 2
    timing = sr.ipopt_report.timing
    assert timing and timing["OverallAlgorithm"] >= timing["StdAugSystemSolverMultiSolve"]


def test_add_earlier_stage_sums_counters_and_timing():
    """Hand-made stage records: sums of iterations, time, evaluation counters and IPOPT
    timing; the earlier stage's own stage records are kept; other details are not summed."""
    from runmad_drake.pipeline import add_earlier_stage
    from runmad_drake.solvers.result import IpoptReport, IterationRecord, SolveResult

    def record(iters, wall, ev, timing, **details):
        hist = [IterationRecord(k, 1.0, 0.0, 0.0, 0.0, False) for k in range(iters)]
        return SolveResult(
            x=np.zeros(1), success=True, status="s", iterations=iters, wall_time_s=wall,
            objective=0.0, constraint_violation=0.0, history=hist, solver="ipopt-mumps",
            options=None, solver_options={}, ipopt_report=IpoptReport(timing=timing),
            details={"eval_time_s": ev, "setup_s": 1.0, **details},
        )  # fmt: skip

    first = record(3, 2.0, 0.5, {"OverallAlgorithm": 2.0, "A": 1.0}, coarse={"iterations": 9})
    last = record(4, 5.0, 1.5, {"OverallAlgorithm": 5.0, "B": 2.0})
    add_earlier_stage(last, first)
    assert (last.iterations, last.wall_time_s, len(last.history)) == (7, 7.0, 7)
    assert last.details["eval_time_s"] == 2.0 and last.details["setup_s"] == 1.0
    assert last.details["coarse"] == {"iterations": 9}
    assert last.ipopt_report.timing == {"OverallAlgorithm": 7.0, "A": 1.0, "B": 2.0}


def test_first_stages_stop_at_the_acceptable_level_and_user_options_win():
    from runmad_drake.pipeline.settings import FIRST_STAGE_IPOPT_OPTIONS
    from runmad_drake.pipeline.stages import _first_stage

    job = JobSettings(options={"acceptable_iter": 3, "extra": {"mu_init": 0.5}})
    first = _first_stage(job).options
    assert first["acceptable_iter"] == 3  # the user's
    assert first["acceptable_tol"] == FIRST_STAGE_IPOPT_OPTIONS["acceptable_tol"]
    assert first["extra"] == {"acceptable_obj_change_tol": 1e-5, "mu_init": 0.5}
    assert job.options == {"acceptable_iter": 3, "extra": {"mu_init": 0.5}}  # not mutated
    assert _first_stage(JobSettings(first_stage_options={})).options == {}
    assert _first_stage(JobSettings(solver="snopt")).options == {}


def test_soft_start_recipe_is_the_problems_own_unless_given(model, dynamics):
    """``"auto"`` takes the problem's recipe (straight running: weight 100 on the joint
    rows, 400 iterations, adaptive barrier; curved running: weight 10 on all rows, 1100
    iterations, monotone barrier); explicit values win; None is off; bad values name the
    field."""
    from runmad_drake.pipeline import soft_start_recipe
    from runmad_drake.problems import running
    from runmad_drake.problems.curved import CurvedSettings, build_curved

    straight = build_running(model, dynamics, load_bundled("straight"), RunningSettings(4))
    curved = build_curved(model, dynamics, None, CurvedSettings(n_intervals=4, clearance=False))
    assert soft_start_recipe(straight, JobSettings()) == (100.0, "joints", 400, 4, "adaptive")
    # curved running: half of N
    assert soft_start_recipe(curved, JobSettings()) == (10.0, "all", 1100, 2, "monotone")
    assert running.SOFT_START_MAX_ITER == 400
    given = JobSettings(soft_start_weight=3.0, soft_start_rows="joints", soft_start_max_iter=7,
                        soft_start_nodes=3, soft_start_mu_strategy="adaptive")  # fmt: skip
    assert soft_start_recipe(curved, given) == (3.0, "joints", 7, 3, "adaptive")
    monotone = JobSettings(soft_start_mu_strategy="monotone")
    assert soft_start_recipe(straight, monotone).mu_strategy == "monotone"
    assert soft_start_recipe(curved, JobSettings(soft_start_nodes=None)).n_intervals == 4
    assert soft_start_recipe(straight, JobSettings(soft_start_weight=None))[0] is None
    for bad, field in (
        (JobSettings(soft_start_weight=0.0), "soft_start_weight"),
        (JobSettings(soft_start_weight="heavy"), "soft_start_weight"),
        (JobSettings(soft_start_rows="pelvis"), "soft_start_rows"),
        (JobSettings(soft_start_max_iter=0), "soft_start_max_iter"),
        (JobSettings(soft_start_max_iter=2.5), "soft_start_max_iter"),
        (JobSettings(soft_start_max_iter="long"), "soft_start_max_iter"),
        (JobSettings(soft_start_nodes=1), "soft_start_nodes"),
        (JobSettings(soft_start_nodes=2.5), "soft_start_nodes"),
        (JobSettings(soft_start_mu_strategy="probing"), "soft_start_mu_strategy"),
        (JobSettings(soft_start_mu_strategy=None), "soft_start_mu_strategy"),
    ):
        with pytest.raises(ValueError, match=field):
            soft_start_recipe(straight, bad)
    # the recipe reaches the first stage: a 2-iteration soft stage of curved running
    _, sr = solve_problem(
        curved,
        JobSettings(seed=1, max_iter=3, soft_start_max_iter=2, progress=False,
                    restart_when_stalled=False, random_attempts=1),
    )  # fmt: skip
    assert sr.details["soft_start"]["weight"] == 10.0
    assert sr.details["soft_start"]["rows"] == "all"
    assert sr.details["soft_start"]["iterations"] == 2
    assert sr.details["soft_start"]["n_intervals"] == 2  # curved running: half of N = 4
    assert sr.details["soft_start"]["mu_strategy"] == "monotone"


def test_soft_stage_at_another_n(model, dynamics):
    """``soft_start_nodes``: the soft stage runs at that N, the exact problem at its own
    N starts from it (resampled); bad values name the field."""
    problem = build_running(model, dynamics, load_bundled("straight"), RunningSettings(4))
    job = JobSettings(seed=1, max_iter=3, soft_start_max_iter=2, soft_start_nodes=2,
                      progress=False, restart_when_stalled=False, random_attempts=1)  # fmt: skip
    result, sr = solve_problem(problem, job)
    assert sr.details["soft_start"]["n_intervals"] == 2
    assert sr.details["soft_start"]["iterations"] == 2 and sr.iterations == 2 + 3
    assert result.x.shape[0] == 5  # the exact problem's N + 1 nodes
    for bad in (1, 2.5, "25"):
        with pytest.raises(ValueError, match="soft_start_nodes"):
            solve_problem(problem, replace(job, soft_start_nodes=bad))


def test_the_soft_stage_is_not_restarted_at_its_limit(model, dynamics, monkeypatch):
    """The soft stage's iteration limit is deliberate: its settings never restart a
    stalled solve (the job's restart applies to the exact stage only)."""
    from runmad_drake.pipeline import stages as pipeline

    seen = {}

    def capture(problem, first_problem, first_settings, settings, *rest):
        seen["first"], seen["rest"] = first_settings, settings
        raise StopIteration

    monkeypatch.setattr(pipeline, "_two_stages", capture)
    problem = build_running(model, dynamics, load_bundled("straight"), RunningSettings(3))
    with pytest.raises(StopIteration):
        solve_problem(
            problem, JobSettings(progress=False, restart_when_stalled=True, random_attempts=1)
        )
    assert seen["first"].restart_when_stalled is False
    assert seen["first"].max_iter == problem.soft_start_max_iter == 400
    assert seen["rest"].restart_when_stalled is True


def test_coarse_stage_runs_its_soft_stage_at_the_coarse_n(model, dynamics, monkeypatch):
    """With ``coarse_nodes``, the problem's node fraction does not compound: the coarse
    problem's soft stage runs at the coarse N (``soft_start_nodes=None``) unless a count
    is given."""
    from runmad_drake.pipeline import stages as pipeline
    from runmad_drake.problems.curved import CurvedSettings, build_curved

    seen = []

    def capture(problem, first_problem, first_settings, settings, *rest):
        seen.append((first_problem.traj.n_intervals, first_settings.soft_start_nodes))
        raise StopIteration

    monkeypatch.setattr(pipeline, "_two_stages", capture)
    curved = build_curved(model, dynamics, None, CurvedSettings(n_intervals=6, clearance=False))
    for given, expected in ((pipeline.AUTO, None), (3, 3)):
        with pytest.raises(StopIteration):
            solve_problem(curved, JobSettings(progress=False, coarse_nodes=4,
                                              soft_start_nodes=given))  # fmt: skip
        assert seen[-1] == (4, expected)


def test_the_soft_stage_gets_the_recipes_barrier_update(
    model, dynamics, monkeypatch, standing_like
):
    """Straight running's soft stage hands IPOPT ``mu_strategy = "adaptive"`` (read off
    the option dictionary IPOPT receives), its exact stage the job's options (IPOPT's
    monotone default). A ``mu_strategy`` the user gives (field or ``extra``, in
    ``options`` or ``first_stage_options``) is what the soft stage gets and records; an
    explicit ``soft_start_mu_strategy`` beats it; a start from a static result gets the
    recipe's too (curved running's recipe: monotone); SNOPT gets none."""
    from runmad_drake.pipeline import stages as pipeline

    seen = {}

    def capture(problem, first_problem, first_settings, settings, initial, knee, label, info):
        seen["first"], seen["rest"], seen["info"] = first_settings, settings, info
        raise StopIteration

    monkeypatch.setattr(pipeline, "_two_stages", capture)
    problem = build_running(model, dynamics, load_bundled("straight"), RunningSettings(3))

    def stages(job, initial=None, solved=problem):
        """(soft stage's IPOPT mu_strategy, exact stage's, recorded) for ``job``."""
        with pytest.raises(StopIteration):
            solve_problem(solved, job, initial_result=initial)

        def ipopt(settings):
            opts = pipeline.SolverOptions(**settings.options).ipopt_options("ipopt-mumps")
            return opts["mu_strategy"]

        return ipopt(seen["first"]), ipopt(seen["rest"]), seen["info"].get("mu_strategy")

    job = JobSettings(progress=False)
    assert stages(job) == ("adaptive", "monotone", "adaptive")
    for user in (
        {"options": {"mu_strategy": "monotone"}},
        {"options": {"extra": {"mu_strategy": "monotone"}}},
        {"first_stage_options": {"mu_strategy": "monotone"}},
        {"first_stage_options": {"extra": {"mu_strategy": "monotone"}}},
    ):
        assert stages(replace(job, **user))[::2] == ("monotone", "monotone"), user
    # extra is what IPOPT receives, so it is what the stage records
    both = {"mu_strategy": "adaptive", "extra": {"mu_strategy": "monotone"}}
    assert stages(replace(job, options=both)) == ("monotone", "monotone", "monotone")
    explicit = replace(job, soft_start_mu_strategy="adaptive", options={"mu_strategy": "monotone"})
    assert stages(explicit) == ("adaptive", "monotone", "adaptive")
    assert stages(job, standing_like) == ("adaptive", "monotone", "adaptive")
    user = replace(job, first_stage_options={"mu_strategy": "monotone"})
    assert stages(user, standing_like)[::2] == ("monotone", "monotone")
    from runmad_drake.problems.curved import CurvedSettings, build_curved

    curved = build_curved(model, dynamics, None, CurvedSettings(n_intervals=4, clearance=False))
    assert stages(job, standing_like, curved)[::2] == ("monotone", "monotone")
    with pytest.raises(StopIteration):
        solve_problem(problem, JobSettings(solver="snopt", progress=False))
    assert "mu_strategy" not in seen["info"]
    assert "mu_strategy" not in (seen["first"].options.get("extra") or {})


def test_curved_running_keeps_mumps_matching_in_its_soft_stage_only(model, dynamics, monkeypatch):
    """Curved running's exact problem is solved without MUMPS's matching
    (``mumps_permuting_scaling = 0``, its ``solver_defaults``), its soft stage with IPOPT's
    default 7 (``Problem.soft_start_solver_options``): read off the option dictionary each
    IPOPT call receives, and recorded with the soft stage. A job's own option wins in
    both stages, its first-stage option in the soft stage."""
    from runmad_drake.pipeline import stages as pipeline
    from runmad_drake.problems.curved import CurvedSettings, build_curved

    seen = []
    real_solve = pipeline.solve

    def spy(prog, solver, initial_guess=None, options=None, **kwargs):
        seen.append(options.ipopt_options("ipopt-mumps")["mumps_permuting_scaling"])
        return real_solve(prog, solver, initial_guess, options.replace(max_iter=1), **kwargs)

    monkeypatch.setattr(pipeline, "solve", spy)
    curved = build_curved(model, dynamics, None, CurvedSettings(n_intervals=4, clearance=False))
    job = JobSettings(progress=False, restart_when_stalled=False, random_attempts=1)
    _, sr = solve_problem(curved, job)
    assert seen == [7, 0]
    assert sr.details["soft_start"]["solver_options"] == {"mumps_permuting_scaling": 7}
    seen.clear()
    _, sr = solve_problem(curved, replace(job, options={"mumps_permuting_scaling": 3}))
    assert seen == [3, 3]
    assert sr.details["soft_start"]["solver_options"] == {"mumps_permuting_scaling": 3}
    seen.clear()  # so do the job's first-stage options, in the soft stage
    first = {**job.first_stage_options, "mumps_permuting_scaling": 5}
    solve_problem(curved, replace(job, first_stage_options=first))
    assert seen == [5, 0]
    # straight running has no soft-stage options of its own
    straight = build_running(model, dynamics, load_bundled("straight"), RunningSettings(3))
    assert straight.soft_start_solver_options == {}
    # the recipe's own fields cannot be set there; the error names the field
    for key in ("max_iter", "mu_strategy", "extra"):
        bad = replace(curved, soft_start_solver_options={key: 1})
        with pytest.raises(ValueError, match="soft_start_solver_options"):
            solve_problem(bad, job)


def test_a_stop_signal_between_two_stages_ends_the_study_with_its_iterate(model, dynamics):
    """A stop signal that comes while no solve runs (here: set during the soft stage, which
    notices nothing, as one between the stages would) stops the exact stage at its first
    iteration: the study ends "interrupted" with the soft stage's solution as its iterate,
    and the next study starts clean."""
    from runmad_drake.solvers import monitor

    problem = build_running(model, dynamics, load_bundled("straight"), RunningSettings(4))
    seen = []

    def progress(rec):
        seen.append(rec.iter)
        if len(seen) == 2:
            monitor.stop_event.set()  # what the study's handler does on a signal

    job = JobSettings(seed=1, max_iter=30, soft_start_max_iter=2, progress=progress,
                      random_attempts=1, restart_when_stalled=False)  # fmt: skip
    result, sr = solve_problem(problem, job)
    assert sr.status == "interrupted" and sr.details["soft_start"]["iterations"] == 2
    assert sr.iterations <= 2 + 2  # the exact stage stopped at once
    assert not monitor.stop_event.is_set()  # cleared when the study ended
    _, again = solve_problem(problem, replace(job, progress=False, max_iter=3))
    assert again.status != "interrupted"
