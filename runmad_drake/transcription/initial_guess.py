"""Initial guesses for a collocation problem.

* :func:`random_guess` — uniform within each variable's bounds, from a seeded
  generator (the paper's "random initial guess"; reproducible for a given seed).
* :func:`smooth_periodic_signals` — random smooth periodic signals within bounds, the
  pieces of a random start with consistent kinematics
  (:func:`runmad_drake.pipeline.smooth_random_guess`).
* :func:`guess_from_trajectory` — a known trajectory (e.g. a saved result) resampled
  periodically or linearly onto this problem's nodes.
"""

from __future__ import annotations

import numpy as np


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


#: Harmonics of :func:`smooth_periodic_signals` (a running cycle's joint angles are mostly
#: in their first three).
SMOOTH_HARMONICS = 3
#: Samples per period on which :func:`smooth_periodic_signals` finds each signal's peak.
_PEAK_SAMPLES = 512


def smooth_periodic_signals(
    rng: np.random.Generator,
    lower: np.ndarray,
    upper: np.ndarray,
    n_nodes: int,
    harmonics: int = SMOOTH_HARMONICS,
    unbounded_range: float = 1.0,
    max_step: np.ndarray | float = np.inf,
) -> np.ndarray:
    """Random smooth periodic signals within bounds, sampled on ``n_nodes`` nodes that span
    one period (node ``n_nodes − 1`` is one period after node 0 and equals it).

    Column ``j`` is ``m_j + A_j g_j(φ)`` at the phases ``φ = k / (n_nodes − 1)``: ``g_j`` a
    Fourier series of ``harmonics`` harmonics with standard-normal coefficients divided by
    the harmonic's number, scaled to a peak of 1 over the period; the mean ``m_j`` uniform
    in ``[lower_j, upper_j]`` and the amplitude ``A_j`` uniform in ``[0, min(m_j − lower_j,
    upper_j − m_j)]``, so every value lies within the bounds; the amplitude is then
    lowered where needed so that no two neighbouring nodes differ by more than
    ``max_step_j``.

    Args:
        rng: the generator (``numpy.random.default_rng``).
        lower, upper: ``(m,)`` bounds (an infinite side is replaced as in
            :func:`random_guess`, by ``∓unbounded_range``).
        n_nodes: nodes (≥ 1; one node gets the means).
        harmonics: harmonics per signal (≥ 1).
        unbounded_range: half-width of the range drawn for an unbounded side.
        max_step: ``(m,)`` or a scalar (≥ 0): the largest change between neighbouring
            nodes (e.g. a rate bound times the step, so that difference quotients stay
            within their bounds); default unlimited.

    Returns:
        ``(n_nodes, m)``.

    Raises:
        ValueError: naming the argument, for ``n_nodes < 1``, ``harmonics < 1``,
            ``lower > upper`` or ``max_step < 0``.
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    if n_nodes < 1:
        raise ValueError(f"n_nodes must be >= 1, got {n_nodes}")
    if harmonics < 1:
        raise ValueError(f"harmonics must be >= 1, got {harmonics}")
    if lower.shape != upper.shape or np.any(lower > upper):
        raise ValueError("lower and upper must have one shape with lower <= upper")
    max_step = np.broadcast_to(np.asarray(max_step, dtype=float), lower.shape)
    if np.any(~(max_step >= 0)):
        raise ValueError("max_step must be >= 0")
    lo = np.where(np.isfinite(lower), lower, np.minimum(-unbounded_range, upper))
    hi = np.where(np.isfinite(upper), upper, np.maximum(unbounded_range, lo))
    m = lo.size
    k = np.arange(1, harmonics + 1)
    cos_coef, sin_coef = rng.standard_normal((2, m, harmonics)) / k

    def series(phase: np.ndarray) -> np.ndarray:  # (p,) -> (p, m)
        angle = 2.0 * np.pi * np.outer(phase, k)
        return np.cos(angle) @ cos_coef.T + np.sin(angle) @ sin_coef.T

    peak = np.abs(series(np.arange(_PEAK_SAMPLES) / _PEAK_SAMPLES)).max(axis=0)
    mean = lo + (hi - lo) * rng.random(m)
    amplitude = rng.random(m) * np.minimum(mean - lo, hi - mean)
    if n_nodes == 1:
        return mean[None, :].copy()
    raw = series(np.arange(n_nodes) / (n_nodes - 1))
    steepest = np.abs(np.diff(raw / peak, axis=0)).max(axis=0)
    with np.errstate(divide="ignore"):
        amplitude = np.minimum(amplitude, max_step / steepest)
    out = mean + amplitude * raw / peak
    out[-1] = out[0]
    # a node between the peak samples may overshoot the sampled peak by a hair
    return np.clip(out, lo, hi)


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
    if traj.duration_pin is not None:  # (a pin implies the T variable)
        duration = traj.fixed_duration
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
    from runmad_drake.dynamics import layout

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
