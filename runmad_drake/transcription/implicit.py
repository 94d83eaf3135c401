"""The interface every implicit dynamics model offers to the transcription.

An implicit model is a residual ``f(x, xdot, u) = 0`` with ``n_states`` rows, evaluated
for a batch of nodes at once, together with its Jacobian with respect to the stacked
vector ``w = [x (n_states), xdot (n_states), u (n_controls)]`` in a *fixed* sparsity
pattern (the pattern never depends on the point, so IPOPT's symbolic factorisation is
reused across iterations).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class ImplicitDynamics(Protocol):
    """Residual ``f(x, xdot, u)`` of an implicit ODE, batched over nodes.

    Shapes: ``x`` and ``xdot`` are ``(n, n_states)``, ``u`` is ``(n, n_controls)``;
    the residual is ``(n, n_states)``. ``jacobian_sparsity`` is ``(rows, cols)`` with
    ``rows`` in ``[0, n_states)`` and ``cols`` in ``[0, 2 n_states + n_controls)`` for the
    column blocks ``[x | xdot | u]``; ``residual_and_jacobian`` returns the Jacobian
    values in that order as an ``(n, nnz)`` array.
    """

    n_states: int
    n_controls: int

    @property
    def jacobian_sparsity(self) -> tuple[np.ndarray, np.ndarray]: ...

    def residual(self, x: np.ndarray, xdot: np.ndarray, u: np.ndarray) -> np.ndarray: ...

    def residual_and_jacobian(
        self, x: np.ndarray, xdot: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]: ...
