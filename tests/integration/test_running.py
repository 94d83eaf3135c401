"""Straight running, reduced for CI: N = 10, warm-started from a small checked-in solution
(``tests/data/straight_N10.npz``, made by ``tests/data/make_warm_starts.py straight``),
solved again with ipopt-mumps; the solution must satisfy the physics of periodic running."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import (
    assert_gradient_matches_central_differences,
    assert_row_gradient_matches_central_differences,
)

from runmad_drake import layout
from runmad_drake.analysis.acceptance import is_running_gait
from runmad_drake.analysis.checks import physical_checks
from runmad_drake.analysis.loads import ground_reactions
from runmad_drake.data.tracking import load_bundled
from runmad_drake.io.results import Result
from runmad_drake.pipeline import JobSettings, solve_problem
from runmad_drake.problems.base import RUNNING_RANDOM_ATTEMPTS, tracking_weights
from runmad_drake.problems.running import RunningSettings, build_running

WARM_START = Path(__file__).resolve().parents[1] / "data" / "straight_N10.npz"


def test_tracking_weight_split():
    w_ang, w_grf = tracking_weights(30, 6, 5.0)
    assert w_ang == pytest.approx(30 / 60) and w_grf == pytest.approx(30 / 60)
    assert w_ang + w_grf == pytest.approx(1.0)


def test_running_settings_are_validated():
    with pytest.raises(ValueError, match="n_intervals"):
        RunningSettings(n_intervals=1).validate()
    with pytest.raises(ValueError, match="duration"):
        RunningSettings(duration=-1.0).validate()


@pytest.mark.skipif(not WARM_START.is_file(), reason="warm start not generated")
def test_reduced_running_converges_and_is_physical(model, dyn):
    data = load_bundled("straight")
    problem = build_running(model, dyn, data, RunningSettings(n_intervals=10))
    warm = Result.load(WARM_START)
    result, sr = solve_problem(
        problem, JobSettings(max_iter=1500, progress=False), initial_result=warm
    )
    assert sr.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"), sr.status
    x, u = result.x, result.u
    names = model.dof_names
    # periodic: everything but tx/tz equal at both ends; tx advances by v·T, tz by 0
    keep = [
        j
        for j in range(layout.N_STATES)
        if j not in (names.index("pelvis_tx"), names.index("pelvis_tz"))
    ]
    np.testing.assert_allclose(x[-1, keep], x[0, keep], atol=1e-3)
    np.testing.assert_allclose(u[-1], u[0], atol=1e-3)
    checks = physical_checks(result, model, dyn)
    assert checks["mean_pelvis_speed_m_s"] == pytest.approx(float(data.speed[0]), rel=1e-3)
    # The vertical impulse over the cycle carries the weight. Backward Euler balances the
    # discrete momentum only to O(h): at N = 10 (h = 79 ms) that is a few percent (the
    # issue's 2 % applies to N = 50 and is reported by benchmarks/solve_times.py).
    assert checks["mean_vertical_grf_bw"] == pytest.approx(1.0, abs=0.05)
    # two stance phases, one per foot
    gr = ground_reactions(dyn.model, x).grf_bw[:-1]
    for col, side in ((1, "r"), (4, "l")):
        stance = gr[:, col] > 0.05
        assert 0.1 <= stance.mean() <= 0.6, (side, stance.mean())
        assert stance.any() and (~stance).any()


@pytest.mark.skipif(not WARM_START.is_file(), reason="warm start not generated")
def test_reduced_running_with_impulse_bands(model, dyn):
    """A real solve with the recommended bands (N = 10, warm start): at this h the
    unconstrained gait's mean vertical GRF is 1.041 BW, so the total band is active; the
    solution's checks (computed from the packaged result) respect both bands."""
    from runmad_drake.transcription.constraints import (
        RECOMMENDED_FOOT_IMPULSE_BAND,
        RECOMMENDED_IMPULSE_BAND,
    )

    settings = RunningSettings(
        n_intervals=10,
        vertical_impulse_band=RECOMMENDED_IMPULSE_BAND,
        foot_impulse_band=RECOMMENDED_FOOT_IMPULSE_BAND,
    )
    problem = build_running(model, dyn, load_bundled("straight"), settings)
    result, sr = solve_problem(
        problem, JobSettings(max_iter=1500, progress=False), initial_result=Result.load(WARM_START)
    )
    assert sr.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"), sr.status
    checks = physical_checks(result, model, dyn)
    assert 0.98 - 1e-3 <= checks["mean_vertical_grf_bw"] <= 1.02 + 1e-3
    gr = ground_reactions(dyn.model, result.x).grf_bw[:-1]
    for col in (1, 4):  # each foot's mean vertical GRF, and a stance phase each
        assert 0.4 - 1e-3 <= gr[:, col].mean() <= 0.6 + 1e-3
        assert 0.1 <= checks["stance_fraction"]["r" if col == 1 else "l"] <= 0.6
    # a random start ending here would be accepted by the running multi-start
    assert is_running_gait(problem, result)


