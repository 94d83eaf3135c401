"""Drake ``LeafSystem`` wrappers of the runMaD force elements, for forward simulation.

The same numpy force elements that the implicit residual uses
(:mod:`runmad_drake.dynamics.muscles`, :mod:`~runmad_drake.dynamics.contact`,
:mod:`~runmad_drake.dynamics.joint_torques`) are wrapped as systems and connected to a
continuous-time ``MultibodyPlant`` (37 positions: the 33 DOFs plus the 4 knee translations)
so that the model can be integrated with Drake's integrators::

    excitation e(t) ─► MuscleSystem (a, s) ──τ_mus (37)──┐
    arm controls m(t) ─► JointTorqueSystem ──τ_pas+τ_arm─┤ Adder ─ τ_other ─┬─► Adder ─► plant τ
    plant state ─► ContactSystem ──spatial forces──► plant F  │          │
                               └──────────────────► KneeConstraintSystem ─τ_c─┘

All systems read the plant state ``[q_full (37), v_full (37)]`` (Drake order); the minimal
coordinates are ``q = q_full[dof_position_index]``, ``q̇ = v_full[dof_position_index]``.

Generalized forces on the 33 minimal coordinates (muscles, passive, arms) are put on the
DOF coordinates of the full plant and 0 on the knee translations. This is exact: any
``τ_full`` with ``Gᵀ τ_full = τ₃₃`` does the same virtual work on every motion of the
constraint manifold (``δq_full = G δq``), and two such ``τ_full`` differ by an element of
``ker Gᵀ = range Cᵀ`` (``C`` = constraint Jacobian below), which only changes the
constraint multipliers λ. Since G has identity rows on the DOFs, the choice
``τ_full[dof] = τ₃₃, τ_full[K] = 0`` gives ``Gᵀ τ_full = τ₃₃``. (The muscle path
polynomials already include the effect of the knee translations on l_MTU.)

Knee constraint. The knee translations ``q_K = f(θ)`` are a holonomic, scleronomic
constraint ``c(q_full) = q_K − f(θ) = 0`` (4 rows) with Jacobian ``C`` (4 × 37):
``C[i, K_i] = 1``, ``C[i, θ_i] = −f'_i(θ_i)``, and ``C v̇ = f'' θ̇² − 2ω ċ − ω² c`` is the
Baumgarte-stabilised acceleration condition (``ċ = C v``). :class:`KneeConstraintSystem`
solves the KKT system ``M v̇ = h + Cᵀλ``, ``C v̇ = b`` with Drake's mass matrix and
``h = τ_applied − C(q, v) v + τ_g`` (from ``CalcInverseDynamics`` at v̇ = 0 with gravity,
the contact forces and all other generalized forces) for λ and outputs the ideal
constraint force ``τ_c = Cᵀλ``, which acts on the 4 knee translations *and* (with −f' λ)
on the 2 knee angles. A force on the translations alone would make them prescribed-motion
actuators that do work (``λ·v_K ≠ 0``) and whose reaction is missing on θ, so
``Gᵀ(M v̇ − h) ≠ 0``, i.e. the motion would not be the runMaD dynamics. With ``Cᵀλ`` the
power is ``λᵀ ċ ≈ 0`` and ``Gᵀ Cᵀ = (C G)ᵀ = 0``, so the forward dynamics are exactly the
Lagrangian reduction used by the residual (checked in ``tests/unit/test_systems.py``). The
constraint system's inputs are the plant state and the other systems' outputs, which
depend only on states (and time), never on the plant's generalized-force input, so there
is no algebraic loop.

Baumgarte gain: ``ω = KNEE_BAUMGARTE_RATE = 100 1/s`` (critically damped error dynamics
``c̈ + 2ω ċ + ω² c = 0``, time constant 10 ms — slower than the integrator's step but fast
compared with the motion, so drift from integration error is removed without adding
stiffness of its own).
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import MultibodyForces
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import BasicVector, Context, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, LogVectorOutput
from scipy.linalg import cho_factor, cho_solve

from runmad_drake import constants
from runmad_drake.constants import N_ARM_TORQUES, N_CONTACT_POINTS, N_DOF, N_MUSCLES
from runmad_drake.dynamics import contact as contact_model
from runmad_drake.dynamics import joint_torques
from runmad_drake.dynamics import muscles as muscle_model
from runmad_drake.model.runmad import N_FULL, RunmadModel, add_runmad_to_builder

__all__ = [
    "KNEE_BAUMGARTE_RATE",
    "ContactSystem",
    "ForwardHandles",
    "JointTorqueSystem",
    "KneeConstraintSystem",
    "MuscleSystem",
    "SimulationResult",
    "TimeFunctionSource",
    "build_forward_diagram",
    "contact_point_kinematics",
    "contact_potential_energy",
    "equilibrium_contraction_state",
    "passive_potential_energy",
    "set_initial_state",
    "simulate",
]

#: Baumgarte rate ω [1/s] of the knee constraint (c̈ + 2ω ċ + ω² c = 0).
KNEE_BAUMGARTE_RATE = 100.0

_N_STATE_FULL = 2 * N_FULL


# ------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------


def _minimal(model: RunmadModel, x_full: NDArray) -> tuple[NDArray, NDArray]:
    """Minimal (q, q̇) (33,) each from the plant state [q_full, v_full] (74,)."""
    idx = model.dof_position_index
    return x_full[idx], x_full[N_FULL + idx]


def _full_from_minimal(model: RunmadModel, tau33: NDArray) -> NDArray:
    """τ_full (37,): τ₃₃ on the DOF coordinates, 0 on the knee translations."""
    out = np.zeros(N_FULL)
    out[model.dof_position_index] = tau33
    return out


def _as_time_function(value: Any, size: int, name: str) -> Callable[[float], NDArray] | None:
    """None (→ zeros), a constant array (size,) or a callable t ↦ (size,)."""
    if value is None:
        return None
    if callable(value):
        return value
    arr = np.array(value, dtype=float)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},) or be a callable, got {arr.shape}")
    return lambda t: arr


class TimeFunctionSource(LeafSystem):
    """A vector source y(t) = ``fun(t)`` of size ``size`` (e.g. excitations, arm controls).

    Args:
        fun: callable t [s] ↦ array (size,).
        size: output size.
    """

    def __init__(self, fun: Callable[[float], ArrayLike], size: int) -> None:
        super().__init__()
        self._fun = fun
        self._size = int(size)
        self.DeclareVectorOutputPort("y", self._size, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        y = np.asarray(self._fun(context.get_time()), dtype=float)
        if y.shape != (self._size,):
            raise ValueError(f"time function returned shape {y.shape}, expected ({self._size},)")
        output.SetFromVector(y)


# ------------------------------------------------------------------------------------------
# Muscles
# ------------------------------------------------------------------------------------------


class MuscleSystem(LeafSystem):
    """The 92 Hill muscles with continuous states ``[s (92), a (92)]`` (this order).

    Input ports:
        ``excitation`` (92) neural excitations e [-];
        ``plant_state`` (74) ``[q_full, v_full]`` of the plant (Drake order; only q is used).

    Output ports:
        ``generalized_force`` (37): τ_mus = −(∂l_MTU/∂q)ᵀ F_SEE [N·m] on the DOF coordinates
        of the plant, 0 on the knee translations (see the module docstring);
        ``muscle_force`` (92): tendon (SEE) force F_SEE [N];
        ``muscle_state`` (184): ``[s, a]``.

    Derivatives: ȧ = (e/T_act + (1 − e)/T_deact)(e − a) [1/s] (S2); ṡ [1/s] solves the
    contraction residual (S3) F_SEE − (F_CE(a, s, ṡ) + F_PEE) cos φ − 0.001 ṡ = 0 by
    :func:`muscles.contraction_velocity` (inverting the force–velocity relation).
    All outputs depend only on the states (no direct feedthrough from ``excitation``).

    Args:
        model: the loaded model (:func:`runmad_drake.model.load_runmad`).
        s0, a0: default states (92,) each (defaults: s = 1, a = 0.01).
    """

    def __init__(
        self, model: RunmadModel, s0: ArrayLike | None = None, a0: ArrayLike | None = None
    ) -> None:
        super().__init__()
        self.model = model
        self.params = muscle_model.MuscleParameters.from_records(model.muscle_records)
        self.paths = muscle_model.MusclePaths(
            model.dof_names, model.muscle_records, model.sidecar["fit_range_rad"]
        )
        s0 = np.ones(N_MUSCLES) if s0 is None else np.asarray(s0, float)
        a0 = np.full(N_MUSCLES, 0.01) if a0 is None else np.asarray(a0, float)
        self.DeclareContinuousState(BasicVector(np.concatenate([s0, a0])), 0, 0, 2 * N_MUSCLES)
        self.excitation_port = self.DeclareVectorInputPort("excitation", N_MUSCLES)
        self.state_port = self.DeclareVectorInputPort("plant_state", _N_STATE_FULL)
        st = {self.all_state_ticket()}
        inp = {self.input_port_ticket(self.state_port.get_index())}
        self.generalized_force_port = self.DeclareVectorOutputPort(
            "generalized_force", N_FULL, self._calc_tau, prerequisites_of_calc=st | inp
        )
        self.muscle_force_port = self.DeclareVectorOutputPort(
            "muscle_force", N_MUSCLES, self._calc_force, prerequisites_of_calc=st | inp
        )
        self.muscle_state_port = self.DeclareVectorOutputPort(
            "muscle_state", 2 * N_MUSCLES, self._calc_state, prerequisites_of_calc=st
        )

    # -- helpers
    def _sa(self, context: Context) -> tuple[NDArray, NDArray]:
        x = context.get_continuous_state_vector().CopyToVector()
        return x[:N_MUSCLES], x[N_MUSCLES:]

    def _q(self, context: Context) -> NDArray:
        return _minimal(self.model, self.state_port.Eval(context))[0]

    def _calc_tau(self, context: Context, output: BasicVector) -> None:
        s, _ = self._sa(context)
        L, J, _ = self.paths.lengths_and_jacobian(self._q(context), dense=True)
        F = muscle_model.tendon_force(L, s, self.params)
        output.SetFromVector(_full_from_minimal(self.model, -J.T @ F))

    def _calc_force(self, context: Context, output: BasicVector) -> None:
        s, _ = self._sa(context)
        L = self.paths.lengths(self._q(context))
        output.SetFromVector(muscle_model.tendon_force(L, s, self.params))

    def _calc_state(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

    def DoCalcTimeDerivatives(self, context: Context, derivatives: Any) -> None:  # noqa: N802
        """ṡ (92) [1/s] from the inverted contraction residual, ȧ (92) [1/s] from S2."""
        s, a = self._sa(context)
        e = self.excitation_port.Eval(context)
        L = self.paths.lengths(self._q(context))
        sdot = muscle_model.contraction_velocity(L, s, a, self.params)
        adot = muscle_model.activation_rate(a, e, self.params)
        derivatives.get_mutable_vector().SetFromVector(np.concatenate([sdot, adot]))

    def set_muscle_state(self, context: Context, s: ArrayLike, a: ArrayLike) -> None:
        """Write s (92) and a (92) into this system's (sub)context."""
        x = np.concatenate([np.asarray(s, float), np.asarray(a, float)])
        context.get_mutable_continuous_state_vector().SetFromVector(x)


