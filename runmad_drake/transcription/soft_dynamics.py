"""Soft multibody dynamics: the first stage of a cold start (a residual-actuator homotopy).

From a random initial guess, IPOPT must make the multibody rows (S1, generalized-force
balance in body weights) hold while the contact forces, muscle forces and the kinematics
are all far from consistent; measured on straight running it takes tiny steps there and
does not converge (N = 25 and 50, 1000–3000 iterations, objective stuck at 400–1500).
Softening the joint rows first — their equality replaced by a quadratic penalty, as if
every joint had an ideal actuator whose squared output is penalised — lets the first
stage find a gait that tracks the data while the rest of the dynamics (the pelvis rows,
i.e. the whole-body momentum balance with the ground forces, and the kinematic,
activation and contraction rows) hold exactly; the full problem is then warm-started
from it.

* :class:`MultibodyPenalty`: ``scale · Σ_rows f(z)²`` of one interval over the joint
  rows (39–65 of :mod:`runmad_drake.dynamics.residual`, in BW·m), exact gradient.
* :func:`soften_multibody_rows`: frees those rows of every ``dynamics[i->i+1]``
  constraint of a problem and adds the penalty, ``weight / N`` per interval (so the term
  is ``weight`` × the mean over intervals of the summed squared residuals), and
  penalises instead of constrains the :data:`EXACT_STAGE_CONSTRAINTS`
  (:class:`OutsideBandPenalty`).
"""

from __future__ import annotations

import numpy as np

from runmad_drake.dynamics.residual import ROW_ACT, ROW_MB
from runmad_drake.solvers import add_sparse_cost
from runmad_drake.solvers.sparse import registered_evaluator
from runmad_drake.transcription.constraints import IMPULSE_BAND

#: Number of pelvis (root) DOFs, the first coordinates of ``q``: their rows stay exact.
N_ROOT_DOFS = 6
#: Rows of an interval's residual that are softened: the multibody rows of the 27 joint
#: DOFs. The six pelvis rows (the whole body's momentum balance) stay exact, so the body
#: must still be carried by the ground: the first stage is a model with penalised ideal
#: joint actuators added, not one that can float.
SOFT_ROWS = slice(ROW_MB + N_ROOT_DOFS, ROW_ACT)
#: The row sets :func:`soften_multibody_rows` offers: the joint rows (default) or all 33
#: multibody rows (the pelvis rows too: then the body may also be held up by penalised
#: residual forces).
ROW_SETS = {"joints": SOFT_ROWS, "all": slice(ROW_MB, ROW_ACT)}
#: Descriptions of the one-row constraints the soft stage turns into a penalty
#: (:class:`OutsideBandPenalty`, weight :data:`BAND_PENALTY_WEIGHT`): the vertical impulse
#: bands of both feet and of each foot
#: (:func:`~runmad_drake.transcription.constraints.add_vertical_impulse_band`). They rule out
#: floating (limb motion standing in for ground force) and hopping on one leg, which the
#: soft stage needs even more than the exact problem (with the joint rows free, fast limb
#: motion costs little); as hard constraints there they held IPOPT back, left out the exact
#: stage started from a floating solution.
EXACT_STAGE_CONSTRAINTS = (
    IMPULSE_BAND,
    f"{IMPULSE_BAND}_r",
    f"{IMPULSE_BAND}_l",
)
#: Weight of :class:`OutsideBandPenalty` in the soft stage [1 / BW²]: a floating solution
#: (mean vertical GRF 0.2 BW) costs 100 · 0.78² ≈ 61 for the total band alone, more than a
#: whole running gait's objective (1000 passed no more random starts: docs/performance.md).
BAND_PENALTY_WEIGHT = 100.0


