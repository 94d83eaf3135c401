"""Passive joint moments (paper S13-S14) and arm torque actuators (S15).

Generalized forces on the 33 minimal coordinates q (toolbox DOF order), in N m (all DOFs
that carry them are rotational). Pure numpy, vectorised over leading axes, and runs on
numpy object arrays of AutoDiffXd (branches on values only).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from runmad_drake.constants import ARM_TORQUE_SCALE, PASSIVE_DAMPING, PASSIVE_K1, PASSIVE_K2
from runmad_drake.dynamics.muscles import readonly

__all__ = ["ArmTorques", "PassiveJointMoments"]


def _is_missing(v: Any) -> bool:
    return v is None or (isinstance(v, float) and np.isnan(v))


class PassiveJointMoments:
    """Passive joint moments of the non-pelvis DOFs (gait3d_pelvis213.c)::

        M = -K1 (q - q_neutral) - B qdot + K2 max(0, q_min - q)^2 - K2 max(0, q - q_max)^2

    with K1 = 1 N m/rad, K2 = 5000 N m/rad^2, B = 1 N m s/rad (``runmad_drake.constants``),
    [q_min, q_max] = ``range_passiveMoment`` and q_neutral = ``default_value`` of dofs.csv.
    DOFs without a passive range (the 6 pelvis DOFs) get M = 0. The Jacobians are
    diagonal.

    Args:
        dof_names: the 33 DOF names.
        active: bool mask (33,) of DOFs with passive moments.
        lower, upper: passive range [rad] (ignored where not active).
        neutral: neutral angles q_neutral [rad].
    """

    def __init__(
        self,
        dof_names: Sequence[str],
        active: Any,
        lower: Any,
        upper: Any,
        neutral: Any,
    ) -> None:
        self.dof_names: tuple[str, ...] = tuple(dof_names)
        self.active = readonly(active, bool)
        self.lower = readonly(np.where(self.active, lower, 0.0))
        self.upper = readonly(np.where(self.active, upper, 0.0))
        self.neutral = readonly(neutral)
        self._k1 = np.where(self.active, PASSIVE_K1, 0.0)
        self._k2 = np.where(self.active, PASSIVE_K2, 0.0)
        self._b = np.where(self.active, PASSIVE_DAMPING, 0.0)

    @classmethod
    def from_records(cls, records: Sequence[Mapping[str, Any]]) -> PassiveJointMoments:
        """Build from the sidecar ``dofs`` records (dofs.csv column names, NaN -> None)."""
        lo = [r.get("range_passiveMoment_lower") for r in records]
        hi = [r.get("range_passiveMoment_upper") for r in records]
        active = [not (_is_missing(a) or _is_missing(b)) for a, b in zip(lo, hi, strict=True)]
        return cls(
            dof_names=[r["name"] for r in records],
            active=active,
            lower=[0.0 if _is_missing(v) else float(v) for v in lo],
            upper=[0.0 if _is_missing(v) else float(v) for v in hi],
            neutral=[float(r["default_value"]) for r in records],
        )

    def moments_and_derivatives(self, q: Any, qdot: Any) -> tuple[Any, Any, Any]:
        """Passive moments and the diagonals of their Jacobians.

        Args:
            q: coordinates, shape (..., 33) [rad, m].
            qdot: coordinate rates, same shape [rad/s, m/s].

        Returns:
            ``(M, dM_dq, dM_dqdot)``, each (..., 33): M [N m], dM_dq [N m/rad] and
            dM_dqdot [N m s/rad] are the diagonals (dM_i/dq_i, dM_i/dqdot_i); all other
            partials are 0.
        """
        q = np.asarray(q)
        qdot = np.asarray(qdot)
        below = self.lower - q
        above = q - self.upper
        pb = np.where(np.asarray(below > 0, dtype=bool), below, 0.0)
        pa = np.where(np.asarray(above > 0, dtype=bool), above, 0.0)
        M = (
            -self._k1 * (q - self.neutral)
            - self._b * qdot
            + self._k2 * pb * pb
            - self._k2 * pa * pa
        )
        dM_dq = -self._k1 - 2.0 * self._k2 * (pb + pa)
        dM_dqdot = np.array(np.broadcast_to(-self._b, np.shape(M)))
        return M, dM_dq, dM_dqdot

    def moments(self, q: Any, qdot: Any) -> Any:
        """Passive moments [N m], shape (..., 33)."""
        return self.moments_and_derivatives(q, qdot)[0]


class ArmTorques:
    """Arm torque actuators: tau_j = ``ARM_TORQUE_SCALE`` (10 N m) * m_k (S15).

    The 10 controls m map to the torque-actuated DOFs in DOF order.

    Args:
        n_dof: number of coordinates (33).
        dof_indices: indices (10,) of the torque-actuated DOFs in q, increasing.
        scale: torque per unit control [N m].
    """

    def __init__(self, n_dof: int, dof_indices: Any, scale: float = ARM_TORQUE_SCALE) -> None:
        self.n_dof = int(n_dof)
        self.dof_indices = readonly(dof_indices, np.intp)
        if np.any(np.diff(self.dof_indices) <= 0):
            raise ValueError("dof_indices must be strictly increasing (DOF order)")
        self.scale = float(scale)
        jac = np.zeros((self.n_dof, self.dof_indices.size))
        jac[self.dof_indices, np.arange(self.dof_indices.size)] = self.scale
        #: Constant Jacobian d tau/d m, shape (33, 10) [N m].
        self.jacobian = readonly(jac)

    @property
    def n_controls(self) -> int:
        """Number of torque controls (10)."""
        return int(self.dof_indices.size)

    @property
    def sparsity(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Constant sparse Jacobian ``(rows, cols, data)``: rows = DOF, cols = control."""
        n = self.n_controls
        return self.dof_indices, np.arange(n), np.full(n, self.scale)

    @classmethod
    def from_records(
        cls, records: Sequence[Mapping[str, Any]], scale: float = ARM_TORQUE_SCALE
    ) -> ArmTorques:
        """Build from the sidecar ``dofs`` records (``torque_actuated`` column)."""
        idx = [
            i
            for i, r in enumerate(records)
            if not _is_missing(r.get("torque_actuated")) and bool(r["torque_actuated"])
        ]
        return cls(len(records), idx, scale)

    def torques(self, m: Any) -> np.ndarray:
        """Generalized forces of the arm actuators.

        Args:
            m: controls, shape (..., 10) [-].

        Returns:
            (..., 33) [N m]; zero on the DOFs without an actuator.
        """
        m = np.asarray(m)
        if m.shape[-1] != self.n_controls:
            raise ValueError(f"m must have last dimension {self.n_controls}")
        out = np.zeros(m.shape[:-1] + (self.n_dof,), dtype=m.dtype if m.dtype == object else float)
        if m.dtype == object:
            out[...] = 0.0
        out[..., self.dof_indices] = self.scale * m
        return out
