"""Initial guesses built from earlier results: standing → running, straight → curved, and
curved → another circle. Each guess must satisfy the constraints that are linear or
purely geometric at the start (periodicity with the shifted/rotated pelvis, the curve
constraint, the backward-Euler kinematic rows of the pelvis), checked against the
program's own constraint values — an independent path from how the guess was built."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from runmad_drake import layout
from runmad_drake.data.tracking import load_bundled
from runmad_drake.io.results import Result
from runmad_drake.pipeline import (
    WARM_START_IPOPT_OPTIONS,
    JobSettings,
    initial_guess,
    is_static_start,
)
from runmad_drake.problems.curved import CurvedSettings, build_curved
from runmad_drake.problems.running import RunningSettings, build_running
from runmad_drake.solvers.result import constraint_violations

DATA = Path(__file__).resolve().parents[1] / "data"


def _violation(prog, z, prefix: str) -> float:
    """Largest violation of the constraints whose description starts with ``prefix``."""
    v = [val for name, val in constraint_violations(prog, z) if name.startswith(prefix)]
    return max(v) if v else 0.0


def test_standing_start_advances_the_pelvis_at_the_running_speed(model, dynamics, standing_like):
    problem = build_running(model, dynamics, load_bundled("straight"), RunningSettings(6))
    standing = standing_like
    assert is_static_start(problem, standing)
    z = initial_guess(problem, JobSettings(), standing)
    traj = problem.traj
    X = z[traj.var_index(traj.x)]
    T = z[traj.var_index(np.array([traj.duration]))][0]
    np.testing.assert_allclose(T, load_bundled("straight").duration)
    i_tx = model.dof_names.index("pelvis_tx")
    vx = problem.speed[0]
    # the pelvis moves at v: positions v t, rates v; all other coordinates = the pose
    np.testing.assert_allclose(X[:, i_tx], vx * T * np.arange(7) / 6, atol=1e-12)
    np.testing.assert_allclose(X[:, layout.QDOT_OFFSET + i_tx], vx, atol=1e-12)
    others = [j for j in range(layout.N_DOF) if j not in (i_tx, i_tx + 2)]
    np.testing.assert_allclose(X[:, others], np.repeat(standing.x[:1, others], 7, 0))
    # every linear equality (periodicity with the shift v T, tx(0) = 0) holds
    assert _violation(problem.prog, z, "LinearEquality") < 1e-9


def test_standing_start_uses_the_default_barrier(model, dynamics, monkeypatch, standing_like):
    """A standing pose is far from a running solution: no warm-start barrier options."""
    import runmad_drake.pipeline.stages as pipeline

    seen = {}

    def fake_solve(prog, solver, initial_guess, options, progress):
        seen["extra"] = dict(options.extra)
        seen["prog"] = prog
        raise RuntimeError("stop")

    monkeypatch.setattr(pipeline, "solve", fake_solve)
    problem = build_running(model, dynamics, load_bundled("straight"), RunningSettings(4))
    with pytest.raises(RuntimeError, match="stop"):
        pipeline.solve_problem(problem, JobSettings(progress=False), standing_like)
    assert not set(WARM_START_IPOPT_OPTIONS) & set(seen["extra"])
    straight = Result.load(DATA / "straight_N10.npz")
    with pytest.raises(RuntimeError, match="stop"):
        pipeline.solve_problem(problem, JobSettings(progress=False), straight)
    assert seen["extra"]["mu_init"] == WARM_START_IPOPT_OPTIONS["mu_init"]
    assert seen["prog"] is problem.prog  # a trajectory result: no soft first stage


def test_standing_start_solves_the_soft_problem_first(model, dynamics, monkeypatch, standing_like):
    """A standing pose is as far from running as a random guess: the soft-dynamics first
    stage runs on a relaxed copy (its own program), unless it is switched off."""
    import runmad_drake.pipeline.stages as pipeline

    seen = []

    def fake_solve(prog, solver, initial_guess, options, progress):
        seen.append(prog)
        raise RuntimeError("stop")

    monkeypatch.setattr(pipeline, "solve", fake_solve)
    problem = build_running(model, dynamics, load_bundled("straight"), RunningSettings(4))
    standing = standing_like
    with pytest.raises(RuntimeError, match="stop"):
        pipeline.solve_problem(problem, JobSettings(progress=False), standing)
    assert seen[-1] is not problem.prog
    costs = {b.evaluator().get_description() for b in seen[-1].GetAllCosts()}
    assert any("multibody" in c for c in costs), costs
    with pytest.raises(RuntimeError, match="stop"):
        pipeline.solve_problem(
            problem, JobSettings(progress=False, soft_start_weight=None), standing
        )
    assert seen[-1] is problem.prog


def _kinematic_rows(dynamics, X, T, N) -> float:
    """Largest backward-Euler kinematic residual ``q̇_{k+1} − (q_{k+1} − q_k)/h``."""
    h = T / N
    f = dynamics.residual(X[1:], (X[1:] - X[:-1]) / h, np.zeros((N, layout.N_CONTROLS)))
    return float(np.max(np.abs(f[:, : layout.N_DOF])))


@pytest.mark.parametrize("radius", [3.734, 10.0])
def test_curved_from_straight_puts_the_pelvis_on_the_circle(model, dynamics, radius):
    settings = CurvedSettings(n_intervals=8, radius=radius, clearance=False)
    problem = build_curved(model, dynamics, None, settings)
    straight = Result.load(DATA / "straight_N10.npz")
    z = initial_guess(problem, JobSettings(), straight)
    traj = problem.traj
    X = z[traj.var_index(traj.x)]
    i_tx, i_tz = model.dof_names.index("pelvis_tx"), model.dof_names.index("pelvis_tz")
    # on the circle up to the straight run's lateral sway (outward = right, left turn)
    sway = straight.x[:, i_tz]
    rho = np.hypot(X[:, i_tx], X[:, i_tz])
    assert np.all(rho - radius >= sway.min() - 1e-9) and np.all(rho - radius <= sway.max() + 1e-9)
    np.testing.assert_allclose(rho[[0, -1]], radius + sway[0], atol=1e-12)
    # the curve constraint (rotated end state), the remaining periodicity and the
    # kinematic rows hold
    assert _violation(problem.prog, z, "curve") < 1e-9
    assert _violation(problem.prog, z, "LinearEquality") < 1e-9
    assert _kinematic_rows(dynamics, X, problem.nominal_duration, 8) < 1e-9
    # the joint angles are the straight result's, resampled by phase
    i_knee = model.dof_names.index("knee_angle_r")
    np.testing.assert_allclose(X[[0, -1], i_knee], straight.x[[0, -1], i_knee], atol=1e-12)


def test_a_result_of_the_same_problem_comes_back_unchanged(model, dynamics):
    curved = Result.load(DATA / "curved_predict_N8.npz")
    problem = build_curved(model, dynamics, None, CurvedSettings(n_intervals=8))
    z = initial_guess(problem, JobSettings(), curved)
    traj = problem.traj
    np.testing.assert_allclose(z[traj.var_index(traj.x)], curved.x, atol=1e-8)
    np.testing.assert_allclose(z[traj.var_index(traj.u)], curved.u, atol=1e-12)


def test_curved_result_moves_to_another_circle(model, dynamics):
    """A chain over radii: the N = 8 curved solution (r = 3.734 m) re-placed on r = 5 m."""
    curved = Result.load(DATA / "curved_predict_N8.npz")
    problem = build_curved(
        model, dynamics, None, CurvedSettings(n_intervals=8, radius=5.0, clearance=False)
    )
    z = initial_guess(problem, JobSettings(), curved)
    X = z[problem.traj.var_index(problem.traj.x)]
    i_tx, i_tz = model.dof_names.index("pelvis_tx"), model.dof_names.index("pelvis_tz")
    # the radial sway of the old solution is kept
    old = np.hypot(curved.x[:, i_tx], curved.x[:, i_tz]) - curved.problem["radius"]
    np.testing.assert_allclose(np.hypot(X[:, i_tx], X[:, i_tz]) - 5.0, old, atol=1e-9)
    assert _violation(problem.prog, z, "curve") < 1e-9
    assert _kinematic_rows(dynamics, X, problem.nominal_duration, 8) < 1e-9


def test_coarse_to_fine_solves_the_coarse_problem_first(model, dynamics):
    """``coarse_nodes``: a solve at 3 intervals, then the 6-interval problem warm-started
    from it; iterations and time are the sum, the coarse run is recorded."""
    from runmad_drake.pipeline import solve_problem

    problem = build_running(model, dynamics, load_bundled("straight"), RunningSettings(6))
    job = JobSettings(
        init="data", max_iter=3, progress=False, restart_when_stalled=False, coarse_nodes=3
    )
    result, sr = solve_problem(problem, job)
    coarse = sr.details["coarse"]
    assert coarse["n_intervals"] == 3 and coarse["iterations"] == 3
    assert sr.iterations == 6 and result.n_nodes == 7
    assert sr.wall_time_s >= coarse["wall_time_s"]
    with pytest.raises(ValueError, match="coarse_nodes"):
        solve_problem(problem, JobSettings(coarse_nodes=1, progress=False))
