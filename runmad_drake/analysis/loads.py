"""Loads along a runMaD trajectory: ground reactions (per foot, centre of pressure, free
moment), contact-body loads, muscle quantities and joint moments by source.

A trajectory is ``time (n,)`` [s], ``x (n, 250)`` and ``u (n, 102)`` in the node layout of
:mod:`runmad_drake.layout` (single nodes ``(250,)`` / ``(102,)`` are accepted and
treated as n = 1). All outputs are SI in the world frame (x forward, y up, z right; ground
plane y = 0). Feet are ordered right, left (index 0, 1 of the foot axis).

The force elements are the same numpy functions the implicit residual uses, so the
numbers here are what the optimizer saw.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces

from runmad_drake import constants, layout
from runmad_drake.constants import N_CONTACT_POINTS, N_DOF
from runmad_drake.dynamics import contact as contact_model
from runmad_drake.dynamics import joint_torques
from runmad_drake.dynamics import muscles as muscle_model
from runmad_drake.model.runmad import RunmadModel
from runmad_drake.simulation.systems import contact_point_kinematics

__all__ = [
    "COP_FORCE_THRESHOLD",
    "OPENSIM_COP_MIN_FORCE",
    "GroundReactions",
    "JointMoments",
    "MuscleQuantities",
    "center_of_pressure",
    "contact_body_loads",
    "contact_kinematics",
    "external_load",
    "ground_reactions",
    "joint_moments",
    "muscle_quantities",
    "net_joint_moments",
    "scheme_accelerations",
]

#: Vertical force below which the centre of pressure is undefined (NaN) [N].
COP_FORCE_THRESHOLD = 20.0
#: Vertical force [N] below which an exported load's point is its contact points' weighted
#: ground projection rather than the centre of pressure (:func:`external_load`).
OPENSIM_COP_MIN_FORCE = 1.0


def _nodes(x: ArrayLike, width: int) -> NDArray[np.float64]:
    x = np.atleast_2d(np.asarray(x, dtype=float))
    if x.shape[-1] != width:
        raise ValueError(f"expected last dimension {width}, got shape {x.shape}")
    return x


def contact_kinematics(
    model: RunmadModel, x: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Contact point positions and velocities, each (n, 16, 3) [m, m/s, world].

    Args:
        model: the loaded model.
        x: states (n, 250) (only q and q̇ are used).
    """
    x = _nodes(x, layout.N_STATES)
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    n = x.shape[0]
    p = np.empty((n, N_CONTACT_POINTS, 3))
    pd = np.empty((n, N_CONTACT_POINTS, 3))
    for k in range(n):
        q, qd = x[k, layout.Q], x[k, layout.QDOT]
        xf = np.concatenate([model.full_positions(q), model.full_velocities(q, qd)])
        p[k], pd[k] = contact_point_kinematics(model, plant, ctx, xf)
    return p, pd


