"""A running cycle as a symmetric half cycle: the second half of the cycle is the mirror
image of the first (:mod:`runmad_drake.dynamics.mirror`), advanced by half a stride.

A cycle of ``N`` intervals over ``T`` becomes a trajectory of ``N / 2`` intervals over
``T / 2`` whose end is the mirrored start, advanced by ``v_x · T / 2``
(:func:`add_mirror_periodicity`). The half cycle holds every distinct node of the cycle
once through the map: node ``k + N / 2`` of the cycle is ``M(x_k)``, so a mean over the
cycle's nodes is a mean over the half's nodes of the term and of its mirror
(:func:`mirrored_table` for the measured data), and :meth:`HalfCycle.unfold` gives back
the whole cycle (what every result, file, figure and check sees). PredSim solves its
gaits this way by default (its ``HalfGaitCycle``); here it also rules out the asymmetric
optima a full cycle can reach (hopping on one leg) and halves each iteration's cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from runmad_drake import layout
from runmad_drake.dynamics.mirror import MirrorMap
from runmad_drake.transcription.constraints import add_advance
from runmad_drake.transcription.initial_guess import resample_nodes


@dataclass(frozen=True)
class HalfCycle:
    """How a half-cycle trajectory stands for its whole cycle.

    Attributes:
        mirror: the model's :class:`~runmad_drake.dynamics.mirror.MirrorMap`.
        forward_speed: ``v_x`` [m/s]: the pelvis ``tx`` advances by ``v_x · T / 2`` over the
            half.
    """

    mirror: MirrorMap
    forward_speed: float

    def unfold(
        self, x: np.ndarray, u: np.ndarray, half_duration: float
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """The whole cycle from its first half.

        Args:
            x: ``(n + 1, 250)`` states of the half (``n = N / 2`` intervals).
            u: ``(n + 1, 102)`` controls.
            half_duration: ``T / 2`` [s].

        Returns:
            ``(x (N + 1, 250), u (N + 1, 102), T)``: nodes ``0 … n`` as given, nodes
            ``n + k`` the mirrored node ``k`` advanced by ``v_x · T / 2`` (node ``n`` is both
            the half's end and the mirrored start: the constraint makes them equal, the
            given end is kept).
        """
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        second = self.mirror.state(x[1:])
        second[:, layout.Q_OFFSET + layout.I_TX] += self.forward_speed * half_duration
        return (
            np.vstack([x, second]),
            np.vstack([u, self.mirror.control(u[1:])]),
            2.0 * float(half_duration),
        )

    @staticmethod
    def fold(
        x: np.ndarray, u: np.ndarray, duration: float, n_half: int
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """The first half of a whole cycle ``x`` ``(n_in, 250)``, ``u`` over ``duration`` [s],
        resampled by phase to ``n_half + 1`` nodes: ``(x, u, T / 2)``."""
        if np.asarray(x).shape[0] < 2:
            raise ValueError("folding needs a cycle of at least two nodes")
        full_x = resample_nodes(np.asarray(x, dtype=float), 2 * n_half + 1)
        full_u = resample_nodes(np.asarray(u, dtype=float), 2 * n_half + 1)
        return full_x[: n_half + 1], full_u[: n_half + 1], 0.5 * float(duration)


def add_mirror_periodicity(traj, half: HalfCycle) -> None:
    """``x_n = M(x_0)`` (with ``tx_n = tx_0 + v_x · T_half``) and ``u_n = M(u_0)`` as linear
    equalities, ``n`` the trajectory's last node and ``T_half`` its duration (free or
    fixed)."""
    prog = traj.prog
    P = half.mirror.state_matrix
    nx = P.shape[0]
    i_tx = layout.Q_OFFSET + layout.I_TX
    keep = np.array([j for j in range(nx) if j != i_tx])
    A = sp.hstack([sp.eye(nx, format="csr"), -P], format="csr")[keep]
    prog.AddLinearEqualityConstraint(
        A.toarray(), np.zeros(keep.size), np.concatenate([traj.x[-1], traj.x[0]])
    )
    Pu = half.mirror.control_matrix
    nu = Pu.shape[0]
    prog.AddLinearEqualityConstraint(
        sp.hstack([sp.eye(nu), -Pu]).toarray(),
        np.zeros(nu),
        np.concatenate([traj.u[-1], traj.u[0]]),
    )
    add_advance(traj, i_tx, float(half.forward_speed))


def mirrored_table(
    mean: np.ndarray, var: np.ndarray, partner: np.ndarray, sign: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Targets for the unmirrored signal of a mirrored node.

    Node ``k`` of the second half is ``M(x_k)``, whose signal ``j`` is
    ``sign_j · y_{partner_j}(x_k)``; comparing it with the measured ``mean_j``, ``var_j``
    equals comparing ``y_{partner_j}(x_k)`` with ``sign_j · mean_j`` (variance ``var_j``).

    Args:
        mean, var: ``(n, k)`` the data of the second half.
        partner: ``(k,)`` column of each signal's partner among the ``k``
            (its inverse is itself).
        sign: ``(k,)`` ±1.

    Returns:
        ``(mean', var')`` ``(n, k)``: column ``partner_j`` holds ``sign_j · mean_j``.
    """
    mean, var = np.asarray(mean, dtype=float), np.asarray(var, dtype=float)
    out_mean, out_var = np.empty_like(mean), np.empty_like(var)
    out_mean[:, partner] = mean * sign
    out_var[:, partner] = var
    return out_mean, out_var
