"""The implicit musculoskeletal dynamics ``f(x, xdot, u) = 0`` of runMaD and its Jacobian.

Layout (``runmad_drake.layout``): ``x = [q (33), qdot (33), s (92), a (92)]``,
``u = [e (92), m (10)]``; the Jacobian columns are ``[x (250) | xdot (250) | u (102)]``.

Residual rows and their scaling (each row is O(1) near running):

====================  ==========================================================  =========
rows                  equation                                                    unit
====================  ==========================================================  =========
0–32   kinematics     ``qdot − dq/dt``                                            rad/s, m/s
33–65  multibody S1   ``(M q̈ + C − G − J_cᵀ F_c − τ_mus − τ_pas − τ_arm) / BW``   BW·m, BW
66–157 activation S2  ``T_act · (ȧ − r(e)(e − a))``                               –
158–249 contraction S3 ``F_SEE − (F_CE + F_PEE) cos φ − 0.001 ṡ``                   F_max
====================  ==========================================================  =========

``BW`` = ``constants.BODY_WEIGHT`` [N] (talus massless); the multibody rows are the
generalized-force imbalance in body weights (moments in BW·m, pelvis forces in BW).

Multibody rows: Drake's ``CalcInverseDynamics`` on the full plant (37 coordinates: the
33 minimal ones plus two knee translations per leg, prescribed by the knee angle θ as
``t_x = f_x(θ)``, ``t_y = f_y(θ)``), with gravity and the 16 contact forces applied as
spatial forces at the contact points, projected onto the minimal coordinates with
``τ₃₃ = Gᵀ τ_full`` where ``G = ∂q_full/∂q`` (so ``v_full = G q̇``,
``v̇_full = G q̈ + Ġ q̇``). This is exact: the knee translations are holonomic
functions of θ and Gᵀ removes the constraint forces (d'Alembert).

Jacobian: ``∂/∂q̈ = Gᵀ M_full G``; ``∂/∂(q, q̇)`` of inverse dynamics and contact by one
of two paths (``RunmadDynamics(multibody=...)``), which agree to rounding (tested):

* ``"symbolic"`` (default): the full plant's Newton–Euler equations with gravity and the
  16 contact forces as a CasADi expression graph, differentiated by CasADi and compiled
  once per model (:mod:`runmad_drake.dynamics.multibody`); one call evaluates
  ``tau_full``, ``∂tau_full/∂(q_full, v_full)``, ``M_full`` and the contact forces with
  their Jacobian for all nodes (≈ 4 ms for 50 nodes), and numpy applies the knee map
  (chain rule with ``G``, ``∂v_full/∂(q, q̇)`` and the knee rows of ``∂v̇_full/∂(q, q̇)``).
* ``"drake"``: one forward-mode ``AutoDiffXd`` pass through Drake per node with 66
  derivatives (positions and velocities seeded; the accelerations carry no derivatives and
  ``M_full ∂v̇_full/∂(q, q̇)`` of the four knee rows is added in numpy); the contact
  points' kinematics and the 16 forces are computed in numpy from one pose/velocity query
  per contact body and enter as one AutoDiff spatial force per body (≈ 2.5 ms per node;
  pydrake holds the GIL there, so threads do not help). This path also finds the
  Jacobian's sparsity pattern, at construction.

The muscle, passive and arm terms are analytic from the sparse path Jacobian (including
the Hessian of the muscle-path polynomials), vectorised over nodes. ``residual`` (values
only) uses the same path's values (symbolic: one call for all nodes; Drake: one float
inverse dynamics per node, ≈ 0.25 ms per node).

Where the toolbox differs from the paper, we follow the paper for the contact model (the
two agree) and the toolbox's C code for the muscle (see
``runmad_drake.dynamics.muscles.contraction_residual_derivatives``).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.multibody.math import SpatialForce, SpatialForce_
from pydrake.multibody.tree import MultibodyForces_

from runmad_drake import constants, layout
from runmad_drake.dynamics import contact as contact_model
from runmad_drake.dynamics import joint_torques
from runmad_drake.dynamics import muscles as muscle_model

N_Q = layout.N_DOF
N_X = layout.N_STATES
N_U = layout.N_CONTROLS
N_W = 2 * N_X + N_U  # Jacobian columns [x | xdot | u]

ROW_KIN = 0
ROW_MB = N_Q
ROW_ACT = 2 * N_Q
ROW_CON = 2 * N_Q + layout.N_MUSCLES

#: Scale of the multibody rows: 1 / body weight [1/N].
MULTIBODY_ROW_SCALE = 1.0 / constants.BODY_WEIGHT
#: Scale of the activation rows [s].
ACTIVATION_ROW_SCALE = constants.ACTIVATION_TIME
#: Evaluation paths of the multibody rows (``RunmadDynamics(multibody=...)``).
MULTIBODY_PATHS = ("symbolic", "drake")
#: Number of (q, qdot) points whose foot forces :class:`RunmadDynamics` remembers.
GRF_CACHE_SIZE = 4096


def _knee_evaluate(fun, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(f, f', f'')`` of a knee translation function at ``theta`` ``(n,)`` [rad]."""
    if hasattr(fun, "evaluate"):
        f, d1, d2 = fun.evaluate(theta)
    else:
        f, d1, d2 = fun(theta, 0), fun(theta, 1), fun(theta, 2)
    return (np.asarray(f, dtype=float), np.asarray(d1, dtype=float), np.asarray(d2, dtype=float))


def _third_derivatives(fun, theta: np.ndarray) -> np.ndarray:
    """Third derivative ``(n,)`` [m/rad³] of a knee translation function at ``theta`` ``(n,)``
    (polynomial: exact; spline: piecewise constant ``6 d_k`` inside the knots, 0 outside)."""
    theta = np.asarray(theta, dtype=float)
    if hasattr(fun, "coefs"):  # Polynomial
        return np.polyval(np.polyder(fun.coefs, 3), theta)
    xs = fun.x
    k = np.clip(np.searchsorted(xs, theta, side="right") - 1, 0, xs.size - 2)
    inside = (theta >= xs[0]) & (theta <= xs[-1])
    return np.where(inside, 6.0 * np.asarray(fun.d)[k], 0.0)


