"""Reusable objective terms, each a sparse evaluator with its exact gradient.

Every term is added as one binding per node (or per interval), so Drake's solvers see
small AutoDiff problems and the IPOPT+MUMPS backend gets dense per-binding gradients.
The effort and regularisation terms share one evaluator per term, which also evaluates
all its nodes in one call (``batch_value``, ``batch_value_and_jacobian``; each row equal
to the single-node result bit for bit), used by the IPOPT+MUMPS backend.
All terms are dimensionless; each has a ``weight`` and is normalised by the number of
nodes (a *mean* over nodes), so weights keep their meaning when ``N`` changes.

Definitions (``n`` = number of nodes the mean runs over):

* :class:`PowerSumCost` (muscle effort, torque effort):
  ``weight / n · Σ_i c_i |v_i|^p`` per node, with ``c_i`` fixed coefficients
  (volume weights ``F_ISO · l_CE,opt`` normalised to sum 1 for muscles, ``1/10`` for the
  ten arm torques) and an optional division by ``‖speed‖^p`` for running.
* :class:`RegularizationCost`: ``weight / N · mean_j ((z_{i+1,j} − z_{i,j}) / h)²`` per
  interval over all states and controls ``j`` (``h = T/N``, ``T`` free or fixed).
* :class:`TrackingCost` (tracking, added by the running problems): per node
  ``weight / n · mean_j (y_j(z) − ȳ_j)² / σ_j²`` for a measured signal ``y``. The
  per-node evaluators of one term can share a :class:`TrackingTerm` (the whole table of
  targets and variances, and a batched signal), which evaluates all its nodes at once.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from runmad_drake.solvers import add_sparse_cost


class PowerSumCost:
    """``scale · Σ_i c_i |v_i|^p`` of one node's variables ``v`` (a sparse evaluator).

    Args:
        coefficients: ``c`` ``(m,)``, nonnegative.
        exponent: ``p`` ≥ 1.
        scale: overall factor (weight / number of nodes / speed^p).
    """

    num_outputs = 1

    def __init__(self, coefficients: np.ndarray, exponent: float, scale: float) -> None:
        c = np.asarray(coefficients, dtype=float)
        if np.any(c < 0):
            raise ValueError("coefficients must be >= 0")
        if exponent < 1:
            raise ValueError(f"exponent must be >= 1, got {exponent}")
        self.coefficients = c
        self.exponent = float(exponent)
        self.scale = float(scale)
        self.num_inputs = c.size
        self.sparsity = (np.zeros(c.size, dtype=np.int64), np.arange(c.size, dtype=np.int64))

    def value(self, z: np.ndarray) -> np.ndarray:
        """Cost value as a ``(1,)`` array."""
        return np.array([self.scale * np.sum(self.coefficients * np.abs(z) ** self.exponent)])

    def value_and_jacobian(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Value ``(1,)`` and gradient ``(m,)``."""
        p = self.exponent
        a = np.abs(z)
        val = self.scale * np.sum(self.coefficients * a**p)
        grad = self.scale * self.coefficients * p * a ** (p - 1) * np.sign(z)
        return np.array([val]), grad

    def batch_value(self, Z: np.ndarray) -> np.ndarray:
        """Values ``(n_b, 1)`` of ``n_b`` nodes' inputs ``Z`` ``(n_b, m)``, equal bit for
        bit to :meth:`value` row by row (same operations, row-wise sums)."""
        return (self.scale * np.sum(self.coefficients * np.abs(Z) ** self.exponent, axis=1))[
            :, None
        ]

    def batch_value_and_jacobian(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values ``(n_b, 1)`` and gradients ``(n_b, m)``; rows equal
        :meth:`value_and_jacobian` bit for bit."""
        p = self.exponent
        A = np.abs(Z)
        val = self.scale * np.sum(self.coefficients * A**p, axis=1)
        grad = self.scale * self.coefficients * p * A ** (p - 1) * np.sign(Z)
        return val[:, None], grad


class RegularizationCost:
    """``scale · mean_j ((z_next,j − z_prev,j)/h)²`` of one interval.

    Input ``z = [w_prev (m), w_next (m), T]`` (``T`` a variable: free or pinned) or
    ``[w_prev, w_next]`` with a constant ``T``; ``h = T / n_intervals``;
    ``scale = weight / n_intervals``.
    """

    num_outputs = 1

    def __init__(self, m: int, n_intervals: int, scale: float, duration: float | None) -> None:
        self.m = int(m)
        self.n_intervals = int(n_intervals)
        self.scale = float(scale)
        self.duration = duration
        self.num_inputs = 2 * self.m + (1 if duration is None else 0)
        self.sparsity = (
            np.zeros(self.num_inputs, dtype=np.int64),
            np.arange(self.num_inputs, dtype=np.int64),
        )

    def _parts(self, z):
        m = self.m
        T = z[2 * m] if self.duration is None else self.duration
        h = T / self.n_intervals
        d = (z[m : 2 * m] - z[:m]) / h
        return d, h, T

    def value(self, z: np.ndarray) -> np.ndarray:
        """Cost value as a ``(1,)`` array."""
        d, _, _ = self._parts(z)
        return np.array([self.scale * np.mean(d * d)])

    def value_and_jacobian(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Value ``(1,)`` and gradient ``(num_inputs,)``."""
        d, h, T = self._parts(z)
        m = self.m
        val = self.scale * np.mean(d * d)
        g_next = self.scale * 2.0 * d / (m * h)
        grad = np.concatenate([-g_next, g_next])
        if self.duration is None:
            grad = np.concatenate([grad, [-2.0 * val / T]])
        return np.array([val]), grad

    def _batch_parts(self, Z):
        """``D (n_b, m)``, ``h`` as a column ``(n_b, 1)`` (or the constant's scalar), ``T``."""
        m = self.m
        T = Z[:, 2 * m] if self.duration is None else self.duration
        h = T / self.n_intervals
        if self.duration is None:
            h = h[:, None]
        D = (Z[:, m : 2 * m] - Z[:, :m]) / h
        return D, h, T

    def batch_value(self, Z: np.ndarray) -> np.ndarray:
        """Values ``(n_b, 1)`` of ``n_b`` intervals' inputs ``Z`` ``(n_b, num_inputs)``,
        equal bit for bit to :meth:`value` row by row (same operations, row-wise means)."""
        D, _, _ = self._batch_parts(Z)
        return (self.scale * np.mean(D * D, axis=1))[:, None]

    def batch_value_and_jacobian(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values ``(n_b, 1)`` and gradients ``(n_b, num_inputs)``; rows equal
        :meth:`value_and_jacobian` bit for bit."""
        D, h, T = self._batch_parts(Z)
        m = self.m
        val = self.scale * np.mean(D * D, axis=1)
        G = self.scale * 2.0 * D / (m * h)
        parts = [-G, G]
        if self.duration is None:
            parts.append((-2.0 * val / T)[:, None])
        return val[:, None], np.concatenate(parts, axis=1)


class TrackingCost:
    """``scale · mean_j (y_j(z) − target_j)² / variance_j`` of one node.

    Args:
        signal: ``(z, derivatives) ↦ (y (k,), dy/dz (k, num_inputs) dense or None)``;
            called with ``derivatives=False`` for values only.
        num_inputs: length of ``z``.
        target: ``(k,)`` measured means.
        variance: ``(k,)`` measured variances (> 0).
        scale: ``weight / n_nodes``.
    """

    num_outputs = 1

    def __init__(
        self,
        signal: Callable[[np.ndarray, bool], tuple[np.ndarray, np.ndarray | None]],
        num_inputs: int,
        target: np.ndarray,
        variance: np.ndarray,
        scale: float,
    ) -> None:
        self.signal = signal
        self.num_inputs = int(num_inputs)
        self.target = np.asarray(target, dtype=float)
        self.variance = np.asarray(variance, dtype=float)
        if self.target.shape != self.variance.shape:
            raise ValueError("target and variance must have the same shape")
        if np.any(~np.isfinite(self.variance)) or np.any(self.variance <= 0):
            raise ValueError("tracking variance must be finite and > 0")
        self.scale = float(scale)
        self.sparsity = (
            np.zeros(self.num_inputs, dtype=np.int64),
            np.arange(self.num_inputs, dtype=np.int64),
        )
        #: The :class:`TrackingTerm` this node belongs to and its row there (set by
        #: :meth:`TrackingTerm.node`; ``None`` for a stand-alone cost).
        self.batch_term: TrackingTerm | None = None
        self.batch_row: int | None = None

    def value(self, z: np.ndarray) -> np.ndarray:
        """Cost value as a ``(1,)`` array."""
        y, _ = self.signal(z, False)
        r = (y - self.target) ** 2 / self.variance
        return np.array([self.scale * np.mean(r)])

    def value_and_jacobian(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Value ``(1,)`` and gradient ``(num_inputs,)``."""
        y, dy = self.signal(z, True)
        e = y - self.target
        k = e.size
        val = self.scale * np.mean(e * e / self.variance)
        grad = (self.scale * 2.0 / k) * ((e / self.variance) @ dy)
        return np.array([val]), grad


#: ``jacobian`` of a :class:`TrackingTerm` whose signal is the input itself (``y = z``).
IDENTITY = "identity"


class TrackingTerm:
    """One tracking term over ``n`` nodes: the table of targets and variances, the
    per-node :class:`TrackingCost` evaluators (:meth:`node`) and a batched evaluation
    of any subset of its nodes, equal bit for bit to the per-node evaluators.

    Args:
        signal: the per-node signal of :class:`TrackingCost`.
        batch_signal: ``(Z (n_b, num_inputs), derivatives) ↦ (Y (n_b, k), dY)`` with
            ``dY`` ``(n_b, k, num_inputs)`` (``None`` for values only), each row equal to
            ``signal`` bit for bit; or ``None`` with ``jacobian =`` :data:`IDENTITY` for
            ``y = z``.
        num_inputs: length of one node's ``z``.
        targets, variances: ``(n, k)`` measured means and variances (> 0).
        scale: ``weight / n``, the same for every node.
        jacobian: ``"signal"`` (``dY`` from ``batch_signal``) or :data:`IDENTITY`
            (``dy/dz = I``, ``k == num_inputs``; the product with it is skipped, which
            changes no bit: each entry is one product with 1 plus zeros).
    """

    def __init__(
        self,
        signal: Callable[[np.ndarray, bool], tuple[np.ndarray, np.ndarray | None]],
        batch_signal: Callable[[np.ndarray, bool], tuple[np.ndarray, np.ndarray | None]] | None,
        num_inputs: int,
        targets: np.ndarray,
        variances: np.ndarray,
        scale: float,
        jacobian: str = "signal",
    ) -> None:
        self.targets = np.asarray(targets, dtype=float)
        self.variances = np.asarray(variances, dtype=float)
        if self.targets.ndim != 2 or self.targets.shape != self.variances.shape:
            raise ValueError(
                "targets and variances must be (n, k) arrays of the same shape, got "
                f"{self.targets.shape} and {self.variances.shape}"
            )
        if jacobian not in ("signal", IDENTITY):
            raise ValueError(f"jacobian must be 'signal' or {IDENTITY!r}, got {jacobian!r}")
        if jacobian == IDENTITY and self.targets.shape[1] != num_inputs:
            raise ValueError(
                f"an identity signal needs k == num_inputs, got {self.targets.shape[1]} "
                f"and {num_inputs}"
            )
        if jacobian == "signal" and batch_signal is None:
            raise ValueError("batch_signal is required unless jacobian is 'identity'")
        self.signal = signal
        self.batch_signal = batch_signal
        self.num_inputs = int(num_inputs)
        self.scale = float(scale)
        self.jacobian = jacobian
        self.nodes = [self.node(r) for r in range(self.targets.shape[0])]

    def node(self, row: int) -> TrackingCost:
        """The per-node evaluator of row ``row`` (a new one; :attr:`nodes` holds one per
        row)."""
        ev = TrackingCost(
            self.signal, self.num_inputs, self.targets[row], self.variances[row], self.scale
        )
        ev.batch_term, ev.batch_row = self, int(row)
        return ev

    def _signal(self, Z: np.ndarray, derivatives: bool):
        if self.jacobian == IDENTITY:
            return Z, None
        return self.batch_signal(Z, derivatives)

    def batch_value(self, Z: np.ndarray, rows: Sequence[int]) -> np.ndarray:
        """Values ``(n_b, 1)`` of the nodes ``rows`` ``(n_b,)`` at their inputs ``Z``
        ``(n_b, num_inputs)``; row ``b`` equals ``nodes[rows[b]].value(Z[b])`` bit for bit
        (the same operations, row-wise means)."""
        rows = np.asarray(rows, dtype=np.intp)
        Y, _ = self._signal(np.atleast_2d(Z), False)
        R = (Y - self.targets[rows]) ** 2 / self.variances[rows]
        return (self.scale * np.mean(R, axis=1))[:, None]

    def batch_value_and_jacobian(
        self, Z: np.ndarray, rows: Sequence[int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Values ``(n_b, 1)`` and gradients ``(n_b, num_inputs)``; row ``b`` equals
        ``nodes[rows[b]].value_and_jacobian(Z[b])`` bit for bit (each node's product
        ``(e / σ²) @ dy`` is the same matrix–vector product as there)."""
        rows = np.asarray(rows, dtype=np.intp)
        Y, dY = self._signal(np.atleast_2d(Z), True)
        V = self.variances[rows]
        E = Y - self.targets[rows]
        W = E / V
        k = E.shape[1]
        val = self.scale * np.mean(E * E / V, axis=1)
        c = self.scale * 2.0 / k
        if self.jacobian == IDENTITY:
            grad = c * W
        else:
            grad = np.empty((E.shape[0], self.num_inputs))
            for b in range(E.shape[0]):
                grad[b] = c * (W[b] @ dY[b])
        return val[:, None], grad


def add_power_sum_cost(
    prog,
    variables: np.ndarray,
    coefficients: np.ndarray,
    exponent: float,
    weight: float,
    normaliser: float = 1.0,
    description: str = "effort",
) -> list:
    """Add ``weight / (n · normaliser) · Σ_nodes Σ_i c_i |v_i|^p`` as one binding per node.

    Args:
        prog: the program.
        variables: ``(n, m)`` decision variables (one row per node in the mean).
        coefficients: ``(m,)`` coefficients ``c_i``.
        exponent: ``p``.
        weight: term weight.
        normaliser: divides the term (e.g. ``‖speed‖^3`` for running).
        description: binding name prefix.

    Returns:
        The list of cost bindings.
    """
    variables = np.atleast_2d(variables)
    n = variables.shape[0]
    ev = PowerSumCost(coefficients, exponent, weight / (n * normaliser))
    return [add_sparse_cost(prog, ev, variables[i], f"{description}[{i}]") for i in range(n)]


def add_regularization_cost(traj, weight: float, description: str = "regularization") -> list:
    """Add the mean squared rate of all states and controls over the intervals of ``traj``.

    Args:
        traj: a :class:`~runmad_drake.transcription.collocation.Trajectory` with ``N ≥ 1``.
        weight: term weight.
    """
    N = traj.n_intervals
    if N < 1:
        raise ValueError("regularization needs a trajectory with at least one interval")
    m = traj.x.shape[1] + traj.u.shape[1]
    ev = RegularizationCost(m, N, weight / N, traj.constant_duration)
    out = []
    for i in range(N):
        parts = [traj.x[i], traj.u[i], traj.x[i + 1], traj.u[i + 1]]
        if traj.duration is not None:
            parts.append(np.array([traj.duration]))
        out.append(add_sparse_cost(traj.prog, ev, np.concatenate(parts), f"{description}[{i}]"))
    return out
