"""Static equilibrium of one node: ``f(x, 0, u) = 0`` with the velocities at zero.

In a static problem every velocity is zero, so the kinematic rows ``qdot − dq/dt = 0`` hold
trivially and the velocities are not unknowns. :class:`StaticEquilibriumEvaluator` leaves
both out: its input is the node's states *without* the velocity states, plus the
controls, and its output the remaining residual rows. The trajectory still stores the full
state (velocities bounded to exactly 0), so results keep the common layout.

Keeping the velocities out matters numerically: the friction law has a slope of
``μ F_y / v0`` (≈ 10⁵ N·s/m per loaded point) at zero sliding velocity, which would couple
the fixed velocities into the multibody rows with huge derivatives.
"""

from __future__ import annotations

import numpy as np
from pydrake.solvers import MathematicalProgram

from runmad_drake.solvers import add_sparse_constraint
from runmad_drake.transcription.collocation import Trajectory
from runmad_drake.transcription.implicit import ImplicitDynamics


class StaticEquilibriumEvaluator:
    """``f(x, 0, u)`` without the kinematic rows, as a sparse evaluator.

    Args:
        dynamics: the implicit model.
        velocity_states: indices into x of the velocities (held at 0).
        kinematic_rows: residual rows ``qdot − dq/dt`` (left out).

    Input ``z = [x without velocities, u]``; output: all rows except the kinematic ones.
    """

    def __init__(
        self, dynamics: ImplicitDynamics, velocity_states: np.ndarray, kinematic_rows: np.ndarray
    ) -> None:
        self.dynamics = dynamics
        nx, nu = dynamics.n_states, dynamics.n_controls
        self.nx, self.nu = nx, nu
        vel = np.asarray(velocity_states, dtype=np.int64)
        kin = np.asarray(kinematic_rows, dtype=np.int64)
        self.kept_states = np.setdiff1d(np.arange(nx), vel)
        self.kept_rows = np.setdiff1d(np.arange(nx), kin)
        nk = self.kept_states.size
        self.num_inputs = nk + nu
        self.num_outputs = self.kept_rows.size
        rows, cols = (np.asarray(a, dtype=np.int64) for a in dynamics.jacobian_sparsity)
        state_pos = np.full(nx, -1)
        state_pos[self.kept_states] = np.arange(nk)
        row_pos = np.full(nx, -1)
        row_pos[self.kept_rows] = np.arange(self.kept_rows.size)
        in_x = cols < nx
        in_u = cols >= 2 * nx
        col = np.full(cols.size, -1)
        col[in_x] = state_pos[cols[in_x]]
        col[in_u] = nk + cols[in_u] - 2 * nx
        keep = (col >= 0) & (row_pos[rows] >= 0)
        self._keep = np.flatnonzero(keep)
        self.sparsity = (row_pos[rows[keep]], col[keep])
        self.nnz = self._keep.size

    def _split(self, z):
        z = np.atleast_2d(z)
        x = np.zeros((z.shape[0], self.nx))
        x[:, self.kept_states] = z[:, : self.kept_states.size]
        return x, np.zeros_like(x), z[:, self.kept_states.size :]

    def value(self, z: np.ndarray) -> np.ndarray:
        """Residual rows ``(num_outputs,)``."""
        return self.dynamics.residual(*self._split(z))[0, self.kept_rows]

    def value_and_jacobian(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residual ``(num_outputs,)`` and Jacobian values ``(nnz,)``."""
        f, jd = self.dynamics.residual_and_jacobian(*self._split(z))
        return f[0, self.kept_rows], jd[0, self._keep]


def build_static(
    dynamics: ImplicitDynamics,
    velocity_states: np.ndarray,
    kinematic_rows: np.ndarray,
    prog: MathematicalProgram | None = None,
) -> Trajectory:
    """One static node: variables ``x (1, n_x)``, ``u (1, n_u)``, velocities fixed at 0,
    and the equilibrium constraint (see :class:`StaticEquilibriumEvaluator`)."""
    prog = prog or MathematicalProgram()
    x = prog.NewContinuousVariables(1, dynamics.n_states, "x")
    u = prog.NewContinuousVariables(1, dynamics.n_controls, "u")
    ev = StaticEquilibriumEvaluator(dynamics, velocity_states, kinematic_rows)
    vel = np.asarray(velocity_states, dtype=np.int64)
    prog.AddBoundingBoxConstraint(np.zeros(vel.size), np.zeros(vel.size), x[0, vel])
    zeros = np.zeros(ev.num_outputs)
    vars_ = np.concatenate([x[0, ev.kept_states], u[0]])
    b = add_sparse_constraint(prog, ev, zeros, zeros, vars_, "dynamics[static]")
    return Trajectory(prog, x, u, None, None, 0, "static", [b], ev)
