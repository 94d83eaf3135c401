"""The implicit musculoskeletal dynamics ``f(x, xdot, u) = 0`` of runMaD and its Jacobian.

Layout (``runmad_drake.dynamics.layout``): ``x = [q (33), qdot (33), s (92), a (92)]``,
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

Jacobian: ``∂/∂q̈ = Gᵀ M_full G`` (mass matrix); ``∂/∂(q, q̇)`` of inverse dynamics and
contact by forward-mode ``AutoDiffXd`` through Drake with 66 derivatives; the muscle,
passive and arm terms analytically (including the Hessian of the muscle-path
polynomials). The sparsity pattern is fixed at construction.

Where the toolbox differs from the paper, we follow the paper for the contact model (the
two agree) and the toolbox's C code for the muscle (see
``runmad_drake.dynamics.muscles.contraction_residual_derivatives``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.multibody.math import SpatialForce_
from pydrake.multibody.tree import MultibodyForces_

from runmad_drake import constants
from runmad_drake.dynamics import contact as contact_model
from runmad_drake.dynamics import joint_torques, layout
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


def _third_derivative(fun, theta: float) -> float:
    """Third derivative of a knee translation function (spline: piecewise constant)."""
    if hasattr(fun, "coefs"):  # Polynomial
        return float(np.polyval(np.polyder(fun.coefs, 3), theta))
    xs = fun.x
    if theta < xs[0] or theta > xs[-1]:
        return 0.0
    k = int(np.clip(np.searchsorted(xs, theta, side="right") - 1, 0, xs.size - 2))
    return 6.0 * float(fun.d[k])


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
        p_rel_world: AutoDiff ``(16,)`` list of 3-vectors ``p_BQ`` expressed in world
            (lever arms for applying forces); internal.
    """

    p: np.ndarray
    pdot: np.ndarray
    dp: np.ndarray | None
    dpdot: np.ndarray | None


