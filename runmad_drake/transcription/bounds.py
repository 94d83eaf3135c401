"""Variable bounds of one node (paper Table S2 and the toolbox's defaults).

Bounds are built from the sidecar's DOF records (``dofs.csv`` columns:
``paper_bound_standing_lower/upper``, ``paper_bound_running_lower/upper`` [rad or m]).

Non-DOF bounds (toolbox ``Gait3d`` states table; ``../shared/README.md``):

* ``qdot`` ∈ [−30, 30] rad/s or m/s,
* ``s`` ∈ [−1, 3] (normalised by ``l_CE,opt``),
* ``a``, ``e`` ∈ [0, 5] (the toolbox's range; the optimum stays in [0, 1]),
* arm torque controls ``m`` ∈ [−5, 5] (× 10 N·m).

Standing (paper): ``pelvis_rotation``, ``pelvis_tx``, ``pelvis_tz`` fixed at 0,
``pelvis_ty`` ∈ [0.5, 1.5] m. Running: the table's running ranges, ``pelvis_tx``,
``pelvis_tz`` ∈ [−5, 5] m and ``pelvis_ty`` ∈ [−1, 2] m as the toolbox's running3D.m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from runmad_drake import constants, layout

QDOT_LIMIT = 30.0
S_RANGE = (-1.0, 3.0)
ACTIVATION_RANGE = (0.0, 5.0)
ARM_CONTROL_RANGE = (-constants.ARM_CONTROL_LIMIT, constants.ARM_CONTROL_LIMIT)

MODES = ("standing", "running")


@dataclass(frozen=True)
class NodeBounds:
    """Lower/upper bounds of one node's states ``(250,)`` and controls ``(102,)``."""

    x_lower: np.ndarray
    x_upper: np.ndarray
    u_lower: np.ndarray
    u_upper: np.ndarray

    def copy(self) -> NodeBounds:
        """A deep copy (the arrays can then be edited)."""
        return NodeBounds(
            self.x_lower.copy(), self.x_upper.copy(), self.u_lower.copy(), self.u_upper.copy()
        )


def _f(value) -> float:
    return float("nan") if value is None else float(value)


def node_bounds(dofs: list[dict], mode: str) -> NodeBounds:
    """Bounds of one node for ``mode`` ``"standing"`` or ``"running"``.

    Args:
        dofs: the 33 DOF records of the sidecar (toolbox order).
        mode: which column set of paper Table S2 to use.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if len(dofs) != layout.N_DOF:
        raise ValueError(f"expected {layout.N_DOF} DOF records, got {len(dofs)}")
    xl = np.empty(layout.N_STATES)
    xu = np.empty(layout.N_STATES)
    lo = np.array([_f(d[f"paper_bound_{mode}_lower"]) for d in dofs])
    hi = np.array([_f(d[f"paper_bound_{mode}_upper"]) for d in dofs])
    names = [d["name"] for d in dofs]
    idx = {n: i for i, n in enumerate(names)}
    if mode == "standing":
        for n in ("pelvis_rotation", "pelvis_tx", "pelvis_tz"):
            lo[idx[n]] = hi[idx[n]] = 0.0
        lo[idx["pelvis_ty"]], hi[idx["pelvis_ty"]] = 0.5, 1.5
    else:
        for n in ("pelvis_tx", "pelvis_tz"):
            lo[idx[n]], hi[idx[n]] = -5.0, 5.0
        lo[idx["pelvis_ty"]], hi[idx["pelvis_ty"]] = -1.0, 2.0
    if np.any(~np.isfinite(lo)) or np.any(~np.isfinite(hi)) or np.any(lo > hi):
        bad = [names[i] for i in np.flatnonzero(~(lo <= hi))]
        raise ValueError(f"invalid {mode} bounds for DOFs {bad}")
    xl[layout.Q], xu[layout.Q] = lo, hi
    xl[layout.QDOT], xu[layout.QDOT] = -QDOT_LIMIT, QDOT_LIMIT
    xl[layout.S], xu[layout.S] = S_RANGE
    xl[layout.A], xu[layout.A] = ACTIVATION_RANGE
    ul = np.empty(layout.N_CONTROLS)
    uu = np.empty(layout.N_CONTROLS)
    ul[layout.E], uu[layout.E] = ACTIVATION_RANGE
    ul[layout.M], uu[layout.M] = ARM_CONTROL_RANGE
    return NodeBounds(xl, xu, ul, uu)


def add_node_bounds(prog, x_vars: np.ndarray, u_vars: np.ndarray, bounds: NodeBounds) -> None:
    """Add bounding-box constraints on every node of ``x_vars`` ``(n, 250)`` and
    ``u_vars`` ``(n, 102)`` (one binding for all states, one for all controls)."""
    x_vars = np.atleast_2d(x_vars)
    u_vars = np.atleast_2d(u_vars)
    n = x_vars.shape[0]
    prog.AddBoundingBoxConstraint(
        np.tile(bounds.x_lower, n), np.tile(bounds.x_upper, n), x_vars.reshape(-1)
    )
    prog.AddBoundingBoxConstraint(
        np.tile(bounds.u_lower, n), np.tile(bounds.u_upper, n), u_vars.reshape(-1)
    )
