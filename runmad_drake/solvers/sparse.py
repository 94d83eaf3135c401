"""Sparse constraint and cost evaluators, and how they are added to a MathematicalProgram.

Our own constraint/cost terms implement :class:`SparseEvaluator`: a function of a vector
``z`` (the binding's variables, shape ``(num_inputs,)``) that returns its value
``(num_outputs,)`` and the nonzeros of its Jacobian ``(nnz,)`` in the fixed order of
``sparsity = (rows, cols)``.

:func:`add_sparse_constraint` / :func:`add_sparse_cost` add such an evaluator to a
``pydrake.solvers.MathematicalProgram`` as a ``PyFunctionConstraint``/``PyFunctionCost``
that Drake's own solvers can evaluate (float and ``AutoDiffXd`` input, chain rule applied
sparsely) with the gradient sparsity declared through ``SetGradientSparsityPattern`` so
that IPOPT receives a sparse Jacobian.  The evaluator is also *registered* with the program
so the ``ipopt-mumps`` backend calls ``value_and_jacobian`` directly with numpy
(see :func:`registered_evaluator`).

Registration: pybind11 returns the same Python wrapper object for the same C++ evaluator
as long as a Python reference to that wrapper is alive (verified with drake 1.51.1).  The
registry of a program holds such a reference, so ``binding.evaluator()`` obtained later
from ``prog.generic_constraints()`` is the identical object and is found by ``id``.  The
registry is keyed weakly on the program; clones (``prog.Clone()``, which share evaluators)
are found through the registry of the original while that is alive.  An evaluator that is
not found is still solved correctly by ``ipopt-mumps`` (through ``Eval`` with AutoDiffXd),
only more slowly.
"""

from __future__ import annotations

import abc
import weakref
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import Binding, Constraint, Cost, MathematicalProgram

__all__ = [
    "SparseEvaluator",
    "FunctionSparseEvaluator",
    "add_sparse_constraint",
    "add_sparse_cost",
    "registered_evaluator",
    "check_evaluator",
    "unique_sparsity",
]


