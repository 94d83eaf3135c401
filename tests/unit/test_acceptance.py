"""The verdict on a running cycle (runmad_drake.analysis.acceptance) on checked-in results:
the data-started N = 50 optimum of straight running is accepted; the same cycle made
wrong in one way at a time (too long, shifted in phase, a contact spike) is rejected by
the check for that, with a sentence that says so; a converged random-start optimum that
is not running at the data's cadence is rejected; a static result has no verdict."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from runmad_drake.analysis import acceptance
from runmad_drake.analysis.acceptance import running_verdict
from runmad_drake.analysis.loads import ground_reactions
from runmad_drake.data.tracking import load_bundled
from runmad_drake.io.results import Result

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def good() -> Result:
    """``runmad run --init data --nodes 50`` (the default route), saved."""
    return Result.load(DATA / "straight_N50.npz")


@pytest.fixture(scope="module")
def straight():
    return load_bundled("straight")


def _variant(result: Result, **fields) -> Result:
    kw = dict(time=result.time, x=result.x, u=result.u, duration=result.duration,
              speed=result.speed, problem=result.problem, solver=result.solver,
              periodic=result.periodic)  # fmt: skip
    kw.update(fields)
    return Result(**kw)


def _failed(verdict) -> set[str]:
    return {c.name for c in verdict.checks if not c.passed}


def test_the_data_started_optimum_is_accepted(model, dyn, good, straight):
    verdict = running_verdict(good, model, dyn, straight)
    assert verdict.accepted, verdict.failures
    names = {c.name for c in verdict.checks}
    # every kind of check ran: physics, stance, peaks, timing, duration, angles
    for name in ("converged", "mean_vertical_grf_bw", "stance_phases_r", "peak_vertical_grf_l_bw",
                 "touchdown_r_offset", "toe_off_l_offset", "stance_duration_r_relative",
                 "duration_relative", "angle_error_sd"):  # fmt: skip
        assert name in names
    doc = verdict.to_json()
    assert doc["accepted"] is True and doc["failures"] == []
    assert all({"name", "value", "bound", "passed"} <= set(c) for c in doc["checks"])


def test_a_cycle_too_long_for_the_data_is_rejected(model, dyn, good, straight):
    """The optimum's motion spread over 1.5 times its duration (1.08 s against the data's
    0.771 s)."""
    slow = _variant(good, time=1.5 * good.time, duration=1.5 * good.duration)
    verdict = running_verdict(slow, model, dyn, straight)
    assert _failed(verdict) == {"duration_relative"}
    (message,) = verdict.failures
    assert f"{1.5 * good.duration:.3f} s" in message and "0.771 s" in message


def test_a_cycle_out_of_phase_with_the_data_is_rejected(model, dyn, good, straight):
    """The same cycle shifted by a quarter: contact and toe-off 25 % of the cycle off."""
    N = good.n_nodes - 1
    x = np.roll(good.x[:N], N // 4, axis=0)
    shifted = _variant(good, x=np.concatenate([x, x[:1]]))
    failed = _failed(running_verdict(shifted, model, dyn, straight))
    for foot in "rl":
        assert {f"touchdown_{foot}_offset", f"toe_off_{foot}_offset"} <= failed
    # the physics of the cycle are unchanged
    assert not failed & {"mean_vertical_grf_bw", "stance_phases_r", "peak_vertical_grf_r_bw"}


def test_a_contact_spike_is_rejected(model, dyn, good, straight):
    """The pelvis 2 cm lower at the right foot's peak-force node: an 18 BW spike."""
    N = good.n_nodes - 1
    k = int(np.argmax(ground_reactions(model, good.x[:N]).grf_bw[:, 1]))
    x = good.x.copy()
    x[k, model.dof_names.index("pelvis_ty")] -= 0.02
    verdict = running_verdict(_variant(good, x=x), model, dyn, straight)
    assert "peak_vertical_grf_r_bw" in _failed(verdict)
    grf = straight.grf()
    j = grf.names.index("GRF_y_r")
    i = int(np.argmax(grf.mean[:, j]))  # the data's peak, and its SD there
    limit = acceptance.PEAK_GRF_FACTOR * (grf.mean[i, j] + 2 * grf.sd[i, j])
    check = next(c for c in verdict.checks if c.name == "peak_vertical_grf_r_bw")
    assert check.value > limit and check.bound.endswith(f"{limit:.2f} BW")


