"""Curved-running problem: settings, heading-relative tracking, reduced solve."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from runmad_drake import layout
from runmad_drake.analysis.acceptance import is_running_gait
from runmad_drake.problems.base import RUNNING_RANDOM_ATTEMPTS
from runmad_drake.problems.curved import CurvedSettings, build_curved, curve_report, data_guess

WARM_START = Path(__file__).resolve().parents[1] / "data" / "curved_predict_N8.npz"


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"mode": "fly"}, "mode"),
        ({"radius": -1.0}, "radius"),
        ({"radius": 0.0}, "radius"),
        ({"turn": "up"}, "turn"),
        ({"mode": "track", "turn": "right"}, "turn"),
        ({"speed": (0.1, 0.0)}, "speed"),
        ({"n_intervals": 1}, "n_intervals"),
        ({"duration": 20.0}, "duration"),
        ({"clearance_m": -0.1}, "clearance_m"),
        ({"muscle_effort_weight": -1.0}, "muscle_effort_weight"),
        ({"vertical_impulse_band": (1.1, 0.9)}, "vertical_impulse_band"),
        ({"vertical_impulse_band": (-0.1, 1.0)}, "vertical_impulse_band"),
        ({"foot_impulse_band": (0.6, 0.4)}, "foot_impulse_band"),
    ],
)
def test_settings_validation(kwargs, field):
    with pytest.raises(ValueError, match=field):
        CurvedSettings(**kwargs).validate()


def test_radius_too_small_for_chord(model, dynamics):
    with pytest.raises(ValueError, match="radius .* chord"):
        build_curved(
            model,
            dynamics,
            None,
            CurvedSettings(n_intervals=4, radius=2.0, speed=(6.0, 0.0), duration=0.8),
        )


@pytest.mark.parametrize(
    "kwargs",
    [
        {"mode": "predict", "turn": "left"},
        {"mode": "predict", "turn": "right", "radius": 10.0, "speed": (3.5, 0.0)},
        {"mode": "track"},
        {"mode": "predict", "radius": math.inf, "speed": (4.0, 0.0)},
    ],
)
def test_data_guess_tracks_angles_exactly(model, dynamics, kwargs):
    """The data placed on the circle has zero angle-tracking cost: the simulated heading
    (circle tangent at the pelvis) and the data heading are consistent, for both turns."""
    pb = build_curved(
        model, dynamics, None, CurvedSettings(n_intervals=6, clearance=False, **kwargs)
    )
    z0 = data_guess(pb)
    terms = pb.objective_terms(z0)
    assert terms["track_angles"] < 1e-20
    # a random start is retried with the next seed unless it is a running gait
    assert (
        pb.random_attempts == RUNNING_RANDOM_ATTEMPTS and pb.accept_random_start is is_running_gait
    )
    X = z0[pb.traj.var_index(pb.traj.x)]
    rep = curve_report(pb, z0)
    if math.isfinite(pb.radius):
        assert abs(rep["rotation"]["position"] - pb.theta()) < 1e-12
        assert abs(rep["rotation"]["pelvis_rotation"] - pb.theta()) < 1e-12
        assert abs(rep["circle"]["radius_error"]) < 1e-9
        # heading: forward axis of the pelvis roughly along the path
        i = model.dof_names.index("pelvis_rotation")
        psi = pb.heading(X[:, 3], X[:, 5])[0]
        assert np.abs(X[:, i] - psi).max() < 0.6
    else:
        assert abs(X[-1, 3] - 4.0 * pb.nominal_duration) < 1e-12


def test_impulse_band_is_the_mean_vertical_grf(model, dynamics):
    """Curved running with the band: its one row is the mean over the cycle's nodes of the
    two feet's vertical GRF, recomputed here node by node with ``dynamics.grf``."""
    from runmad_drake.solvers import registered_evaluator

    settings = CurvedSettings(n_intervals=6, clearance=False, vertical_impulse_band=(0.98, 1.02))
    pb = build_curved(model, dynamics, None, settings)
    (b,) = [
        b
        for b in pb.prog.GetAllConstraints()
        if b.evaluator().get_description() == "vertical_impulse_band"
    ]
    assert tuple(b.evaluator().lower_bound()) == (0.98,)
    assert tuple(b.evaluator().upper_bound()) == (1.02,)
    z = data_guess(pb)
    X = z[pb.traj.var_index(pb.traj.x)]
    X[:, model.dof_names.index("pelvis_ty")] -= 0.08  # feet into the ground: forces > 0
    z[pb.traj.var_index(pb.traj.x)] = X
    nq = layout.N_DOF
    expected = np.mean([dynamics.grf(x[:nq], x[nq : 2 * nq])[[1, 4]].sum() for x in X[:6]])
    assert expected > 1e-3
    value = registered_evaluator(pb.prog, b).value(z[pb.traj.var_index(b.variables())])
    np.testing.assert_allclose(value[0], expected, rtol=1e-12)