def test_running_multi_start_accepts_only_running_gaits(model, dyn):
    """Straight running tries a second seed (``Problem.random_attempts``) when the first
    random start is not a running gait. The checked-in N = 10 warm start is not one by
    the verdict (its mean vertical GRF is 1.041 BW, the bands' test above), nor is the
    same cycle lifted 0.3 m off the ground (below 1 % BW of smooth contact force)."""
    problem = build_running(model, dyn, load_bundled("straight"), RunningSettings(n_intervals=10))
    assert (
        problem.random_attempts == RUNNING_RANDOM_ATTEMPTS
        and problem.accept_random_start is is_running_gait
    )
    warm = Result.load(WARM_START)
    assert not is_running_gait(problem, warm)
    lifted = Result.load(WARM_START)
    lifted.x[:, layout.Q.start + model.dof_names.index("pelvis_ty")] += 0.3
    assert physical_checks(lifted, model, dyn)["mean_vertical_grf_bw"] < 0.01  # smooth contact
    assert not is_running_gait(problem, lifted)


def test_tracking_quality_of_the_data_itself(model, dyn):
    """A trajectory made of the measured means tracks them exactly: RMS 0, all angle
    samples within ±1 SD (independent of any solve)."""
    from runmad_drake.analysis.checks import tracking_quality
    from runmad_drake.pipeline import package_result
    from runmad_drake.problems.running import data_guess
    from runmad_drake.solvers.result import SolveResult

    data = load_bundled("straight")
    pb = build_running(model, dyn, data, RunningSettings(n_intervals=8))
    z = data_guess(pb)
    sr = SolveResult(
        x=z,
        success=False,
        status="none",
        iterations=0,
        wall_time_s=0.0,
        objective=0.0,
        constraint_violation=0.0,
        history=[],
        solver="none",
        options=None,
        solver_options={},
    )
    tq = tracking_quality(package_result(pb, sr), model, dyn, data)
    assert max(tq["angles_rms_deg"].values()) < 1e-9
    assert tq["angles_within_1sd"] == 1.0
    assert set(tq["grf_rms_percent_bw"]) == {
        "GRF_x_r",
        "GRF_y_r",
        "GRF_z_r",
        "GRF_x_l",
        "GRF_y_l",
        "GRF_z_l",
    }


