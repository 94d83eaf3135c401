"""Ground contact of the 16 foot points (paper S16-S19, toolbox contact_3d.al).

For a contact point with ground-frame (world) position p = (x, y, z) [m] (y up, ground at
y = 0) and velocity pdot [m/s]::

    d   = 1/2 (sqrt(y^2 + p0^2) - y)                smooth penetration depth [m]
    F_y = k BW d (1 - b ydot)                       normal force [N]
    F_x = -mu F_y xdot / sqrt(xdot^2 + v0^2)        friction, per axis as written
    F_z = -mu F_y zdot / sqrt(zdot^2 + v0^2)

with k = 100 BW/m, b = 0.75 s/m, p0 = 1 mm, mu = 1, v0 = 1 cm/s (``runmad_drake.constants``)
and BW the body weight [N]. The forces act on the body at the point, expressed in the
world frame. As in the paper and the toolbox, F_y turns negative (pulls) when the point
moves upward faster than 1/b; nothing is clipped.

Pure numpy, vectorised over any leading shape (``(..., 16, 3)``, or any ``(..., 3)``), and
runs on numpy object arrays of AutoDiffXd (value-independent formulas, no branches).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from runmad_drake.constants import (
    BODY_WEIGHT,
    CONTACT_DAMPING_S_PER_M,
    CONTACT_STIFFNESS_BW_PER_M,
    CONTACT_TRANSITION_DEPTH,
    FRICTION_COEFFICIENT,
    FRICTION_TRANSITION_VELOCITY,
)

__all__ = ["contact_forces", "contact_forces_and_derivatives", "penetration_depth"]


def penetration_depth(y: Any) -> Any:
    """Smooth penetration depth d = 1/2 (sqrt(y^2 + p0^2) - y) [m] for height y [m].

    d -> -y deep in the ground, d = p0/2 at y = 0, d -> p0^2/(4 y) -> 0 far above.
    """
    y = np.asarray(y)
    return 0.5 * (np.sqrt(y * y + CONTACT_TRANSITION_DEPTH**2) - y)


def _check(p: np.ndarray, pdot: np.ndarray) -> None:
    if p.shape[-1] != 3 or pdot.shape[-1] != 3:
        raise ValueError("p and pdot must have a last dimension of 3 (x, y, z)")


def contact_forces(p: Any, pdot: Any, body_weight: float = BODY_WEIGHT) -> np.ndarray:
    """Contact forces on the points [N], world frame.

    Args:
        p: point positions in the world frame, shape (..., 16, 3) [m].
        pdot: point velocities in the world frame, same shape [m/s].
        body_weight: body weight BW [N] (default ``constants.BODY_WEIGHT``).

    Returns:
        Forces (..., 16, 3) [N], columns (F_x, F_y, F_z).
    """
    return contact_forces_and_derivatives(p, pdot, body_weight, derivatives=False)[0]


def contact_forces_and_derivatives(
    p: Any, pdot: Any, body_weight: float = BODY_WEIGHT, derivatives: bool = True
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Contact forces and their exact derivatives as per-point 3x3 blocks.

    Args:
        p: point positions in the world frame, shape (..., 16, 3) [m].
        pdot: point velocities in the world frame, same shape [m/s].
        body_weight: body weight BW [N].
        derivatives: compute the derivative blocks (else they are ``None``).

    Returns:
        ``(F, dF_dp, dF_dpdot)``: F (..., 16, 3) [N]; dF_dp and dF_dpdot (..., 16, 3, 3)
        with ``dF_dp[..., i, r, c] = dF_r/dp_c`` of point i [N/m], and likewise
        dF_dpdot [N s/m]. Structure: the force depends only on the point's own height y
        (not on x, z), so dF_dp has only column 1 (= d/dy) nonzero; dF_dpdot has nonzeros
        (0, 0), (0, 1), (1, 1), (2, 1), (2, 2) (F_y depends on ydot; F_x on xdot and ydot;
        F_z on zdot and ydot). The other entries are exactly 0 and always present.
    """
    p = np.asarray(p)
    pdot = np.asarray(pdot)
    _check(p, pdot)
    k = CONTACT_STIFFNESS_BW_PER_M * body_weight  # [N/m]
    b = CONTACT_DAMPING_S_PER_M
    mu = FRICTION_COEFFICIENT
    v0sq = FRICTION_TRANSITION_VELOCITY**2
    y = p[..., 1]
    xd, yd, zd = pdot[..., 0], pdot[..., 1], pdot[..., 2]
    root = np.sqrt(y * y + CONTACT_TRANSITION_DEPTH**2)
    d = 0.5 * (root - y)
    damp = 1.0 - b * yd
    fy = k * d * damp
    nx = np.sqrt(xd * xd + v0sq)
    nz = np.sqrt(zd * zd + v0sq)
    gx = xd / nx
    gz = zd / nz
    fx = -mu * fy * gx
    fz = -mu * fy * gz
    F = np.stack([fx, fy, fz], axis=-1)
    if not derivatives:
        return F, None, None
    dd_dy = 0.5 * (y / root - 1.0)
    dfy_dy = k * dd_dy * damp
    dfy_dyd = -k * d * b
    zero = np.zeros(np.shape(fy))
    dF_dp = np.stack(
        [
            np.stack([zero, -mu * gx * dfy_dy, zero], axis=-1),
            np.stack([zero, dfy_dy, zero], axis=-1),
            np.stack([zero, -mu * gz * dfy_dy, zero], axis=-1),
        ],
        axis=-2,
    )
    dgx = v0sq / (nx * nx * nx)
    dgz = v0sq / (nz * nz * nz)
    dF_dpdot = np.stack(
        [
            np.stack([-mu * fy * dgx, -mu * gx * dfy_dyd, zero], axis=-1),
            np.stack([zero, dfy_dyd, zero], axis=-1),
            np.stack([zero, -mu * gz * dfy_dyd, -mu * fy * dgz], axis=-1),
        ],
        axis=-2,
    )
    return F, dF_dp, dF_dpdot
