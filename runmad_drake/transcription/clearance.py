"""No interpenetration of body segments: sphere-pair clearance constraints.

Every guarded segment carries a few spheres fixed to its body (a capsule sampled by
spheres). For a pair of spheres ``i`` (body ``A``) and ``j`` (body ``B``) the constraint at
one node is the smooth inequality

    g_ij(q) = ‖p_i(q) − p_j(q)‖² − (ρ_i + ρ_j + c)² ≥ 0        [m²]

with ``p`` the sphere centres in the world frame [m], ``ρ`` their radii [m] and ``c`` the
clearance [m] (default 1 cm). Its gradient with respect to the 33 minimal coordinates is
exact: ``∂g/∂q = 2 (p_i − p_j)ᵀ (J_i − J_j) G(q)`` with ``J`` Drake's translational
Jacobians ``CalcJacobianTranslationalVelocity(kV)`` (all joints are 1-dof, so
``q̇_full = v_full`` and ``J = ∂p/∂q_full``) and ``G = ∂q_full/∂q`` the knee map.

Spheres (:data:`DEFAULT_SPHERES`) are defined in the neutral pose (all DOFs at the .osim
defaults, pelvis at (0, 1, 0) m) as points along the segment axes and converted to the
body frames; radii are sized from the segment geometry of the model (bone lengths from
the joint centres: femur 0.396 m, tibia 0.43 m, calcaneus-toe 0.18 m, humerus 0.29 m,
forearm 0.25 m) and kept slightly *below* typical soft-tissue radii so that the
measured running data satisfy the constraint with margin (the goal is to stop legs
passing through each other, not to model soft-tissue contact):

* thigh (``femur``): at 25/55/85 % of hip→knee, radii 6.0/5.0/4.0 cm,
* shank (``tibia``): at 20/50/85 % of knee→ankle, radii 4.5/4.0/3.5 cm,
* foot: calcaneus heel and mid-foot (3.5, 3.0 cm), toes (2.5 cm),
* trunk (``torso``): 3 spheres along the trunk axis, radius 10 cm; ``pelvis``: 1 sphere
  radius 9 cm,
* arm: upper arm 2 × 4 cm, forearm 2 × 3.5 cm (on ``ulna``), hand 3.5 cm.

Pairs (:func:`default_pairs`): every right-leg sphere against every left-leg sphere
(thigh, shank, foot: 9 × 9 = 81) and every arm sphere against every trunk/pelvis sphere
of the same side's trunk (5 × 4 per arm = 40): 121 sphere pairs per node.

Why one row per sphere pair: measured at N = 50 (curved running, data start) the 121 rows
per node make MUMPS's factor 16 % larger than without clearance; one smooth-minimum row per
segment pair was 6 % smaller but moved no outcome (docs/performance.md, "Levers tried").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from runmad_drake import layout
from runmad_drake.solvers import add_sparse_constraint

#: Default clearance between sphere surfaces [m].
DEFAULT_CLEARANCE = 0.01


@dataclass(frozen=True)
class Sphere:
    """A sphere fixed to a body.

    Attributes:
        name: label (e.g. ``"thigh_r_1"``).
        body: Drake body name.
        group: segment group (``"thigh"``, ``"shank"``, ``"foot"``, ``"trunk"``, ``"arm"``).
        side: ``"r"``, ``"l"`` or ``""`` (trunk).
        center_neutral: centre in the world frame at the neutral pose [m], (3,).
        radius: [m].
    """

    name: str
    body: str
    group: str
    side: str
    center_neutral: tuple[float, float, float]
    radius: float


def _lerp(a, b, t):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return tuple(float(v) for v in a + t * (b - a))


def _side_spheres(side: str) -> list[Sphere]:
    """Spheres of one side at the neutral pose (world coordinates from the model)."""
    s = 1.0 if side == "r" else -1.0
    hip = (-0.071, 0.934, s * 0.084)
    knee = (-0.075, 0.538, s * 0.084)
    ankle = (-0.075, 0.108, s * 0.084)
    out = []
    for k, (t, rad) in enumerate(((0.25, 0.060), (0.55, 0.050), (0.85, 0.040))):
        out.append(
            Sphere(f"thigh_{side}_{k}", f"femur_{side}", "thigh", side, _lerp(hip, knee, t), rad)
        )
    for k, (t, rad) in enumerate(((0.20, 0.045), (0.50, 0.040), (0.85, 0.035))):
        out.append(
            Sphere(f"shank_{side}_{k}", f"tibia_{side}", "shank", side, _lerp(knee, ankle, t), rad)
        )
    # calcn origin (-0.124, 0.066, ±0.091); contact points at y = -0.02, x 0..0.15 (calcn)
    out.append(
        Sphere(f"foot_{side}_0", f"calcn_{side}", "foot", side, (-0.09, 0.075, s * 0.091), 0.035)
    )
    out.append(
        Sphere(f"foot_{side}_1", f"calcn_{side}", "foot", side, (0.0, 0.07, s * 0.091), 0.030)
    )
    out.append(
        Sphere(f"foot_{side}_2", f"toes_{side}", "foot", side, (0.08, 0.07, s * 0.092), 0.025)
    )
    shoulder = (-0.098, 1.453, s * 0.170)
    elbow = (-0.084, 1.167, s * 0.160)
    wrist = (-0.066, 0.918, s * 0.176)
    out.append(
        Sphere(f"arm_{side}_0", f"humerus_{side}", "arm", side, _lerp(shoulder, elbow, 0.40), 0.040)
    )
    out.append(
        Sphere(f"arm_{side}_1", f"humerus_{side}", "arm", side, _lerp(shoulder, elbow, 0.80), 0.040)
    )
    out.append(
        Sphere(f"arm_{side}_2", f"ulna_{side}", "arm", side, _lerp(elbow, wrist, 0.35), 0.035)
    )
    out.append(
        Sphere(f"arm_{side}_3", f"ulna_{side}", "arm", side, _lerp(elbow, wrist, 0.75), 0.035)
    )
    out.append(
        Sphere(f"arm_{side}_4", f"hand_{side}", "arm", side, _lerp(elbow, wrist, 1.15), 0.035)
    )
    return out


def _trunk_spheres() -> list[Sphere]:
    lumbar = (-0.101, 1.082, 0.0)
    neck = (-0.101, 1.45, 0.0)
    out = [
        Sphere(f"trunk_{k}", "torso", "trunk", "", _lerp(lumbar, neck, t), 0.10)
        for k, t in enumerate((0.15, 0.45, 0.75))
    ]
    out.append(Sphere("pelvis_0", "pelvis", "trunk", "", (-0.07, 0.98, 0.0), 0.09))
    return out


#: The default sphere set (right side, left side, trunk).
DEFAULT_SPHERES: tuple[Sphere, ...] = (*_side_spheres("r"), *_side_spheres("l"), *_trunk_spheres())

LEG_GROUPS = ("thigh", "shank", "foot")


def default_pairs(
    spheres: Sequence[Sphere] = DEFAULT_SPHERES, legs: bool = True, arms: bool = True
) -> list[tuple[int, int]]:
    """Index pairs into ``spheres``: right leg × left leg, and each arm × trunk."""
    pairs = []
    if legs:
        right = [i for i, s in enumerate(spheres) if s.group in LEG_GROUPS and s.side == "r"]
        left = [i for i, s in enumerate(spheres) if s.group in LEG_GROUPS and s.side == "l"]
        pairs += [(i, j) for i in right for j in left]
    if arms:
        trunk = [i for i, s in enumerate(spheres) if s.group == "trunk"]
        arm = [i for i, s in enumerate(spheres) if s.group == "arm"]
        pairs += [(i, j) for i in arm for j in trunk]
    return pairs


class SphereKinematics:
    """World positions of the spheres and their exact Jacobians wrt the 33 coordinates.

    Args:
        model: :class:`~runmad_drake.model.runmad.RunmadModel`.
        spheres: the sphere set (centres given at the neutral pose).
    """

    def __init__(self, model, spheres: Sequence[Sphere] = DEFAULT_SPHERES) -> None:
        self.model = model
        self.spheres = tuple(spheres)
        plant = model.plant
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.radii = np.array([s.radius for s in self.spheres])
        # Body-frame positions from the neutral pose.
        model.set_state(self.context, model.dofs.default)
        self.bodies = list(dict.fromkeys(s.body for s in self.spheres))
        self._frames, self._points, self._index = [], [], []
        for b in self.bodies:
            body = plant.GetBodyByName(b)
            X_WB = plant.EvalBodyPoseInWorld(self.context, body)
            idx = [i for i, s in enumerate(self.spheres) if s.body == b]
            p_W = np.array([self.spheres[i].center_neutral for i in idx]).T
            p_B = X_WB.inverse().multiply(p_W)
            self._frames.append(body.body_frame())
            self._points.append(np.asarray(p_B).reshape(3, -1))
            self._index.append(np.asarray(idx))
        self.body_dofs = self._body_dof_columns()
        #: (n_spheres,) sorted columns of q (33) that can move each sphere.
        self.sphere_dofs = [self.body_dofs[s.body] for s in self.spheres]

    def _body_dof_columns(self) -> dict[str, np.ndarray]:
        """For each body: the minimal coordinates whose joints are inboard of it."""
        plant, model = self.plant, self.model
        dj = model.sidecar["drake_joints"]["dofs"]
        cols: dict[str, set[int]] = {b: set() for b in self.bodies}
        for j, name in enumerate(model.dof_names):
            joint = plant.GetJointByName(dj[name]["joint"])
            affected = plant.GetBodiesKinematicallyAffectedBy([joint.index()])
            names = {plant.get_body(bi).name() for bi in affected}
            for b in self.bodies:
                if b in names:
                    cols[b].add(j)
        return {b: np.array(sorted(c), dtype=np.int64) for b, c in cols.items()}

    def positions(self, q: np.ndarray) -> np.ndarray:
        """Sphere centres (n_spheres, 3) [m, world] at ``q`` (33,)."""
        return self._positions_at(self.model.full_positions(q))

    def positions_batch(self, Q: np.ndarray) -> list[np.ndarray]:
        """:meth:`positions` of ``n`` nodes ``Q`` (n, 33): a list of ``n`` arrays
        (n_spheres, 3), each equal to ``positions(Q[k])`` bit for bit (the knee map is
        evaluated for all nodes at once, by the same formulas)."""
        qf = self.model.full_positions(np.atleast_2d(np.asarray(Q, dtype=float)))
        return [self._positions_at(qf_k) for qf_k in qf]

    def _positions_at(self, q_full: np.ndarray) -> np.ndarray:
        self.plant.SetPositions(self.context, q_full)
        out = np.empty((len(self.spheres), 3))
        world = self.plant.world_frame()
        for frame, pts, idx in zip(self._frames, self._points, self._index, strict=True):
            out[idx] = self.plant.CalcPointsPositions(self.context, frame, pts, world).T
        return out

    def positions_and_jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centres (n_s, 3) [m] and ``∂p/∂q`` (n_s, 3, 33) [m/rad or m/m]."""
        q = np.asarray(q, dtype=float)
        return self._positions_and_jacobians_at(
            self.model.full_positions(q), self.model.position_map_jacobian(q)
        )

    def positions_and_jacobians_batch(self, Q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """:meth:`positions_and_jacobians` of ``n`` nodes ``Q`` (n, 33), each pair equal
        to the single-node result bit for bit (the knee map for all nodes at once)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        qf = self.model.full_positions(Q)
        G = self.model.position_map_jacobian(Q)
        return [self._positions_and_jacobians_at(qf[k], G[k].copy()) for k in range(Q.shape[0])]

    def _positions_and_jacobians_at(
        self, q_full: np.ndarray, G: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        self.plant.SetPositions(self.context, q_full)
        n = len(self.spheres)
        p = np.empty((n, 3))
        J = np.empty((n, 3, layout.N_DOF))
        world = self.plant.world_frame()
        for frame, pts, idx in zip(self._frames, self._points, self._index, strict=True):
            p[idx] = self.plant.CalcPointsPositions(self.context, frame, pts, world).T
            Jf = self.plant.CalcJacobianTranslationalVelocity(
                self.context, JacobianWrtVariable.kV, frame, pts, world, world
            )  # (3 k, 37), rows point-major
            J[idx] = (Jf @ G).reshape(len(idx), 3, layout.N_DOF)
        return p, J


class ClearanceEvaluator:
    """``g(q) = ‖p_i − p_j‖² − (ρ_i + ρ_j + c)²`` [m²] for sphere pairs at one node.

    Input ``q`` (33,); output (n_pairs,); constraint ``g ≥ 0``. Sparse Jacobian: row
    ``k`` depends on the union of the coordinates inboard of both spheres' bodies.

    Args:
        kin: :class:`SphereKinematics`.
        pairs: ``[(i, j), ...]`` indices into ``kin.spheres``.
        clearance: ``c`` [m] (≥ 0).
    """

    def __init__(
        self, kin: SphereKinematics, pairs: Sequence[tuple[int, int]], clearance: float
    ) -> None:
        if not (np.isfinite(clearance) and clearance >= 0):
            raise ValueError(f"clearance must be a finite number >= 0 m, got {clearance}")
        if len(pairs) == 0:
            raise ValueError("clearance constraint needs at least one sphere pair")
        self.kin = kin
        self.pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        self.clearance = float(clearance)
        r = kin.radii
        self.min_dist = r[self.pairs[:, 0]] + r[self.pairs[:, 1]] + self.clearance
        self.num_inputs = layout.N_DOF
        self.num_outputs = len(self.pairs)
        rows, cols = [], []
        #: per pair: the sorted columns of ``q`` its row depends on
        self.row_columns: list[np.ndarray] = []
        for k, (i, j) in enumerate(self.pairs):
            c = np.union1d(kin.sphere_dofs[i], kin.sphere_dofs[j])
            self.row_columns.append(c)
            rows.append(np.full(c.size, k))
            cols.append(c)
        self.sparsity = (np.concatenate(rows), np.concatenate(cols))

    def value(self, q: np.ndarray) -> np.ndarray:
        """``g`` (n_pairs,) [m²]."""
        return self._gaps(self.kin.positions(q))

    def value_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``g`` (n_pairs,) and Jacobian values (nnz,) in ``sparsity`` order [m²/rad, m]."""
        return self._gaps_and_jacobian(*self.kin.positions_and_jacobians(q))

    def batch_value(self, Q: np.ndarray) -> np.ndarray:
        """``g`` of ``n`` nodes ``Q`` (n, 33): (n, n_pairs), rows equal to :meth:`value`
        bit for bit (the ``ipopt-mumps`` backend evaluates all nodes in one call)."""
        return np.stack([self._gaps(p) for p in self.kin.positions_batch(Q)])

    def batch_value_and_jacobian(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``g`` (n, n_pairs) and Jacobian values (n, nnz) of ``n`` nodes ``Q`` (n, 33),
        rows equal to :meth:`value_and_jacobian` bit for bit."""
        rows = [self._gaps_and_jacobian(p, J) for p, J in self.kin.positions_and_jacobians_batch(Q)]
        return np.stack([r[0] for r in rows]), np.stack([r[1] for r in rows])

    def _gaps(self, p: np.ndarray) -> np.ndarray:
        d = p[self.pairs[:, 0]] - p[self.pairs[:, 1]]
        return np.einsum("ij,ij->i", d, d) - self.min_dist**2

    def _gaps_and_jacobian(self, p: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        d = p[a] - p[b]
        g = np.einsum("ij,ij->i", d, d) - self.min_dist**2
        dg = 2.0 * np.einsum("ij,ijk->ik", d, J[a] - J[b])  # (n_pairs, 33)
        return g, dg[self.sparsity]  # row-major by pair, the order of ``sparsity``


@dataclass
class ClearanceConstraints:
    """Result of :func:`add_clearance_constraints`: the per-pair evaluator bound at each
    node (``g`` [m²]), the bindings and their nodes."""

    evaluator: ClearanceEvaluator
    bindings: list
    nodes: list[int]


def add_clearance_constraints(
    traj,
    model,
    clearance: float = DEFAULT_CLEARANCE,
    spheres: Sequence[Sphere] = DEFAULT_SPHERES,
    pairs: Sequence[tuple[int, int]] | None = None,
    nodes: Sequence[int] | None = None,
    description: str = "clearance",
) -> ClearanceConstraints:
    """Add the clearance rows ``≥ 0`` at ``nodes`` (default: the ``N`` distinct nodes
    ``0 … N−1``; node ``N`` is a rotated/shifted copy of node 0 on a periodic or curved
    cycle).

    Args:
        traj: the trajectory.
        model: the loaded model.
        clearance: minimum surface distance between paired spheres [m].
        spheres: sphere set; pairs: index pairs (default :func:`default_pairs`).
    """
    kin = SphereKinematics(model, spheres)
    pairs = default_pairs(kin.spheres) if pairs is None else list(pairs)
    ev = ClearanceEvaluator(kin, pairs, clearance)
    if nodes is None:
        nodes = list(range(max(traj.n_nodes - 1, 1)))
    bindings = [
        add_sparse_constraint(
            traj.prog, ev, 0.0, np.inf, traj.x[k, layout.Q], f"{description}[{k}]"
        )
        for k in nodes
    ]
    return ClearanceConstraints(ev, bindings, list(nodes))