class MultibodyPenalty:
    """``scale · Σ_{i ∈ SOFT_ROWS} f_i(z)²`` of one interval (a sparse evaluator).

    Args:
        interval: the interval's
            :class:`~runmad_drake.transcription.collocation.IntervalDynamicsEvaluator`
            (its last batch is reused when evaluated at the same point).
        scale: weight per interval [1 / BW²].
        rows: the residual rows penalised (default :data:`SOFT_ROWS`).
    """

    num_outputs = 1

    def __init__(self, interval, scale: float, rows: slice = SOFT_ROWS) -> None:
        if not scale > 0:
            raise ValueError(f"MultibodyPenalty scale must be > 0, got {scale}")
        self.interval = interval
        self.scale = float(scale)
        self.rows = rows
        self.num_inputs = int(interval.num_inputs)
        r, c = interval.sparsity
        self._mask = (r >= rows.start) & (r < rows.stop)
        self._rows, self._cols = r[self._mask], c[self._mask]
        self.sparsity = (
            np.zeros(self.num_inputs, dtype=np.int64),
            np.arange(self.num_inputs, dtype=np.int64),
        )

    def value(self, z: np.ndarray) -> np.ndarray:
        """Penalty ``(1,)``."""
        f = self.interval.value(z)[self.rows]
        return np.array([self.scale * float(f @ f)])

    def value_and_jacobian(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Penalty ``(1,)`` and its gradient ``(num_inputs,)``: ``2 scale Σ f_i ∇f_i``."""
        f, jac = self.interval.value_and_jacobian(z)
        grad = np.zeros(self.num_inputs)
        np.add.at(grad, self._cols, 2.0 * self.scale * f[self._rows] * jac[self._mask])
        fm = f[self.rows]
        return np.array([self.scale * float(fm @ fm)]), grad


class OutsideBandPenalty:
    """``weight · d(g(z), [lower, upper])²`` of a one-row constraint ``g`` (a sparse
    evaluator): zero inside the band, the squared distance to it outside (C¹).

    Args:
        constraint: the constraint's sparse evaluator (``num_outputs == 1``).
        lower, upper: the band, in the constraint's units.
        weight: penalty weight [1 / unit²], > 0.
    """

    num_outputs = 1

    def __init__(self, constraint, lower: float, upper: float, weight: float) -> None:
        if int(constraint.num_outputs) != 1:
            raise ValueError("OutsideBandPenalty needs a one-row constraint")
        if not weight > 0:
            raise ValueError(f"OutsideBandPenalty weight must be > 0, got {weight}")
        if not lower <= upper:
            raise ValueError(f"OutsideBandPenalty needs lower <= upper, got {lower}, {upper}")
        self.constraint = constraint
        self.lower, self.upper, self.weight = float(lower), float(upper), float(weight)
        self.num_inputs = int(constraint.num_inputs)
        self._cols = np.asarray(constraint.sparsity[1], dtype=np.int64)
        self.sparsity = (
            np.zeros(self.num_inputs, dtype=np.int64),
            np.arange(self.num_inputs, dtype=np.int64),
        )

    def _excess(self, g: float) -> float:
        return g - min(max(g, self.lower), self.upper)

    def value(self, z: np.ndarray) -> np.ndarray:
        """Penalty ``(1,)``."""
        e = self._excess(float(self.constraint.value(z)[0]))
        return np.array([self.weight * e * e])

    def value_and_jacobian(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Penalty ``(1,)`` and its gradient ``(num_inputs,)``: ``2 weight e ∇g``."""
        g, jac = self.constraint.value_and_jacobian(z)
        e = self._excess(float(g[0]))
        grad = np.zeros(self.num_inputs)
        np.add.at(grad, self._cols, 2.0 * self.weight * e * np.asarray(jac, dtype=float))
        return np.array([self.weight * e * e]), grad


def soften_multibody_rows(problem, weight: float, rows: str = "joints") -> list:
    """Replace the joint-row equalities of ``problem``'s dynamics constraints by a penalty.

    Modifies ``problem`` in place: the :data:`SOFT_ROWS` of every ``dynamics[i->i+1]``
    binding get bounds ``(−∞, ∞)``, one :class:`MultibodyPenalty` per interval (scale
    ``weight / N``) is added to the objective and to ``problem.costs["multibody_penalty"]``,
    and each of the :data:`EXACT_STAGE_CONSTRAINTS` is replaced by an
    :class:`OutsideBandPenalty` (``problem.costs[<its description>]``).

    Args:
        problem: a trajectory problem (:class:`~runmad_drake.problems.base.Problem`).
        weight: penalty weight [1 / (BW·m)²] (e.g. 10: a residual of 0.1 BW·m on every
            joint row of every interval costs 10 · 0.01 · 27 = 2.7).
        rows: ``"joints"`` (:data:`SOFT_ROWS`) or ``"all"`` (the pelvis rows too).

    Returns:
        The interval penalty cost bindings (the band penalties are in ``problem.costs``).
    """
    if not weight > 0:
        raise ValueError(f"soft-dynamics weight must be > 0, got {weight}")
    if rows not in ROW_SETS:
        raise ValueError(f"soft-dynamics rows must be one of {sorted(ROW_SETS)}, got {rows!r}")
    soft = ROW_SETS[rows]
    prog = problem.prog
    N = problem.traj.n_intervals
    out = []
    for b in prog.GetAllConstraints():
        if not b.evaluator().get_description().startswith("dynamics["):
            continue
        ev = registered_evaluator(prog, b)
        if ev is None:
            raise ValueError("soften_multibody_rows needs sparse dynamics constraints")
        lb = np.array(b.evaluator().lower_bound(), dtype=float)
        ub = np.array(b.evaluator().upper_bound(), dtype=float)
        lb[soft], ub[soft] = -np.inf, np.inf
        b.evaluator().UpdateLowerBound(lb)
        b.evaluator().UpdateUpperBound(ub)
        out.append(
            add_sparse_cost(
                prog, MultibodyPenalty(ev, weight / N, soft), b.variables(), "multibody_penalty"
            )
        )
    if not out:
        raise ValueError("the problem has no dynamics[i->i+1] constraints to soften")
    problem.costs["multibody_penalty"] = out
    for b in prog.GetAllConstraints():
        name = b.evaluator().get_description()
        if name not in EXACT_STAGE_CONSTRAINTS:
            continue
        ev = registered_evaluator(prog, b)
        if ev is None:
            raise ValueError(f"soften_multibody_rows needs a sparse {name} constraint")
        (lower,), (upper,) = b.evaluator().lower_bound(), b.evaluator().upper_bound()
        penalty = OutsideBandPenalty(ev, lower, upper, BAND_PENALTY_WEIGHT)
        problem.costs[name] = [add_sparse_cost(prog, penalty, b.variables(), name)]
        prog.RemoveConstraint(b)
    return out
