"""``load_runmad()``: the runMaD model as a Drake ``MultibodyPlant`` plus its tables.

Coordinates
-----------
The model has 33 minimal coordinates ``q`` (toolbox order = the unlocked .osim
coordinates, rad or m). Drake's plant has 37 positions ``q_full`` (all joints 1-dof, so
``q̇_full = v_full``): the 33 DOFs plus, per knee, two prismatic joints ``knee_tx_<s>``,
``knee_ty_<s>`` (the tibia origin along femur x / y [m]) whose positions are prescribed
functions ``f_x(θ), f_y(θ)`` of the knee angle θ (OpenSim's SimmSpline, or the toolbox's
degree-4 polynomial with ``knee="polynomial"``).

Exact maps (``K`` = set of the 4 knee translation rows)::

    q_full  = φ(q):      q_full[dof_index] = q,  q_full[K] = f(θ)
    G       = ∂φ/∂q      (37 × 33): identity rows for the DOFs, G[K, knee] = f'(θ)
    v_full  = G q̇
    v̇_full  = G q̈ + Ġ q̇,  (Ġ q̇)[K] = f''(θ) θ̇²
    τ_33    = Gᵀ τ_full  (generalized forces on the minimal coordinates; e.g. the
                          minimal mass matrix is Gᵀ M_full G and the minimal inverse
                          dynamics is Gᵀ ID_full(φ(q), G q̇, G q̈ + Ġ q̇))

This is the exact Lagrangian reduction of the plant onto the 33-dof constraint manifold
(the prismatic knee joints are driven by constraint forces that do no virtual work along
G's columns); it equals OpenSim's CustomJoint knee (one mobility) to round-off.

This module never imports OpenSim.
"""

from __future__ import annotations

import functools
import json
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import BodyIndex, Frame, MultibodyForces
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from runmad_drake.constants import N_CONTACT_POINTS, N_DOF, N_MUSCLES
from runmad_drake.model.knee import knee_functions
from runmad_drake.model.paths import SDF_PATH, SIDECAR_PATH

#: Number of Drake positions (33 DOFs + 2 prismatic translations per knee).
N_FULL = 37
KNEE_OPTIONS = ("spline", "polynomial")


@functools.lru_cache(maxsize=1)
def load_sidecar() -> dict:
    """The parsed sidecar ``models/runmad.json`` (cached; treat as read-only)."""
    return json.loads(SIDECAR_PATH.read_text())


def add_runmad_to_builder(
    builder: DiagramBuilder, time_step: float = 0.0
) -> tuple[MultibodyPlant, Any]:
    """Add the runMaD plant (+ SceneGraph) to ``builder`` and finalize it.

    Gravity is set to the sidecar's (0, −9.80665, 0) m/s². Use this when you need your
    own diagram (e.g. with a MeshcatVisualizer); :func:`load_runmad` uses it too.
    Returns ``(plant, scene_graph)``. Default positions are *not* set here (the knee
    translations would be 0); :class:`RunmadModel` sets them from the neutral pose.
    """
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    Parser(plant).AddModels(str(SDF_PATH))
    plant.mutable_gravity_field().set_gravity_vector(np.array(load_sidecar()["gravity"]))
    plant.Finalize()
    return plant, scene_graph


@dataclass
class DofTable:
    """The 33 DOFs (toolbox order). Angles in rad, translations in m.

    Attributes: ``names`` (33), ``units`` (33, "rad"/"m"), ``default`` (33,) neutral values
    (.osim default_value), ``osim_range`` (33, 2), ``fit_range`` (33, 2; NaN where no muscle
    polynomial spans the DOF), ``passive_range`` (33, 2; NaN for the pelvis),
    ``torque_actuated`` (33,) bool (the 10 arm DOFs), ``bounds`` {"standing", "running"} →
    (33, 2) from the paper's Table S2, ``records`` the raw dofs.csv rows (sidecar ``dofs``).
    """

    names: list[str]
    units: list[str]
    default: NDArray[np.float64]
    osim_range: NDArray[np.float64]
    fit_range: NDArray[np.float64]
    passive_range: NDArray[np.float64]
    torque_actuated: NDArray[np.bool_]
    bounds: dict[str, NDArray[np.float64]]
    records: list[dict]

    def index(self, name: str) -> int:
        """Index (0-based) of DOF ``name`` in the 33-vector."""
        return self.names.index(name)


