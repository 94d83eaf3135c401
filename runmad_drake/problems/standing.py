"""Standing: the paper's first problem.

One node, static (``xdot = 0``, velocities 0): the implicit dynamics ``f(x, 0, u) = 0``
(without its trivial kinematic rows, see ``transcription.static``) with states in
paper Table S2's standing bounds (``pelvis_rotation``, ``pelvis_tx``, ``pelvis_tz`` fixed at
0, ``pelvis_ty`` ∈ [0.5, 1.5] m), minimising muscle effort (volume-weighted excitations
cubed, weights summing to 1) plus arm-torque effort (mean squared control), from a
random initial guess. IPOPT settings as the toolbox's standing script: ``tol = 1e-7``,
``constr_viol_tol = 1e-6``; in addition the solve stops at IPOPT's *acceptable* level
(overall error 1e-4 and constraint violation 1e-6 for 15 iterations in a row), and a
random-start job tries up to :data:`RANDOM_ATTEMPTS` seeds until one converges on flat
feet (:func:`stands_on_flat_feet`).

Why (``benchmarks/results/standing_seeds.md``): with ``tol = 1e-7`` alone and the
limited-memory Hessian few seeds converge (the others sit near feasible points with a dual
infeasibility of 1e-3-1e-4); with the acceptable level most do. The optima are discrete:
both feet flat, one foot or both feet on the toes (the local optimum the toolbox warns
about). Which one a seed reaches changes with the last bits of the arithmetic (another
machine or BLAS kernel), so no single seed is safe on every machine: hence the attempts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from runmad_drake import layout
from runmad_drake.analysis.loads import contact_body_loads
from runmad_drake.problems.base import Problem, muscle_effort_coefficients
from runmad_drake.transcription import bounds as bounds_mod
from runmad_drake.transcription.costs import add_power_sum_cost
from runmad_drake.transcription.static import build_static

#: Seed of the default random initial guess: the first that converged on flat feet in the
#: seed study (``benchmarks/results/standing_seeds.md``); a random-start job continues with
#: the next seeds (:data:`RANDOM_ATTEMPTS`) where it does not stand flat.
DEFAULT_SEED = 10
#: Random starts a standing job tries (seed, seed + 1, ...) before it settles for the best
#: converged one (``Problem.random_attempts``).
RANDOM_ATTEMPTS = 8
#: Vertical load each heel (calcn) and each toe segment must carry for
#: :func:`stands_on_flat_feet` [BW].
FLAT_FOOT_MIN_LOAD_BW = 0.02


def stands_on_flat_feet(problem: Problem, result) -> bool:
    """True when every heel and toe segment carries at least
    :data:`FLAT_FOOT_MIN_LOAD_BW` of the body weight in ``result`` (a one-node Result);
    False for a stance on the toes of either foot."""
    x = result.x[0]
    loads = contact_body_loads(problem.dynamics, x[layout.Q], x[layout.QDOT])
    return min(loads.values()) >= FLAT_FOOT_MIN_LOAD_BW


@dataclass
class StandingSettings:
    """Settings of the standing problem.

    Attributes:
        muscle_effort_weight: weight of the muscle effort term [-].
        torque_effort_weight: weight of the arm-torque effort term [-].
        muscle_effort_exponent: exponent of the excitations (the toolbox's standing3D.m
            uses 2, with the same exponent for the arm torques).
        arm_bounds: ``"paper"`` (±40° arm flexion/adduction/rotation, Table S2) or
            ``"toolbox"`` (±88°, the toolbox's standing3D.m).
    """

    muscle_effort_weight: float = 1.0
    torque_effort_weight: float = 1.0
    muscle_effort_exponent: float = 2.0
    arm_bounds: str = "paper"
    solver_defaults: dict = field(
        default_factory=lambda: {
            "tol": 1e-7,
            "constr_viol_tol": 1e-6,
            "acceptable_tol": 1e-4,
            "acceptable_constr_viol_tol": 1e-6,
            "max_iter": 1500,
        }
    )


def build_standing(model, dynamics, settings: StandingSettings | None = None) -> Problem:
    """Transcribe the standing problem.

    Args:
        model: the loaded model.
        dynamics: :class:`~runmad_drake.dynamics.residual.RunmadDynamics` of ``model``.
        settings: problem settings (defaults: the paper's).
    """
    settings = settings or StandingSettings()
    if settings.arm_bounds not in ("paper", "toolbox"):
        raise ValueError(f"arm_bounds must be 'paper' or 'toolbox', got {settings.arm_bounds!r}")
    qdot = np.arange(layout.QDOT_OFFSET, layout.QDOT_OFFSET + layout.N_DOF)
    traj = build_static(dynamics, qdot, np.arange(layout.N_DOF))
    nb = bounds_mod.node_bounds(model.dofs.records, "standing")
    nb.x_lower[layout.QDOT] = nb.x_upper[layout.QDOT] = 0.0
    if settings.arm_bounds == "toolbox":
        for name in model.dof_names:
            if name.startswith(("arm_flex", "arm_add", "arm_rot")):
                i = model.dof_names.index(name)
                nb.x_lower[i], nb.x_upper[i] = -np.deg2rad(88.0), np.deg2rad(88.0)
    bounds_mod.add_node_bounds(traj.prog, traj.x, traj.u, nb)
    costs = {
        "muscle_effort": add_power_sum_cost(
            traj.prog,
            traj.u[:, layout.E],
            muscle_effort_coefficients(model),
            settings.muscle_effort_exponent,
            settings.muscle_effort_weight,
            description="muscle_effort",
        ),
        "torque_effort": add_power_sum_cost(
            traj.prog,
            traj.u[:, layout.M],
            np.full(layout.N_ARM_TORQUES, 1.0 / layout.N_ARM_TORQUES),
            2.0,
            settings.torque_effort_weight,
            description="torque_effort",
        ),
    }
    return Problem(
        name="standing",
        traj=traj,
        dynamics=dynamics,
        bounds=nb,
        costs=costs,
        settings=settings,
        solver_defaults=dict(settings.solver_defaults),
        random_attempts=RANDOM_ATTEMPTS,
        accept_random_start=stands_on_flat_feet,
    )