def test_vertical_impulse_band_is_the_checked_mean_grf_with_exact_derivatives(model, dynamics):
    """The band's constraint value equals the physical check's mean vertical GRF of the same
    trajectory (an independent path: pipeline.physical_checks on the packaged result), and
    its gradient matches central differences (step 1e-6, relative tolerance 1e-5)."""
    from runmad_drake.solvers.sparse import registered_evaluator

    settings = RunningSettings(n_intervals=10, vertical_impulse_band=(0.98, 1.02))
    problem = build_running(model, dynamics, load_bundled("straight"), settings)
    (binding,) = [
        b
        for b in problem.prog.GetAllConstraints()
        if b.evaluator().get_description() == "vertical_impulse_band"
    ]
    assert binding.evaluator().lower_bound()[0] == 0.98
    assert binding.evaluator().upper_bound()[0] == 1.02
    from runmad_drake.pipeline import initial_guess

    # the checked-in N = 10 solution: a running gait, mean vertical GRF ≈ 1 BW
    z = initial_guess(problem, JobSettings(), Result.load(WARM_START))
    zb = z[problem.traj.var_index(binding.variables())]
    ev = registered_evaluator(problem.prog, binding)
    value, jac = ev.value_and_jacobian(zb)
    from runmad_drake.pipeline import package_result
    from runmad_drake.solvers.result import SolveResult

    sr = SolveResult(
        x=z, success=True, status="s", iterations=0, wall_time_s=0.0, objective=0.0,
        constraint_violation=0.0, history=[], solver="ipopt-mumps", options=None,
        solver_options={},
        variable_index={v.get_id(): i for i, v in enumerate(problem.prog.decision_variables())},
    )  # fmt: skip
    checks = physical_checks(package_result(problem, sr), model, dynamics)
    np.testing.assert_allclose(value[0], checks["mean_vertical_grf_bw"], rtol=1e-9)
    assert 0.9 < value[0] < 1.1
    rng = np.random.default_rng(0)
    assert_gradient_matches_central_differences(
        ev.value, jac, zb, rng.choice(zb.size, 12, replace=False)
    )
    for field, band in (
        ("vertical_impulse_band", (1.1, 0.9)),
        ("vertical_impulse_band", (0.9, np.inf)),
        ("foot_impulse_band", (0.4, 0.5, 0.6)),
        ("foot_impulse_band", (0.4,)),
    ):
        with pytest.raises(ValueError, match=field):
            build_running(
                model, dynamics, load_bundled("straight"),
                RunningSettings(n_intervals=4, **{field: band}),
            )  # fmt: skip


def test_foot_impulse_bands_split_the_total(model, dynamics):
    """Per-foot bands: one row per foot; on the checked-in N = 10 gait the two rows add up
    to the total band's row, each foot carries about half the body weight, and each row's
    gradient matches central differences (step 1e-6, relative tolerance 1e-5)."""
    from runmad_drake.pipeline import initial_guess
    from runmad_drake.solvers.sparse import registered_evaluator

    settings = RunningSettings(
        n_intervals=10, vertical_impulse_band=(0.9, 1.1), foot_impulse_band=(0.4, 0.6)
    )
    problem = build_running(model, dynamics, load_bundled("straight"), settings)
    bands = {
        b.evaluator().get_description(): b
        for b in problem.prog.GetAllConstraints()
        if b.evaluator().get_description().startswith("vertical_impulse_band")
    }
    assert sorted(bands) == [
        "vertical_impulse_band", "vertical_impulse_band_l", "vertical_impulse_band_r"
    ]  # fmt: skip
    z = initial_guess(problem, JobSettings(), Result.load(WARM_START))
    values = {}
    rng = np.random.default_rng(2)
    for name, b in bands.items():
        ev = registered_evaluator(problem.prog, b)
        zb = z[problem.traj.var_index(b.variables())]
        values[name] = ev.value(zb)[0]
        if name == "vertical_impulse_band":
            continue
        assert tuple(b.evaluator().lower_bound()) == (0.4,)
        _, jac = ev.value_and_jacobian(zb)
        assert_row_gradient_matches_central_differences(ev.value, jac, zb, rng)
    total = values["vertical_impulse_band"]
    right, left = values["vertical_impulse_band_r"], values["vertical_impulse_band_l"]
    np.testing.assert_allclose(right + left, total, rtol=1e-12)
    assert 0.4 < right < 0.6 and 0.4 < left < 0.6
    with pytest.raises(ValueError, match="foot"):
        from runmad_drake.transcription.constraints import add_vertical_impulse_band

        add_vertical_impulse_band(problem.traj, dynamics, 0.4, 0.6, foot="x")
