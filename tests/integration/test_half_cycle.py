"""Straight running as a symmetric half cycle (``--symmetry half``): one real solve through
the CLI from the checked-in full-cycle golden, and the checks of its result against
independent paths: the whole-cycle problem's own constraint rows and objective at the
unfolded cycle, the mirror map at ``t + T / 2``, the acceptance of ``runmad run``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from runmad_drake import layout
from runmad_drake.cli import main
from runmad_drake.data.tracking import load_bundled
from runmad_drake.dynamics.mirror import mirror_map
from runmad_drake.io.results import Result
from runmad_drake.pipeline import JobSettings, initial_guess
from runmad_drake.problems.running import RunningSettings, build_running
from runmad_drake.solvers.result import constraint_violations
from runmad_drake.transcription.symmetry import HalfCycle, mirrored_table

DATA = Path(__file__).resolve().parents[1] / "data"
N = 16
BANDS = {"vertical_impulse_band": (0.98, 1.02), "foot_impulse_band": (0.4, 0.6)}


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """``runmad run --symmetry half --nodes 16`` from the full N = 10 golden: the folder."""
    out = tmp_path_factory.mktemp("half") / "run"
    golden = str(DATA / "straight_N10.npz")
    argv = ["run", "--symmetry", "half", "--nodes", str(N), "--init", golden,
            "--out", str(out), "--quiet", "--no-animation", "--no-figures"]  # fmt: skip
    assert main(argv) == 0  # 0: converged and accepted
    return out


def _z_of(problem, x, u, T):
    traj, prog = problem.traj, problem.prog
    z = np.zeros(prog.num_vars())
    z[traj.var_index(traj.x)] = x
    z[traj.var_index(traj.u)] = u
    z[prog.FindDecisionVariableIndex(traj.duration)] = T
    return z


def test_the_result_is_the_whole_cycle_accepted(solved):
    result = Result.load(solved / "result.npz")
    summary = json.loads((solved / "summary.json").read_text())
    assert result.n_nodes == N + 1 and result.problem["n_intervals"] == N
    assert result.problem["settings"]["symmetry"] == "half"
    assert summary["acceptance"]["accepted"] is True
    np.testing.assert_allclose(result.time, np.linspace(0, result.duration, N + 1))


def test_the_cycle_is_periodic_and_symmetric(model, solved):
    result = Result.load(solved / "result.npz")
    x, u = result.x, result.u
    i_tx = layout.Q_OFFSET + layout.I_TX
    shift = np.zeros(layout.N_STATES)
    shift[i_tx] = result.speed * result.duration
    np.testing.assert_allclose(x[-1], x[0] + shift, rtol=0, atol=1e-9)
    np.testing.assert_allclose(u[-1], u[0], rtol=0, atol=1e-9)
    # the right leg's angles at t equal the left leg's at t + T/2
    names = model.dof_names
    right = [names.index(n) for n in names if n.endswith("_r")]
    left = [names.index(n[:-2] + "_l") for n in names if n.endswith("_r")]
    h = N // 2
    np.testing.assert_allclose(x[: h + 1, right], x[h:, left], rtol=0, atol=1e-9)
    mm = mirror_map(model)
    second = mm.state(x[: h + 1])
    second[:, i_tx] += 0.5 * result.speed * result.duration
    np.testing.assert_allclose(x[h:], second, rtol=0, atol=1e-9)


def test_the_whole_cycle_problem_holds_at_the_unfolded_cycle(model, dynamics, solved):
    """The full-cycle problem's own rows (dynamics of both halves, periodicity, bounds, the
    bands) hold at the unfolded cycle, and its objective terms equal the half problem's."""
    result = Result.load(solved / "result.npz")
    data = load_bundled("straight")
    full = build_running(model, dynamics, data, RunningSettings(N, **BANDS))
    z = _z_of(full, result.x, result.u, result.duration)
    worst = max(v for _, v in constraint_violations(full.prog, z))
    # the second half's rows are the first half's mirrored: no row is violated more than
    # the half problem's worst (IPOPT's tolerance 1e-3)
    assert worst <= result.solver.constraint_violation * (1 + 1e-6) + 1e-12
    half = build_running(model, dynamics, data, RunningSettings(N, symmetry="half", **BANDS))
    zh = initial_guess(half, JobSettings(), result)  # the first half, node for node
    terms_h, terms_f = half.objective_terms(zh), full.objective_terms(z)
    assert set(terms_h) == set(terms_f)
    for name, value in terms_f.items():
        assert terms_h[name] == pytest.approx(value, rel=1e-9, abs=1e-12), name
    assert sum(terms_f.values()) == pytest.approx(result.solver.objective, rel=1e-6)


