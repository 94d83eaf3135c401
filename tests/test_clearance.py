"""Clearance constraints: exact Jacobian (central FD), crossed legs, default pose, data."""

from __future__ import annotations

import numpy as np
import pytest

from runmad_drake.data.tracking import load_bundled
from runmad_drake.transcription import clearance as C

FD_STEP = 1e-6
#: g is a smooth polynomial of sines/cosines of q with |∂g/∂q| ≲ 1 m²: central FD error
#: ≲ 1e-10 (measured 2e-10); tolerance 1e-8.
FD_TOL = 1e-8


@pytest.fixture(scope="module")
def ev(model):
    kin = C.SphereKinematics(model)
    return C.ClearanceEvaluator(kin, C.default_pairs(kin.spheres), C.DEFAULT_CLEARANCE)


def check_jacobian_fd(ev, q: np.ndarray, tol: float) -> np.ndarray:
    """``ev``'s sparse Jacobian at ``q`` against central differences (step
    :data:`FD_STEP`) within ``tol``, and no FD entry above ``tol`` outside its sparsity;
    returns the dense Jacobian."""
    _, data = ev.value_and_jacobian(q)
    J = np.zeros((ev.num_outputs, 33))
    np.add.at(J, ev.sparsity, data)
    Jfd = np.zeros_like(J)
    for k in range(33):
        e = np.zeros(33)
        e[k] = FD_STEP
        Jfd[:, k] = (ev.value(q + e) - ev.value(q - e)) / (2 * FD_STEP)
    assert np.abs(J - Jfd).max() < tol
    mask = np.zeros_like(J, dtype=bool)
    mask[ev.sparsity] = True
    assert np.abs(Jfd[~mask]).max() < tol
    return J


def test_jacobian_fd(model, ev):
    rng = np.random.default_rng(0)
    q = model.dofs.default + 0.3 * rng.standard_normal(33)
    J = check_jacobian_fd(ev, q, FD_TOL)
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
    res = C.min_leg_distance(model, q[None])
    assert res["min"] < 0  # spheres overlap: negative surface distance


def test_measured_running_satisfies(model):
    """The measured mean kinematics keep ≥ 3 cm between the legs' spheres."""
    for which in ("straight", "curved"):
        d = load_bundled(which)
        Q = np.zeros((d.n_samples, 33))
        for j, n in enumerate(model.dof_names):
            t = "translation" if n in ("pelvis_tx", "pelvis_ty", "pelvis_tz") else "angle"
            Q[:, j] = d[(t, n)].mean
        assert C.min_leg_distance(model, Q)["min"] > 0.03


def test_validation(model):
    kin = C.SphereKinematics(model)
    with pytest.raises(ValueError, match="clearance"):
        C.ClearanceEvaluator(kin, C.default_pairs(), -0.01)
    pairs = C.ClearanceEvaluator(kin, C.default_pairs(kin.spheres), C.DEFAULT_CLEARANCE)
    groups = C.default_groups(kin.spheres, C.default_pairs(kin.spheres))
    with pytest.raises(ValueError, match="sharpness"):
        C.SegmentClearanceEvaluator(pairs, groups, 0.0)
    with pytest.raises(ValueError, match="exactly once"):
        C.SegmentClearanceEvaluator(pairs, groups[1:])
    with pytest.raises(ValueError, match="clearance rows"):
        C.add_clearance_constraints(None, model, rows="pairs")


@pytest.fixture(scope="module")
def seg(ev):
    groups = C.default_groups(ev.kin.spheres, [tuple(p) for p in ev.pairs])
    return C.SegmentClearanceEvaluator(ev, groups)


def test_segment_groups(seg):
    """15 segment pairs per node: 9 leg pairs of 3 × 3 spheres, per arm upper arm (2),
    forearm (2) and hand (1) against the 4 trunk spheres."""
    sizes = [len(g) for g in seg.groups]
    assert sizes == [9] * 9 + [8, 8, 4] * 2
    names = {(seg.pairs.kin.spheres[i].name[:7], seg.pairs.kin.spheres[j].name[:7])
             for g in seg.groups for i, j in seg.pairs.pairs[g[:1]]}  # fmt: skip
    assert ("thigh_r", "thigh_l") in names and ("foot_r_", "shank_l") in names


def _normalised_gaps(seg, q):
    return seg.pairs.value(q) / (2.0 * seg.pairs.min_dist)


