"""The muscle path fit (runmad_drake.model.muscle_fit) against analytic cases: a polynomial
it must recover exactly, the basis' derivatives by central differences, and the widened
ranges by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import FD_STEP

from runmad_drake.model import muscle_fit


def test_monomials_are_every_term_up_to_order_four() -> None:
    for n, count in ((1, 5), (2, 15), (3, 35), (4, 70)):  # C(n + 4, 4)
        terms = muscle_fit.monomials(n)
        assert len(terms) == count == math.comb(n + 4, 4) and len(set(terms)) == count
        assert terms[0] == (0,) * n and all(sum(t) <= 4 for t in terms)


def test_basis_derivatives_match_central_differences() -> None:
    """Tolerance: rounding eps·|P|/h ~ 1e-10 plus truncation h² ~ 1e-12."""
    rng = np.random.default_rng(2)
    q = rng.uniform(-1.5, 1.5, (6, 3))
    terms = muscle_fit.monomials(3)
    _, deriv = muscle_fit._basis(q, terms)
    for k in range(3):
        dq = np.zeros(3)
        dq[k] = FD_STEP
        fd = (muscle_fit._basis(q + dq, terms)[0] - muscle_fit._basis(q - dq, terms)[0]) / (
            2 * FD_STEP
        )
        np.testing.assert_allclose(deriv[:, k, :], fd, rtol=0, atol=1e-8)


def test_fit_recovers_a_polynomial_of_the_same_form() -> None:
    """Lengths and moment arms of a known 6-term polynomial on the grid: the fit finds its
    terms and coefficients (to the 12 digits kept) and its errors are round-off."""
    truth = {(0, 0, 0): 0.31, (1, 0, 0): -0.021, (0, 1, 1): 0.004, (2, 0, 0): 0.0035,
             (1, 1, 1): -0.0012, (0, 0, 3): 0.0007}  # fmt: skip
    ranges = [(-0.5, 1.3), (-0.4, 0.4), (-0.3, 0.6)]
    q = muscle_fit.grid(ranges)
    assert q.shape == (muscle_fit.GRID_STEPS**3, 3)
    value, deriv = muscle_fit._basis(q, list(truth))
    c = np.array(list(truth.values()))
    lengths, arms = value @ c, -deriv @ c
    exps, coefs, fit = muscle_fit.fit_path(q, lengths, arms)
    found = dict(zip((tuple(e) for e in exps), coefs, strict=True))
    assert set(truth) <= set(found)
    for term, coef in found.items():
        assert coef == pytest.approx(truth.get(term, 0.0), abs=1e-10)
    assert fit["length_rms_m"] < 1e-11 and fit["moment_arm_rms_m"] < 1e-11


def test_widened_ranges_hold_the_toolbox_and_the_data() -> None:
    deg = math.radians
    toolbox = {"hip_adduction_r": [deg(-13), deg(13)], "hip_adduction_l": [deg(-13), deg(13)],
               "knee_angle_r": [deg(-118), deg(8)], "pelvis_tx": None}  # fmt: skip
    data = {"hip_adduction_r": (deg(-19.3), deg(24.3)), "hip_adduction_l": (deg(-22.4), deg(3)),
            "knee_angle_r": (deg(-100), deg(-5))}  # fmt: skip
    out = muscle_fit.widened_fit_ranges(toolbox, data)
    # both sides: the union -22.4..24.3, plus 5 degrees, out to multiples of 5 degrees
    for side in "rl":
        assert np.rad2deg(out[f"hip_adduction_{side}"]) == pytest.approx([-30, 30])
    assert np.rad2deg(out["knee_angle_r"]) == pytest.approx([-118, 8])  # the data inside
    assert out["pelvis_tx"] is None
