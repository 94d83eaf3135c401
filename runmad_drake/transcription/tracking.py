"""Tracking terms of the running problems (the constraints they share: :mod:`.constraints`).

* :func:`add_angle_tracking` — ``weight / n · Σ_nodes mean_j (q_j − q̄_j)² / σ_j²``
  over tracked coordinates (a linear signal of the node's ``q``).
* :func:`add_grf_tracking` — the same for the ground reaction forces of both feet
  [BW], a nonlinear signal of the node's ``(q, qdot)`` through the contact model.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from runmad_drake import layout
from runmad_drake.solvers import add_sparse_cost
from runmad_drake.transcription.constraints import cycle_nodes, node_state
from runmad_drake.transcription.costs import IDENTITY, TrackingTerm


def _check_table(name: str, mean: np.ndarray, var: np.ndarray, n: int, k: int) -> None:
    if mean.shape != (n, k) or var.shape != (n, k):
        raise ValueError(
            f"{name}: mean and variance must have shape ({n}, {k}), got {mean.shape}, {var.shape}"
        )
    if not np.all(np.isfinite(mean)):
        raise ValueError(f"{name}: mean contains NaN or inf")
    if not np.all(var > 0):
        raise ValueError(f"{name}: variances must be > 0 (floor them first)")


def add_angle_tracking(
    traj,
    dof_indices: Sequence[int],
    mean: np.ndarray,
    var: np.ndarray,
    weight: float,
    nodes: Sequence[int] | None = None,
    description: str = "track_angles",
) -> list:
    """Track coordinates ``q[dof_indices]`` at ``nodes`` (default ``0 … N−1``).

    Args:
        traj: the trajectory.
        dof_indices: ``(k,)`` indices into ``q``.
        mean, var: ``(len(nodes), k)`` measured means [rad, m] and variances.
        weight: term weight; the term is the mean over nodes and variables.
    """
    nodes = cycle_nodes(traj, nodes)
    idx = np.asarray(dof_indices, dtype=np.int64)
    mean, var = np.asarray(mean, float), np.asarray(var, float)
    _check_table(description, mean, var, len(nodes), idx.size)
    k = idx.size
    eye = np.eye(k)

    def signal(z, derivatives=True):
        return z, eye

    term = TrackingTerm(signal, None, k, mean, var, weight / len(nodes), jacobian=IDENTITY)
    return [
        add_sparse_cost(traj.prog, ev, traj.x[i, layout.Q][idx], f"{description}[{i}]")
        for ev, i in zip(term.nodes, nodes, strict=True)
    ]


def add_grf_tracking(
    traj,
    dynamics,
    mean: np.ndarray,
    var: np.ndarray,
    weight: float,
    nodes: Sequence[int] | None = None,
    description: str = "track_grf",
) -> list:
    """Track the ground reaction forces ``[x, y, z]_r, [x, y, z]_l`` [BW].

    Args:
        traj: the trajectory.
        dynamics: :class:`~runmad_drake.dynamics.residual.RunmadDynamics` (provides
            ``grf(q, qdot)`` and ``grf_and_jacobian(q, qdot)``).
        mean, var: ``(len(nodes), 6)`` [BW], [BW²].
        weight: term weight.
    """
    nodes = cycle_nodes(traj, nodes)
    mean, var = np.asarray(mean, float), np.asarray(var, float)
    _check_table(description, mean, var, len(nodes), 6)
    nq = layout.N_DOF

    def signal(z, derivatives=True):
        if not derivatives:
            return dynamics.grf(z[:nq], z[nq:]), None
        return dynamics.grf_and_jacobian(z[:nq], z[nq:])

    def batch_signal(Z, derivatives=True):
        return dynamics.grf_batch(Z[:, :nq], Z[:, nq:], derivatives)

    term = TrackingTerm(signal, batch_signal, 2 * nq, mean, var, weight / len(nodes))
    return [
        add_sparse_cost(traj.prog, ev, node_state(traj, i), f"{description}[{i}]")
        for ev, i in zip(term.nodes, nodes, strict=True)
    ]