def test_a_half_cycle_result_starts_a_full_cycle_problem(model, dynamics, solved):
    result = Result.load(solved / "result.npz")
    full = build_running(model, dynamics, load_bundled("straight"), RunningSettings(N, **BANDS))
    z = initial_guess(full, JobSettings(), result)
    traj = full.traj
    np.testing.assert_allclose(z[traj.var_index(traj.x)], result.x, rtol=0, atol=1e-12)
    assert traj.duration_value(z) == pytest.approx(result.duration)


@pytest.mark.parametrize("start", ["full", "standing"])
def test_starts_of_a_half_cycle_problem(model, dynamics, standing_like, start):
    """A full cycle starts the half problem with its first half; a standing pose with the
    pelvis advancing over T / 2; both satisfy the linear rows (mirrored periodicity)."""
    data = load_bundled("straight")
    half = build_running(model, dynamics, data, RunningSettings(10, symmetry="half"))
    traj = half.traj
    if start == "full":
        golden = Result.load(DATA / "straight_N10.npz")
        z = initial_guess(half, JobSettings(), golden)
        np.testing.assert_allclose(z[traj.var_index(traj.x)], golden.x[:6], atol=1e-12)
        assert traj.duration_value(z) == pytest.approx(golden.duration / 2)
    else:
        z = initial_guess(half, JobSettings(), standing_like)
        tau = traj.duration_value(z)
        assert tau == pytest.approx(data.duration / 2)
        X = z[traj.var_index(traj.x)]
        np.testing.assert_allclose(
            X[:, layout.I_TX], half.speed[0] * tau * np.arange(6) / 5, atol=1e-12
        )
    # the data guess is the data's first half
    zd = half.data_guess(half)
    assert traj.duration_value(zd) == pytest.approx(data.duration / 2)


def test_mirrored_table_matches_the_mirrored_signal(model):
    """Comparing the mirrored node with the data equals comparing the node with the table."""
    rng = np.random.default_rng(0)
    g = rng.normal(size=(4, 6))
    mean, var = rng.normal(size=(4, 6)), rng.uniform(0.5, 2, (4, 6))
    mm = mirror_map(model)
    partner, sign = mm.grf_columns
    np.testing.assert_array_equal(partner, [3, 4, 5, 0, 1, 2])
    np.testing.assert_array_equal(sign, [1, 1, -1, 1, 1, -1])
    m2, v2 = mirrored_table(mean, var, partner, sign)
    direct = (mm.grf(g) - mean) ** 2 / var
    np.testing.assert_allclose(((g - m2) ** 2 / v2).sum(1), direct.sum(1), rtol=1e-12)


def test_unfold_and_fold(model):
    rng = np.random.default_rng(3)
    half = HalfCycle(mirror_map(model), 3.0)
    x, u = rng.normal(size=(6, layout.N_STATES)), rng.normal(size=(6, layout.N_CONTROLS))
    X, U, T = half.unfold(x, u, 0.4)
    assert X.shape == (11, layout.N_STATES) and U.shape == (11, layout.N_CONTROLS) and T == 0.8
    xf, uf, tau = HalfCycle.fold(X, U, T, 5)
    np.testing.assert_array_equal(xf, x)
    np.testing.assert_array_equal(uf, u)
    assert tau == 0.4


@pytest.mark.parametrize(
    ("settings", "fragment"),
    [
        ({"n_intervals": 11, "symmetry": "half"}, "n_intervals must be even"),
        ({"symmetry": "half", "speed": (3.0, 0.5)}, "speed along x"),
        ({"symmetry": "mirror"}, "symmetry must be one of"),
    ],
)
def test_bad_half_cycle_settings(model, dynamics, settings, fragment):
    with pytest.raises(ValueError, match=fragment):
        build_running(model, dynamics, load_bundled("straight"), RunningSettings(**settings))


def test_cli_refuses_odd_nodes_for_a_half_cycle(capsys):
    assert main(["run", "--symmetry", "half", "--nodes", "11", "--out", "/tmp/never"]) == 2
    assert "--nodes must be even with --symmetry half" in capsys.readouterr().err
