"""Direct collocation of an implicit model into a Drake ``MathematicalProgram``.

Nodes ``x_0 … x_{n-1}`` and ``u_0 … u_{n-1}`` are decision variables; for a
trajectory with ``N`` intervals there are ``n = N + 1`` nodes and the step is
``h = T / N``. The duration ``T`` [s] is a decision variable free within bounds, or a
fixed value, a constant in the rows.

Schemes (one constraint binding per interval ``i → i+1``):

* ``"backward_euler"`` (the paper's toolbox):
  ``f(x_{i+1}, (x_{i+1} − x_i)/h, u_{i+1}) = 0``;
* ``"midpoint"``: ``f((x_i + x_{i+1})/2, (x_{i+1} − x_i)/h, (u_i + u_{i+1})/2) = 0``.

A *static* problem (standing) has one node and ``f(x_0, 0, u_0) = 0``: see
:func:`runmad_drake.transcription.static.build_static`.

Each binding declares its exact gradient sparsity (chain rule of the model's fixed
pattern through the scheme), so every solver receives a sparse Jacobian, and carries a
fast numpy path (:class:`~runmad_drake.solvers.SparseEvaluator`) for the IPOPT+MUMPS
backend. All interval bindings share one :class:`IntervalDynamicsEvaluator`, whose
``batch_value``/``batch_value_and_jacobian`` evaluate every interval in one call of the
model (the backend batches bindings that share such an evaluator); Drake's own solvers
call the per-binding ``value``/``value_and_jacobian``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from pydrake.solvers import MathematicalProgram

from runmad_drake.solvers import add_sparse_constraint
from runmad_drake.transcription.implicit import ImplicitDynamics

SCHEMES = ("backward_euler", "midpoint")


def _merge_pattern(rows: np.ndarray, cols: np.ndarray, n_cols: int):
    """Merge duplicate ``(row, col)`` entries.

    Returns the unique ``(rows, cols)`` (row-major sorted) and an index array that maps
    each input entry to its unique slot (to be used with ``np.add.at`` or ``bincount``).
    """
    keys = rows.astype(np.int64) * n_cols + cols.astype(np.int64)
    unique, inverse = np.unique(keys, return_inverse=True)
    return (unique // n_cols).astype(np.int64), (unique % n_cols).astype(np.int64), inverse


class IntervalDynamicsEvaluator:
    """Collocation defect of one interval as a sparse evaluator.

    Input vector ``z`` (in this order): ``x_prev (n_x)``, ``x_next (n_x)``,
    ``u_prev (n_u)`` (midpoint only), ``u_next (n_u)``, ``T`` (free duration).
    Output: the ``n_x`` residual rows of the model at the collocation point.

    Args:
        dynamics: the implicit model.
        n_intervals: ``N``, so that ``h = T / N``.
        scheme: ``"backward_euler"`` or ``"midpoint"``.
        duration: fixed duration [s], or ``None`` if ``T`` is the last input.
    """

    def __init__(
        self,
        dynamics: ImplicitDynamics,
        n_intervals: int,
        scheme: str = "backward_euler",
        duration: float | None = None,
    ) -> None:
        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
        if n_intervals < 1:
            raise ValueError(f"n_intervals must be >= 1, got {n_intervals}")
        if duration is not None and not duration > 0:
            raise ValueError(f"duration must be > 0 s, got {duration}")
        self.dynamics = dynamics
        self.n_intervals = int(n_intervals)
        self.scheme = scheme
        self.duration = duration
        nx, nu = dynamics.n_states, dynamics.n_controls
        self.nx, self.nu = nx, nu
        self.weight_prev = 0.5 if scheme == "midpoint" else 0.0
        # Offsets in z.
        self.off_xp, self.off_xn = 0, nx
        if scheme == "midpoint":
            self.off_up, self.off_un = 2 * nx, 2 * nx + nu
            n_in = 2 * nx + 2 * nu
        else:
            self.off_up, self.off_un = None, 2 * nx
            n_in = 2 * nx + nu
        self.off_T = n_in if duration is None else None
        self.num_inputs = n_in + (1 if duration is None else 0)
        self.num_outputs = nx
        self._build_pattern()

    # --- sparsity ------------------------------------------------------------------------
    def _build_pattern(self) -> None:
        nx = self.nx
        rows, cols = (np.asarray(a, dtype=np.int64) for a in self.dynamics.jacobian_sparsity)
        in_x = cols < nx
        in_xd = (cols >= nx) & (cols < 2 * nx)
        in_u = cols >= 2 * nx
        w = self.weight_prev
        r_list, c_list, src, kind = [], [], [], []
        idx = np.arange(rows.size)

        def emit(mask, col_offset, col_base, k):
            r_list.append(rows[mask])
            c_list.append(cols[mask] - col_base + col_offset)
            src.append(idx[mask])
            kind.append(np.full(int(mask.sum()), k))

        # kinds: 0 dx_next (x-part * (1-w)), 1 dx_prev (x-part * w), 2 xdot -> next (+1/h),
        # 3 xdot -> prev (-1/h), 4 du_next (1-w), 5 du_prev (w)
        emit(in_x, self.off_xn, 0, 0)
        if w > 0:
            emit(in_x, self.off_xp, 0, 1)
        emit(in_xd, self.off_xn, nx, 2)
        emit(in_xd, self.off_xp, nx, 3)
        emit(in_u, self.off_un, 2 * nx, 4)
        if w > 0:
            emit(in_u, self.off_up, 2 * nx, 5)
        r = np.concatenate(r_list)
        c = np.concatenate(c_list)
        self._src = np.concatenate(src)
        self._kind = np.concatenate(kind)
        if self.off_T is not None:
            # dT: -sum_j J_xd[r, j] xdot_j / T, for every row that has an xdot entry.
            t_rows = np.unique(rows[in_xd])
            r = np.concatenate([r, t_rows])
            c = np.concatenate([c, np.full(t_rows.size, self.off_T)])
            self._t_rows = t_rows
            self._xd_src = idx[in_xd]
            self._xd_rows = rows[in_xd]
            self._xd_cols = cols[in_xd] - nx
        n_raw = r.size
        self.sparsity_rows, self.sparsity_cols, slot = _merge_pattern(r, c, self.num_inputs)
        self.nnz = self.sparsity_rows.size
        #: Rows of the last batch, see :meth:`_remember`: the batch ``(z, f, jac)`` and its
        #: rows keyed by the bytes of ``z`` (built at the first lookup).
        self._memo_batch: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None = None
        self._memo: dict[bytes, tuple[np.ndarray, np.ndarray | None]] = {}
        # raw entries (n, n_raw) @ gather (n_raw, nnz) sums duplicates into unique slots.
        self._gather = sp.csr_matrix(
            (np.ones(n_raw), (np.arange(n_raw), slot)), shape=(n_raw, self.nnz)
        )
        if self.off_T is not None:
            n_xd = self._xd_src.size
            self._t_sum = sp.csr_matrix(
                (np.ones(n_xd), (np.arange(n_xd), self._xd_rows)), shape=(n_xd, self.nx)
            )

    @property
    def sparsity(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, cols)`` of the nonzeros of ``d output / d z`` (fixed)."""
        return self.sparsity_rows, self.sparsity_cols

    # --- evaluation ----------------------------------------------------------------------
    def split(self, z: np.ndarray):
        """Split ``z`` (or a batch ``(n, num_inputs)``) into ``x, xdot, u, h``."""
        z = np.atleast_2d(z)
        nx, nu = self.nx, self.nu
        xp = z[:, self.off_xp : self.off_xp + nx]
        xn = z[:, self.off_xn : self.off_xn + nx]
        un = z[:, self.off_un : self.off_un + nu]
        T = z[:, self.off_T] if self.off_T is not None else np.full(z.shape[0], self.duration)
        h = T / self.n_intervals
        w = self.weight_prev
        if w > 0:
            up = z[:, self.off_up : self.off_up + nu]
            x = w * xp + (1 - w) * xn
            u = w * up + (1 - w) * un
        else:
            x, u = xn, un
        xdot = (xn - xp) / h[:, None]
        return x, xdot, u, h, T

    def _remember(self, z: np.ndarray, f: np.ndarray, jac: np.ndarray | None) -> None:
        """Keep the rows of the last batch (keyed by the exact bytes of each ``z`` row) so
        that costs built on these residuals at the same points reuse them (the keys are
        made at the first lookup: the exact problem never looks)."""
        self._memo_batch = (np.array(z, dtype=float), f, jac)
        self._memo = {}

    def _lookup(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray | None] | None:
        """The last batch's row at exactly ``z``, or ``None``."""
        if self._memo_batch is not None:
            zb, f, jac = self._memo_batch
            self._memo = {
                np.ascontiguousarray(zb[k]).tobytes(): (f[k], None if jac is None else jac[k])
                for k in range(zb.shape[0])
            }
            self._memo_batch = None
        return self._memo.get(np.ascontiguousarray(z, dtype=float).tobytes())

    def value(self, z: np.ndarray) -> np.ndarray:
        """Residual rows ``(n_x,)`` at ``z`` ``(num_inputs,)``."""
        hit = self._lookup(z)
        if hit is not None:
            return hit[0].copy()
        return self.batch_value(np.atleast_2d(z))[0]

    def batch_value(self, z: np.ndarray) -> np.ndarray:
        """Residuals ``(n, n_x)`` of ``n`` intervals, ``z`` ``(n, num_inputs)`` (values only;
        the ``ipopt-mumps`` backend calls this once for all intervals at a trial point)."""
        z = np.atleast_2d(np.asarray(z, dtype=float))
        x, xdot, u, _, _ = self.split(z)
        f = self.dynamics.residual(x, xdot, u)
        self._remember(z, f, None)
        return f

    def value_and_jacobian(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residual ``(n_x,)`` and Jacobian values ``(nnz,)`` in ``sparsity`` order (taken
        from the last batch if it contained exactly this ``z``)."""
        hit = self._lookup(z)
        if hit is not None and hit[1] is not None:
            return hit[0].copy(), hit[1].copy()
        f, jac = self.batch_value_and_jacobian(np.atleast_2d(z))
        return f[0], jac[0]

    def batch_value_and_jacobian(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised over intervals: ``z`` is ``(n, num_inputs)``.

        Returns the residuals ``(n, n_x)`` and Jacobian values ``(n, nnz)``.
        """
        x, xdot, u, h, T = self.split(z)
        f, jd = self.dynamics.residual_and_jacobian(x, xdot, u)
        w = self.weight_prev
        inv_h = 1.0 / h
        scale = np.empty((z.shape[0], 6))
        scale[:, 0] = 1 - w
        scale[:, 1] = w
        scale[:, 2] = inv_h
        scale[:, 3] = -inv_h
        scale[:, 4] = 1 - w
        scale[:, 5] = w
        raw = jd[:, self._src] * scale[:, self._kind]
        if self.off_T is not None:
            # d f / d T = sum_j J_xd[r, j] * d xdot_j / d T,  d xdot / d T = -xdot / T
            contrib = jd[:, self._xd_src] * (-xdot[:, self._xd_cols] / T[:, None])
            t_vals = np.asarray(self._t_sum.T @ contrib.T).T
            raw = np.concatenate([raw, t_vals[:, self._t_rows]], axis=1)
        out = np.asarray(self._gather.T @ raw.T).T
        self._remember(np.atleast_2d(np.asarray(z, dtype=float)), f, out)
        return f, out


@dataclass
class Trajectory:
    """Decision variables of a collocation problem.

    Attributes:
        prog: the Drake program.
        x: state variables ``(n_nodes, n_states)``.
        u: control variables ``(n_nodes, n_controls)``.
        duration: the free duration variable ``T``, or ``None`` when ``T`` is a constant
            in the rows.
        fixed_duration: the fixed duration [s] (``None`` when free).
        n_intervals: ``N`` (0 for a static problem).
        scheme: collocation scheme name, ``"static"`` for one node.
    """

    prog: MathematicalProgram
    x: np.ndarray
    u: np.ndarray
    duration: object | None
    fixed_duration: float | None
    n_intervals: int
    scheme: str
    dynamics_bindings: list = field(default_factory=list)
    interval_evaluator: object | None = None

    @property
    def constant_duration(self) -> float | None:
        """The duration [s] where it enters the rows as a constant: ``fixed_duration``
        when there is no ``T`` variable, else ``None`` (evaluators then take ``T`` as an
        input)."""
        return self.fixed_duration if self.duration is None else None

    @property
    def n_nodes(self) -> int:
        """Number of nodes (``N + 1``, or 1 for a static problem)."""
        return self.x.shape[0]

    def duration_value(self, z: np.ndarray) -> float:
        """Duration [s] in the decision vector ``z`` (the fixed value when not free)."""
        if self.duration is None:
            return float(self.fixed_duration or 0.0)
        idx = self.prog.FindDecisionVariableIndex(self.duration)
        return float(z[idx])

    def var_index(self, variables) -> np.ndarray:
        """Indices of ``variables`` (any array shape) in the decision vector."""
        flat = np.asarray(variables).reshape(-1)
        return np.asarray(self.prog.FindDecisionVariableIndices(flat), dtype=np.int64).reshape(
            np.shape(variables)
        )


def build_trajectory(
    dynamics: ImplicitDynamics,
    n_intervals: int,
    *,
    scheme: str = "backward_euler",
    duration: float | None = None,
    duration_bounds: tuple[float, float] = (0.2, 2.0),
    prog: MathematicalProgram | None = None,
) -> Trajectory:
    """Create the variables and the dynamics constraints of a trajectory.

    Args:
        dynamics: implicit model ``f(x, xdot, u) = 0``.
        n_intervals: ``N`` ≥ 1 intervals (``N + 1`` nodes); a static problem is built by
            :func:`~runmad_drake.transcription.static.build_static`.
        scheme: ``"backward_euler"`` (default, as the paper's toolbox) or ``"midpoint"``.
        duration: fixed duration ``T`` [s]; ``None`` makes ``T`` a decision variable
            bounded by ``duration_bounds`` [s].
        prog: add to this program instead of a new one.

    Returns:
        The :class:`Trajectory` with one dynamics binding per interval.
    """
    if n_intervals < 1:
        raise ValueError(
            f"n_intervals must be >= 1 (a static problem: transcription.static), got {n_intervals}"
        )
    prog = prog or MathematicalProgram()
    nx, nu = dynamics.n_states, dynamics.n_controls
    n_nodes = n_intervals + 1
    x = prog.NewContinuousVariables(n_nodes, nx, "x")
    u = prog.NewContinuousVariables(n_nodes, nu, "u")

    T = None
    if duration is not None and not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite number > 0 s, got {duration!r}")
    if duration is None:
        lo, hi = duration_bounds
        if not 0 < lo <= hi:
            raise ValueError(f"duration_bounds must satisfy 0 < lo <= hi, got {duration_bounds}")
        T = prog.NewContinuousVariables(1, "T")[0]
        prog.AddBoundingBoxConstraint(lo, hi, T)
    constant = None if T is not None else duration
    ev = IntervalDynamicsEvaluator(dynamics, n_intervals, scheme, constant)
    zeros = np.zeros(nx)
    bindings = []
    for i in range(n_intervals):
        parts = [x[i], x[i + 1]]
        if scheme == "midpoint":
            parts.append(u[i])
        parts.append(u[i + 1])
        if T is not None:
            parts.append(np.array([T]))
        b = add_sparse_constraint(
            prog, ev, zeros, zeros, np.concatenate(parts), f"dynamics[{i}->{i + 1}]"
        )
        bindings.append(b)
    return Trajectory(prog, x, u, T, duration, n_intervals, scheme, bindings, ev)
