"""Initial guesses for a collocation problem.

* :func:`random_guess` — uniform within each variable's bounds, from a seeded
  generator (the paper's "random initial guess"; reproducible for a given seed).
* :func:`random_start` — the random start of a problem: :func:`random_guess` with
  neutral controls and, optionally, grounded feet (:func:`ground_random_guess`).
* :func:`guess_from_trajectory` — a known trajectory (e.g. a saved result) resampled
  periodically or linearly onto this problem's nodes.
* :func:`guess_from_static_pose` — a static pose (a standing result) repeated on every node
  of a running cycle, the pelvis advancing at the running speed.
"""

from __future__ import annotations

import numpy as np

from runmad_drake import layout


def variable_bounds(prog) -> tuple[np.ndarray, np.ndarray]:
    """Intersection of all bounding-box constraints: ``(lower, upper)`` per decision variable.

    Variables without a bound get ``(-inf, inf)``.
    """
    n = prog.num_vars()
    lo = np.full(n, -np.inf)
    hi = np.full(n, np.inf)
    for b in prog.bounding_box_constraints():
        idx = np.asarray(prog.FindDecisionVariableIndices(b.variables()), dtype=np.int64)
        c = b.evaluator()
        np.maximum.at(lo, idx, c.lower_bound())
        np.minimum.at(hi, idx, c.upper_bound())
    return lo, hi


def random_guess(prog, seed: int = 0, unbounded_range: float = 1.0) -> np.ndarray:
    """Uniform random decision vector within the bounds of ``prog``.

    Args:
        prog: the program (its bounding-box constraints define the ranges).
        seed: generator seed (``numpy.random.default_rng``).
        unbounded_range: variables with an infinite bound are drawn from
            ``[-unbounded_range, unbounded_range]`` clipped to the finite side.

    Returns:
        ``(prog.num_vars(),)`` initial guess.
    """
    lo, hi = variable_bounds(prog)
    rng = np.random.default_rng(seed)
    a = np.where(np.isfinite(lo), lo, np.minimum(-unbounded_range, hi))
    b = np.where(np.isfinite(hi), hi, np.maximum(unbounded_range, a))
    return a + (b - a) * rng.random(lo.size)


def periodic_backward_euler_rates(q: np.ndarray, duration: float) -> np.ndarray:
    """Rates of the coordinates ``q`` ``(N + 1, m)`` on the nodes of one cycle of
    ``duration`` ``T`` [s] that make backward Euler's kinematic rows hold: ``q̇_k = (q_k −
    q_{k−1}) / (T / N)`` for ``k ≥ 1``, and node 0's equal to node ``N``'s (periodic
    rates). Returns ``(N + 1, m)`` [unit of ``q`` per s]."""
    N = q.shape[0] - 1
    qd = np.empty_like(q)
    qd[1:] = np.diff(q, axis=0) / (duration / N)
    qd[0] = qd[-1]
    return qd


def resample_nodes(values: np.ndarray, n_out: int) -> np.ndarray:
    """Resample node values ``(n_in, m)`` to ``(n_out, m)`` on the normalised time [0, 1].

    Both node sets span the same normalised time from 0 to 1 inclusive (so a periodic
    ``N + 1``-node trajectory keeps its end node, including shifted translations).
    Linear interpolation; a single input node is repeated.
    """
    values = np.asarray(values, dtype=float)
    n_in = values.shape[0]
    if n_out < 1:
        raise ValueError(f"n_out must be >= 1, got {n_out}")
    if n_in == 1:
        return np.repeat(values, n_out, axis=0)
    t_in = np.linspace(0.0, 1.0, n_in)
    t_out = np.linspace(0.0, 1.0, n_out) if n_out > 1 else np.zeros(1)
    out = np.empty((n_out, values.shape[1]))
    for j in range(values.shape[1]):
        out[:, j] = np.interp(t_out, t_in, values[:, j])
    return out


def guess_from_trajectory(
    traj,
    x_nodes: np.ndarray,
    u_nodes: np.ndarray,
    duration: float | None = None,
    base: np.ndarray | None = None,
) -> np.ndarray:
    """Decision vector of ``traj`` filled from node values of another trajectory.

    Args:
        traj: the target :class:`~runmad_drake.transcription.collocation.Trajectory`.
        x_nodes: ``(n_in, 250)`` states; resampled to ``traj.n_nodes``.
        u_nodes: ``(n_in, 102)`` controls.
        duration: value for a free duration [s] (a pinned duration keeps its fixed value).
        base: vector to start from (other variables keep these values); zeros otherwise.
    """
    prog = traj.prog
    z = np.zeros(prog.num_vars()) if base is None else np.array(base, dtype=float)
    xs = resample_nodes(x_nodes, traj.n_nodes)
    us = resample_nodes(u_nodes, traj.n_nodes)
    z[traj.var_index(traj.x)] = xs
    z[traj.var_index(traj.u)] = us
    if traj.duration is not None and duration is not None:
        z[prog.FindDecisionVariableIndex(traj.duration)] = duration
    return z