def equilibrium_contraction_state(
    model: RunmadModel,
    q: ArrayLike,
    a: ArrayLike,
    params: muscle_model.MuscleParameters | None = None,
    tol: float = 1e-12,
) -> NDArray[np.float64]:
    """Contraction states s (92,) with ṡ = 0 at pose q (33,) and activations a (92,).

    Solves F_SEE(l_MTU(q), s) = (F_CE(a, s, 0) + F_PEE(s)) cos φ(s) + 0 per muscle by
    bisection on s ∈ [0.05, (l_MTU − l_slack)/l_CE,opt + 0.5] (the residual falls from a
    stretched tendon to a slack one). Where the bracket holds no sign change the returned
    s is at the end of the bracket nearer to the root. Useful as a consistent initial
    muscle state for :func:`simulate` (its default).

    Args:
        model: the loaded model; q: pose (33,); a: activations (92,) or scalar [-].
        params: muscle parameters (default: from the model); tol: bracket width [-].

    Returns:
        s (92,) [-].
    """
    p = params or muscle_model.MuscleParameters.from_records(model.muscle_records)
    paths = muscle_model.MusclePaths(
        model.dof_names, model.muscle_records, model.sidecar["fit_range_rad"]
    )
    L = paths.lengths(np.asarray(q, float))
    a = np.broadcast_to(np.asarray(a, float), (N_MUSCLES,))
    lo = np.full(N_MUSCLES, 0.05)
    hi = np.maximum((L - p.lslack) / p.lopt + 0.5, lo + 0.1)

    def f(s: NDArray) -> NDArray:
        return muscle_model.contraction_residual(L, s, np.zeros_like(s), a, p)

    flo = f(lo)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        fm = f(mid)
        same = np.sign(fm) == np.sign(flo)
        lo = np.where(same, mid, lo)
        flo = np.where(same, fm, flo)
        hi = np.where(same, hi, mid)
        if np.all(hi - lo < tol):
            break
    return 0.5 * (lo + hi)