def center_of_pressure(
    points: ArrayLike, forces: ArrayLike, threshold: float = COP_FORCE_THRESHOLD
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Centre of pressure on the ground plane y = 0 and free moment of a set of point forces.

    The point forces F_i at p_i (..., k, 3) are replaced by the resultant F = Σ F_i acting
    at r = (r_x, 0, r_z) plus a free moment T about the vertical axis, with the same moment
    about the origin, M = Σ p_i × F_i = r × F + (0, T, 0). Componentwise (r_y = 0):
    M_x = −r_z F_y, M_z = r_x F_y, M_y = r_z F_x − r_x F_z + T, so
    r_x = M_z/F_y, r_z = −M_x/F_y, T = M_y − r_z F_x + r_x F_z.

    Args:
        points: (..., k, 3) positions [m, world].
        forces: (..., k, 3) forces [N, world].
        threshold: where F_y ≤ threshold [N] the CoP and T are NaN.

    Returns:
        ``(cop (..., 3) [m] with cop[..., 1] = 0, free_moment (...) [N·m])``.
    """
    p = np.asarray(points, dtype=float)
    f = np.asarray(forces, dtype=float)
    F = f.sum(axis=-2)
    M = np.cross(p, f).sum(axis=-2)
    ok = F[..., 1] > threshold
    fy = np.where(ok, F[..., 1], 1.0)
    rx = M[..., 2] / fy
    rz = -M[..., 0] / fy
    T = M[..., 1] - rz * F[..., 0] + rx * F[..., 2]
    cop = np.stack([rx, np.zeros_like(rx), rz], axis=-1)
    cop[~ok] = np.nan
    T = np.where(ok, T, np.nan)
    return cop, T


@dataclass
class GroundReactions:
    """Ground reactions of a trajectory (n nodes). Foot axis: 0 = right, 1 = left.

    Attributes:
        points: (n, 16, 3) contact point positions [m, world].
        point_forces: (n, 16, 3) contact forces [N, world].
        force: (n, 2, 3) GRF per foot [N]; ``force_bw`` the same in body weights
            (BW = ``constants.BODY_WEIGHT``).
        cop: (n, 2, 3) centre of pressure per foot on y = 0 [m] (NaN where F_y ≤ threshold).
        free_moment: (n, 2) free moment about the vertical through the CoP [N·m] (NaN idem).
        total_cop, total_free_moment: the same for both feet together, (n, 3) and (n,).
    """

    points: NDArray[np.float64]
    point_forces: NDArray[np.float64]
    force: NDArray[np.float64]
    force_bw: NDArray[np.float64]
    cop: NDArray[np.float64]
    free_moment: NDArray[np.float64]
    total_cop: NDArray[np.float64]
    total_free_moment: NDArray[np.float64]
    #: contact point indices of the right and left foot (into the 16 points)
    foot_points: tuple[NDArray[np.intp], NDArray[np.intp]] = ()
    #: contact point indices of each contact body, ``{"calcn_r": ..., "toes_r": ...}``
    body_points: dict[str, NDArray[np.intp]] = field(default_factory=dict)

    @property
    def grf_bw(self) -> NDArray[np.float64]:
        """(n, 6) GRF [BW]: right ``Fx, Fy, Fz`` then left (the tracked GRF layout)."""
        return self.force_bw.reshape(-1, 6)

    def foot_load(
        self, foot: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """One foot's load in OpenSim's ExternalLoads convention (:func:`external_load`).

        Args:
            foot: 0 = right, 1 = left.
        """
        idx = self.foot_points[foot]
        return external_load(self.points[:, idx], self.point_forces[:, idx])

    def segment_loads(
        self,
    ) -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]]:
        """The load on each contact body (``calcn_r``, ``toes_r``, ``calcn_l``,
        ``toes_l``) in OpenSim's ExternalLoads convention (:func:`external_load`): applied
        to its own body, OpenSim's inverse dynamics sees the toe forces' moment about the
        mtp joint.

        Raises:
            ValueError: the reactions were made without the contact bodies' points.
        """
        if not self.body_points:
            raise ValueError("GroundReactions.body_points is empty: no contact bodies")
        return {
            body: external_load(self.points[:, idx], self.point_forces[:, idx])
            for body, idx in self.body_points.items()
        }


def external_load(
    points: ArrayLike, forces: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Point forces as one load in OpenSim's ExternalLoads convention: the resultant applied
    at a point on the ground plane plus the torque that makes it equivalent to the point
    forces (same resultant, same moment about every point; exact in every row).

    The point is continuous in time and always finite: where the vertical force F_y ≥
    :data:`COP_FORCE_THRESHOLD` the centre of pressure (the torque is then a free moment
    about the vertical only, as a force plate's); where F_y ≤ :data:`OPENSIM_COP_MIN_FORCE`
    the points' ground projections weighted by their vertical forces plus 1 N at their mean
    (in swing: the middle of the segment's contact points, moving with the foot);
    in between a smooth blend of the two.

    Args:
        points: (n, k, 3) contact point positions [m, world].
        forces: (n, k, 3) contact forces [N, world].

    Returns:
        ``(force (n, 3) [N], point (n, 3) [m] with point[:, 1] = 0, torque (n, 3) [N·m])``.
    """
    p = np.asarray(points, dtype=float)
    f = np.asarray(forces, dtype=float)
    force = f.sum(axis=1)
    moment = np.cross(p, f).sum(axis=1)  # about the origin
    ground = p.copy()
    ground[..., 1] = 0.0
    fy = np.maximum(f[..., 1], 0.0)
    w0 = OPENSIM_COP_MIN_FORCE
    spread = (np.einsum("nk,nkj->nj", fy, ground) + w0 * ground.mean(axis=1)) / (
        fy.sum(axis=1) + w0
    )[:, None]
    cop, _ = center_of_pressure(p, f, OPENSIM_COP_MIN_FORCE)
    span = COP_FORCE_THRESHOLD - OPENSIM_COP_MIN_FORCE
    s = np.clip((force[:, 1] - OPENSIM_COP_MIN_FORCE) / span, 0.0, 1.0)
    blend = (s * s * (3.0 - 2.0 * s))[:, None]  # smoothstep: C1 at both ends
    point = np.where(blend > 0.0, blend * np.nan_to_num(cop) + (1.0 - blend) * spread, spread)
    return force, point, moment - np.cross(point, force)


def ground_reactions(
    model: RunmadModel, x: ArrayLike, threshold: float = COP_FORCE_THRESHOLD
) -> GroundReactions:
    """GRF per foot [N, BW], centre of pressure and free moment along a trajectory.

    Args:
        model: the loaded model.
        x: states (n, 250).
        threshold: vertical-force threshold of the CoP [N].
    """
    p, pd = contact_kinematics(model, x)
    F = contact_model.contact_forces(p, pd, constants.BODY_WEIGHT)
    cp = model.contact_points
    right, left = cp.foot_indices("r"), cp.foot_indices("l")
    force = np.stack([F[:, right].sum(1), F[:, left].sum(1)], axis=1)
    cops, frees = [], []
    for idx in (right, left):
        c, t = center_of_pressure(p[:, idx], F[:, idx], threshold)
        cops.append(c)
        frees.append(t)
    tc, tt = center_of_pressure(p, F, threshold)
    return GroundReactions(
        points=p,
        point_forces=F,
        force=force,
        force_bw=force / constants.BODY_WEIGHT,
        cop=np.stack(cops, axis=1),
        free_moment=np.stack(frees, axis=1),
        total_cop=tc,
        total_free_moment=tt,
        foot_points=(right, left),
        body_points={
            body: np.array([i for i, b in enumerate(cp.bodies) if b == body], dtype=np.intp)
            for body in dict.fromkeys(cp.bodies)
        },
    )


def contact_body_loads(dynamics, q: ArrayLike, qd: ArrayLike) -> dict[str, float]:
    """Vertical ground contact force [BW] carried by each contact body at one pose.

    Args:
        dynamics: a :class:`~runmad_drake.dynamics.residual.RunmadDynamics` (its
            ``contact_forces`` and ``contact_bodies``).
        q: generalized positions (33,) [m, rad].
        qd: generalized velocities (33,) [m/s, rad/s].

    Returns:
        ``{body name: F_y / BW}`` for ``calcn_r``, ``toes_r``, ``calcn_l``, ``toes_l``
        (BW = ``constants.BODY_WEIGHT``; world y up).
    """
    F = dynamics.contact_forces(np.asarray(q, dtype=float), np.asarray(qd, dtype=float))
    return {
        body.name(): float(F[idx, 1].sum() / constants.BODY_WEIGHT)
        for body, _, _, idx in dynamics.contact_bodies
    }


@dataclass
class MuscleQuantities:
    """Muscle quantities along a trajectory, each (n, 92) (toolbox muscle order).

    Attributes:
        force: tendon (SEE) force = muscle force [N].
        l_mtu: muscle-tendon length [m].
        l_ce: CE (fibre) length [m]; ``l_ce_norm`` in l_CE,opt.
        pennation: pennation angle φ [rad].
        v_ce: fibre velocity l_CE,opt ṡ cos φ [m/s] (negative = shortening).
        ce_power: power delivered by the CE, −F_CE v_CE [W] (positive when shortening).
        sdot: the ṡ used [1/s].
    """

    force: NDArray[np.float64]
    l_mtu: NDArray[np.float64]
    l_ce: NDArray[np.float64]
    l_ce_norm: NDArray[np.float64]
    pennation: NDArray[np.float64]
    v_ce: NDArray[np.float64]
    ce_power: NDArray[np.float64]
    sdot: NDArray[np.float64]


def _params(model: RunmadModel) -> tuple[muscle_model.MuscleParameters, muscle_model.MusclePaths]:
    p = muscle_model.MuscleParameters.from_records(model.muscle_records)
    paths = muscle_model.MusclePaths(
        model.dof_names, model.muscle_records, model.sidecar["fit_range_rad"]
    )
    return p, paths


def muscle_quantities(
    model: RunmadModel,
    x: ArrayLike,
    xdot: ArrayLike | None = None,
    time: ArrayLike | None = None,
) -> MuscleQuantities:
    """Muscle forces, lengths, velocities and CE power along a trajectory.

    ṡ is taken from ``xdot`` (n, 250) if given (e.g. the collocation's derivatives), else
    from ``np.gradient(s, time)`` if ``time`` (n,) [s] is given, else solved from the
    contraction dynamics at each node (:func:`muscles.contraction_velocity`, the forward
    dynamics' ṡ).

    Args:
        model: the loaded model.
        x: states (n, 250).
        xdot: state derivatives (n, 250), optional.
        time: node times (n,) [s], optional.
    """
    x = _nodes(x, layout.N_STATES)
    p, paths = _params(model)
    q, s, a = x[:, layout.Q], x[:, layout.S], x[:, layout.A]
    L = paths.lengths(q)
    if xdot is not None:
        sdot = _nodes(xdot, layout.N_STATES)[:, layout.S]
    elif time is not None and x.shape[0] > 1:
        sdot = np.gradient(s, np.asarray(time, dtype=float), axis=0)
    else:
        sdot = muscle_model.contraction_velocity(L, s, a, p)
    lce, cos = muscle_model.fiber_length_and_pennation(s, p)
    return MuscleQuantities(
        force=muscle_model.tendon_force(L, s, p),
        l_mtu=L,
        l_ce=lce * p.lopt,
        l_ce_norm=lce,
        pennation=np.arccos(np.clip(cos, -1.0, 1.0)),
        v_ce=sdot * cos * p.lopt,
        ce_power=muscle_model.ce_power(s, sdot, a, p),
        sdot=sdot,
    )


@dataclass
class JointMoments:
    """Generalized forces on the 33 DOFs produced by the actuators, each (n, 33).

    [N·m] on rotational DOFs, [N] on the pelvis translations (there only 0: no actuator acts
    on the pelvis).

    Attributes:
        muscle: τ_mus = −Σ_i (∂l_MTU,i/∂q)ᵀ F_SEE,i (S12).
        passive: passive joint moments (S13–S14, including damping).
        arm: arm torques 10 N·m · m (S15).
        total: muscle + passive + arm; for a dynamically consistent trajectory this equals
            the inverse-dynamics joint moments (:func:`net_joint_moments`).
    """

    muscle: NDArray[np.float64]
    passive: NDArray[np.float64]
    arm: NDArray[np.float64]
    total: NDArray[np.float64]


def joint_moments(model: RunmadModel, x: ArrayLike, u: ArrayLike) -> JointMoments:
    """Joint moments of the muscles, passive elements and arm actuators.

    Args:
        model: the loaded model.
        x: states (n, 250); u: controls (n, 102).
    """
    x = _nodes(x, layout.N_STATES)
    u = _nodes(u, layout.N_CONTROLS)
    p, paths = _params(model)
    q, qd, s = x[:, layout.Q], x[:, layout.QDOT], x[:, layout.S]
    L, J, _ = paths.lengths_and_jacobian(q, dense=True)
    F = muscle_model.tendon_force(L, s, p)
    mus = -np.einsum("nmj,nm->nj", J, F)
    pas = joint_torques.PassiveJointMoments.from_records(model.dofs.records).moments(q, qd)
    arm = joint_torques.ArmTorques.from_records(model.dofs.records).torques(u[:, layout.M])
    return JointMoments(mus, pas, arm, mus + pas + arm)


def net_joint_moments(
    model: RunmadModel,
    x: ArrayLike,
    qddot: ArrayLike | None = None,
    time: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Inverse-dynamics joint moments (n, 33) [N·m, N]: what the actuators must produce.

    τ_net = M q̈ + c(q, q̇) − τ_g(q) − J_cᵀ F_c (minimal coordinates, via Drake's
    ``CalcInverseDynamics`` on the full plant and Gᵀ, with the 16 contact forces of the
    model applied at the contact points). The pelvis rows are the residual forces and
    moments (≈ 0 for a dynamically consistent motion).

    Args:
        model: the loaded model.
        x: states (n, 250).
        qddot: accelerations (n, 33); if omitted, ``np.gradient(q̇, time)``.
        time: node times (n,) [s] (needed without ``qddot``).
    """
    x = _nodes(x, layout.N_STATES)
    q, qd = x[:, layout.Q], x[:, layout.QDOT]
    if qddot is None:
        if time is None or x.shape[0] < 2:
            raise ValueError("give qddot, or time with at least 2 nodes")
        qdd = np.gradient(qd, np.asarray(time, dtype=float), axis=0)
    else:
        qdd = _nodes(qddot, N_DOF)
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    pts, vel = contact_kinematics(model, x)
    Fc = contact_model.contact_forces(pts, vel, constants.BODY_WEIGHT)
    frames = model.contact_points.frames
    world = plant.world_frame()
    out = np.empty((x.shape[0], N_DOF))
    for k in range(x.shape[0]):
        model.set_state(ctx, q[k], qd[k])
        forces = MultibodyForces(plant)
        plant.CalcForceElementsContribution(ctx, forces)
        tau = plant.CalcInverseDynamics(ctx, model.full_accelerations(q[k], qd[k], qdd[k]), forces)
        for i, fr in enumerate(frames):
            Jv = plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, fr, np.zeros(3), world, world
            )
            tau -= Jv.T @ Fc[k, i]
        out[k] = model.minimal_forces(q[k], tau)
    return out


def scheme_accelerations(result) -> NDArray[np.float64]:
    """The generalized accelerations (n, 33) [rad/s², m/s²] the transcription's dynamics
    hold with at each node: the backward-Euler rates ``(q̇_k − q̇_{k−1}) / h``.

    Node 0 starts the first interval and carries no dynamics row. In a cycle that includes
    its end node (the last node is node 0 again; on a circle, node 0 turned by the pelvis
    heading gained over the cycle, so the pelvis_tx/tz rates are turned back) it gets the
    last node's rates; in a periodic cycle without it, the rate of the step from the last
    node round to node 0; in an open trajectory node 1's. On a circle node 0 is not the
    last node's dynamics turned: the contact model's friction acts per ground axis (the
    toolbox's), so its forces at a turned foot velocity differ; there only nodes 1…n−1
    satisfy the dynamics with these rates. A static pose (one node) has zero
    accelerations. For the midpoint scheme the dynamics hold between nodes, so these node
    rates are not exactly those the optimizer saw.

    Args:
        result: a :class:`~runmad_drake.io.results.Result`.
    """
    qd = np.asarray(result.x[:, layout.QDOT], dtype=float)
    n = qd.shape[0]
    qdd = np.zeros_like(qd)
    if n < 2:
        return qdd
    qdd[1:] = np.diff(qd, axis=0) / np.diff(np.asarray(result.time, dtype=float))[:, None]
    q = result.x[:, layout.Q]
    turn = q[-1, layout.I_ROT] - q[0, layout.I_ROT]  # node n-1 is node 0 turned about y
    c, s = np.cos(turn), np.sin(turn)

    def turned_back(v):  # R_y(-turn) (x, z) = (c x - s z, s x + c z)
        out = v.copy()
        out[layout.I_TX], out[layout.I_TZ] = (c * v[layout.I_TX] - s * v[layout.I_TZ],
                                              s * v[layout.I_TX] + c * v[layout.I_TZ])  # fmt: skip
        return out

    cycle = result.periodic or "radius" in result.problem  # a straight or a curved cycle
    if cycle and result.includes_end:  # the last node is node 0 (turned on a circle)
        qdd[0] = turned_back(qdd[-1])
    elif result.periodic:  # node 0 follows the last node after the cycle's last step
        qdd[0] = (qd[0] - qd[-1]) / (result.duration - result.time[-1])
    else:
        qdd[0] = qdd[1]
    return qdd
