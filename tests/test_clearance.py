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


def test_jacobian_fd(model, ev):
    rng = np.random.default_rng(0)
    q = model.dofs.default + 0.3 * rng.standard_normal(33)
    _, data = ev.value_and_jacobian(q)
    J = np.zeros((ev.num_outputs, 33))
    np.add.at(J, ev.sparsity, data)
    Jfd = np.zeros_like(J)
    for k in range(33):
        e = np.zeros(33)
        e[k] = FD_STEP
        Jfd[:, k] = (ev.value(q + e) - ev.value(q - e)) / (2 * FD_STEP)
    assert np.abs(J - Jfd).max() < FD_TOL
    mask = np.zeros_like(J, dtype=bool)
    mask[ev.sparsity] = True
    assert np.abs(Jfd[~mask]).max() < FD_TOL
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