def _cross_ad(
    a: np.ndarray, da: np.ndarray, b: np.ndarray, db: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``a × b`` ``(k, 3)`` and its derivative ``(k, 3, nd)`` from values ``(k, 3)`` and
    derivatives ``(k, 3, nd)``, with AutoDiffXd's order of operations
    (``d(x y − z w) = (dx y + x dy) − (dz w + z dw)``)."""
    out = np.empty_like(a)
    dout = np.empty(np.broadcast_shapes(da.shape, db.shape))
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        out[:, i] = a[:, j] * b[:, k] - a[:, k] * b[:, j]
        dout[:, i] = (da[:, j] * b[:, k, None] + a[:, j, None] * db[:, k]) - (
            da[:, k] * b[:, j, None] + a[:, k, None] * db[:, j]
        )
    return out, dout


_ZERO3 = np.zeros(3)


@dataclass(frozen=True)
class _KneeTerm:
    """One knee translation coordinate evaluated for a batch of ``n`` poses."""

    full: int  # Drake position index of the translation
    dof: int  # minimal index of the knee angle θ
    f: np.ndarray  # (n,) value [m]
    d1: np.ndarray  # (n,) df/dθ [m/rad]
    d2: np.ndarray  # (n,) d²f/dθ² [m/rad²]
    d3: np.ndarray | None  # (n,) d³f/dθ³ [m/rad³] or None


@dataclass(frozen=True)
class _Knee:
    dof: int  # minimal index of the knee angle
    full_tx: int
    full_ty: int
    fx: object
    fy: object


@dataclass
class ContactKinematics:
    """Positions and velocities of the contact points in the world frame for one node.

    Attributes:
        p: ``(16, 3)`` positions [m]; ``pdot``: ``(16, 3)`` velocities [m/s].
        dp: ``(16, 3, 66)`` and ``dpdot``: ``(16, 3, 66)`` derivatives with respect to
            ``[q (33), qdot (33)]`` (``None`` when not requested).
    """

    p: np.ndarray
    pdot: np.ndarray
    dp: np.ndarray | None
    dpdot: np.ndarray | None


class RunmadDynamics:
    """Implicit dynamics of the runMaD model (implements ``ImplicitDynamics``).

    Args:
        model: the loaded model (:func:`runmad_drake.model.load_runmad`).
        multibody: how the multibody rows and their derivatives are evaluated:
            ``"symbolic"`` (Newton–Euler in CasADi, compiled once per model and cached,
            :mod:`~runmad_drake.dynamics.multibody`; ≈ 6x faster than the Drake
            passes, the default), or ``"drake"`` (Drake's float plant and one ``AutoDiffXd``
            pass per node: the independent reference the tests compare against). Both give
            the same rows to rounding (tested); the Jacobian's sparsity pattern always
            comes from the Drake path.
    """

    n_states = N_X
    n_controls = N_U

    def __init__(self, model, multibody: str = "symbolic") -> None:
        if multibody not in MULTIBODY_PATHS:
            raise ValueError(
                f"multibody must be one of {list(MULTIBODY_PATHS)} (got {multibody!r})"
            )
        #: ``"symbolic"`` or ``"drake"`` (see the class docstring).
        self.multibody = multibody
        self._symbolic = None
        self.model = model
        plant = model.plant
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.plant_ad = plant.ToAutoDiffXd()
        self.context_ad = self.plant_ad.CreateDefaultContext()
        self.nq_full = plant.num_positions()
        if plant.num_velocities() != self.nq_full:
            raise ValueError("the runMaD plant must have q̇ = v (1-dof joints only)")
        dof_names = list(model.dof_names)
        self.dof_names = dof_names
        for name in dof_names + ["knee_tx_r", "knee_ty_r", "knee_tx_l", "knee_ty_l"]:
            j = plant.GetJointByName(name)
            if j.position_start() != j.velocity_start() or j.num_positions() != 1:
                raise ValueError(f"joint {name} is not a 1-dof joint with q̇ = v")
        self.full_index = np.asarray(model.dof_position_index, dtype=np.int64)
        kpos, kdof = model.knee_position_index, model.knee_dof_index
        kfun = model.knee_function_list
        # order: knee_tx_r, knee_ty_r, knee_tx_l, knee_ty_l
        self.knees = [
            _Knee(int(kdof[i]), int(kpos[i]), int(kpos[i + 1]), kfun[i], kfun[i + 1])
            for i in (0, 2)
        ]
        covered = set(self.full_index.tolist())
        for k in self.knees:
            covered |= {k.full_tx, k.full_ty}
        if covered != set(range(self.nq_full)):
            raise ValueError(
                "the plant has coordinates that are neither DOFs nor knee translations"
            )

        # Force elements.
        self.dof_records = model.dofs.records
        self.muscle_params = muscle_model.MuscleParameters.from_records(model.muscle_records)
        self.paths = muscle_model.MusclePaths(
            dof_names, model.muscle_records, model.sidecar["fit_range_rad"]
        )
        self.passive = joint_torques.PassiveJointMoments.from_records(self.dof_records)
        self.arms = joint_torques.ArmTorques.from_records(self.dof_records)

        # Contact points grouped by body (indices into the model's 16 points).
        cp = model.contact_points
        self.contact_bodies = []
        for body_name in dict.fromkeys(cp.bodies):
            idx = np.array([i for i, b in enumerate(cp.bodies) if b == body_name])
            body_ad = self.plant_ad.GetBodyByName(body_name)
            body = plant.GetBodyByName(body_name)
            self.contact_bodies.append((body, body_ad, cp.positions[idx], idx))
        self.n_contacts = len(cp.bodies)
        #: Contact body (index into ``contact_bodies``) and body-frame offset [m] per point.
        self._point_body = np.empty(self.n_contacts, dtype=np.intp)
        self._point_offsets = np.empty((self.n_contacts, 3))
        self._body_sum = np.zeros((len(self.contact_bodies), self.n_contacts))
        for j, (_, _, p_BQ, idx) in enumerate(self.contact_bodies):
            self._point_body[idx] = j
            self._point_offsets[idx] = p_BQ
            self._body_sum[j, idx] = 1.0
        #: Indices of the contact points of the right and left foot.
        self.right_points = cp.foot_indices("r")
        self.left_points = cp.foot_indices("l")
        #: (2, 16) sums of the points' forces into the right and left foot.
        self._foot_sum = np.zeros((2, self.n_contacts))
        self._foot_sum[0, self.right_points] = 1.0
        self._foot_sum[1, self.left_points] = 1.0
        #: Foot forces [BW] (and d/d[q, qdot]) computed by the residual passes, keyed by
        #: the exact bytes of (q, qdot): GRF tracking costs at the same points reuse them.
        self._grf_cache: OrderedDict[bytes, tuple[np.ndarray, np.ndarray | None]] = OrderedDict()
        #: Count of changes to ``_grf_cache``, and :meth:`grf_batch`'s last answer
        #: ``(count, q, qdot, grf, dgrf)``, valid while the count is unchanged.
        self._grf_generation = 0
        self._grf_batch_memo: tuple | None = None
        # Reused buffers and constant seeds of the Drake passes.
        nf, nd = self.nq_full, 2 * N_Q
        self._forces = MultibodyForces_[float](plant)
        self._forces_ad = MultibodyForces_[AutoDiffXd](self.plant_ad)
        self._zero3_ad = InitializeAutoDiff(np.zeros(3), np.zeros((3, 0)))[:, 0]
        self._no_grad = np.zeros((nf, 0))  # accelerations enter ID without derivatives
        cols = np.arange(N_Q)
        self._G0 = np.zeros((nf, N_Q))
        self._G0[self.full_index, cols] = 1.0
        self._seed_q0 = np.zeros((nf, nd))
        self._seed_q0[self.full_index, cols] = 1.0
        self._seed_v0 = np.zeros((nf, nd))
        self._seed_v0[self.full_index, N_Q + cols] = 1.0
        # Sparse muscle-path Jacobian: entries e = (muscle path_rows[e], DOF path_cols[e]).
        pr, pc = self.paths.sparsity
        self._path_rows, self._path_cols = np.asarray(pr, np.intp), np.asarray(pc, np.intp)
        npath = self._path_rows.size
        #: (npath, 33) 0/1 matrix summing path entries into their DOF.
        self._path_to_dof = np.zeros((npath, N_Q))
        self._path_to_dof[np.arange(npath), self._path_cols] = 1.0
        e1, e2 = [], []
        for i in range(layout.N_MUSCLES):
            ent = np.flatnonzero(self._path_rows == i)
            e1.append(np.repeat(ent, ent.size))
            e2.append(np.tile(ent, ent.size))
        self._pair_e1 = np.concatenate(e1)
        self._pair_e2 = np.concatenate(e2)
        key = self._path_cols[self._pair_e1] * N_Q + self._path_cols[self._pair_e2]
        #: (33*33, npairs) scatter of the pairs (e1, e2) of one muscle into ∂τ/∂q.
        self._pair_scatter = sp.csr_matrix(
            (np.ones(key.size), (key, np.arange(key.size))), shape=(N_Q * N_Q, key.size)
        )
        self._build_pattern()

    # ------------------------------------------------------------------ coordinate maps
    def _knee_terms(self, q: np.ndarray, third: bool = False) -> list[_KneeTerm]:
        """Knee translation functions evaluated once for a batch of poses.

        Args:
            q: ``(n, 33)`` minimal coordinates.
            third: also evaluate the third derivatives.

        Returns:
            One :class:`_KneeTerm` per translation coordinate (4), with ``(n,)`` arrays
            ``f`` [m], ``d1`` [m/rad], ``d2`` [m/rad²], ``d3`` [m/rad³] (``None`` unless
            ``third``).
        """
        out = []
        for k in self.knees:
            th = q[:, k.dof]
            for fun, i in ((k.fx, k.full_tx), (k.fy, k.full_ty)):
                f, d1, d2 = _knee_evaluate(fun, th)
                d3 = _third_derivatives(fun, th) if third else None
                out.append(_KneeTerm(i, k.dof, f, d1, d2, d3))
        return out

    def _full_state_batch(
        self,
        q: np.ndarray,
        qdot: np.ndarray,
        qddot: np.ndarray | None,
        kn: list[_KneeTerm],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(q_full, v_full, vdot_full)`` ``(n, 37)`` from ``(n, 33)`` minimal arrays."""
        n = q.shape[0]
        qf = np.empty((n, self.nq_full))
        vf = np.empty((n, self.nq_full))
        qf[:, self.full_index] = q
        vf[:, self.full_index] = qdot
        af = None
        if qddot is not None:
            af = np.empty((n, self.nq_full))
            af[:, self.full_index] = qddot
        for t in kn:
            thd = qdot[:, t.dof]
            qf[:, t.full] = t.f
            vf[:, t.full] = t.d1 * thd
            if af is not None:
                af[:, t.full] = t.d1 * qddot[:, t.dof] + t.d2 * thd * thd
        return qf, vf, af

    def full_state(self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray | None = None):
        """Drake's full positions, velocities (and accelerations) from the 33 minimal ones.

        Args:
            q, qdot, qddot: ``(33,)`` minimal coordinates [rad, m] and rates.

        Returns:
            ``(q_full, v_full, vdot_full)`` of shape ``(37,)`` (``vdot_full`` is ``None``
            when ``qddot`` is).
        """
        q2 = np.asarray(q, dtype=float).reshape(1, N_Q)
        qd2 = np.asarray(qdot, dtype=float).reshape(1, N_Q)
        qdd2 = None if qddot is None else np.asarray(qddot, dtype=float).reshape(1, N_Q)
        qf, vf, af = self._full_state_batch(q2, qd2, qdd2, self._knee_terms(q2))
        return qf[0], vf[0], None if af is None else af[0]

    def position_map_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``G = ∂q_full/∂q`` ``(37, 33)`` at ``q`` (33,)."""
        q2 = np.asarray(q, dtype=float).reshape(1, N_Q)
        return self._position_map_jacobians(self._knee_terms(q2))[0]

    def _position_map_jacobians(self, kn: list[_KneeTerm]) -> np.ndarray:
        """``G`` ``(n, 37, 33)`` of every node of a batch's knee terms."""
        G = np.broadcast_to(self._G0, (kn[0].d1.size, *self._G0.shape)).copy()
        for t in kn:
            G[:, t.full, t.dof] = t.d1
        return G

    def project(self, q: np.ndarray, tau_full: np.ndarray) -> np.ndarray:
        """Generalized forces on the 33 minimal coordinates: ``Gᵀ τ_full``.

        Args:
            q: ``(33,)`` or ``(n, 33)`` coordinates; tau_full: ``(37,)`` or ``(n, 37)``.

        Returns:
            ``(33,)`` or ``(n, 33)`` [N·m, N].
        """
        q2 = np.asarray(q, dtype=float).reshape(-1, N_Q)
        tf = np.asarray(tau_full, dtype=float).reshape(q2.shape[0], self.nq_full)
        out = self._project_batch(tf, self._knee_terms(q2))
        return out[0] if np.ndim(q) == 1 else out

    def _project_batch(self, tau_full: np.ndarray, kn: list[_KneeTerm]) -> np.ndarray:
        """``Gᵀ τ_full`` for a batch: ``(n, 37)`` -> ``(n, 33)``."""
        tau = tau_full[:, self.full_index].copy()
        for t in kn:
            tau[:, t.dof] += t.d1 * tau_full[:, t.full]
        return tau

    # ------------------------------------------------------------------ contact
    def contact_kinematics(
        self, q: np.ndarray, qdot: np.ndarray, derivatives: bool = False
    ) -> ContactKinematics:
        """World positions/velocities of the 16 contact points (and their derivatives)."""
        q2 = np.asarray(q, dtype=float).reshape(1, N_Q)
        qd2 = np.asarray(qdot, dtype=float).reshape(1, N_Q)
        kn = self._knee_terms(q2)
        qf, vf, _ = self._full_state_batch(q2, qd2, None, kn)
        if not derivatives:
            self.plant.SetPositions(self.context, qf[0])
            self.plant.SetVelocities(self.context, vf[0])
            p, pd, _ = self._contact_kinematics_float()
            return ContactKinematics(p, pd, None, None)
        self._set_ad_state(qf[0], vf[0], self._state_seeds(kn, qd2)[0])
        ck, _, _ = self._contact_kinematics_ad()
        return ck

    def _contact_kinematics_float(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points' ``p``, ``pdot`` and lever arms ``r = R p_BQ`` ``(16, 3)`` from the float
        context (already set) [m, m/s, m]; one pose/velocity query per body."""
        n = self.n_contacts
        p = np.empty((n, 3))
        pd = np.empty((n, 3))
        lever = np.empty((n, 3))
        for body, _, p_BQ, idx in self.contact_bodies:
            X = self.plant.EvalBodyPoseInWorld(self.context, body)
            V = self.plant.EvalBodySpatialVelocityInWorld(self.context, body)
            r = p_BQ @ X.rotation().matrix().T  # (k, 3)
            lever[idx] = r
            p[idx] = X.translation() + r
            pd[idx] = V.translational() + np.cross(V.rotational(), r)
        return p, pd, lever

    def _state_seeds(self, kn: list[_KneeTerm], qdot: np.ndarray) -> np.ndarray:
        """``∂[q_full, v_full]/∂[q, qdot]`` ``(n, 74, 66)`` of a batch: identity rows for
        the 33 DOFs, the knee translations' ``f'(θ)`` and ``f''(θ) θ̇`` (the chain rule both
        multibody paths apply).

        Args:
            kn: the batch's knee terms; qdot: ``(n, 33)`` minimal rates.
        """
        n, nf = qdot.shape[0], self.nq_full
        seed = np.zeros((n, 2 * nf, 2 * N_Q))
        seed[:, :nf] = self._seed_q0
        seed[:, nf:] = self._seed_v0
        for t in kn:
            seed[:, t.full, t.dof] = t.d1
            seed[:, nf + t.full, t.dof] = t.d2 * qdot[:, t.dof]
            seed[:, nf + t.full, N_Q + t.dof] = t.d1
        return seed

    def _set_ad_state(self, qf: np.ndarray, vf: np.ndarray, seed: np.ndarray) -> None:
        """Set the AutoDiff context to one node seeded with d/d[q, qdot] (66 derivatives).

        Args:
            qf, vf: ``(37,)`` full positions and velocities of the node.
            seed: its ``(74, 66)`` row of :meth:`_state_seeds`.
        """
        nf = self.nq_full
        self.plant_ad.SetPositions(self.context_ad, InitializeAutoDiff(qf, seed[:nf])[:, 0])
        self.plant_ad.SetVelocities(self.context_ad, InitializeAutoDiff(vf, seed[nf:])[:, 0])

    def _contact_kinematics_ad(self) -> tuple[ContactKinematics, np.ndarray, np.ndarray]:
        """Contact kinematics and lever arms from the AutoDiff context (already set).

        One pose and one spatial-velocity query per contact body; the points' positions,
        velocities and their derivatives follow in numpy from the body's ``R``, ``o``,
        ``ω``, ``v`` and their gradients (``p = o + R p_BQ``, ``ṗ = v + ω × r``).

        Returns:
            ``(kinematics, r, dr)``: lever arms ``r = R p_BQ`` ``(16, 3)`` [m] and
            ``dr`` ``(16, 3, 66)``.
        """
        nd = 2 * N_Q
        nb = len(self.contact_bodies)
        val = np.empty((nb, 18))
        grad = np.empty((nb, 18, nd))
        for j, (_, body, _, _) in enumerate(self.contact_bodies):
            X = self.plant_ad.EvalBodyPoseInWorld(self.context_ad, body)
            V = self.plant_ad.EvalBodySpatialVelocityInWorld(self.context_ad, body)
            vec = np.concatenate(
                [
                    X.rotation().matrix().reshape(-1),
                    X.translation(),
                    V.rotational(),
                    V.translational(),
                ]
            )
            val[j] = ExtractValue(vec)[:, 0]
            grad[j] = ExtractGradient(vec)  # (18, 66)
        b, p_BQ = self._point_body, self._point_offsets  # (16,), (16, 3)
        R, dR = val[b, :9].reshape(-1, 3, 3), grad[b, :9].reshape(-1, 3, 3, nd)
        # The sums and products below follow the order of AutoDiffXd arithmetic on the
        # per-point expressions (r = R p_BQ, ṗ = v + ω × r), so that entries that vanish
        # structurally come out exactly 0 (the sparsity pattern is found numerically).
        p0, p1, p2 = p_BQ[:, None, 0], p_BQ[:, None, 1], p_BQ[:, None, 2]
        lever = R[:, :, 0] * p0 + R[:, :, 1] * p1 + R[:, :, 2] * p2  # r = R p_BQ (16, 3)
        dlever = (
            dR[:, :, 0] * p0[:, :, None]
            + dR[:, :, 1] * p1[:, :, None]
            + dR[:, :, 2] * p2[:, :, None]
        )  # (16, 3, 66)
        w, dw = val[b, 12:15], grad[b, 12:15]
        p = val[b, 9:12] + lever
        dp = grad[b, 9:12] + dlever
        wxr, dwxr = _cross_ad(w, dw, lever, dlever)
        pd = val[b, 15:18] + wxr
        dpd = grad[b, 15:18] + dwxr
        return ContactKinematics(p, pd, dp, dpd), lever, dlever

    @staticmethod
    def _grf_key(q: np.ndarray, qdot: np.ndarray) -> bytes:
        return (
            np.ascontiguousarray(q, float).tobytes() + np.ascontiguousarray(qdot, float).tobytes()
        )

    def _foot_forces(
        self, F: np.ndarray, dF: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Foot forces [BW] ``(6,)`` (and ``(6, 66)``) from the point forces ``F``
        ``(16, 3)`` [N] (and ``dF`` ``(16, 3, 66)``) of one node."""
        grf = (self._foot_sum @ F).reshape(-1) / constants.BODY_WEIGHT
        if dF is None:
            return grf, None
        dgrf = (self._foot_sum @ dF.reshape(self.n_contacts, -1)).reshape(6, -1)
        return grf, dgrf / constants.BODY_WEIGHT

    def _remember_grf(self, key: bytes, F: np.ndarray, dF: np.ndarray | None) -> None:
        """Store the foot forces of the point forces ``F`` (and ``dF``) of one node."""
        self._store_grf(key, *self._foot_forces(F, dF))

    def _store_grf(self, key: bytes, grf: np.ndarray, dgrf: np.ndarray | None) -> None:
        """Store foot forces [BW] ``(6,)`` and their Jacobian ``(6, 66)`` (or None: values
        only, which never replace a stored Jacobian) under ``key``."""
        if dgrf is None and key in self._grf_cache and self._grf_cache[key][1] is not None:
            return
        self._grf_generation += 1
        self._grf_cache[key] = (grf, dgrf)
        self._grf_cache.move_to_end(key)
        while len(self._grf_cache) > GRF_CACHE_SIZE:
            self._grf_cache.popitem(last=False)

    def grf(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Ground reaction force of each foot [BW], ``(6,)`` = ``[Fx, Fy, Fz]`` right then
        left foot in the world frame, for ``q, qdot`` ``(33,)`` (float path; reused when a
        residual pass already computed it at exactly this point)."""
        key = self._grf_key(q, qdot)
        hit = self._grf_cache.get(key)
        if hit is not None:
            return hit[0].copy()
        F = self.contact_forces(q, qdot)
        self._remember_grf(key, F, None)
        return self._grf_cache[key][0].copy()

    def grf_and_jacobian(self, q: np.ndarray, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ground reaction force of each foot [BW] and its exact Jacobian.

        Args:
            q, qdot: ``(33,)`` coordinates and rates.

        Returns:
            ``grf`` ``(6,)`` = ``[Fx, Fy, Fz]`` right then left foot in the world frame
            [BW], and ``d grf / d[q, qdot]`` ``(6, 66)`` [BW/rad, BW s/rad, ...].

        A :meth:`residual_and_jacobian` pass computes the same quantities for each of its
        nodes and remembers them (keyed by the exact bytes of ``(q, qdot)``, the last
        :data:`GRF_CACHE_SIZE` points), so tracking costs evaluated after the constraints
        at the same point cost nothing extra; otherwise one AutoDiffXd kinematics pass.
        """
        q = np.asarray(q, float)
        qdot = np.asarray(qdot, float)
        key = self._grf_key(q, qdot)
        hit = self._grf_cache.get(key)
        if hit is not None and hit[1] is not None:
            return hit[0].copy(), hit[1].copy()
        ck = self.contact_kinematics(q, qdot, True)
        F, dF_dp, dF_dpd = contact_model.contact_forces_and_derivatives(ck.p, ck.pdot)
        dF = np.einsum("kij,kjn->kin", dF_dp, ck.dp) + np.einsum("kij,kjn->kin", dF_dpd, ck.dpdot)
        self._remember_grf(key, F, dF)
        grf, dgrf = self._grf_cache[key]
        return grf.copy(), dgrf.copy()

    def grf_batch(
        self, q: np.ndarray, qdot: np.ndarray, derivatives: bool = False
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """:meth:`grf` (or :meth:`grf_and_jacobian`) of ``n`` nodes at once.

        Args:
            q, qdot: ``(n, 33)`` coordinates and rates of the nodes.
            derivatives: also return the Jacobians.

        Returns:
            ``grf`` ``(n, 6)`` [BW] and, with ``derivatives``, ``d grf / d[q, qdot]``
            ``(n, 6, 66)`` (else ``None``); row ``k`` is what :meth:`grf` /
            :meth:`grf_and_jacobian` return for node ``k``, bit for bit (the same cache
            entries; a node not in the cache is computed by them). A repeated call with
            the same nodes and an unchanged cache returns copies of the last answer.
        """
        q = np.asarray(q, dtype=float).reshape(-1, N_Q)
        qdot = np.asarray(qdot, dtype=float).reshape(-1, N_Q)
        memo = self._grf_batch_memo
        if (
            memo is not None
            and memo[0] == self._grf_generation
            and (memo[4] is not None or not derivatives)
            and np.array_equal(memo[1], q)
            and np.array_equal(memo[2], qdot)
        ):
            return memo[3].copy(), (memo[4].copy() if derivatives else None)
        n = q.shape[0]
        grf = np.empty((n, 6))
        dgrf = np.empty((n, 6, 2 * N_Q)) if derivatives else None
        cache = self._grf_cache
        # the same bytes as _grf_key(q[k], qdot[k]), built for all nodes at once
        keys = np.ascontiguousarray(np.concatenate([q, qdot], axis=1))
        for k in range(n):
            hit = cache.get(keys[k].tobytes())
            if hit is None or (derivatives and hit[1] is None):
                if derivatives:
                    grf[k], dgrf[k] = self.grf_and_jacobian(q[k], qdot[k])
                else:
                    grf[k] = self.grf(q[k], qdot[k])
                continue
            grf[k] = hit[0]
            if derivatives:
                dgrf[k] = hit[1]
        self._grf_batch_memo = (self._grf_generation, q.copy(), qdot.copy(), grf, dgrf)
        return grf.copy(), (None if dgrf is None else dgrf.copy())

    def clear_grf_cache(self) -> None:
        """Forget all remembered foot forces (the next queries compute them anew)."""
        self._grf_cache.clear()
        self._grf_generation += 1
        self._grf_batch_memo = None

    def contact_forces(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Contact forces on the 16 points in the world frame [N], shape ``(16, 3)``."""
        ck = self.contact_kinematics(q, qdot)
        return contact_model.contact_forces(ck.p, ck.pdot)

    # ------------------------------------------------------------------ multibody rows
    def _multibody_float_batch(
        self,
        qf: np.ndarray,
        vf: np.ndarray,
        af: np.ndarray,
        kn: list[_KneeTerm],
        grf_keys: list[bytes] | None = None,
    ) -> np.ndarray:
        """Multibody generalized-force imbalance ``Gᵀ ID(q, v, v̇; gravity, contact)``
        [N·m, N] ``(n, 33)`` for a batch (``(n, 37)`` full states), without muscles,
        passive and arm torques. The 16 contact forces enter as one spatial force per
        contact body at its origin (force ``Σ F_i``, moment ``Σ r_i × F_i``). With
        ``grf_keys`` (one per node) the foot forces are remembered for :meth:`grf`."""
        if self.multibody == "symbolic":
            tau_full, F = self.symbolic_multibody.values(qf, vf, af)
            if grf_keys is not None:
                for k, key in enumerate(grf_keys):
                    self._remember_grf(key, F[k], None)
            return self._project_batch(tau_full, kn)
        plant, ctx, forces = self.plant, self.context, self._forces
        world = plant.world_frame()
        tau_full = np.empty_like(qf)
        for k in range(qf.shape[0]):
            plant.SetPositions(ctx, qf[k])
            plant.SetVelocities(ctx, vf[k])
            plant.CalcForceElementsContribution(ctx, forces)
            p, pd, lever = self._contact_kinematics_float()
            F = contact_model.contact_forces(p, pd)
            if grf_keys is not None:
                self._remember_grf(grf_keys[k], F, None)
            moment = np.cross(lever, F)
            for body, _, _, idx in self.contact_bodies:
                body.AddInForce(
                    ctx,
                    _ZERO3,
                    SpatialForce(moment[idx].sum(0), F[idx].sum(0)),
                    world,
                    forces,
                )
            tau_full[k] = plant.CalcInverseDynamics(ctx, af[k], forces)
        return self._project_batch(tau_full, kn)

    def _multibody_ad_node(
        self, qf: np.ndarray, vf: np.ndarray, af: np.ndarray, seed: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Full-plant inverse dynamics of one node and its derivatives by Drake.

        One AutoDiffXd inverse dynamics with 66 derivatives ``d/d[q, qdot]`` (the
        accelerations carry no derivatives: ``∂ID/∂v̇_full = M_full``, returned for
        :meth:`_minimal_rows`); contact forces as one AutoDiff spatial force per contact
        body, with their derivatives from numpy.

        Args:
            qf, vf, af: ``(37,)`` full positions, velocities, accelerations of the node.
            seed: its ``(74, 66)`` row of :meth:`_state_seeds`.

        Returns:
            ``tau_full`` ``(37,)`` [N·m, N], ``∂tau_full/∂[q, qdot]`` at fixed ``v̇_full``
            ``(37, 66)``, the float mass matrix ``M_full`` ``(37, 37)``, and the contact
            point forces ``F`` ``(16, 3)`` [N] with ``dF/d[q, qdot]`` ``(16, 3, 66)``.
        """
        nd = 2 * N_Q
        self._set_ad_state(qf, vf, seed)
        plant, ctx, forces = self.plant_ad, self.context_ad, self._forces_ad
        plant.CalcForceElementsContribution(ctx, forces)
        ck, lever, dlever = self._contact_kinematics_ad()
        F, dF_dp, dF_dpd = contact_model.contact_forces_and_derivatives(ck.p, ck.pdot)
        dF = np.einsum("kij,kjn->kin", dF_dp, ck.dp) + np.einsum("kij,kjn->kin", dF_dpd, ck.dpdot)
        moment, dmoment = _cross_ad(lever, dlever, F, dF)
        # one spatial force per contact body at its origin: [Σ r × F, Σ F] (nb, 6)
        S = self._body_sum  # (nb, 16)
        wrench = S @ np.concatenate([moment, F], axis=1)
        dwrench = (S @ np.concatenate([dmoment, dF], axis=1).reshape(self.n_contacts, -1)).reshape(
            -1, nd
        )
        w_ad = InitializeAutoDiff(wrench.reshape(-1), dwrench)[:, 0].reshape(-1, 6)
        world = plant.world_frame()
        for j, (_, body, _, _) in enumerate(self.contact_bodies):
            body.AddInForce(
                ctx,
                self._zero3_ad,
                SpatialForce_[AutoDiffXd](w_ad[j, :3], w_ad[j, 3:]),
                world,
                forces,
            )
        tau_full_ad = plant.CalcInverseDynamics(ctx, InitializeAutoDiff(af, self._no_grad), forces)
        self.plant.SetPositions(self.context, qf)
        M = self.plant.CalcMassMatrix(self.context)
        return ExtractValue(tau_full_ad)[:, 0], ExtractGradient(tau_full_ad), M, F, dF

    def _multibody_ad(self, q, qdot, qddot):
        """Multibody imbalance (33,) and its derivatives for one node by the Drake path:
        ``d/d[q, qdot]`` (33, 66) and ``d/dqddot = Gᵀ M G`` (33, 33)."""
        tau, D, _, _ = self.multibody_drake_batch(q, qdot, qddot)
        return tau[0], D[0, :, : 2 * N_Q], D[0, :, 2 * N_Q :]

    @property
    def symbolic_multibody(self):
        """The :class:`~runmad_drake.dynamics.multibody.SymbolicMultibody` of
        this plant (built, and compiled or loaded from the cache, on first use)."""
        if self._symbolic is None:
            from runmad_drake.dynamics.multibody import SymbolicMultibody

            cp = self.model.contact_points
            bodies = [int(self.plant.GetBodyByName(b).index()) for b in cp.bodies]
            self._symbolic = SymbolicMultibody(self.plant, (bodies, cp.positions))
        return self._symbolic

    def multibody_ad_batch(
        self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Multibody rows without muscle, passive and arm terms, with derivatives, for a
        batch of nodes, by the path chosen with ``multibody``
        (:meth:`multibody_symbolic_batch` or :meth:`multibody_drake_batch`; same inputs
        and outputs)."""
        if self.multibody == "symbolic":
            return self.multibody_symbolic_batch(q, qdot, qddot)
        return self.multibody_drake_batch(q, qdot, qddot)

    def multibody_symbolic_batch(
        self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`multibody_drake_batch` by the compiled CasADi Newton–Euler function.

        One call evaluates all nodes: the full plant's ``tau_full``, ``∂tau_full/∂[q_full,
        v_full]``, ``M_full`` and the contact forces with their Jacobian; the knee map
        then turns them into the minimal coordinates' rows by the same chain rule as the
        Drake path (:meth:`_state_seeds`, :meth:`_minimal_rows`).
        """
        q, qdot, qddot = (np.asarray(a, dtype=float).reshape(-1, N_Q) for a in (q, qdot, qddot))
        n, nf, nd = q.shape[0], self.nq_full, 2 * N_Q
        kn = self._knee_terms(q, third=True)
        qf, vf, af = self._full_state_batch(q, qdot, qddot, kn)
        tau_full, J, M, F, JF = self.symbolic_multibody.derivatives(qf, vf, af)
        seed = self._state_seeds(kn, qdot)
        dF = (JF.reshape(n, -1, 2 * nf) @ seed).reshape(n, self.n_contacts, 3, nd)
        tau, D = self._minimal_rows(tau_full, J @ seed, M, kn, qdot, qddot)
        grf = np.einsum("fc,ncx->nfx", self._foot_sum, F).reshape(n, 6)
        dgrf = np.einsum("fc,ncxd->nfxd", self._foot_sum, dF).reshape(n, 6, nd)
        return tau, D, grf / constants.BODY_WEIGHT, dgrf / constants.BODY_WEIGHT

    def _minimal_rows(
        self,
        tau_full: np.ndarray,
        dtau_full: np.ndarray,
        M: np.ndarray,
        kn: list[_KneeTerm],
        qdot: np.ndarray,
        qddot: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The 33 minimal rows and their derivatives from the full plant's, for a batch
        (both multibody paths): ``tau = Gᵀ tau_full``, ``∂tau/∂[q, qdot]`` by the chain
        rule (``∂Gᵀ/∂θ`` and the knee rows' ``∂v̇_full/∂[q, qdot]`` through ``M_full``),
        ``∂tau/∂qddot = Gᵀ M_full G``.

        Args:
            tau_full: ``(n, 37)`` [N·m, N]; dtau_full: ``(n, 37, 66)`` ``∂/∂[q, qdot]`` at
                fixed ``v̇_full``; M: ``(n, 37, 37)`` mass matrices; kn: knee terms with
                third derivatives; qdot, qddot: ``(n, 33)``.

        Returns:
            ``tau`` ``(n, 33)`` and ``D`` ``(n, 33, 99)`` = ``d tau/d[q, qdot, qddot]``.
        """
        n, nd = tau_full.shape[0], 2 * N_Q
        ga = np.zeros((n, len(kn), nd))  # ∂v̇_full/∂[q, qdot] of the knee rows
        cols = np.empty(len(kn), dtype=np.intp)
        for j, t in enumerate(kn):
            thd, thdd = qdot[:, t.dof], qddot[:, t.dof]
            ga[:, j, t.dof] = t.d2 * thdd + t.d3 * thd * thd
            ga[:, j, N_Q + t.dof] = 2.0 * t.d2 * thd
            cols[j] = t.full
        dtau_full = dtau_full + M[:, :, cols] @ ga
        tau = tau_full[:, self.full_index]
        dtau = dtau_full[:, self.full_index]
        for t in kn:
            tau[:, t.dof] += t.d1 * tau_full[:, t.full]
            dtau[:, t.dof] += t.d1[:, None] * dtau_full[:, t.full]
            dtau[:, t.dof, t.dof] += t.d2 * tau_full[:, t.full]
        G = self._position_map_jacobians(kn)
        D = np.empty((n, N_Q, 3 * N_Q))
        D[:, :, :nd] = dtau
        D[:, :, nd:] = G.transpose(0, 2, 1) @ M @ G
        return tau, D

    def multibody_drake_batch(
        self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Multibody rows without muscle, passive and arm terms, with derivatives, for a
        batch of nodes (one AutoDiffXd pass per node; see :meth:`_multibody_ad_node`).

        Args:
            q, qdot, qddot: ``(n, 33)`` coordinates [rad, m], rates, accelerations.

        Returns:
            ``tau`` ``(n, 33)`` [N·m, N] (unscaled); ``D`` ``(n, 33, 99)`` =
            ``d tau/d[q, qdot, qddot]``; foot forces ``grf`` ``(n, 6)`` [BW] (right then
            left ``[Fx, Fy, Fz]``, world frame) and ``dgrf`` ``(n, 6, 66)`` =
            ``d grf/d[q, qdot]``. Nodes are independent: any split of a batch gives the
            same rows.
        """
        q, qdot, qddot = (np.asarray(a, dtype=float).reshape(-1, N_Q) for a in (q, qdot, qddot))
        n = q.shape[0]
        kn = self._knee_terms(q, third=True)
        qf, vf, af = self._full_state_batch(q, qdot, qddot, kn)
        seed = self._state_seeds(kn, qdot)
        nodes = [self._multibody_ad_node(qf[k], vf[k], af[k], seed[k]) for k in range(n)]
        tau_full, dtau_full, M, F, dF = (np.stack(parts) for parts in zip(*nodes, strict=True))
        feet = [self._foot_forces(F[k], dF[k]) for k in range(n)]
        grf, dgrf = (np.stack(parts) for parts in zip(*feet, strict=True))
        return (*self._minimal_rows(tau_full, dtau_full, M, kn, qdot, qddot), grf, dgrf)

    # ------------------------------------------------------------------ muscles
    def _muscle_terms(self, q, s, sdot, a, derivatives):
        """Muscle lengths, forces, residuals and moments for a batch ``(n, ·)``.

        Uses only the sparse path Jacobian ``dL/dq`` at :attr:`MusclePaths.sparsity`
        (``Jd`` ``(n, nnz_path)``); the moment derivative ``∂τ_mus/∂q`` ``(n, 33, 33)`` is
        ``−Σ_i F_i ∂²L_i/∂q² − Σ_i ∂F_i/∂L_i ∂L_i/∂q ∂L_i/∂qᵀ``, the second sum scattered
        from the pairs of path entries of each muscle.
        """
        p = self.muscle_params
        n = q.shape[0]
        L, _, Jd = self.paths.lengths_and_jacobian(q, dense=False)  # (n,92), (n,npath)
        Fsee, dF_dl, dF_ds = muscle_model.tendon_force_derivatives(L, s, p)
        out = {"L": L, "Jd": Jd, "F": Fsee}
        out["tau"] = -(Jd * Fsee[:, self._path_rows]) @ self._path_to_dof
        if derivatives:
            f, df_dl, df_ds, df_dsd, df_da = muscle_model.contraction_residual_derivatives(
                L, s, sdot, a, p
            )
            out.update(f=f, df_dl=df_dl, df_ds=df_ds, df_dsd=df_dsd, df_da=df_da)
            out["dF_dl"], out["dF_ds"] = dF_dl, dF_ds
            H = self.paths.weighted_hessian(q, Fsee)  # (n, 33, 33) Σ F_i H_i
            e1, e2 = self._pair_e1, self._pair_e2
            vals = Jd[:, e1] * Jd[:, e2] * dF_dl[:, self._path_rows[e1]]  # (n, npairs)
            outer = np.asarray(self._pair_scatter @ vals.T).T.reshape(n, N_Q, N_Q)
            out["dtau_dq"] = -H - outer
        else:
            out["f"] = muscle_model.contraction_residual(L, s, sdot, a, p)
        return out

    @staticmethod
    def _split(x, xdot, u):
        x = np.atleast_2d(np.asarray(x, dtype=float))
        xdot = np.atleast_2d(np.asarray(xdot, dtype=float))
        u = np.atleast_2d(np.asarray(u, dtype=float))
        if x.shape[1] != N_X or xdot.shape != x.shape or u.shape != (x.shape[0], N_U):
            raise ValueError(
                f"expected x, xdot of shape (n, {N_X}) and u of shape (n, {N_U}); got "
                f"{x.shape}, {xdot.shape}, {u.shape}"
            )
        return x, xdot, u

    def residual(self, x: np.ndarray, xdot: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Scaled residual ``f(x, xdot, u)``, shape ``(n, 250)`` for ``(n, 250)`` inputs
        (``(250,)`` and ``(102,)`` for one node are accepted too).

        Multibody values by the ``multibody`` path (symbolic: one call for all nodes;
        Drake: one float ``CalcInverseDynamics`` per node); the muscle, passive, arm and
        activation terms are vectorised over the nodes.
        """
        x, xdot, u = self._split(x, xdot, u)
        n = x.shape[0]
        q, qd = x[:, layout.Q], x[:, layout.QDOT]
        s, a = x[:, layout.S], x[:, layout.A]
        qdd = xdot[:, layout.QDOT]
        e, m = u[:, layout.E], u[:, layout.M]
        out = np.empty((n, N_X))
        out[:, ROW_KIN:ROW_MB] = qd - xdot[:, layout.Q]
        kn = self._knee_terms(q)
        qf, vf, af = self._full_state_batch(q, qd, qdd, kn)
        keys = [self._grf_key(q[k], qd[k]) for k in range(n)]
        tau_mb = self._multibody_float_batch(qf, vf, af, kn, keys)
        mus = self._muscle_terms(q, s, xdot[:, layout.S], a, derivatives=False)
        tau_pas = self.passive.moments(q, qd)
        tau_arm = self.arms.torques(m)
        out[:, ROW_MB:ROW_ACT] = (tau_mb - mus["tau"] - tau_pas - tau_arm) * MULTIBODY_ROW_SCALE
        out[:, ROW_ACT:ROW_CON] = ACTIVATION_ROW_SCALE * muscle_model.activation_residual(
            xdot[:, layout.A], a, e, self.muscle_params
        )
        out[:, ROW_CON:] = mus["f"]
        return out

    # ------------------------------------------------------------------ Jacobian
    def _build_pattern(self) -> None:
        """Fix the sparsity pattern of ``∂f/∂[x, xdot, u]``."""
        nm = layout.N_MUSCLES
        qcols = np.arange(N_Q)
        rows, cols = [], []
        # kinematics: d/dqdot (x block) = I, d/d(dq/dt) (xdot block) = -I
        rows += [ROW_KIN + qcols, ROW_KIN + qcols]
        cols += [layout.QDOT_OFFSET + qcols, N_X + layout.Q_OFFSET + qcols]
        self._n_kin = 2 * N_Q
        # multibody block: dense (33 x 602) candidate, pruned to the structural pattern
        mb_mask = self._multibody_structure()
        r_mb, c_mb = np.nonzero(mb_mask)
        self._mb_rows, self._mb_cols = r_mb, c_mb
        rows.append(ROW_MB + r_mb)
        cols.append(c_mb)
        # activation rows: adot (xdot block), a (x), e (u)
        mi = np.arange(nm)
        rows += [ROW_ACT + mi] * 3
        cols += [N_X + layout.A_OFFSET + mi, layout.A_OFFSET + mi, 2 * N_X + layout.E_OFFSET + mi]
        # contraction rows: q of the spanned DOFs, s, sdot, a
        rows += [ROW_CON + self._path_rows, ROW_CON + mi, ROW_CON + mi, ROW_CON + mi]
        cols += [
            layout.Q_OFFSET + self._path_cols,
            layout.S_OFFSET + mi,
            N_X + layout.S_OFFSET + mi,
            layout.A_OFFSET + mi,
        ]
        self._rows = np.concatenate(rows).astype(np.int64)
        self._cols = np.concatenate(cols).astype(np.int64)
        keys = self._rows * N_W + self._cols
        if np.unique(keys).size != keys.size:
            raise AssertionError("duplicate entries in the residual's sparsity pattern")
        self._build_multibody_sources()

    def _build_multibody_sources(self) -> None:
        """Where each multibody-row entry of the pattern comes from.

        ``q``, ``qdot`` and ``qddot`` columns: the dense per-node block ``D`` ``(33, 99)``
        (AutoDiff inverse dynamics and contact, ``Gᵀ M G``, muscle moments' ``∂/∂q``,
        passive moments); ``s`` columns: path entry ``e`` (``∂L/∂q · ∂F_SEE/∂s``);
        ``m`` columns: the constant arm torque scale.
        """
        r, c = self._mb_rows, self._mb_cols
        xdd0 = N_X + layout.QDOT_OFFSET
        m0 = 2 * N_X + layout.M_OFFSET
        in_q = c < layout.QDOT_OFFSET + N_Q
        in_a = (c >= xdd0) & (c < xdd0 + N_Q)
        in_s = (c >= layout.S_OFFSET) & (c < layout.S_OFFSET + layout.N_MUSCLES)
        in_m = (c >= m0) & (c < m0 + layout.N_ARM_TORQUES)
        if not np.all(in_q | in_a | in_s | in_m):
            raise AssertionError("multibody pattern entry in an unexpected column block")
        dense = in_q | in_a
        self._mb_dense_pos = np.flatnonzero(dense)
        dcol = np.where(in_a, c - xdd0 + 2 * N_Q, c)
        self._mb_dense_src = (r * 3 * N_Q + dcol)[dense]
        path_entry = {
            (int(i), int(j)): e
            for e, (i, j) in enumerate(zip(self._path_rows, self._path_cols, strict=True))
        }
        self._mb_s_pos = np.flatnonzero(in_s)
        self._mb_s_src = np.array(
            [
                path_entry[(int(cc) - layout.S_OFFSET, int(rr))]
                for rr, cc in zip(r[in_s], c[in_s], strict=True)
            ],
            dtype=np.intp,
        )
        self._mb_m_pos = np.flatnonzero(in_m)

    def _multibody_structure(self) -> np.ndarray:
        """Boolean (33, 602) structure of the multibody rows.

        Inverse dynamics and contact: the union of the nonzeros of the exact AutoDiff
        Jacobian at three random states (a structurally nonzero entry of an analytic
        function vanishes at a random point with probability zero). Muscles: DOF pairs
        spanned by a common muscle (path Hessian), the muscle's ``s``; passive moments:
        the diagonal in ``q`` and ``qdot``; arm torques: the ``m`` controls.
        """
        rng = np.random.default_rng(20201127)
        lo = np.array([d["paper_bound_running_lower"] for d in self.dof_records])
        hi = np.array([d["paper_bound_running_upper"] for d in self.dof_records])
        mask = np.zeros((N_Q, N_W), dtype=bool)
        for _ in range(3):
            q = lo + (hi - lo) * rng.random(N_Q)
            q[self.dof_names.index("pelvis_ty")] = 0.9 + 0.1 * rng.random()
            qd = rng.uniform(-3, 3, N_Q)
            qdd = rng.uniform(-10, 10, N_Q)
            _, dtau, Mg = self._multibody_ad(q, qd, qdd)
            mask[:, layout.Q] |= dtau[:, :N_Q] != 0
            mask[:, layout.QDOT] |= dtau[:, N_Q:] != 0
            mask[:, N_X + layout.QDOT_OFFSET : N_X + layout.QDOT_OFFSET + N_Q] |= Mg != 0
        for i in range(layout.N_MUSCLES):
            d = self.paths.jacobian_cols[self.paths.jacobian_rows == i]
            mask[np.ix_(d, layout.Q_OFFSET + d)] = True
            mask[d, layout.S_OFFSET + i] = True
        diag = np.arange(N_Q)
        pas = self.passive.active
        mask[diag[pas], layout.Q_OFFSET + diag[pas]] = True
        mask[diag[pas], layout.QDOT_OFFSET + diag[pas]] = True
        arm_dofs = self.arms.dof_indices
        mask[arm_dofs, 2 * N_X + layout.M_OFFSET + np.arange(arm_dofs.size)] = True
        return mask

    @property
    def jacobian_sparsity(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, cols)`` of the residual Jacobian in ``[x | xdot | u]`` columns."""
        return self._rows, self._cols

    @cached_property
    def nnz(self) -> int:
        """Number of structural nonzeros of the residual Jacobian per node."""
        return int(self._rows.size)

    def residual_and_jacobian(
        self, x: np.ndarray, xdot: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Residual ``(n, 250)`` and Jacobian values ``(n, nnz)`` in ``jacobian_sparsity``
        order, for inputs ``x, xdot (n, 250)``, ``u (n, 102)``.

        The multibody rows by the ``multibody`` path (symbolic: one compiled call for all
        nodes; Drake: one AutoDiffXd pass and one float mass matrix per node); everything
        else is vectorised over the nodes.
        """
        x, xdot, u = self._split(x, xdot, u)
        n = x.shape[0]
        q, qd = x[:, layout.Q], x[:, layout.QDOT]
        s, a = x[:, layout.S], x[:, layout.A]
        qdd, sdot, adot = xdot[:, layout.QDOT], xdot[:, layout.S], xdot[:, layout.A]
        e, m = u[:, layout.E], u[:, layout.M]
        p = self.muscle_params
        f = np.empty((n, N_X))
        f[:, ROW_KIN:ROW_MB] = qd - xdot[:, layout.Q]
        # D: per node [d/dq | d/dqdot | d/dqddot] of the multibody rows (before scaling)
        tau_mb, D, grf, dgrf = self.multibody_ad_batch(q, qd, qdd)
        for k in range(n):
            self._store_grf(self._grf_key(q[k], qd[k]), grf[k], dgrf[k])
        mus = self._muscle_terms(q, s, sdot, a, derivatives=True)
        tau_pas, dpas_dq, dpas_dqd = self.passive.moments_and_derivatives(q, qd)
        tau_arm = self.arms.torques(m)
        f[:, ROW_MB:ROW_ACT] = (tau_mb - mus["tau"] - tau_pas - tau_arm) * MULTIBODY_ROW_SCALE
        D[:, :, :N_Q] -= mus["dtau_dq"]
        diag = np.arange(N_Q)
        D[:, diag, diag] -= dpas_dq
        D[:, diag, N_Q + diag] -= dpas_dqd
        mb = np.empty((n, self._mb_rows.size))
        mb[:, self._mb_dense_pos] = D.reshape(n, -1)[:, self._mb_dense_src]
        # d(-tau_mus)/ds_i = +dL_i/dq_j dF_SEE,i/ds_i
        src = self._mb_s_src
        mb[:, self._mb_s_pos] = mus["Jd"][:, src] * mus["dF_ds"][:, self._path_rows[src]]
        mb[:, self._mb_m_pos] = -self.arms.scale
        mb *= MULTIBODY_ROW_SCALE
        ra, ra_dadot, ra_da, ra_de = muscle_model.activation_residual_derivatives(adot, a, e, p)
        f[:, ROW_ACT:ROW_CON] = ACTIVATION_ROW_SCALE * ra
        f[:, ROW_CON:] = mus["f"]
        dcon_dq = mus["df_dl"][:, self._path_rows] * mus["Jd"]
        parts = [
            np.ones((n, N_Q)),
            -np.ones((n, N_Q)),
            mb,
            ACTIVATION_ROW_SCALE * ra_dadot,
            ACTIVATION_ROW_SCALE * ra_da,
            ACTIVATION_ROW_SCALE * ra_de,
            dcon_dq,
            mus["df_ds"],
            mus["df_dsd"],
            mus["df_da"],
        ]
        return f, np.concatenate(parts, axis=1)
