"""The stance bands (``transcription.tracking.add_stance_band``): the smooth indicator, the
constraint's value against the gait checks' stance computed another way, its derivatives
against central differences, settings validation, and the soft stage's penalty."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fd_check import assert_row_gradient_matches_central_differences

from runmad_drake.constants import STANCE_THRESHOLD_BW
from runmad_drake.data.tracking import load_bundled
from runmad_drake.dynamics import layout
from runmad_drake.io.export import ground_reactions
from runmad_drake.io.results import Result
from runmad_drake.pipeline import JobSettings, initial_guess, physical_checks
from runmad_drake.problems.running import RunningSettings, build_running
from runmad_drake.solvers.sparse import registered_evaluator
from runmad_drake.transcription.tracking import (
    STANCE_BAND,
    add_stance_band,
    check_stance_band,
    stance_indicator,
)

WARM_START = Path(__file__).parent / "data" / "straight_N10.npz"


def test_stance_indicator_is_half_at_the_threshold_with_its_derivative():
    """``s = F²/(F²+F₀²)``: 0 at F = 0, ½ at the checks' threshold, > ½ exactly above it,
    → 1 for large F; its derivative against central differences (step 1e-6, absolute
    tolerance 1e-6 on values of order 10)."""
    f = np.array([-0.1, -0.02, 0.0, 0.01, STANCE_THRESHOLD_BW, 0.2, 1.0, 2.5])
    s, ds = stance_indicator(f)
    assert s[2] == 0.0 and s[4] == pytest.approx(0.5, abs=1e-15)
    np.testing.assert_array_equal(s > 0.5, np.abs(f) > STANCE_THRESHOLD_BW)  # even in F
    np.testing.assert_allclose(s, f**2 / (f**2 + STANCE_THRESHOLD_BW**2), rtol=1e-15)
    assert s[-1] > 0.999 and np.all((s >= 0) & (s < 1))
    h = 1e-6
    fd = (stance_indicator(f + h)[0] - stance_indicator(f - h)[0]) / (2 * h)
    np.testing.assert_allclose(ds, fd, atol=1e-6)
    with pytest.raises(ValueError, match="threshold"):
        stance_indicator(f, 0.0)


@pytest.fixture(scope="module")
def banded(model, dynamics):
    settings = RunningSettings(n_intervals=10, stance_band=(0.2, 0.45))
    problem = build_running(model, dynamics, load_bundled("straight"), settings)
    bands = {
        b.evaluator().get_description(): b
        for b in problem.prog.GetAllConstraints()
        if b.evaluator().get_description().startswith(STANCE_BAND)
    }
    return problem, bands


@pytest.mark.skipif(not WARM_START.is_file(), reason="warm start not generated")
def test_stance_band_is_the_smooth_stance_fraction_with_exact_derivatives(model, dynamics, banded):
    """On the checked-in N = 10 running gait: one row per foot with the given bounds; each
    row equals the mean over the cycle's nodes of the indicator of that foot's vertical
    GRF computed by another path (``io.export.ground_reactions`` of the node states), and
    agrees with the gait checks' hard stance count to within one node in ten; gradients
    match central differences (step 1e-6, relative tolerance 1e-5)."""
    problem, bands = banded
    assert sorted(bands) == [f"{STANCE_BAND}_l", f"{STANCE_BAND}_r"]
    result = Result.load(WARM_START)
    z = initial_guess(problem, JobSettings(), result)
    x = z[problem.traj.var_index(problem.traj.x)]
    N = problem.traj.n_intervals
    grf = ground_reactions(dynamics, x[:N, layout.Q], x[:N, layout.QDOT])["grf_bw"]
    hard = physical_checks(result, model, dynamics)["stance_fraction"]
    rng = np.random.default_rng(5)
    for foot, column in (("r", 1), ("l", 4)):
        b = bands[f"{STANCE_BAND}_{foot}"]
        assert tuple(b.evaluator().lower_bound()) == (0.2,)
        assert tuple(b.evaluator().upper_bound()) == (0.45,)
        ev = registered_evaluator(problem.prog, b)
        zb = z[problem.traj.var_index(b.variables())]
        value, jac = ev.value_and_jacobian(zb)
        f = grf[:, column]
        expected = np.mean(f**2 / (f**2 + STANCE_THRESHOLD_BW**2))
        np.testing.assert_allclose(value[0], expected, rtol=1e-9)
        assert abs(value[0] - hard[foot]) <= 1.0 / N
        assert_row_gradient_matches_central_differences(ev.value, jac, zb, rng)


def test_stance_band_settings_are_validated(model, dynamics, banded):
    problem, _ = banded
    assert check_stance_band(None) is None
    assert check_stance_band(("0.2", 0.45)) == (0.2, 0.45)
    for band in ((0.5, 0.4), (-0.1, 0.4), (0.2, 1.5), (0.2,), "x", "01"):
        with pytest.raises(ValueError, match="stance_band"):
            RunningSettings(n_intervals=4, stance_band=band).validate()
    with pytest.raises(ValueError, match="foot"):
        add_stance_band(problem.traj, dynamics, 0.2, 0.45, foot="x")
    with pytest.raises(ValueError, match="stance band"):
        add_stance_band(problem.traj, dynamics, 0.5, 0.2, foot="r")


def test_soft_stage_penalises_the_stance_bands(model, dynamics):
    """Like the impulse bands, the stance bands constrain the exact problem only: the soft
    stage replaces each by a penalty that is zero inside the band."""
    from runmad_drake.transcription.soft_dynamics import soften_multibody_rows

    settings = RunningSettings(3, stance_band=(0.2, 0.45))
    problem = build_running(model, dynamics, load_bundled("straight"), settings)
    names = (f"{STANCE_BAND}_r", f"{STANCE_BAND}_l")
    before = [b.evaluator().get_description() for b in problem.prog.GetAllConstraints()]
    assert all(before.count(n) == 1 for n in names)
    soften_multibody_rows(problem, 10.0, "joints")
    after = [b.evaluator().get_description() for b in problem.prog.GetAllConstraints()]
    assert not set(names) & set(after)
    for n in names:
        (cost,) = problem.costs[n]
        ev = registered_evaluator(problem.prog, cost)
        assert ev.lower == 0.2 and ev.upper == 0.45
        # zero inside the band, the weighted squared distance outside (the stance row's
        # own value read from the constraint it replaced)
        g = float(ev.constraint.value(np.zeros(ev.num_inputs))[0])  # all feet at y = 0
        expected = ev.weight * (g - min(max(g, 0.2), 0.45)) ** 2
        assert g > 0.45 and expected > 0  # the feet are in the ground: outside the band
        np.testing.assert_allclose(ev.value(np.zeros(ev.num_inputs))[0], expected, rtol=1e-12)