class RunmadDynamics:
    """Implicit dynamics of the runMaD model (implements ``ImplicitDynamics``).

    Args:
        model: the loaded model (:func:`runmad_drake.model.load_runmad`).
    """

    n_states = N_X
    n_controls = N_U

    def __init__(self, model) -> None:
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
        #: Indices of the contact points of the right and left foot.
        self.right_points = np.array([i for i, b in enumerate(cp.bodies) if b.endswith("_r")])
        self.left_points = np.array([i for i, b in enumerate(cp.bodies) if b.endswith("_l")])
        self._build_pattern()

    # ------------------------------------------------------------------ coordinate maps
    def full_state(self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray | None = None):
        """Drake's full positions, velocities (and accelerations) from the 33 minimal ones.

        Args:
            q, qdot, qddot: ``(33,)`` minimal coordinates [rad, m] and rates.

        Returns:
            ``(q_full, v_full, vdot_full)`` of shape ``(37,)`` (``vdot_full`` is ``None``
            when ``qddot`` is).
        """
        qf = np.empty(self.nq_full)
        vf = np.empty(self.nq_full)
        qf[self.full_index] = q
        vf[self.full_index] = qdot
        af = None
        if qddot is not None:
            af = np.empty(self.nq_full)
            af[self.full_index] = qddot
        for k in self.knees:
            th, thd = q[k.dof], qdot[k.dof]
            for fun, i in ((k.fx, k.full_tx), (k.fy, k.full_ty)):
                d1, d2 = float(fun(th, 1)), float(fun(th, 2))
                qf[i] = float(fun(th))
                vf[i] = d1 * thd
                if af is not None:
                    af[i] = d1 * qddot[k.dof] + d2 * thd * thd
        return qf, vf, af

    def position_map_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``G = ∂q_full/∂q`` ``(37, 33)`` at ``q`` (33,)."""
        G = np.zeros((self.nq_full, N_Q))
        G[self.full_index, np.arange(N_Q)] = 1.0
        for k in self.knees:
            G[k.full_tx, k.dof] = float(k.fx(q[k.dof], 1))
            G[k.full_ty, k.dof] = float(k.fy(q[k.dof], 1))
        return G

    def project(self, q: np.ndarray, tau_full: np.ndarray) -> np.ndarray:
        """Generalized forces on the 33 minimal coordinates: ``Gᵀ τ_full``."""
        tau = np.asarray(tau_full)[self.full_index].copy()
        for k in self.knees:
            tau[k.dof] += float(k.fx(q[k.dof], 1)) * tau_full[k.full_tx]
            tau[k.dof] += float(k.fy(q[k.dof], 1)) * tau_full[k.full_ty]
        return tau

    # ------------------------------------------------------------------ contact
    def contact_kinematics(
        self, q: np.ndarray, qdot: np.ndarray, derivatives: bool = False
    ) -> ContactKinematics:
        """World positions/velocities of the 16 contact points (and their derivatives)."""
        if not derivatives:
            qf, vf, _ = self.full_state(q, qdot)
            self.plant.SetPositions(self.context, qf)
            self.plant.SetVelocities(self.context, vf)
            p = np.empty((self.n_contacts, 3))
            pd = np.empty((self.n_contacts, 3))
            for body, _, p_BQ, idx in self.contact_bodies:
                X = self.plant.EvalBodyPoseInWorld(self.context, body)
                V = self.plant.EvalBodySpatialVelocityInWorld(self.context, body)
                r = X.rotation().matrix() @ p_BQ.T  # (3, k)
                p[idx] = (X.translation()[:, None] + r).T
                pd[idx] = (V.translational()[:, None] + np.cross(V.rotational(), r.T).T).T
            return ContactKinematics(p, pd, None, None)
        self._set_ad_state(q, qdot, None)
        ck, _ = self._contact_kinematics_ad()
        return ck

    def _set_ad_state(self, q, qdot, qddot):
        """Set the AutoDiff context at (q, qdot) seeded with d/d[q, qdot] (66 derivatives).

        Returns ``vdot_full`` as AutoDiff (derivatives from the knee terms) if ``qddot``.
        """
        nf = self.nq_full
        qf, vf, af = self.full_state(q, qdot, qddot)
        gq = np.zeros((nf, 2 * N_Q))
        gv = np.zeros((nf, 2 * N_Q))
        ga = np.zeros((nf, 2 * N_Q)) if qddot is not None else None
        cols = np.arange(N_Q)
        gq[self.full_index, cols] = 1.0
        gv[self.full_index, N_Q + cols] = 1.0
        for k in self.knees:
            th, thd = q[k.dof], qdot[k.dof]
            for fun, i in ((k.fx, k.full_tx), (k.fy, k.full_ty)):
                d1, d2 = float(fun(th, 1)), float(fun(th, 2))
                gq[i, k.dof] = d1
                gv[i, k.dof] = d2 * thd
                gv[i, N_Q + k.dof] = d1
                if ga is not None:
                    d3 = _third_derivative(fun, th)
                    ga[i, k.dof] = d2 * qddot[k.dof] + d3 * thd * thd
                    ga[i, N_Q + k.dof] = 2.0 * d2 * thd
        self.plant_ad.SetPositions(self.context_ad, InitializeAutoDiff(qf, gq)[:, 0])
        self.plant_ad.SetVelocities(self.context_ad, InitializeAutoDiff(vf, gv)[:, 0])
        if ga is None:
            return None
        return InitializeAutoDiff(af, ga)[:, 0]

    def _contact_kinematics_ad(self):
        """Contact kinematics from the AutoDiff context (already set)."""
        n = self.n_contacts
        p = np.empty((n, 3))
        pd = np.empty((n, 3))
        dp = np.empty((n, 3, 2 * N_Q))
        dpd = np.empty((n, 3, 2 * N_Q))
        levers = [None] * n
        for _, body, p_BQ, idx in self.contact_bodies:
            X = self.plant_ad.EvalBodyPoseInWorld(self.context_ad, body)
            V = self.plant_ad.EvalBodySpatialVelocityInWorld(self.context_ad, body)
            R = X.rotation().matrix()
            o = X.translation()
            w = V.rotational()
            v = V.translational()
            for k, i in enumerate(idx):
                r = R @ p_BQ[k]
                pos = o + r
                vel = v + np.array(
                    [
                        w[1] * r[2] - w[2] * r[1],
                        w[2] * r[0] - w[0] * r[2],
                        w[0] * r[1] - w[1] * r[0],
                    ]
                )
                p[i] = ExtractValue(pos)[:, 0]
                pd[i] = ExtractValue(vel)[:, 0]
                dp[i] = ExtractGradient(pos)
                dpd[i] = ExtractGradient(vel)
                levers[i] = r
        return ContactKinematics(p, pd, dp, dpd), levers

    def grf_and_jacobian(self, q: np.ndarray, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ground reaction force of each foot [BW] and its exact Jacobian.

        Args:
            q, qdot: ``(33,)`` coordinates and rates.

        Returns:
            ``grf`` ``(6,)`` = ``[Fx, Fy, Fz]`` right then left foot in the world frame
            [BW], and ``d grf / d[q, qdot]`` ``(6, 66)`` [BW/rad, BW s/rad, ...].
        """
        self._set_ad_state(np.asarray(q, float), np.asarray(qdot, float), None)
        ck, _ = self._contact_kinematics_ad()
        F, dF_dp, dF_dpd = contact_model.contact_forces_and_derivatives(ck.p, ck.pdot)
        dF = np.einsum("kij,kjn->kin", dF_dp, ck.dp) + np.einsum("kij,kjn->kin", dF_dpd, ck.dpdot)
        grf = np.concatenate([F[self.right_points].sum(0), F[self.left_points].sum(0)])
        dgrf = np.concatenate([dF[self.right_points].sum(0), dF[self.left_points].sum(0)])
        return grf / constants.BODY_WEIGHT, dgrf / constants.BODY_WEIGHT

    def contact_forces(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Contact forces on the 16 points in the world frame [N], shape ``(16, 3)``."""
        ck = self.contact_kinematics(q, qdot)
        return contact_model.contact_forces(ck.p, ck.pdot)

    # ------------------------------------------------------------------ residual
    def _multibody_float(self, q, qdot, qddot):
        """Multibody generalized-force imbalance ``Gᵀ ID(q, v, v̇; gravity, contact)``
        [N·m, N] (33,), without muscles, passive and arm torques."""
        qf, vf, af = self.full_state(q, qdot, qddot)
        plant, ctx = self.plant, self.context
        plant.SetPositions(ctx, qf)
        plant.SetVelocities(ctx, vf)
        forces = MultibodyForces_[float](plant)
        plant.CalcForceElementsContribution(ctx, forces)
        ck = self.contact_kinematics(q, qdot)
        F = contact_model.contact_forces(ck.p, ck.pdot)
        world = plant.world_frame()
        from pydrake.multibody.math import SpatialForce

        for body, _, p_BQ, idx in self.contact_bodies:
            X = plant.EvalBodyPoseInWorld(ctx, body)
            R = X.rotation().matrix()
            for k, i in enumerate(idx):
                body.AddInForce(ctx, R @ p_BQ[k], SpatialForce(np.zeros(3), F[i]), world, forces)
        tau_full = plant.CalcInverseDynamics(ctx, af, forces)
        return self.project(q, tau_full)

    def _multibody_ad(self, q, qdot, qddot):
        """Multibody imbalance (33,) and its derivatives: ``d/d[q, qdot]`` (33, 66) and
        ``d/dqddot = Gᵀ M G`` (33, 33)."""
        af_ad = self._set_ad_state(q, qdot, qddot)
        plant = self.plant_ad
        ctx = self.context_ad
        forces = MultibodyForces_[AutoDiffXd](plant)
        plant.CalcForceElementsContribution(ctx, forces)
        ck, levers = self._contact_kinematics_ad()
        F, dF_dp, dF_dpd = contact_model.contact_forces_and_derivatives(ck.p, ck.pdot)
        dF = np.einsum("kij,kjn->kin", dF_dp, ck.dp) + np.einsum("kij,kjn->kin", dF_dpd, ck.dpdot)
        world = plant.world_frame()
        zero3 = InitializeAutoDiff(np.zeros(3), np.zeros((3, 2 * N_Q)))[:, 0]
        for _, body, _, idx in self.contact_bodies:
            for i in idx:
                f_ad = InitializeAutoDiff(F[i], dF[i])[:, 0]
                body.AddInForce(
                    ctx, levers[i], SpatialForce_[AutoDiffXd](zero3, f_ad), world, forces
                )
        tau_full_ad = plant.CalcInverseDynamics(ctx, af_ad, forces)
        tau_full = ExtractValue(tau_full_ad)[:, 0]
        dtau_full = ExtractGradient(tau_full_ad)  # (37, 66)
        tau = tau_full[self.full_index].copy()
        dtau = dtau_full[self.full_index].copy()
        for k in self.knees:
            th = q[k.dof]
            for fun, i in ((k.fx, k.full_tx), (k.fy, k.full_ty)):
                d1, d2 = float(fun(th, 1)), float(fun(th, 2))
                tau[k.dof] += d1 * tau_full[i]
                dtau[k.dof] += d1 * dtau_full[i]
                dtau[k.dof, k.dof] += d2 * tau_full[i]
        # d/dqddot = Gᵀ M_full G (mass matrix at the same q).
        qf, _, _ = self.full_state(q, qdot)
        self.plant.SetPositions(self.context, qf)
        M = self.plant.CalcMassMatrix(self.context)
        G = self.position_map_jacobian(q)
        return tau, dtau, G.T @ M @ G

    def _muscle_terms(self, q, s, sdot, a, derivatives):
        """Muscle lengths, forces, residuals and moments for a batch (n, ·)."""
        p = self.muscle_params
        L, J, _ = self.paths.lengths_and_jacobian(q, dense=True)  # (n,92), (n,92,33)
        out = {"L": L, "J": J}
        Fsee, dF_dl, dF_ds = muscle_model.tendon_force_derivatives(L, s, p)
        out["F"] = Fsee
        out["tau"] = -np.einsum("nmj,nm->nj", J, Fsee)
        if derivatives:
            f, df_dl, df_ds, df_dsd, df_da = muscle_model.contraction_residual_derivatives(
                L, s, sdot, a, p
            )
            out.update(f=f, df_dl=df_dl, df_ds=df_ds, df_dsd=df_dsd, df_da=df_da)
            out["dF_dl"], out["dF_ds"] = dF_dl, dF_ds
            H = self.paths.weighted_hessian(q, Fsee)  # (n, 33, 33) Σ F_i H_i
            out["dtau_dq"] = -H - np.einsum("nmj,nm,nmk->njk", J, dF_dl, J)
            out["dtau_ds"] = -J * dF_ds[:, :, None]  # (n, 92, 33): d tau_j / d s_m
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
        """Scaled residual ``f(x, xdot, u)``, shape ``(n, 250)`` for ``(n, 250)`` inputs."""
        x, xdot, u = self._split(x, xdot, u)
        n = x.shape[0]
        q, qd = x[:, layout.Q], x[:, layout.QDOT]
        s, a = x[:, layout.S], x[:, layout.A]
        qdd = xdot[:, layout.QDOT]
        e, m = u[:, layout.E], u[:, layout.M]
        out = np.empty((n, N_X))
        out[:, ROW_KIN:ROW_MB] = qd - xdot[:, layout.Q]
        mus = self._muscle_terms(q, s, xdot[:, layout.S], a, derivatives=False)
        tau_pas = self.passive.moments(q, qd)
        tau_arm = self.arms.torques(m)
        for k in range(n):
            tau_mb = self._multibody_float(q[k], qd[k], qdd[k])
            out[k, ROW_MB:ROW_ACT] = tau_mb - mus["tau"][k] - tau_pas[k] - tau_arm[k]
        out[:, ROW_MB:ROW_ACT] *= MULTIBODY_ROW_SCALE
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
        pr, pc = self.paths.sparsity
        self._path_rows, self._path_cols = np.asarray(pr), np.asarray(pc)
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
        order, for inputs ``x, xdot (n, 250)``, ``u (n, 102)``."""
        x, xdot, u = self._split(x, xdot, u)
        n = x.shape[0]
        q, qd = x[:, layout.Q], x[:, layout.QDOT]
        s, a = x[:, layout.S], x[:, layout.A]
        qdd, sdot, adot = xdot[:, layout.QDOT], xdot[:, layout.S], xdot[:, layout.A]
        e, m = u[:, layout.E], u[:, layout.M]
        p = self.muscle_params
        f = np.empty((n, N_X))
        f[:, ROW_KIN:ROW_MB] = qd - xdot[:, layout.Q]
        mus = self._muscle_terms(q, s, sdot, a, derivatives=True)
        tau_pas, dpas_dq, dpas_dqd = self.passive.moments_and_derivatives(q, qd)
        tau_arm = self.arms.torques(m)
        dmb = np.zeros((n, N_Q, N_W))
        for k in range(n):
            tau_mb, dtau, Mg = self._multibody_ad(q[k], qd[k], qdd[k])
            f[k, ROW_MB:ROW_ACT] = tau_mb - mus["tau"][k] - tau_pas[k] - tau_arm[k]
            dmb[k, :, layout.Q] = dtau[:, :N_Q]
            dmb[k, :, layout.QDOT] = dtau[:, N_Q:]
            dmb[k, :, N_X + layout.QDOT_OFFSET : N_X + layout.QDOT_OFFSET + N_Q] = Mg
        dmb[:, :, layout.Q] -= mus["dtau_dq"]
        dmb[:, :, layout.S] -= np.transpose(mus["dtau_ds"], (0, 2, 1))
        diag = np.arange(N_Q)
        dmb[:, diag, layout.Q_OFFSET + diag] -= dpas_dq
        dmb[:, diag, layout.QDOT_OFFSET + diag] -= dpas_dqd
        arm_dofs = self.arms.dof_indices
        dmb[:, arm_dofs, 2 * N_X + layout.M_OFFSET + np.arange(arm_dofs.size)] -= self.arms.scale
        f[:, ROW_MB:ROW_ACT] *= MULTIBODY_ROW_SCALE
        dmb *= MULTIBODY_ROW_SCALE
        ra, ra_dadot, ra_da, ra_de = muscle_model.activation_residual_derivatives(adot, a, e, p)
        f[:, ROW_ACT:ROW_CON] = ACTIVATION_ROW_SCALE * ra
        f[:, ROW_CON:] = mus["f"]
        jl = mus["J"][:, self._path_rows, self._path_cols]  # dL/dq at the pattern
        dcon_dq = mus["df_dl"][:, self._path_rows] * jl
        parts = [
            np.ones((n, N_Q)),
            -np.ones((n, N_Q)),
            dmb[:, self._mb_rows, self._mb_cols],
            ACTIVATION_ROW_SCALE * ra_dadot,
            ACTIVATION_ROW_SCALE * ra_da,
            ACTIVATION_ROW_SCALE * ra_de,
            dcon_dq,
            mus["df_ds"],
            mus["df_dsd"],
            mus["df_da"],
        ]
        return f, np.concatenate(parts, axis=1)
