"""The mirror map of the implicit model's variables (the reflection through the sagittal
plane, :mod:`runmad_drake.model.mirror`: partners by name, coordinate signs from the
.osim's axes): states, controls, residual rows, ground reactions and contact points."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from runmad_drake import layout
from runmad_drake.model.mirror import REFLECTION, partner_indices


@dataclass(frozen=True)
class MirrorMap:
    """The mirror map of the model's variables (see the module docstring).

    Attributes:
        q_partner, q_sign: ``(33,)``: ``M(q)[i] = q_sign[i] · q[q_partner[i]]``.
        muscle_partner: ``(92,)``.
        arm_partner, arm_sign: ``(10,)`` for the arm torque controls.
        contact_partner: ``(16,)`` for the contact points.
    """

    q_partner: np.ndarray
    q_sign: np.ndarray
    muscle_partner: np.ndarray
    arm_partner: np.ndarray
    arm_sign: np.ndarray
    contact_partner: np.ndarray

    def coordinates(self, q: np.ndarray) -> np.ndarray:
        """Mirrored coordinates (or their rates) ``(..., 33)``."""
        q = np.asarray(q, dtype=float)
        return q[..., self.q_partner] * self.q_sign

    def state(self, x: np.ndarray) -> np.ndarray:
        """Mirrored states ``(..., 250)`` (or residual rows, ordered like the states)."""
        x = np.asarray(x, dtype=float)
        out = np.empty_like(x)
        out[..., layout.Q] = self.coordinates(x[..., layout.Q])
        out[..., layout.QDOT] = self.coordinates(x[..., layout.QDOT])
        out[..., layout.S] = x[..., layout.S][..., self.muscle_partner]
        out[..., layout.A] = x[..., layout.A][..., self.muscle_partner]
        return out

    def control(self, u: np.ndarray) -> np.ndarray:
        """Mirrored controls ``(..., 102)``."""
        u = np.asarray(u, dtype=float)
        out = np.empty_like(u)
        out[..., layout.E] = u[..., layout.E][..., self.muscle_partner]
        out[..., layout.M] = u[..., layout.M][..., self.arm_partner] * self.arm_sign
        return out

    def grf(self, g: np.ndarray) -> np.ndarray:
        """Mirrored ground reaction ``(..., 6)`` ``[F_r (3), F_l (3)]``: feet swapped, the
        lateral component negated."""
        g = np.asarray(g, dtype=float)
        return np.concatenate([self.point(g[..., 3:6]), self.point(g[..., 0:3])], axis=-1)

    @cached_property
    def grf_columns(self) -> tuple[np.ndarray, np.ndarray]:
        """``(partner, sign)`` ``(6,)`` with ``grf(g)[j] = sign[j] · g[partner[j]]``."""
        m = self.grf(np.eye(6))  # row i: the mirror of unit vector i
        partner = np.abs(m).argmax(axis=0)
        return partner, m[partner, np.arange(6)]

    @staticmethod
    def point(p: np.ndarray) -> np.ndarray:
        """A mirrored world point or force ``(..., 3)``."""
        return np.asarray(p, dtype=float) @ REFLECTION

    def contact_points(self, p: np.ndarray) -> np.ndarray:
        """The 16 contact points ``(..., 16, 3)`` [world] as their partners' mirror images."""
        return self.point(np.asarray(p, dtype=float)[..., self.contact_partner, :])

    @cached_property
    def state_matrix(self) -> sp.csr_matrix:
        """``(250, 250)`` signed permutation ``P`` with ``P x = state(x)``."""
        return _matrix(self.state, layout.N_STATES)

    @cached_property
    def control_matrix(self) -> sp.csr_matrix:
        """``(102, 102)`` signed permutation with ``P u = control(u)``."""
        return _matrix(self.control, layout.N_CONTROLS)


def _matrix(fun, n: int) -> sp.csr_matrix:
    return sp.csr_matrix(fun(np.eye(n)).T)


def mirror_map(model) -> MirrorMap:
    """The mirror map of ``model``
    (:class:`~runmad_drake.model.runmad.RunmadModel`), from its DOF records'
    ``mirror_partner`` / ``mirror_sign``, its muscle, arm and contact point names.

    Raises:
        ValueError: a name without its partner, or records without mirror signs (a model
        converted before they were recorded).
    """
    names = list(model.dof_names)
    recs = model.dofs.records
    if any("mirror_sign" not in r for r in recs):
        raise ValueError("the model's DOF records have no mirror signs: re-run the converter")
    q_partner = partner_indices(names, "coordinate")
    for i, r in enumerate(recs):
        if names[q_partner[i]] != r["mirror_partner"]:
            raise ValueError(f"coordinate {names[i]!r}: partner {r['mirror_partner']!r} by axes")
    q_sign = np.array([float(r["mirror_sign"]) for r in recs])
    arm_idx = np.flatnonzero(model.dofs.torque_actuated)
    arm = [names[i] for i in arm_idx]
    return MirrorMap(
        q_partner=q_partner,
        q_sign=q_sign,
        muscle_partner=partner_indices(list(model.muscle_names), "muscle"),
        arm_partner=partner_indices(arm, "arm torque"),
        arm_sign=q_sign[arm_idx],
        contact_partner=partner_indices(list(model.contact_points.names), "contact point"),
    )