def test_a_foot_that_never_lifts_is_rejected_without_a_crash(
    model, dyn, good, straight, monkeypatch
):
    """A right foot with load at every node (its vertical GRF raised by 0.5 BW throughout;
    the ground reactions are replaced, the rest of the verdict is the real one): a stance
    over the whole cycle has no touchdown to compare; the stance checks say what is wrong."""
    N = good.n_nodes - 1
    real = ground_reactions(model, good.x[:N])
    grf = real.grf_bw.copy()
    grf[:, 1] += 0.5

    class Loaded:
        grf_bw = grf

    monkeypatch.setattr(acceptance, "ground_reactions", lambda model, x: Loaded)
    verdict = running_verdict(good, model, dyn, straight)
    assert {"stance_fraction_r", "mean_vertical_grf_bw"} <= _failed(verdict)
    assert "touchdown_r_offset" not in {c.name for c in verdict.checks}
    assert "stance of the right foot 100 % of the cycle" in " ".join(verdict.failures)


def test_without_data_only_the_physics_are_judged(model, dyn, good):
    verdict = running_verdict(good, model, dyn, None)
    assert verdict.accepted
    names = {c.name for c in verdict.checks}
    assert "duration_relative" not in names and "angle_error_sd" not in names
    peak = next(c for c in verdict.checks if c.name == "peak_vertical_grf_r_bw")
    assert peak.bound == f"≤ {acceptance.PEAK_GRF_LIMIT_BW} BW"


def test_a_coarse_cycle_that_does_not_carry_the_body_weight_is_rejected(model, dyn, straight):
    """The N = 10 golden result (solved without the impulse bands): 1.041 BW on average."""
    coarse = Result.load(DATA / "straight_N10.npz")
    verdict = running_verdict(coarse, model, dyn, straight)
    assert _failed(verdict) == {"mean_vertical_grf_bw"}
    assert verdict.failures[0].startswith("mean vertical GRF 1.041 BW")


def test_a_static_result_has_no_verdict(model, dyn, standing_like):
    verdict = running_verdict(standing_like, model, dyn, None)
    assert verdict.accepted and verdict.checks == []


def test_cycle_offsets_wrap_around_the_cycle_end():
    assert acceptance._cycle_offset(0.98, 0.02) == pytest.approx(0.04)
    assert acceptance._cycle_offset(0.25, 0.75) == pytest.approx(0.5)


def test_the_converged_random_optimum_of_seed_1_is_rejected(model, dyn, straight):
    """Straight running from random seed 1, N = 50, as in ``benchmarks/solve_times.py --init
    random --seeds 1 --nodes 50 --coarse-nodes 0 --impulse-band 0.98,1.02 --foot-impulse-band
    0.4,0.6 --keep-results DIR``: IPOPT's Solve_Succeeded with a 1.21 s cycle, three stance
    phases per foot and a 7 BW contact spike; it passes the mean-GRF and stance-fraction checks
    and must still be rejected. (Solved with the toolbox's muscle polynomials; the verdict reads
    only its kinematics and ground reactions, which do not depend on them.)"""
    bad = Result.load(DATA / "straight_random_seed1_N50.npz")
    assert bad.solver.status == "Solve_Succeeded"
    assert bad.duration == pytest.approx(1.214, abs=1e-3)
    verdict = running_verdict(bad, model, dyn, straight)
    assert not verdict.accepted
    failed = _failed(verdict)
    assert {"mean_vertical_grf_bw", "stance_fraction_r", "stance_fraction_l"}.isdisjoint(failed)
    assert {"stance_phases_r", "stance_phases_l", "peak_vertical_grf_r_bw",
            "duration_relative"} <= failed  # fmt: skip