@dataclass
class ContactPoints:
    """The 16 contact points: ``names`` (CP_* markers), ``toolbox_names``, ``bodies``,
    ``positions`` (16, 3) [m] in the body frames, ``frames`` the Drake frames (same order)."""

    names: list[str]
    toolbox_names: list[str]
    bodies: list[str]
    positions: NDArray[np.float64]
    frames: list[Frame] = field(repr=False)

    def foot_indices(self, side: str) -> NDArray[np.intp]:
        """Indices of the contact points on the ``side`` ("r" or "l") foot, from the body
        names (``calcn_r``, ``toes_r``, ...)."""
        if side not in ("r", "l"):
            raise ValueError(f"side must be 'r' or 'l', got {side!r}")
        return np.array(
            [i for i, b in enumerate(self.bodies) if b.endswith("_" + side)], dtype=np.intp
        )


def _f(x: Any) -> float:
    return np.nan if x is None else float(x)


class RunmadModel:
    """The runMaD model: Drake plant + the 33-DOF coordinate maps + model tables.

    Attributes
    ----------
    plant, scene_graph, diagram : the finalized double ``MultibodyPlant`` (37 positions), its
        ``SceneGraph`` and the diagram containing both.
    knee : "spline" or "polynomial" (knee translation functions used by the maps).
    dof_names : the 33 DOF names (toolbox order); ``dofs``: :class:`DofTable`.
    muscle_names : 92 names; ``muscles``: dict column → array (92,) (numbers) or list;
        ``muscle_records``: the sidecar's 92 muscle dicts (with ``path``).
    contact_points : :class:`ContactPoints`.
    total_mass [kg] (tali massless, 74.9646), body_weight [N] = total_mass · 9.80665.
    dof_position_index : (33,) Drake position index of each DOF.
    knee_position_index : (4,) Drake position index of knee_tx_r, knee_ty_r, knee_tx_l,
        knee_ty_l; ``knee_dof_index`` (4,) the minimal index of the driving knee angle.
    sidecar : the raw sidecar dict.
    """

    def __init__(self, knee: str = "spline") -> None:
        if knee not in KNEE_OPTIONS:
            raise ValueError(f"knee must be one of {KNEE_OPTIONS}, not {knee!r}")
        self.knee = knee
        sc = load_sidecar()
        self.sidecar = sc
        builder = DiagramBuilder()
        self.plant, self.scene_graph = add_runmad_to_builder(builder)
        self.diagram: Diagram = builder.Build()
        plant = self.plant
        assert plant.num_positions() == N_FULL and plant.num_velocities() == N_FULL

        self.dof_names: list[str] = list(sc["dof_names"])
        assert len(self.dof_names) == N_DOF
        dj = sc["drake_joints"]["dofs"]
        self.dof_position_index = np.array(
            [plant.GetJointByName(dj[n]["joint"]).position_start() for n in self.dof_names]
        )
        kc = sc["knee_coupling"]
        kidx, kdof, self._knee_funcs = [], [], []
        for side in ("r", "l"):
            rec = kc[f"knee_{side}"]
            fx, fy = knee_functions(kc, side, knee)
            for axis, fn in (("x", fx), ("y", fy)):
                kidx.append(plant.GetJointByName(rec[axis]["drake_joint"]).position_start())
                kdof.append(self.dof_names.index(rec["coordinate"]))
                self._knee_funcs.append(fn)
        self.knee_position_index = np.array(kidx)
        self.knee_dof_index = np.array(kdof)
        #: The 4 knee translation functions (θ ↦ m), same order as knee_position_index;
        #: each is called as ``fn(theta, deriv)`` with deriv 0..2.
        self.knee_function_list = tuple(self._knee_funcs)
        assert sorted([*self.dof_position_index, *kidx]) == list(range(N_FULL))

        # tables
        recs = sc["dofs"]
        rng = lambda lo, hi: np.array([[_f(r[lo]), _f(r[hi])] for r in recs])  # noqa: E731
        self.dofs = DofTable(
            names=self.dof_names,
            units=[r["unit"] for r in recs],
            default=np.array([_f(r["default_value"]) for r in recs]),
            osim_range=rng("osim_range_lower", "osim_range_upper"),
            fit_range=np.array(
                [
                    sc["fit_range_rad"][n] if sc["fit_range_rad"][n] else [np.nan, np.nan]
                    for n in self.dof_names
                ],
                dtype=float,
            ),
            passive_range=rng("range_passiveMoment_lower", "range_passiveMoment_upper"),
            torque_actuated=np.array([bool(r["torque_actuated"]) for r in recs]),
            bounds={
                "standing": rng("paper_bound_standing_lower", "paper_bound_standing_upper"),
                "running": rng("paper_bound_running_lower", "paper_bound_running_upper"),
            },
            records=recs,
        )
        self.muscle_records: list[dict] = sc["muscles"]
        self.muscle_names: list[str] = [m["name"] for m in self.muscle_records]
        assert len(self.muscle_names) == N_MUSCLES
        self.muscles: dict[str, Any] = {}
        for key in self.muscle_records[0]:
            col = [m[key] for m in self.muscle_records]
            if all(isinstance(v, int | float) and not isinstance(v, bool) for v in col):
                self.muscles[key] = np.array(col, dtype=float)
            else:
                self.muscles[key] = col
        cps = sc["contact_points"]
        assert len(cps) == N_CONTACT_POINTS
        self.contact_points = ContactPoints(
            names=[c["name"] for c in cps],
            toolbox_names=[c["toolbox_name"] for c in cps],
            bodies=[c["body"] for c in cps],
            positions=np.array([c["position_m"] for c in cps]),
            frames=[plant.GetFrameByName(c["name"]) for c in cps],
        )
        self.total_mass: float = float(sc["total_mass_kg"])
        self.body_weight: float = float(sc["body_weight_N"])
        plant.SetDefaultPositions(self.full_positions(self.dofs.default))
        self._plant_ad = None
        self._context: Context | None = None

    # ---------------------------------------------------------------- scalar-type helpers
    @property
    def plant_ad(self) -> MultibodyPlant:
        """``plant.ToAutoDiffXd()`` (built on first use, then cached)."""
        if self._plant_ad is None:
            self._plant_ad = self.plant.ToAutoDiffXd()
        return self._plant_ad

    @property
    def context(self) -> Context:
        """A cached plant context for quick double evaluations (not thread-safe)."""
        if self._context is None:
            self._context = self.plant.CreateDefaultContext()
        return self._context

    # ---------------------------------------------------------------- knee functions
    def knee_translations(
        self, q: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Knee translation functions at the knee angles in ``q`` (..., 33).

        Returns ``(f, f', f'')``, each (..., 4) in the order knee_tx_r, knee_ty_r,
        knee_tx_l, knee_ty_l: tibia origin in the femur frame [m], its first [m/rad] and
        second [m/rad²] derivative with respect to the knee angle.
        """
        q = np.asarray(q, dtype=float)
        th = q[..., self.knee_dof_index]
        res = [fn.evaluate(th[..., i]) for i, fn in enumerate(self._knee_funcs)]
        return tuple(np.stack([r[d] for r in res], -1) for d in range(3))

    # ---------------------------------------------------------------- coordinate maps
    def full_positions(self, q: ArrayLike) -> NDArray[np.float64]:
        """φ(q): Drake positions (..., 37) from the minimal coordinates q (..., 33)."""
        q = np.asarray(q, dtype=float)
        qf = np.empty((*q.shape[:-1], N_FULL))
        qf[..., self.dof_position_index] = q
        qf[..., self.knee_position_index] = self.knee_translations(q)[0]
        return qf

    def position_map_jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """G = ∂q_full/∂q, shape (..., 37, 33) (dimensionless or m/rad on the knee rows)."""
        q = np.asarray(q, dtype=float)
        G = np.zeros((*q.shape[:-1], N_FULL, N_DOF))
        G[..., self.dof_position_index, np.arange(N_DOF)] = 1.0
        G[..., self.knee_position_index, self.knee_dof_index] = self.knee_translations(q)[1]
        return G

    def position_map_hessian_knee(self, q: ArrayLike) -> NDArray[np.float64]:
        """Second derivatives f''(θ) (..., 4) of the knee rows: ∂²q_full[K_i]/∂θ_i²
        [m/rad²] at Drake rows ``knee_position_index`` and minimal columns
        ``knee_dof_index`` (all other second derivatives of φ are 0)."""
        return self.knee_translations(q)[2]

    def position_map_jacobian_dot_times_v(
        self, q: ArrayLike, qdot: ArrayLike
    ) -> NDArray[np.float64]:
        """Ġ q̇ (..., 37) [m/s² on the knee rows, 0 elsewhere]."""
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        out = np.zeros((*np.broadcast_shapes(q.shape, qdot.shape)[:-1], N_FULL))
        thd = qdot[..., self.knee_dof_index]
        out[..., self.knee_position_index] = self.knee_translations(q)[2] * thd**2
        return out

    def full_velocities(self, q: ArrayLike, qdot: ArrayLike) -> NDArray[np.float64]:
        """v_full = G q̇ (..., 37) from q, q̇ (..., 33)."""
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        v = np.empty((*np.broadcast_shapes(q.shape, qdot.shape)[:-1], N_FULL))
        v[..., self.dof_position_index] = qdot
        v[..., self.knee_position_index] = (
            self.knee_translations(q)[1] * qdot[..., self.knee_dof_index]
        )
        return v

    def full_accelerations(
        self, q: ArrayLike, qdot: ArrayLike, qddot: ArrayLike
    ) -> NDArray[np.float64]:
        """v̇_full = G q̈ + Ġ q̇ (..., 37) from q, q̇, q̈ (..., 33)."""
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        qddot = np.asarray(qddot, dtype=float)
        _, d1, d2 = self.knee_translations(q)
        shape = np.broadcast_shapes(q.shape, qdot.shape, qddot.shape)[:-1]
        a = np.empty((*shape, N_FULL))
        a[..., self.dof_position_index] = qddot
        k = self.knee_dof_index
        a[..., self.knee_position_index] = d1 * qddot[..., k] + d2 * qdot[..., k] ** 2
        return a

    def minimal_forces(self, q: ArrayLike, tau_full: ArrayLike) -> NDArray[np.float64]:
        """τ_33 = Gᵀ τ_full (..., 33) [N m or N] from Drake generalized forces (..., 37)."""
        q = np.asarray(q, dtype=float)
        tau_full = np.asarray(tau_full, dtype=float)
        tau = tau_full[..., self.dof_position_index].copy()
        d1 = self.knee_translations(q)[1]
        contrib = d1 * tau_full[..., self.knee_position_index]
        for i, k in enumerate(self.knee_dof_index):
            tau[..., k] += contrib[..., i]
        return tau

    # ---------------------------------------------------------------- conveniences
    def set_state(self, context: Context, q: ArrayLike, qdot: ArrayLike | None = None) -> None:
        """Write φ(q) and G q̇ (q̇ = 0 if omitted) into a double plant ``context``."""
        q = np.asarray(q, dtype=float)
        self.plant.SetPositions(context, self.full_positions(q))
        v = np.zeros(N_FULL) if qdot is None else self.full_velocities(q, qdot)
        self.plant.SetVelocities(context, v)

    def mass_matrix(self, q: ArrayLike) -> NDArray[np.float64]:
        """Minimal mass matrix Gᵀ M_full G (33, 33) [kg, kg m, kg m²] at q (33,)."""
        ctx = self.context
        self.set_state(ctx, q)
        G = self.position_map_jacobian(q)
        return G.T @ self.plant.CalcMassMatrix(ctx) @ G

    def inverse_dynamics(
        self, q: ArrayLike, qdot: ArrayLike, qddot: ArrayLike
    ) -> NDArray[np.float64]:
        """Minimal inverse dynamics with gravity (33,) [N m or N]: the generalized forces
        τ such that M q̈ + c(q, q̇) − τ_g(q) = τ, i.e. Gᵀ ID_full(φ(q), G q̇, G q̈ + Ġ q̇)."""
        ctx = self.context
        self.set_state(ctx, q, qdot)
        forces = MultibodyForces(self.plant)
        self.plant.CalcForceElementsContribution(ctx, forces)
        tau_full = self.plant.CalcInverseDynamics(
            ctx, self.full_accelerations(q, qdot, qddot), forces
        )
        return self.minimal_forces(q, tau_full)

    def body_origins_in_world(self, q: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """Origin (3,) [m, world] of every plant body (except the world) at q (33,)."""
        ctx = self.context
        self.set_state(ctx, q)
        out = {}
        for i in range(1, self.plant.num_bodies()):
            b = self.plant.get_body(BodyIndex(i))
            out[b.name()] = self.plant.EvalBodyPoseInWorld(ctx, b).translation().copy()
        return out

    def contact_points_in_world(self, q: ArrayLike) -> NDArray[np.float64]:
        """The 16 contact points (16, 3) [m, world] at q (33,)."""
        ctx = self.context
        self.set_state(ctx, q)
        return np.array([f.CalcPoseInWorld(ctx).translation() for f in self.contact_points.frames])


@functools.cache
def _load_cached(knee: str) -> RunmadModel:
    t0 = time.perf_counter()
    model = RunmadModel(knee)
    model.load_time_s = time.perf_counter() - t0
    return model


def load_runmad(knee: str = "spline") -> RunmadModel:
    """The runMaD model (cached per ``knee`` option; ``"spline"`` = OpenSim's SimmSpline
    knee translations, default; ``"polynomial"`` = the toolbox's degree-4 fit).

    Never imports OpenSim. The returned object is shared: do not mutate it. Its
    ``load_time_s`` attribute is the build time of the first call [s].
    """
    return _load_cached(str(knee))