class SparseEvaluator(abc.ABC):
    """A vector function with a fixed sparse Jacobian structure.

    Attributes:
        num_outputs: m, length of the value.
        num_inputs: n, length of the input vector ``z``.
        sparsity: ``(rows, cols)``, int arrays of shape ``(nnz,)`` with
            ``0 <= rows < m`` and ``0 <= cols < n``; fixed for the evaluator's lifetime.
            Duplicate (row, col) pairs are allowed and mean "sum these entries".

    Subclasses implement :meth:`value_and_jacobian` and may override :meth:`value` with a
    cheaper value-only path.  Any object with these attributes and methods is accepted
    (duck typing); deriving from this class is optional.
    """

    num_outputs: int
    num_inputs: int
    sparsity: tuple[np.ndarray, np.ndarray]

    @abc.abstractmethod
    def value_and_jacobian(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(value (m,), jac_data (nnz,))`` at ``z`` (n,), data in ``sparsity`` order."""

    def value(self, z: np.ndarray) -> np.ndarray:
        """Return the value (m,) at ``z`` (n,).  Default: ``value_and_jacobian(z)[0]``."""
        return self.value_and_jacobian(z)[0]


class FunctionSparseEvaluator(SparseEvaluator):
    """A :class:`SparseEvaluator` made from plain functions.

    Args:
        fun: ``fun(z (n,)) -> (value (m,), jac_data (nnz,))``.
        num_inputs: n.
        num_outputs: m.
        rows, cols: Jacobian nonzero positions, shape (nnz,) each.
        value_fun: optional cheaper ``value_fun(z (n,)) -> value (m,)``.
    """

    def __init__(
        self,
        fun: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
        num_inputs: int,
        num_outputs: int,
        rows: Sequence[int] | np.ndarray,
        cols: Sequence[int] | np.ndarray,
        value_fun: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        self._fun = fun
        self._value_fun = value_fun
        self.num_inputs = int(num_inputs)
        self.num_outputs = int(num_outputs)
        self.sparsity = (np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64))
        check_evaluator(self)

    def value_and_jacobian(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(value (m,), jac_data (nnz,))`` at ``z`` (n,)."""
        return self._fun(z)

    def value(self, z: np.ndarray) -> np.ndarray:
        """Return the value (m,) at ``z`` (n,)."""
        if self._value_fun is not None:
            return self._value_fun(z)
        return self._fun(z)[0]


def check_evaluator(evaluator: Any) -> tuple[np.ndarray, np.ndarray]:
    """Validate a (duck-typed) sparse evaluator; return its sparsity as int64 arrays.

    Raises:
        TypeError: a required attribute/method is missing.
        ValueError: sizes or sparsity indices are inconsistent.
    """
    for attr in ("num_outputs", "num_inputs", "sparsity", "value_and_jacobian"):
        if not hasattr(evaluator, attr):
            raise TypeError(f"sparse evaluator {evaluator!r} has no attribute {attr!r}")
    m, n = int(evaluator.num_outputs), int(evaluator.num_inputs)
    if m < 0 or n < 0:
        raise ValueError(f"num_outputs/num_inputs must be >= 0 (got {m}, {n})")
    try:
        rows, cols = evaluator.sparsity
    except (TypeError, ValueError) as exc:
        raise ValueError("sparsity must be a pair (rows, cols) of int arrays") from exc
    rows = np.asarray(rows).astype(np.int64, copy=False).ravel()
    cols = np.asarray(cols).astype(np.int64, copy=False).ravel()
    if rows.shape != cols.shape:
        raise ValueError(f"sparsity rows and cols differ in length ({rows.size} vs {cols.size})")
    if rows.size and (rows.min() < 0 or rows.max() >= m or cols.min() < 0 or cols.max() >= n):
        raise ValueError(f"sparsity indices out of range for a {m}x{n} Jacobian")
    return rows, cols


def unique_sparsity(rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique (row, col) pairs of a sparsity pattern, sorted row-major; shapes (k,), (k,)."""
    if rows.size == 0:
        return rows.astype(np.int64), cols.astype(np.int64)
    width = int(cols.max()) + 1
    key = np.unique(rows.astype(np.int64) * width + cols)
    return key // width, key % width


# --------------------------------------------------------------------------- registry
# prog -> {id(evaluator wrapper): (evaluator wrapper, sparse evaluator, kind)}
_REGISTRY: weakref.WeakKeyDictionary[MathematicalProgram, dict[int, tuple[Any, Any, str]]] = (
    weakref.WeakKeyDictionary()
)


def _register(prog: MathematicalProgram, binding: Binding, evaluator: Any, kind: str) -> None:
    wrapper = binding.evaluator()
    _REGISTRY.setdefault(prog, {})[id(wrapper)] = (wrapper, evaluator, kind)


def registered_evaluator(prog: MathematicalProgram, binding: Binding) -> Any | None:
    """The :class:`SparseEvaluator` behind ``binding`` if it was added with
    :func:`add_sparse_constraint`/:func:`add_sparse_cost` (to ``prog`` or to the program
    it was cloned from), else None."""
    wrapper = binding.evaluator()
    key = id(wrapper)
    entry = _REGISTRY.get(prog, {}).get(key)
    if entry is None:  # e.g. a clone: look in the other live programs' registries
        for reg in list(_REGISTRY.values()):
            entry = reg.get(key)
            if entry is not None:
                break
    if entry is None or entry[0] is not wrapper:
        return None
    return entry[1]


# --------------------------------------------------------------------------- Drake wrappers
class _DrakeFunction:
    """Callable given to ``prog.AddConstraint``/``AddCost``: float and AutoDiffXd paths."""

    def __init__(self, evaluator: Any, rows: np.ndarray, cols: np.ndarray, scalar: bool):
        self.ev = evaluator
        self.m = int(evaluator.num_outputs)
        self.n = int(evaluator.num_inputs)
        self.rows, self.cols = rows, cols
        self.scalar = scalar
        # scatter of jac data (sparsity order) into a dense row-major (m, n) buffer
        self.flat = rows * self.n + cols
        self.has_dup = np.unique(self.flat).size != self.flat.size

    def _dense(self, data: np.ndarray) -> np.ndarray:
        J = np.zeros(self.m * self.n)
        if self.has_dup:
            np.add.at(J, self.flat, data)
        else:
            J[self.flat] = data
        return J.reshape(self.m, self.n)

    def __call__(self, z: np.ndarray) -> Any:
        if z.dtype != object:  # float path
            if hasattr(self.ev, "value"):
                v = np.asarray(self.ev.value(z), dtype=float)
            else:
                v = np.asarray(self.ev.value_and_jacobian(z)[0], dtype=float)
            return float(v[0]) if self.scalar else v
        zv = ExtractValue(z).ravel()
        dz = ExtractGradient(z)  # (n, k)
        v, data = self.ev.value_and_jacobian(zv)
        v = np.asarray(v, dtype=float).ravel()
        data = np.asarray(data, dtype=float).ravel()
        k = dz.shape[1]
        if k == self.n and _is_identity(dz):
            grad = self._dense(data)
        elif k == 0:
            grad = np.zeros((self.m, 0))
        else:
            J = sp.csr_matrix((data, (self.rows, self.cols)), shape=(self.m, self.n))
            grad = np.asarray(J @ dz)
        if self.scalar:
            return AutoDiffXd(float(v[0]), grad[0])
        return InitializeAutoDiff(v.reshape(-1, 1), grad).ravel()


def _is_identity(a: np.ndarray) -> bool:
    n = a.shape[0]
    if a.shape != (n, n):
        return False
    d = np.diagonal(a)
    return bool(np.all(d == 1.0)) and np.count_nonzero(a) == n


def _as_vars(vars: Any, n: int, what: str) -> np.ndarray:
    v = np.asarray(vars, dtype=object).ravel()
    if v.size != n:
        raise ValueError(f"{what}: evaluator has num_inputs={n} but {v.size} variables were given")
    return v


def _bound(b: Any, m: int, name: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(b, dtype=float), (m,)).copy() if np.ndim(b) == 0 else b
    arr = np.asarray(arr, dtype=float).ravel()
    if arr.size != m:
        raise ValueError(f"{name} has {arr.size} entries, expected num_outputs={m}")
    return arr


def add_sparse_constraint(
    prog: MathematicalProgram,
    evaluator: Any,
    lb: Any,
    ub: Any,
    vars: Any,
    description: str = "",
) -> Binding[Constraint]:
    """Add ``lb <= evaluator(vars) <= ub`` to ``prog`` with its sparse gradient declared.

    Args:
        prog: the program.
        evaluator: a :class:`SparseEvaluator` (or duck-typed equivalent).
        lb, ub: bounds, scalar or shape (num_outputs,); use +-inf for one-sided, lb == ub
            for equalities (units of the constraint function).
        vars: decision variables, any shape with num_inputs entries (flattened row-major).
        description: name shown in solver diagnostics and violation reports.

    Returns:
        The ``Binding[Constraint]`` (a ``PyFunctionConstraint``).  Drake's solvers call it
        with float or AutoDiffXd input; the ``ipopt-mumps`` backend calls
        ``evaluator.value_and_jacobian`` directly.
    """
    rows, cols = check_evaluator(evaluator)
    m, n = int(evaluator.num_outputs), int(evaluator.num_inputs)
    v = _as_vars(vars, n, f"add_sparse_constraint({description!r})")
    lo, hi = _bound(lb, m, "lb"), _bound(ub, m, "ub")
    if np.any(lo > hi):
        raise ValueError(f"add_sparse_constraint({description!r}): lb > ub somewhere")
    fn = _DrakeFunction(evaluator, rows, cols, scalar=False)
    binding = prog.AddConstraint(fn, lo, hi, v, description)
    ur, uc = unique_sparsity(rows, cols)
    binding.evaluator().SetGradientSparsityPattern(list(zip(ur.tolist(), uc.tolist(), strict=True)))
    _register(prog, binding, evaluator, "constraint")
    return binding


def add_sparse_cost(
    prog: MathematicalProgram,
    evaluator: Any,
    vars: Any,
    description: str = "",
) -> Binding[Cost]:
    """Add the scalar ``evaluator(vars)`` (num_outputs == 1) to the objective of ``prog``.

    Args:
        prog: the program.
        evaluator: a :class:`SparseEvaluator` with ``num_outputs == 1``; its gradient may be
            dense (``sparsity = (zeros(n), arange(n))``) or sparse.
        vars: decision variables with num_inputs entries.
        description: name of the cost.

    Returns:
        The ``Binding[Cost]`` (a ``PyFunctionCost``), registered for ``ipopt-mumps``.
    """
    rows, cols = check_evaluator(evaluator)
    if int(evaluator.num_outputs) != 1:
        raise ValueError(f"add_sparse_cost: num_outputs must be 1 (got {evaluator.num_outputs})")
    v = _as_vars(vars, int(evaluator.num_inputs), f"add_sparse_cost({description!r})")
    fn = _DrakeFunction(evaluator, rows, cols, scalar=True)
    binding = prog.AddCost(fn, v, description)
    _register(prog, binding, evaluator, "cost")
    return binding
