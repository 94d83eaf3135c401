"""Clearance constraints: exact Jacobian (central FD), crossed legs, default pose, data."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import assert_sparse_jacobian_matches_central_differences

from runmad_drake.analysis.clearance import min_leg_distance
from runmad_drake.data.tracking import load_bundled
from runmad_drake.transcription import clearance as C

#: g is a smooth polynomial of sines/cosines of q with |∂g/∂q| ≲ 1 m²: central FD error
#: ≲ 1e-10 (measured 2e-10); tolerance 1e-8.
FD_TOL = 1e-8


@pytest.fixture(scope="module")
def ev(model):
    kin = C.SphereKinematics(model)
    return C.ClearanceEvaluator(kin, C.default_pairs(kin.spheres), C.DEFAULT_CLEARANCE)


def test_jacobian_fd(model, ev):
    rng = np.random.default_rng(0)
    q = model.dofs.default + 0.3 * rng.standard_normal(33)
    J = assert_sparse_jacobian_matches_central_differences(ev, q, FD_TOL)
    # the knee angle moves the shank spheres through the knee translations (G map)
    assert np.abs(J[:, model.dof_names.index("knee_angle_r")]).max() > 1e-3


def test_default_pose_satisfies(model, ev):
    assert ev.value(model.dofs.default).min() > 0


def test_crossed_legs_violate(model, ev):
    q = model.dofs.default.copy()
    # swing the right leg across the left one: strong adduction of both hips
    q[model.dof_names.index("hip_adduction_r")] = np.deg2rad(25)
    q[model.dof_names.index("hip_adduction_l")] = np.deg2rad(25)
    g = ev.value(q)
    assert g.min() < 0
    res = min_leg_distance(model, q[None])
    assert res["min"] < 0  # spheres overlap: negative surface distance


def test_measured_running_satisfies(model):
    """The measured mean kinematics keep ≥ 3 cm between the legs' spheres."""
    for which in ("straight", "curved"):
        d = load_bundled(which)
        Q = np.zeros((d.n_samples, 33))
        for j, n in enumerate(model.dof_names):
            t = "translation" if n in ("pelvis_tx", "pelvis_ty", "pelvis_tz") else "angle"
            Q[:, j] = d[(t, n)].mean
        assert min_leg_distance(model, Q)["min"] > 0.03


def test_validation(model):
    kin = C.SphereKinematics(model)
    with pytest.raises(ValueError, match="clearance"):
        C.ClearanceEvaluator(kin, C.default_pairs(), -0.01)
    with pytest.raises(ValueError, match="at least one"):
        C.ClearanceEvaluator(kin, [], C.DEFAULT_CLEARANCE)


def test_curved_problem_binds_one_row_per_sphere_pair(model, dynamics):
    """121 sphere-pair rows at each of the N distinct nodes."""
    from runmad_drake.problems.curved import CurvedSettings, build_curved

    pb = build_curved(model, dynamics, None, CurvedSettings(n_intervals=4))
    assert [b.evaluator().num_outputs() for b in pb.clearance.bindings] == [121] * 4
    assert pb.clearance.evaluator.num_outputs == 121


def test_batched_rows_equal_single_node_rows_bit_for_bit(model, ev):
    """The evaluator's batch path (all nodes in one call, the knee map vectorised) give
    each node's single-node values and Jacobians to the last bit, with knee angles inside
    and outside the knee spline's range; the model's vectorised knee map equals the
    per-node one too."""
    rng = np.random.default_rng(21)
    n = 7
    Q = np.tile(model.dofs.default, (n, 1)) + rng.normal(scale=0.3, size=(n, 33))
    knees = model.knee_dof_index
    Q[0, knees] = -2.5  # below the spline range (±2.0944 rad)
    Q[1, knees] = 2.5  # above it
    qf = model.full_positions(Q)
    G = model.position_map_jacobian(Q)
    for k in range(n):
        np.testing.assert_array_equal(qf[k], model.full_positions(Q[k]))
        np.testing.assert_array_equal(G[k], model.position_map_jacobian(Q[k]))
    for evaluator in (ev,):
        V = evaluator.batch_value(Q)
        Vj, D = evaluator.batch_value_and_jacobian(Q)
        assert V.shape == (n, evaluator.num_outputs)
        assert D.shape == (n, evaluator.sparsity[0].size)
        for k in range(n):
            v, d = evaluator.value_and_jacobian(Q[k])
            np.testing.assert_array_equal(V[k], evaluator.value(Q[k]))
            np.testing.assert_array_equal(Vj[k], v)
            np.testing.assert_array_equal(D[k], d)