def test_segment_rows_bound_the_closest_pair(model, seg):
    """Independent check of the smooth minimum: for every group
    ``min h − log(n)/κ ≤ KS ≤ min h`` with ``h = g / (2 d)`` from the per-pair rows, at
    random poses, the default pose and crossed legs; so ``KS ≥ 0`` ⇒ every ``g ≥ 0``."""
    rng = np.random.default_rng(3)
    poses = [model.dofs.default + 0.3 * rng.standard_normal(33) for _ in range(20)]
    crossed = model.dofs.default.copy()
    for name in ("hip_adduction_r", "hip_adduction_l"):
        crossed[model.dof_names.index(name)] = np.deg2rad(25)
    for q in [*poses, model.dofs.default, crossed]:
        ks = seg.value(q)
        h = _normalised_gaps(seg, q)
        for r, g in enumerate(seg.groups):
            slack = np.log(len(g)) / seg.sharpness
            assert h[g].min() - slack - 1e-15 <= ks[r] <= h[g].min() + 1e-15
            assert (ks[r] >= 0) <= (seg.pairs.value(q)[g].min() >= 0)
    assert seg.value(model.dofs.default).min() > 0
    assert seg.value(crossed).min() < 0
    # a clearly closest pair: the smooth minimum is that pair's gap
    h = _normalised_gaps(seg, crossed)
    r = int(np.argmin(seg.value(crossed)))
    hg = np.sort(h[seg.groups[r]])
    gap = hg[1] - hg[0]
    assert gap > 0.01  # m
    bound = np.log1p((hg.size - 1) * np.exp(-seg.sharpness * gap)) / seg.sharpness
    assert 0 <= hg[0] - seg.value(crossed)[r] <= bound + 1e-15 and bound < 1e-9


def test_segment_jacobian_fd(model, seg):
    """Central differences of KS, step 1e-6: KS is smooth (log-sum-exp of smooth h,
    curvature ≲ κ |∂h/∂q|² ≈ 1e3 m/rad²), so the FD error is ≲ κ h_step² ≈ 1e-9 plus
    rounding 1e-16/1e-6; tolerance 1e-7 [m/rad]. No entries outside the sparsity."""
    rng = np.random.default_rng(1)
    for _ in range(3):
        check_jacobian_fd(seg, model.dofs.default + 0.2 * rng.standard_normal(33), 1e-7)


def test_curved_problem_row_layouts(model, dynamics):
    """``CurvedSettings.clearance_rows``: 15 segment rows or 121 sphere-pair rows per node
    (N nodes), the CLI's ``--clearance-rows`` reaches it, bad values name the field."""
    from runmad_drake.cli import build_parser
    from runmad_drake.problems.curved import CurvedSettings, build_curved

    for rows, per_node in (("segments", 15), ("spheres", 121)):
        pb = build_curved(model, dynamics, None, CurvedSettings(n_intervals=4, clearance_rows=rows))
        assert [b.evaluator().num_outputs() for b in pb.clearance.bindings] == [per_node] * 4
        assert pb.clearance.evaluator.num_outputs == 121  # the per-pair rows, for reports
    with pytest.raises(ValueError, match="clearance_rows"):
        CurvedSettings(n_intervals=4, clearance_rows="pairs").validate()
    args = build_parser().parse_args(["curve", "--radius", "5", "--speed", "3"])
    assert args.clearance_rows == "spheres" == CurvedSettings().clearance_rows
    assert args.pin_duration is False is CurvedSettings().pin_duration
    args = build_parser().parse_args(["curve", "--radius", "5", "--speed", "3", "--pin-duration"])
    assert args.pin_duration is True


def test_batched_rows_equal_single_node_rows_bit_for_bit(model, ev, seg):
    """Both evaluators' batch paths (all nodes in one call, the knee map vectorised) give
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
    for evaluator in (ev, seg):
        V = evaluator.batch_value(Q)
        Vj, D = evaluator.batch_value_and_jacobian(Q)
        assert V.shape == (n, evaluator.num_outputs)
        assert D.shape == (n, evaluator.sparsity[0].size)
        for k in range(n):
            v, d = evaluator.value_and_jacobian(Q[k])
            np.testing.assert_array_equal(V[k], evaluator.value(Q[k]))
            np.testing.assert_array_equal(Vj[k], v)
            np.testing.assert_array_equal(D[k], d)
