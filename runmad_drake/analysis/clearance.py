"""Distances between the legs' clearance spheres along a result (the leg-clearance report
of ``summary.json`` and the worst-frame figure); the spheres are those of the clearance
constraints (:mod:`runmad_drake.transcription.clearance`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from runmad_drake import layout
from runmad_drake.transcription.clearance import (
    DEFAULT_SPHERES,
    Sphere,
    SphereKinematics,
    default_pairs,
)


def surface_distances(
    kin: SphereKinematics, q: np.ndarray, pairs: Sequence[tuple[int, int]]
) -> np.ndarray:
    """Surface-to-surface distance ``‖p_i − p_j‖ − ρ_i − ρ_j`` [m] per pair (n_pairs,)."""
    pr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    p = kin.positions(q)
    d = np.linalg.norm(p[pr[:, 0]] - p[pr[:, 1]], axis=1)
    return d - kin.radii[pr[:, 0]] - kin.radii[pr[:, 1]]


def min_leg_distance(
    model,
    q_nodes: np.ndarray,
    spheres: Sequence[Sphere] = DEFAULT_SPHERES,
    pairs: Sequence[tuple[int, int]] | None = None,
) -> dict:
    """Minimum surface distance between the two legs' spheres over a trajectory.

    Args:
        model: the loaded model.
        q_nodes: ``(n, 33)`` coordinates per node (or ``(n, 250)`` states).
        pairs: default: right leg × left leg (:func:`default_pairs` with ``arms=False``).

    Returns:
        ``{"min": m [m], "node": k, "pair": (name_i, name_j), "per_node": (n,) [m]}``.
    """
    q_nodes = np.atleast_2d(np.asarray(q_nodes, dtype=float))[:, : layout.N_DOF]
    kin = SphereKinematics(model, spheres)
    pairs = default_pairs(kin.spheres, legs=True, arms=False) if pairs is None else list(pairs)
    dist = np.array([surface_distances(kin, q, pairs) for q in q_nodes])
    k, j = np.unravel_index(int(np.argmin(dist)), dist.shape)
    i_a, i_b = pairs[j]
    return {
        "min": float(dist[k, j]),
        "node": int(k),
        "pair": (kin.spheres[i_a].name, kin.spheres[i_b].name),
        "per_node": dist.min(axis=1),
    }
