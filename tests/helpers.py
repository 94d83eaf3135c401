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


def assert_row_gradient_matches_central_differences(
    value: Callable[[np.ndarray], np.ndarray],
    grad: np.ndarray,
    z: np.ndarray,
    rng: np.random.Generator,
    n_columns: int = 8,
) -> None:
    """A one-row constraint's gradient ``grad`` at ``z``: against central differences on
    ``n_columns`` random columns with a real derivative (``|grad| > 1e-3``; at least that
    many must exist), and along one random direction through all columns, each within
    ``REL_TOL · max(1, |fd|)`` (step :data:`FD_STEP`)."""
    live = np.flatnonzero(np.abs(grad) > 1e-3)
    assert live.size >= n_columns, live.size
    assert_gradient_matches_central_differences(
        value, grad, z, rng.choice(live, n_columns, replace=False)
    )
    d = rng.standard_normal(z.size)
    fd = (value(z + FD_STEP * d)[0] - value(z - FD_STEP * d)[0]) / (2 * FD_STEP)
    assert abs(grad @ d - fd) <= REL_TOL * max(1.0, abs(fd)), (grad @ d, fd)