# ------------------------------------------------------------------------------------------
# Passive joint moments and arm torques
# ------------------------------------------------------------------------------------------


class JointTorqueSystem(LeafSystem):
    """Passive joint moments (S13–S14) plus arm torques (S15) as generalized forces.

    Input ports: ``plant_state`` (74) ``[q_full, v_full]``; ``arm_control`` (10) m [-].
    Output port: ``generalized_force`` (37) [N·m]: τ_pas(q, q̇) + 10 N·m · m on the DOF
    coordinates (0 on the knee translations, see the module docstring).

    Args:
        model: the loaded model.
        passive: include the passive moments.
        arms: include the arm torques.
        dissipative: include the joint damping −B q̇ (False evaluates the passive moments at
            q̇ = 0: only the conservative K1/K2 terms, for energy-conservation checks).
    """

    def __init__(
        self,
        model: RunmadModel,
        passive: bool = True,
        arms: bool = True,
        dissipative: bool = True,
    ) -> None:
        super().__init__()
        self.model = model
        self.passive = joint_torques.PassiveJointMoments.from_records(model.dofs.records)
        self.arms = joint_torques.ArmTorques.from_records(model.dofs.records)
        self.use_passive, self.use_arms, self.dissipative = passive, arms, dissipative
        self.state_port = self.DeclareVectorInputPort("plant_state", _N_STATE_FULL)
        self.arm_port = self.DeclareVectorInputPort("arm_control", N_ARM_TORQUES)
        self.generalized_force_port = self.DeclareVectorOutputPort(
            "generalized_force", N_FULL, self._calc
        )

    def _calc(self, context: Context, output: BasicVector) -> None:
        q, qd = _minimal(self.model, self.state_port.Eval(context))
        tau = np.zeros(N_DOF)
        if self.use_passive:
            tau += self.passive.moments(q, qd if self.dissipative else np.zeros_like(qd))
        if self.use_arms:
            tau += self.arms.torques(self.arm_port.Eval(context))
        output.SetFromVector(_full_from_minimal(self.model, tau))


