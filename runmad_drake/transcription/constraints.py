"""Constraints shared by the running problems.

* :func:`add_periodicity` — ``x_N = x_0 + shift``, ``u_N = u_0`` as linear equalities,
  with the pelvis translations shifted by ``speed · T`` (``T`` free or fixed).
* :func:`add_vertical_impulse_band` — the cycle's mean vertical ground force within a
  band around body weight (a property of every periodic motion, see there);
  :func:`check_band` is the one parser of such bands (settings and the CLI).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from runmad_drake import layout
from runmad_drake.solvers import FunctionSparseEvaluator, add_sparse_constraint


def cycle_nodes(traj, nodes: Sequence[int] | None) -> list[int]:
    """``nodes``, or by default the cycle's ``N`` distinct nodes ``0 .. N-1`` (one node
    for a static problem)."""
    return list(range(max(traj.n_nodes - 1, 1))) if nodes is None else list(nodes)


def node_state(traj, i: int) -> np.ndarray:
    """Decision variables ``[q, qdot]`` (66,) of node ``i``."""
    return np.concatenate([traj.x[i, layout.Q], traj.x[i, layout.QDOT]])


def add_periodicity(
    traj,
    translation_speed: dict[int, float] | None = None,
    exclude_states: Sequence[int] = (),
) -> None:
    """Periodicity ``x_N = x_0`` and ``u_N = u_0``, with shifted translations.

    Args:
        traj: trajectory with ``N ≥ 1``.
        translation_speed: ``{state index: speed [m/s]}``: those states satisfy
            ``x_N − x_0 = speed · T`` instead (``T`` the duration variable or value).
        exclude_states: state indices without a periodicity constraint.
    """
    if traj.n_intervals < 1:
        raise ValueError("periodicity needs a trajectory with at least one interval")
    prog = traj.prog
    shifts = dict(translation_speed or {})
    skip = set(exclude_states) | set(shifts)
    keep = np.array([j for j in range(traj.x.shape[1]) if j not in skip], dtype=np.int64)
    nk = keep.size
    A = np.hstack([np.eye(nk), -np.eye(nk)])
    prog.AddLinearEqualityConstraint(
        A, np.zeros(nk), np.concatenate([traj.x[-1, keep], traj.x[0, keep]])
    )
    nu = traj.u.shape[1]
    prog.AddLinearEqualityConstraint(
        np.hstack([np.eye(nu), -np.eye(nu)]),
        np.zeros(nu),
        np.concatenate([traj.u[-1], traj.u[0]]),
    )
    for j, v in shifts.items():
        add_advance(traj, j, v)


def add_advance(traj, j: int, speed: float) -> None:
    """``x_N[j] − x_0[j] = speed · T`` as a linear equality (``T`` the trajectory's
    duration variable or its fixed value) [m, m/s, s]."""
    prog = traj.prog
    if traj.duration is not None:
        prog.AddLinearEqualityConstraint(
            np.array([[1.0, -1.0, -speed]]),
            np.zeros(1),
            np.array([traj.x[-1, j], traj.x[0, j], traj.duration]),
        )
    else:
        prog.AddLinearEqualityConstraint(
            np.array([[1.0, -1.0]]),
            np.array([speed * traj.fixed_duration]),
            np.array([traj.x[-1, j], traj.x[0, j]]),
        )


#: Description of the impulse-band constraints (with ``_r`` / ``_l`` for one foot).
IMPULSE_BAND = "vertical_impulse_band"
#: Bands [BW] that ``runmad run`` uses by default: without the total band cold starts
#: floated, without the per-foot band they hopped on one leg (docs/performance.md). Both
#: feet: 1 BW ± 2 % (the running checks' tolerance); each foot: 0.4–0.6 BW (the data:
#: 0.46–0.48 BW per foot).
RECOMMENDED_IMPULSE_BAND = (0.98, 1.02)
RECOMMENDED_FOOT_IMPULSE_BAND = (0.4, 0.6)
#: Rows of the two feet's vertical GRF in ``dynamics.grf``'s ``(6,)`` (right, left).
_VERTICAL_GRF_ROWS = {None: [1, 4], "r": [1], "l": [4]}


def add_vertical_impulse_band(
    traj,
    dynamics,
    lower: float,
    upper: float,
    nodes: Sequence[int] | None = None,
    foot: str | None = None,
):
    """``lower <= mean_k (F_y,r + F_y,l)(q_k, q̇_k) <= upper`` [BW] over the cycle's nodes
    (with ``foot``: that foot's ``F_y`` only).

    Over a periodic cycle the body's vertical momentum returns to its start, so the
    vertical ground impulse equals ``m g T``: the mean vertical GRF is exactly 1 BW for
    the continuous dynamics. Backward Euler enforces the momentum balance only at the
    nodes, and at large ``h = T/N`` an optimiser can trade fast limb motion for ground
    force (measured: a converged N = 50 straight-running solution from a standing start
    with a mean vertical GRF of 0.19 BW and T = 1.25 s). A band around 1 BW excludes such
    solutions and costs a valid gait nothing (those are within 0.5 %).

    Per foot: in running each foot carries the body during its own stance, so each foot's
    mean is about half of it (measured data: 0.46–0.48 BW per foot). A band such as
    0.4–0.6 BW per foot rules out one-legged hopping (measured: random and standing starts
    at N = 50 with only the total band converged to hopping on one leg, 30 % / 0 % stance).

    Args:
        traj: the trajectory.
        dynamics: :class:`~runmad_drake.dynamics.residual.RunmadDynamics`
            (``grf``/``grf_and_jacobian``).
        lower, upper: band [BW], ``0 <= lower <= upper``.
        nodes: nodes in the mean (default: the ``N`` distinct nodes ``0 .. N-1``).
        foot: ``None`` (both feet, description :data:`IMPULSE_BAND`), ``"r"`` or ``"l"``
            (that foot, description ``IMPULSE_BAND + "_r"`` / ``"_l"``).

    Returns:
        The constraint binding (one row, dense in the nodes' ``q, q̇``).
    """
    if not 0 <= lower <= upper:
        raise ValueError(
            f"vertical impulse band must satisfy 0 <= lower <= upper, got {lower}, {upper}"
        )
    if foot not in _VERTICAL_GRF_ROWS:
        raise ValueError(f"foot must be None, 'r' or 'l', got {foot!r}")
    nodes = cycle_nodes(traj, nodes)
    nq, n = layout.N_DOF, len(nodes)
    vertical = np.array(_VERTICAL_GRF_ROWS[foot])

    def mean_force(per_node: np.ndarray) -> np.ndarray:
        # the nodes' forces added one after the other, in node order
        total = 0.0
        for v in per_node:
            total += v
        return np.array([total / n])

    def value(z):
        zs = z.reshape(n, 2 * nq)
        grf, _ = dynamics.grf_batch(zs[:, :nq], zs[:, nq:], False)
        return mean_force(grf[:, vertical].sum(axis=1))

    def value_and_jacobian(z):
        zs = z.reshape(n, 2 * nq)
        grf, dgrf = dynamics.grf_batch(zs[:, :nq], zs[:, nq:], True)
        jac = dgrf[:, vertical].sum(axis=1)  # (n, 66): each node's vertical rows added
        return mean_force(grf[:, vertical].sum(axis=1)), jac.reshape(-1) / n

    ev = FunctionSparseEvaluator(
        value_and_jacobian, n * 2 * nq, 1, np.zeros(n * 2 * nq), np.arange(n * 2 * nq), value
    )
    zvars = np.concatenate([node_state(traj, i) for i in nodes])
    name = IMPULSE_BAND if foot is None else f"{IMPULSE_BAND}_{foot}"
    return add_sparse_constraint(traj.prog, ev, lower, upper, zvars, name)


def _band_pair(name: str, band, what: str) -> tuple[float, float] | None:
    """``band`` as two floats ``(lower, upper)`` (or ``None``); raises ``ValueError``
    "``name`` must be a pair (lower, upper) ``what``" unless it is a pair of numbers (a
    string is not, even one of two digits)."""
    if band is None:
        return None
    message = f"{name} must be a pair (lower, upper) {what}, got {band!r}"
    if isinstance(band, str):
        raise ValueError(message)
    try:
        lower, upper = (float(v) for v in band)
    except (TypeError, ValueError):
        raise ValueError(message) from None
    return lower, upper


def check_band(name: str, band) -> tuple[float, float] | None:
    """``band`` as a ``(lower, upper)`` pair of floats [BW] (or ``None``); raises
    ``ValueError`` naming the setting ``name`` unless ``0 <= lower <= upper < inf``."""
    pair = _band_pair(name, band, "in BW")
    if pair is None:
        return None
    lower, upper = pair
    if not (0.0 <= lower <= upper < np.inf):
        raise ValueError(f"{name} must satisfy 0 <= lower <= upper < inf BW, got {band!r}")
    return lower, upper


def add_impulse_bands(traj, dynamics, total, per_foot) -> None:
    """The total band ``total`` and, for each foot, the band ``per_foot`` (each a
    ``(lower, upper)`` [BW] pair or ``None``; :func:`add_vertical_impulse_band`)."""
    total = check_band("vertical_impulse_band", total)
    per_foot = check_band("foot_impulse_band", per_foot)
    if total is not None:
        lower, upper = total
        add_vertical_impulse_band(traj, dynamics, lower, upper)
    if per_foot is not None:
        lower, upper = per_foot
        for foot in ("r", "l"):
            add_vertical_impulse_band(traj, dynamics, lower, upper, foot=foot)