def guess_from_coordinates(
    traj, q: np.ndarray, duration: float, excitation: float = 0.05
) -> np.ndarray:
    """Decision vector from coordinates on the nodes (e.g. measured kinematics).

    Rates by finite differences (``numpy.gradient`` with ``h = T / N``), contraction states
    ``s = 1`` (optimal fibre length), ``a = e = excitation``, arm controls 0, the duration
    variable (free or pinned) ``duration``.

    Args:
        traj: the trajectory (``N ≥ 1``).
        q: ``(N + 1, 33)`` coordinates [rad, m].
        duration: ``T`` [s].
        excitation: initial activation and excitation [-].

    Returns:
        ``(num_vars,)``.
    """
    from runmad_drake import layout

    n = traj.n_nodes
    q = np.asarray(q, dtype=float)
    if q.shape != (n, layout.N_DOF):
        raise ValueError(f"q must have shape ({n}, {layout.N_DOF}), got {q.shape}")
    x = np.zeros((n, layout.N_STATES))
    x[:, layout.Q] = q
    x[:, layout.QDOT] = np.gradient(q, duration / traj.n_intervals, axis=0)
    x[:, layout.S] = 1.0
    x[:, layout.A] = excitation
    u = np.zeros((n, layout.N_CONTROLS))
    u[:, layout.E] = excitation
    z = np.zeros(traj.prog.num_vars())
    z[traj.var_index(traj.x)] = x
    z[traj.var_index(traj.u)] = u
    if traj.duration is not None:
        z[traj.prog.FindDecisionVariableIndex(traj.duration)] = duration
    return z


def random_start(problem, seed: int, ground_feet: bool = True) -> np.ndarray:
    """The random start of ``problem`` (a :class:`~runmad_drake.problems.base.Problem`):
    every variable uniform within its bounds, node by node (:func:`random_guess`, the
    paper's random initial guess), the controls neutral (0, as the toolbox's random
    guesses), and with ``ground_feet`` each node's pelvis height set so that its lowest
    contact point touches the ground (:func:`ground_random_guess`): a random pelvis height
    puts the feet up to a metre into the ground, where the contact forces are thousands of
    body weights.

    Returns:
        ``(num_vars,)``.
    """
    traj = problem.traj
    z = random_guess(problem.prog, seed=seed)
    z[traj.var_index(traj.u)] = 0.0
    if ground_feet:
        ground_random_guess(problem, z)
    return z


def ground_random_guess(problem, z: np.ndarray, penetration: float = 1e-3) -> None:
    """Set each node's pelvis height in ``z`` (in place) so that the lowest contact point is
    ``penetration`` [m] below the ground, clipped to the pelvis-height bounds."""
    traj, dyn = problem.traj, problem.dynamics
    i_ty = dyn.dof_names.index("pelvis_ty")
    idx = traj.var_index(traj.x[:, layout.Q_OFFSET + i_ty])
    lo, hi = variable_bounds(problem.prog)
    xi = traj.var_index(traj.x)
    for k in range(traj.n_nodes):
        q = z[xi[k, layout.Q]].copy()
        q[i_ty] = 0.0
        lowest = dyn.contact_kinematics(q, np.zeros_like(q)).p[:, 1].min()
        z[idx[k]] = np.clip(-lowest - penetration, lo[idx[k]], hi[idx[k]])


def start_duration(problem) -> float:
    """The duration [s] of ``problem``'s trajectory in a start from a pose: the fixed one,
    else the tracking data's cycle within the settings' ``duration_bounds`` (or their
    middle without data), times the share of the cycle the trajectory spans (a half
    cycle: 1/2)."""
    traj = problem.traj
    if traj.fixed_duration is not None:
        return float(traj.fixed_duration)
    data_T = getattr(problem.data, "duration", None)
    lo, hi = problem.settings.duration_bounds
    T = float(np.clip(data_T, lo, hi)) if data_T else 0.5 * (lo + hi)
    return T * traj.n_intervals / problem.n_intervals


def guess_from_static_pose(
    problem, x_pose: np.ndarray, u_pose: np.ndarray, base: np.ndarray
) -> np.ndarray:
    """Running initial guess from a static pose (the standing result).

    Every node takes the pose ``x_pose`` ``(250,)`` and controls ``u_pose`` ``(102,)``, with
    the pelvis advancing at the problem's speed (``tx, tz = v · t``, ``ṫx, ṫz = v``) so
    that the kinematic rows and the shifted periodicity hold from the start; the duration
    is :func:`start_duration`. Other variables keep ``base``.

    Returns:
        ``(num_vars,)``.
    """
    traj = problem.traj
    names = problem.dynamics.dof_names
    T = start_duration(problem)
    n = traj.n_nodes
    phase = np.arange(n) / (n - 1)
    x = np.repeat(np.asarray(x_pose, dtype=float).reshape(1, -1), n, axis=0)
    u = np.repeat(np.asarray(u_pose, dtype=float).reshape(1, -1), n, axis=0)
    for name, v in zip(("pelvis_tx", "pelvis_tz"), problem.speed, strict=True):
        j = names.index(name)
        x[:, layout.Q_OFFSET + j] = v * T * phase
        x[:, layout.QDOT_OFFSET + j] = v
    return guess_from_trajectory(traj, x, u, duration=T, base=base)