def test_heading_frame_grf_gradient(model, dynamics):
    """Central FD (step 1e-6) of the heading-frame GRF tracking cost at a perturbed node."""
    pb = build_curved(model, dynamics, None, CurvedSettings(n_intervals=6, clearance=False))
    z0 = data_guess(pb)
    b = pb.costs["track_grf"][2]
    from runmad_drake.solvers import registered_evaluator

    ev = registered_evaluator(pb.prog, b)
    idx = pb.prog.FindDecisionVariableIndices(b.variables())
    rng = np.random.default_rng(3)
    z = z0[idx] + 0.01 * rng.standard_normal(len(idx))
    z[model.dof_names.index("pelvis_ty")] -= 0.08  # make the feet touch the ground
    _, g = ev.value_and_jacobian(z)
    h = 1e-6
    fd = np.array(
        [(ev.value(z + h * e)[0] - ev.value(z - h * e)[0]) / (2 * h) for e in np.eye(len(z))]
    )
    scale = max(1.0, np.abs(g).max())
    assert np.abs(g - fd).max() < 1e-6 * scale


def _reduced_problem(model, dynamics):
    return build_curved(model, dynamics, None, CurvedSettings(n_intervals=8))


def test_reduced_solve_curve_geometry(model, dynamics):
    """N = 8, warm start from the checked-in solution: converges, end-to-start rotation =
    θ (1e-6), pelvis on the circle, clearance held.

    The warm start ``tests/data/curved_predict_N8.npz`` is the N = 8 solution
    (Solve_Succeeded, objective 49.30) descended from the converged N = 50 prediction
    (``benchmarks/results/curved_n50.md``) resampled to N = 8 and solved with the warm-start
    barrier options; ``tests/data/make_warm_starts.py curved --init <result>`` regenerates
    it from any result.
    """
    from runmad_drake.io.results import Result
    from runmad_drake.solvers import SolverOptions, solve
    from runmad_drake.transcription.initial_guess import guess_from_trajectory

    pb = _reduced_problem(model, dynamics)
    r0 = Result.load(WARM_START)
    z0 = guess_from_trajectory(pb.traj, r0.x, r0.u, duration=r0.duration)
    from runmad_drake.pipeline import WARM_START_IPOPT_OPTIONS

    opts = SolverOptions(
        tol=1e-3,
        constr_viol_tol=1e-4,
        max_iter=300,
        max_wall_time_s=120.0,
        extra=dict(WARM_START_IPOPT_OPTIONS),
    )
    res = solve(pb.prog, "ipopt-mumps", initial_guess=z0, options=opts)
    assert res.success, (res.status, res.iterations, res.constraint_violation)
    rep = curve_report(pb, res.x)
    for v in rep["rotation"].values():
        assert abs(v - pb.theta()) < 1e-6
    assert abs(rep["circle"]["radius_error"]) < 0.03
    assert rep["circle"]["centre_distance"] < 0.10
    assert rep["min_clearance_g"] > -1e-4
    assert rep["min_leg_distance"] > 0.01 - 1e-3
    X = res.x[pb.traj.var_index(pb.traj.x)]
    assert np.all(np.isfinite(X[:, layout.Q]))
