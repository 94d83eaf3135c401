"""The long real solves, at the README's problem size (N = 50): marked ``slow``, excluded by
default (``pytest -m slow`` runs them; several minutes each on two cores).

They check what a user of ``runmad run`` is promised: the solve converges to a running gait
whose cycle and speed are those of the tracked data, from its default start (random guesses,
seed after seed); from the data it does not today (a strict xfail that says when it does).
"""

from __future__ import annotations

import pytest

from runmad_drake.analysis.acceptance import running_verdict
from runmad_drake.analysis.checks import physical_checks
from runmad_drake.cli import CLI_SYMMETRY
from runmad_drake.data.tracking import load_bundled
from runmad_drake.pipeline import JobSettings, solve_problem
from runmad_drake.problems import RunningSettings, build_running
from runmad_drake.problems.running import recommended_duration_bounds
from runmad_drake.transcription.constraints import (
    RECOMMENDED_FOOT_IMPULSE_BAND,
    RECOMMENDED_IMPULSE_BAND,
)

pytestmark = pytest.mark.slow


@pytest.mark.parametrize(
    "start",
    [
        "random",
        pytest.param("data", marks=pytest.mark.xfail(strict=True, reason=(
            "rejected since the lumbar muscles were fitted symmetrically "
            "(benchmarks/results/runmad_run_default.md)"))),
    ],
)  # fmt: skip
def test_straight_running_at_n50_is_a_running_gait(model, dyn, start):
    data = load_bundled("straight")
    settings = RunningSettings(
        n_intervals=50,
        vertical_impulse_band=RECOMMENDED_IMPULSE_BAND,
        foot_impulse_band=RECOMMENDED_FOOT_IMPULSE_BAND,
        symmetry=CLI_SYMMETRY,
        duration_bounds=recommended_duration_bounds(data),
    )  # as `runmad run`
    problem = build_running(model, dyn, data, settings)
    result, sr = solve_problem(problem, JobSettings(init=start, progress=False))
    assert sr.success, sr.status
    checks = physical_checks(result, model, dyn)
    verdict = running_verdict(result, model, dyn, data)
    assert verdict.accepted, verdict.failures
    # the cycle of the data (0.771 s) within 10 %, at the data's speed
    assert result.duration == pytest.approx(data.duration, rel=0.10)
    assert checks["mean_pelvis_speed_m_s"] == pytest.approx(float(data.speed[0]), rel=1e-3)
