"""Central-difference check of a scalar evaluator's gradient, shared by the tests."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

#: Central-difference step.
FD_STEP = 1e-6
#: ``|g − g_fd| <= REL_TOL · max(1, |g_fd|)``.
REL_TOL = 1e-5


def assert_gradient_matches_central_differences(
    value: Callable[[np.ndarray], np.ndarray],
    grad: np.ndarray,
    z: np.ndarray,
    columns: Iterable[int],
) -> None:
    """``grad[j]`` against ``(value(z + h e_j)[0] − value(z − h e_j)[0]) / 2h``
    (``h`` = :data:`FD_STEP`) for each ``j`` in ``columns``, within
    ``REL_TOL · max(1, |fd|)``."""
    for j in columns:
        zp, zm = z.copy(), z.copy()
        zp[j] += FD_STEP
        zm[j] -= FD_STEP
        fd = (value(zp)[0] - value(zm)[0]) / (2 * FD_STEP)
        assert abs(grad[j] - fd) <= REL_TOL * max(1.0, abs(fd)), (j, grad[j], fd)