# ------------------------------------------------------------------------------------------
# Contact
# ------------------------------------------------------------------------------------------


def contact_point_kinematics(
    model: RunmadModel, plant: MultibodyPlant, context: Context, x_full: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World positions and velocities (16, 3) each [m, m/s] of the 16 contact points.

    Args:
        model: the loaded model (contact point bodies and body-frame positions).
        plant: a plant with the runMaD topology; ``context`` one of its contexts (it is
            overwritten with the state).
        x_full: plant state ``[q_full (37), v_full (37)]``.
    """
    plant.SetPositionsAndVelocities(context, np.asarray(x_full, float))
    cp = model.contact_points
    p = np.empty((N_CONTACT_POINTS, 3))
    pd = np.empty((N_CONTACT_POINTS, 3))
    for name in dict.fromkeys(cp.bodies):
        idx = [i for i, b in enumerate(cp.bodies) if b == name]
        body = plant.GetBodyByName(name)
        X = plant.EvalBodyPoseInWorld(context, body)
        V = plant.EvalBodySpatialVelocityInWorld(context, body)
        r = (X.rotation().matrix() @ cp.positions[idx].T).T
        p[idx] = X.translation() + r
        w = V.rotational()
        pd[idx] = V.translational() + np.column_stack(
            [
                w[1] * r[:, 2] - w[2] * r[:, 1],
                w[2] * r[:, 0] - w[0] * r[:, 2],
                w[0] * r[:, 1] - w[1] * r[:, 0],
            ]
        )
    return p, pd


class _PlantStateSystem(LeafSystem):
    """A system that reads the plant state ``[q_full, v_full]`` (74) on its first input
    port, ``plant_state``, and evaluates ``plant`` (default ``model.plant``) in a context of
    its own."""

    def __init__(self, model: RunmadModel, plant: MultibodyPlant | None) -> None:
        super().__init__()
        self.model = model
        self.plant = plant or model.plant
        self._ctx = self.plant.CreateDefaultContext()
        self.state_port = self.DeclareVectorInputPort("plant_state", _N_STATE_FULL)


class ContactSystem(_PlantStateSystem):
    """Ground contact of the 16 points (S16–S19) as externally applied spatial forces.

    Input port: ``plant_state`` (74) ``[q_full, v_full]``.

    Output ports:
        ``spatial_forces``: list of 16 ``ExternallyAppliedSpatialForce`` (force at the
        contact point, expressed in world, zero moment), for the plant's
        ``get_applied_spatial_force_input_port()``;
        ``grf`` (6): ``[F_x, F_y, F_z]`` of the right then the left foot [N, world];
        ``point_forces`` (48): the 16 point forces (16 × 3, row-major) [N, world].

    Args:
        model: the loaded model.
        plant: the plant the forces are applied to (defines the body indices and the
            kinematics; default ``model.plant``, which has the same topology).
        dissipative: include contact damping and friction. False evaluates the contact model
            at zero point velocity: F = (0, k d(y), 0), a conservative force with potential
            :func:`contact_potential_energy` (for energy-conservation checks).
    """

    def __init__(
        self,
        model: RunmadModel,
        plant: MultibodyPlant | None = None,
        dissipative: bool = True,
    ) -> None:
        super().__init__(model, plant)
        self.dissipative = dissipative
        cp = model.contact_points
        self._p_B = cp.positions
        self._body_index = [self.plant.GetBodyByName(b).index() for b in cp.bodies]
        self.right = cp.foot_indices("r")
        self.left = cp.foot_indices("l")
        self.spatial_force_port = self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial,
        )
        self.grf_port = self.DeclareVectorOutputPort("grf", 6, self._calc_grf)
        self.point_force_port = self.DeclareVectorOutputPort(
            "point_forces", 3 * N_CONTACT_POINTS, self._calc_points
        )

    def point_kinematics(self, x_full: ArrayLike) -> tuple[NDArray, NDArray]:
        """World positions and velocities (16, 3) each [m, m/s] of the contact points."""
        return contact_point_kinematics(self.model, self.plant, self._ctx, x_full)

    def point_forces(self, x_full: ArrayLike) -> NDArray[np.float64]:
        """Contact forces (16, 3) [N, world] at the plant state (74,)."""
        p, pd = self.point_kinematics(x_full)
        if not self.dissipative:
            pd = np.zeros_like(pd)
        return contact_model.contact_forces(p, pd, constants.BODY_WEIGHT)

    def _forces(self, context: Context) -> NDArray:
        return self.point_forces(self.state_port.Eval(context))

    def _calc_spatial(self, context: Context, output: AbstractValue) -> None:
        F = self._forces(context)
        out = []
        for i in range(N_CONTACT_POINTS):
            f = ExternallyAppliedSpatialForce()
            f.body_index = self._body_index[i]
            f.p_BoBq_B = self._p_B[i]
            f.F_Bq_W = SpatialForce(np.zeros(3), F[i])
            out.append(f)
        output.set_value(out)

    def _calc_grf(self, context: Context, output: BasicVector) -> None:
        F = self._forces(context)
        output.SetFromVector(np.concatenate([F[self.right].sum(0), F[self.left].sum(0)]))

    def _calc_points(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._forces(context).ravel())


# ------------------------------------------------------------------------------------------
# Knee constraint
# ------------------------------------------------------------------------------------------


class KneeConstraintSystem(_PlantStateSystem):
    """Exact constraint forces of the knee coupling q_K = f(θ) (see the module docstring).

    Input ports:
        ``plant_state`` (74) ``[q_full, v_full]``;
        ``generalized_force`` (37) all other generalized forces on the plant [N, N·m];
        ``spatial_forces`` (optional; list of ``ExternallyAppliedSpatialForce``) the other
        spatial forces on the plant (contact), connect when the plant receives them.

    Output ports:
        ``generalized_force`` (37): τ_c = Cᵀλ [N on the 4 knee translations, N·m on the 2
        knee angles, 0 elsewhere], such that the plant's accelerations satisfy
        ``v̇_K = f'(θ) θ̈ + f''(θ) θ̇² − 2ω ċ − ω² c`` exactly (ω = ``rate``);
        ``violation`` (8): ``[c (4) [m], ċ (4) [m/s]]``, order knee_tx_r, knee_ty_r,
        knee_tx_l, knee_ty_l.

    Args:
        model: the loaded model (knee functions, index maps).
        plant: the simulated plant (mass matrix, bias, gravity; default ``model.plant``).
        rate: Baumgarte rate ω [1/s] (0 disables the stabilisation).
    """

    def __init__(
        self,
        model: RunmadModel,
        plant: MultibodyPlant | None = None,
        rate: float = KNEE_BAUMGARTE_RATE,
    ) -> None:
        super().__init__(model, plant)
        self.rate = float(rate)
        self.tau_port = self.DeclareVectorInputPort("generalized_force", N_FULL)
        self.spatial_force_port = self.DeclareAbstractInputPort(
            "spatial_forces", AbstractValue.Make([ExternallyAppliedSpatialForce()])
        )
        self.generalized_force_port = self.DeclareVectorOutputPort(
            "generalized_force", N_FULL, self._calc_tau
        )
        self.violation_port = self.DeclareVectorOutputPort("violation", 8, self._calc_violation)

    def constraint(self, x_full: ArrayLike) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """``(c (4) [m], ċ (4) [m/s], C (4, 37), Ċv (4) [m/s²])`` at the plant state (74,)."""
        m = self.model
        x_full = np.asarray(x_full, float)
        qf, vf = x_full[:N_FULL], x_full[N_FULL:]
        q = qf[m.dof_position_index]
        f, d1, d2 = m.knee_translations(q)
        K, th = m.knee_position_index, m.dof_position_index[m.knee_dof_index]
        C = np.zeros((4, N_FULL))
        C[np.arange(4), K] = 1.0
        C[np.arange(4), th] = -d1
        c = qf[K] - f
        cdot = C @ vf
        return c, cdot, C, -d2 * vf[th] ** 2

    def constraint_force(
        self,
        x_full: ArrayLike,
        tau_other: ArrayLike,
        spatial_forces: list[ExternallyAppliedSpatialForce] | None = None,
    ) -> NDArray[np.float64]:
        """τ_c = Cᵀλ (37,) from the KKT system at state x_full (74,) with the other forces."""
        plant, ctx = self.plant, self._ctx
        plant.SetPositionsAndVelocities(ctx, np.asarray(x_full, float))
        forces = MultibodyForces(plant)
        plant.CalcForceElementsContribution(ctx, forces)  # gravity
        world = plant.world_frame()
        for sf in spatial_forces or []:
            body = plant.get_body(sf.body_index)
            R = plant.EvalBodyPoseInWorld(ctx, body).rotation().matrix()
            body.AddInForce(ctx, R @ sf.p_BoBq_B, sf.F_Bq_W, world, forces)
        # ID(v̇ = 0) = C(q, v) v − τ_g − Jᵀ F  ⇒  h = τ_other − ID
        h = np.asarray(tau_other, float) - plant.CalcInverseDynamics(ctx, np.zeros(N_FULL), forces)
        M = plant.CalcMassMatrix(ctx)
        c, cdot, C, cdv = self.constraint(x_full)
        w = self.rate
        b = -cdv - 2.0 * w * cdot - w * w * c  # required C v̇
        sol = cho_solve(cho_factor(M), np.column_stack([h, C.T]))  # M⁻¹ [h, Cᵀ]
        lam = np.linalg.solve(C @ sol[:, 1:], b - C @ sol[:, 0])
        return C.T @ lam

    def _calc_tau(self, context: Context, output: BasicVector) -> None:
        sf = None
        if self.spatial_force_port.HasValue(context):
            sf = self.spatial_force_port.Eval(context)
        tau = self.constraint_force(self.state_port.Eval(context), self.tau_port.Eval(context), sf)
        output.SetFromVector(tau)

    def _calc_violation(self, context: Context, output: BasicVector) -> None:
        c, cdot, _, _ = self.constraint(self.state_port.Eval(context))
        output.SetFromVector(np.concatenate([c, cdot]))


# ------------------------------------------------------------------------------------------
# Energies
# ------------------------------------------------------------------------------------------


def contact_potential_energy(y: ArrayLike, body_weight: float = constants.BODY_WEIGHT) -> Any:
    """Potential U(y) [J] of the conservative contact force F_y = k d(y) of one point.

    U(y) = −∫₀ʸ k d(t) dt with d(t) = ½(√(t² + p0²) − t), k = 100 BW/m:
    ∫ d dt = D(t) = ¼(t√(t² + p0²) + p0² asinh(t/p0)) − t²/4, so U(y) = k (D(0) − D(y)),
    U(0) = 0 (the integral to +∞ diverges logarithmically, so the reference is y = 0).
    Shape like ``y`` [m].
    """
    y = np.asarray(y, dtype=float)
    p0 = constants.CONTACT_TRANSITION_DEPTH
    k = constants.CONTACT_STIFFNESS_BW_PER_M * body_weight
    D = 0.25 * (y * np.sqrt(y * y + p0 * p0) + p0 * p0 * np.arcsinh(y / p0)) - 0.25 * y * y
    return -k * D


def passive_potential_energy(
    passive: joint_torques.PassiveJointMoments, q: ArrayLike
) -> NDArray[np.float64]:
    """Potential [J] of the conservative passive moments, per node: shape q.shape[:-1].

    U = Σ_j ½K1 (q_j − q_neutral,j)² + K2/3 max(0, q_min − q)³ + K2/3 max(0, q − q_max)³
    over the DOFs with passive moments (so that −∂U/∂q = the K1/K2 part of S13–S14).
    """
    q = np.asarray(q, dtype=float)
    act = passive.active
    below = np.maximum(passive.lower - q, 0.0)
    above = np.maximum(q - passive.upper, 0.0)
    u = 0.5 * constants.PASSIVE_K1 * (q - passive.neutral) ** 2 + constants.PASSIVE_K2 / 3.0 * (
        below**3 + above**3
    )
    return np.sum(np.where(act, u, 0.0), axis=-1)


# ------------------------------------------------------------------------------------------
# Diagram
# ------------------------------------------------------------------------------------------


@dataclass
class ForwardHandles:
    """The systems of a forward diagram (``None`` where disabled).

    Attributes: ``plant`` (continuous MultibodyPlant, 37 positions), ``scene_graph``,
    ``muscles`` (:class:`MuscleSystem`), ``joint_torques`` (:class:`JointTorqueSystem`),
    ``contact`` (:class:`ContactSystem`), ``knee`` (:class:`KneeConstraintSystem`),
    ``excitation`` / ``arm_control`` sources, ``loggers`` dict name → VectorLogSink
    (``"plant_state"``, ``"muscle_state"``, ``"grf"``, ``"knee_violation"``) when a
    ``log_period`` was given.
    """

    plant: MultibodyPlant
    scene_graph: Any
    muscles: MuscleSystem | None
    joint_torques: JointTorqueSystem
    contact: ContactSystem | None
    knee: KneeConstraintSystem
    excitation: LeafSystem | None
    arm_control: LeafSystem
    loggers: dict[str, Any] = field(default_factory=dict)


def build_forward_diagram(
    model: RunmadModel,
    excitation: ArrayLike | Callable[[float], ArrayLike] | None = None,
    arm_torque: ArrayLike | Callable[[float], ArrayLike] | None = None,
    contact: bool = True,
    muscles: bool = True,
    passive: bool = True,
    dissipative: bool = True,
    knee_rate: float = KNEE_BAUMGARTE_RATE,
    log_period: float | None = None,
) -> tuple[Diagram, ForwardHandles]:
    """Build the continuous-time forward-dynamics Diagram of runMaD.

    Args:
        model: the loaded model.
        excitation: neural excitations e (92,) [-] constant, or callable t ↦ (92,);
            None = 0. Ignored without muscles.
        arm_torque: arm torque controls m (10,) [-] (torque 10 N·m · m), constant or
            callable t ↦ (10,); None = 0.
        contact: add the ground contact (16 points).
        muscles: add the muscles (states s, a).
        passive: add the passive joint moments.
        dissipative: False removes joint damping, contact damping and friction (their
            formulas evaluated at zero velocity), leaving a conservative system.
        knee_rate: Baumgarte rate ω of the knee constraint [1/s].
        log_period: if given, add VectorLogSinks (period [s]) for the plant state, the muscle
            state, the GRF and the knee violation.

    Returns:
        ``(diagram, handles)``; set the initial state of a diagram context with
        :func:`set_initial_state`, or use :func:`simulate`.
    """
    builder = DiagramBuilder()
    plant, scene_graph = add_runmad_to_builder(builder, time_step=0.0)
    plant.SetDefaultPositions(model.full_positions(model.dofs.default))
    state = plant.get_state_output_port()

    arm_fun = _as_time_function(arm_torque, N_ARM_TORQUES, "arm_torque")
    arm_src = builder.AddSystem(
        TimeFunctionSource(arm_fun or (lambda t: np.zeros(N_ARM_TORQUES)), N_ARM_TORQUES)
    )
    arm_src.set_name("arm_control")
    jt = builder.AddSystem(
        JointTorqueSystem(model, passive=passive, arms=True, dissipative=dissipative)
    )
    jt.set_name("joint_torques")
    builder.Connect(state, jt.state_port)
    builder.Connect(arm_src.get_output_port(0), jt.arm_port)
    tau_sources = [jt.generalized_force_port]

    mus = exc_src = None
    if muscles:
        exc_fun = _as_time_function(excitation, N_MUSCLES, "excitation")
        exc_src = builder.AddSystem(
            TimeFunctionSource(exc_fun or (lambda t: np.zeros(N_MUSCLES)), N_MUSCLES)
        )
        exc_src.set_name("excitation")
        mus = builder.AddSystem(MuscleSystem(model))
        mus.set_name("muscles")
        builder.Connect(state, mus.state_port)
        builder.Connect(exc_src.get_output_port(0), mus.excitation_port)
        tau_sources.append(mus.generalized_force_port)

    adder = builder.AddSystem(Adder(len(tau_sources), N_FULL))
    adder.set_name("tau_other")
    for i, port in enumerate(tau_sources):
        builder.Connect(port, adder.get_input_port(i))

    knee = builder.AddSystem(KneeConstraintSystem(model, plant, knee_rate))
    knee.set_name("knee_constraint")
    builder.Connect(state, knee.state_port)
    builder.Connect(adder.get_output_port(), knee.tau_port)

    cs = None
    if contact:
        cs = builder.AddSystem(ContactSystem(model, plant, dissipative=dissipative))
        cs.set_name("contact")
        builder.Connect(state, cs.state_port)
        builder.Connect(cs.spatial_force_port, plant.get_applied_spatial_force_input_port())
        builder.Connect(cs.spatial_force_port, knee.spatial_force_port)

    total = builder.AddSystem(Adder(2, N_FULL))
    total.set_name("tau_total")
    builder.Connect(adder.get_output_port(), total.get_input_port(0))
    builder.Connect(knee.generalized_force_port, total.get_input_port(1))
    builder.Connect(total.get_output_port(), plant.get_applied_generalized_force_input_port())

    loggers: dict[str, Any] = {}
    if log_period is not None:
        loggers["plant_state"] = LogVectorOutput(state, builder, log_period)
        loggers["knee_violation"] = LogVectorOutput(knee.violation_port, builder, log_period)
        if mus is not None:
            loggers["muscle_state"] = LogVectorOutput(mus.muscle_state_port, builder, log_period)
        if cs is not None:
            loggers["grf"] = LogVectorOutput(cs.grf_port, builder, log_period)

    diagram = builder.Build()
    handles = ForwardHandles(plant, scene_graph, mus, jt, cs, knee, exc_src, arm_src, loggers)
    return diagram, handles


def set_initial_state(
    model: RunmadModel,
    diagram: Diagram,
    handles: ForwardHandles,
    context: Context,
    q0: ArrayLike,
    qdot0: ArrayLike,
    s0: ArrayLike | None = None,
    a0: ArrayLike | None = None,
) -> None:
    """Write the minimal state (q0, q̇0 (33,)) mapped to φ(q0), G q̇0 and the muscle state
    (s0, a0 (92,); defaults: a0 = 0.01, s0 = the equilibrium at q0) into a diagram context."""
    pc = handles.plant.GetMyMutableContextFromRoot(context)
    q0 = np.asarray(q0, float)
    handles.plant.SetPositions(pc, model.full_positions(q0))
    handles.plant.SetVelocities(pc, model.full_velocities(q0, np.asarray(qdot0, float)))
    if handles.muscles is not None:
        a0 = np.full(N_MUSCLES, 0.01) if a0 is None else np.asarray(a0, float)
        if s0 is None:
            s0 = equilibrium_contraction_state(model, q0, a0, handles.muscles.params)
        mc = handles.muscles.GetMyMutableContextFromRoot(context)
        handles.muscles.set_muscle_state(mc, s0, a0)


@dataclass
class SimulationResult:
    """Sampled forward simulation.

    Attributes:
        time: (n,) [s].
        q, qdot: (n, 33) minimal coordinates [rad, m] and rates (from the plant's DOF rows).
        q_full, v_full: (n, 37) Drake state.
        s, a: (n, 92) muscle states (empty (n, 0) without muscles).
        grf: (n, 6) ``[F_x, F_y, F_z]`` right then left foot [N, world], recomputed from the
            state with the simulated contact model (zeros without contact).
        knee_violation: (n, 4) constraint violation c = q_K − f(θ) [m].
        energy: dict of (n,) arrays [J]: ``kinetic`` ½vᵀMv, ``gravity`` (Drake's potential
            energy), ``contact`` Σ U(y_i) (:func:`contact_potential_energy`), ``passive``
            (:func:`passive_potential_energy`, 0 if disabled), ``total``.
        wall_time: [s]; ``num_steps``: integrator steps taken.
    """

    time: NDArray[np.float64]
    q: NDArray[np.float64]
    qdot: NDArray[np.float64]
    q_full: NDArray[np.float64]
    v_full: NDArray[np.float64]
    s: NDArray[np.float64]
    a: NDArray[np.float64]
    grf: NDArray[np.float64]
    knee_violation: NDArray[np.float64]
    energy: dict[str, NDArray[np.float64]]
    wall_time: float
    num_steps: int


def simulate(
    model: RunmadModel,
    q0: ArrayLike,
    qdot0: ArrayLike,
    duration: float,
    s0: ArrayLike | None = None,
    a0: ArrayLike | None = None,
    excitation: ArrayLike | Callable[[float], ArrayLike] | None = None,
    arm_torque: ArrayLike | Callable[[float], ArrayLike] | None = None,
    contact: bool = True,
    muscles: bool = True,
    passive: bool = True,
    dissipative: bool = True,
    integrator: str = "runge_kutta3",
    accuracy: float = 1e-5,
    max_step: float = 2e-3,
    sample_period: float = 2e-3,
    knee_rate: float = KNEE_BAUMGARTE_RATE,
) -> SimulationResult:
    """Forward-simulate runMaD from (q0, q̇0) for ``duration`` [s] with Drake's Simulator.

    Args:
        model: the loaded model.
        q0, qdot0: initial minimal coordinates and rates (33,) [rad, m, /s].
        duration: simulated time [s].
        s0, a0: initial muscle states (92,) (see :func:`set_initial_state`).
        excitation, arm_torque, contact, muscles, passive, dissipative, knee_rate: see
            :func:`build_forward_diagram`.
        integrator: Drake integrator name (``ResetIntegratorFromFlags``), e.g.
            ``"runge_kutta3"`` (error-controlled, default), ``"radau3"``, ``"implicit_euler"``.
        accuracy: target accuracy of error-controlled integrators.
        max_step: maximal step [s].
        sample_period: logging period [s].

    Returns:
        :class:`SimulationResult`.
    """
    diagram, h = build_forward_diagram(
        model,
        excitation,
        arm_torque,
        contact=contact,
        muscles=muscles,
        passive=passive,
        dissipative=dissipative,
        knee_rate=knee_rate,
        log_period=sample_period,
    )
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    set_initial_state(model, diagram, h, ctx, q0, qdot0, s0, a0)
    ResetIntegratorFromFlags(sim, integrator, max_step)
    integ = sim.get_mutable_integrator()
    if integrator not in ("runge_kutta2", "semi_explicit_euler"):  # fixed-step ones
        integ.set_target_accuracy(accuracy)
    sim.Initialize()
    t0 = _time.perf_counter()
    sim.AdvanceTo(float(duration))
    wall = _time.perf_counter() - t0

    log = h.loggers["plant_state"].FindLog(ctx)
    t = log.sample_times().copy()
    xf = log.data().T.copy()
    qf, vf = xf[:, :N_FULL], xf[:, N_FULL:]
    idx = model.dof_position_index
    q, qd = qf[:, idx], vf[:, idx]
    n = t.size
    if h.muscles is not None:
        ms = h.loggers["muscle_state"].FindLog(ctx).data().T
        s, a = ms[:, :N_MUSCLES].copy(), ms[:, N_MUSCLES:].copy()
    else:
        s = a = np.zeros((n, 0))
    kv = h.loggers["knee_violation"].FindLog(ctx).data().T[:, :4].copy()

    # energies and GRF from the sampled states
    plant = h.plant
    pc = plant.CreateDefaultContext()
    cs = h.contact or ContactSystem(model, plant, dissipative)
    ke, pe, ce, grf = np.empty(n), np.empty(n), np.zeros(n), np.zeros((n, 6))
    for k in range(n):
        plant.SetPositionsAndVelocities(pc, xf[k])
        ke[k] = plant.CalcKineticEnergy(pc)
        pe[k] = plant.CalcPotentialEnergy(pc)
        if h.contact is not None:
            p, _ = cs.point_kinematics(xf[k])
            ce[k] = np.sum(contact_potential_energy(p[:, 1]))
            F = cs.point_forces(xf[k])
            grf[k] = np.concatenate([F[cs.right].sum(0), F[cs.left].sum(0)])
    pas = passive_potential_energy(h.joint_torques.passive, q) if passive else np.zeros(n)
    energy = {
        "kinetic": ke,
        "gravity": pe,
        "contact": ce,
        "passive": pas,
        "total": ke + pe + ce + pas,
    }
    return SimulationResult(
        t, q, qd, qf, vf, s, a, grf, kv, energy, wall, int(integ.get_num_steps_taken())
    )
