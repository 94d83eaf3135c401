"""Comparison of a simulated running cycle with measured data (paper Fig. S2).

Net joint moments
-----------------
The simulated net joint moment of a DOF is the generalized force of all actuators on it,
``τ = τ_mus + τ_pas + τ_arm`` (:func:`runmad_drake.analysis.loads.joint_moments`,
``.total``), (n, 33) [N·m on rotational DOFs, N on the pelvis translations]. For a
dynamically consistent trajectory this is what inverse dynamics of the solution gives
(:func:`~runmad_drake.analysis.loads.net_joint_moments`). Any other (n, 33) moments
may be passed instead (e.g. inverse dynamics with the collocation's accelerations).

Sign convention: the generalized force along the positive direction of the coordinate
(the convention of OpenSim's inverse dynamics), e.g. positive ``knee_angle`` is
extension, so a stance-phase extensor moment is positive; positive ``ankle_angle`` is
dorsiflexion, so the push-off plantarflexor moment is negative; positive
``hip_flexion`` is flexion. The measured moments (type ``moment`` of the bundled
straight/curved data) are the BioMAC-Sim-Toolbox's inverse-dynamics generalized forces
for the same gait3d_pelvis213 model and DOF names, in the same convention (checked on
``tests/data/curved_predict_N8.npz``: the stance-phase knee, ankle and hip moments have
the same signs as the data). Their unit column says ``Nm`` for every row (absolute N·m;
``pelvis_t*_force`` rows are residual forces in N); other units are converted with
:data:`MOMENT_UNIT_FACTORS`. Normalised moments are divided by
``constants.BODY_MASS`` (74.96 kg, the model's mass without the massless tali; the
data's metadata leave the subject mass empty and the model is the toolbox model of this
subject), i.e. N·m/kg.

The data's pelvis rows (``pelvis_rotation/obliquity/tilt`` moments and the
``pelvis_t*_force`` forces) are the residuals of the measured motion; the simulation has
no actuator there (0, or its own residuals if inverse-dynamics moments are passed). They
are reported separately (``pelvis_residuals``), not as joint moments.

Pelvis translations
-------------------
The simulation's world frame is not the lab frame (straight running starts at the origin;
a curve starts at ``(−r, 0)`` heading +z), so the pelvis translations are compared
**relative to the first node** (data: the first sample, phase 0) and, with
``align_heading=True`` (default), with the horizontal displacement of each expressed in
its own **chord frame**: rotated about the vertical by ``R_y(−ψ)``, ``ψ = atan2(−Δz, Δx)``
the direction of the cycle's horizontal displacement ``(Δx, Δz)`` (simulation: last node
minus first node; data: its ``cycle_shifts`` of pelvis_tx/tz, else speed · duration).
Then ``tx`` is the distance along the chord (forward), ``tz`` the lateral deviation to
the right of it, ``ty`` the height change. The data's SDs are those of the absolute
positions (the SD of the displacement from the first sample is not in mean/variance
tables); the horizontal variances are rotated assuming uncorrelated x and z. The
absolute pelvis height is also compared (the ground is y = 0 in both frames).

Grids
-----
A result has ``n`` nodes at ``time`` [s] on a uniform grid; if the last node is the cycle
end (``time[-1] − time[0] = duration``, the first node of the next cycle) the statistics
use the ``N = n − 1`` distinct nodes, else all ``N = n``. The data are resampled to the
node phases ``j / N`` with :meth:`TrackingData.resample` (periodic, linear), exactly as
``pipeline.tracking_quality`` does. RMS = ``sqrt(mean_j (sim_j − mean_j)²)``; "within
1 SD" = fraction of samples with ``|sim_j − mean_j| ≤ SD_j``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from runmad_drake import constants, layout
from runmad_drake.analysis.loads import joint_moments
from runmad_drake.data.names import DOF_NAMES
from runmad_drake.model.runmad import RunmadModel

__all__ = [
    "MOMENT_UNIT_FACTORS",
    "PELVIS_DOFS",
    "TRANSLATION_NAMES",
    "ComparisonSeries",
    "chord_frame",
    "comparison_series",
    "moment_unit_factor",
    "summarize_comparison",
]

#: Factor from a measured moment unit to N·m (or N for the pelvis residual forces).
MOMENT_UNIT_FACTORS: dict[str, float] = {
    "Nm": 1.0,
    "N*m": 1.0,
    "N m": 1.0,
    "N.m": 1.0,
    "N·m": 1.0,
    "N": 1.0,
    "Nm/kg": constants.BODY_MASS,
    "N*m/kg": constants.BODY_MASS,
    "N m/kg": constants.BODY_MASS,
    "N/kg": constants.BODY_MASS,
}

#: The six pelvis DOFs (their moments are residuals, not joint moments).
PELVIS_DOFS = DOF_NAMES[:6]
#: The pelvis translations in DOF order.
TRANSLATION_NAMES = ("pelvis_tx", "pelvis_ty", "pelvis_tz")

_PHASE_TOL = 1e-6


def moment_unit_factor(unit: str) -> float:
    """Factor converting a measured moment of unit ``unit`` to N·m (N for forces).

    Raises:
        ValueError: for a unit not in :data:`MOMENT_UNIT_FACTORS`.
    """
    try:
        return MOMENT_UNIT_FACTORS[unit.strip()]
    except KeyError:
        raise ValueError(
            f"moment unit {unit!r} not supported; use one of {list(MOMENT_UNIT_FACTORS)}"
        ) from None


def _data_moment_name(data: Any, dof: str) -> str | None:
    """Name of the data's moment row of a DOF (``pelvis_tx`` -> ``pelvis_tx_force``)."""
    for name in (f"{dof}_force", dof) if dof in TRANSLATION_NAMES else (dof,):
        if ("moment", name) in data:
            return name
    return None


def chord_frame(
    txyz: ArrayLike, chord_xz: ArrayLike, var_xyz: ArrayLike | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, float]:
    """Pelvis translations relative to the first sample, horizontally in the chord frame.

    Args:
        txyz: (k, 3) pelvis_tx, pelvis_ty, pelvis_tz [m] (world or lab frame).
        chord_xz: (2,) horizontal displacement over the cycle (Δx, Δz) [m] in the same
            frame; ``(0, 0)`` means no rotation.
        var_xyz: optional (k, 3) variances of the positions [m²].

    Returns:
        ``(rel (k, 3) [m], var (k, 3) [m²] or None, ψ [rad])``: ``rel = R_y(−ψ) (p − p_0)``
        with ``ψ = atan2(−Δz, Δx)``, so that the chord maps to ``(‖chord‖, 0)``; the
        variances rotated as for uncorrelated x and z (ty unchanged).
    """
    p = np.atleast_2d(np.asarray(txyz, dtype=float))
    if p.shape[-1] != 3:
        raise ValueError(f"txyz must have shape (k, 3), got {p.shape}")
    dx, dz = (float(v) for v in np.asarray(chord_xz, dtype=float).reshape(2))
    psi = math.atan2(-dz, dx) if (dx, dz) != (0.0, 0.0) else 0.0
    c, s = math.cos(psi), math.sin(psi)
    d = p - p[0]
    rel = d.copy()
    rel[:, 0] = c * d[:, 0] - s * d[:, 2]
    rel[:, 2] = s * d[:, 0] + c * d[:, 2]
    var = None
    if var_xyz is not None:
        v = np.atleast_2d(np.asarray(var_xyz, dtype=float))
        var = v.copy()
        var[:, 0] = c * c * v[:, 0] + s * s * v[:, 2]
        var[:, 2] = s * s * v[:, 0] + c * c * v[:, 2]
    return rel, var, psi


def _data_chord(data: Any) -> NDArray[np.float64]:
    """(Δx, Δz) [m] of the data's pelvis over one cycle."""
    dx, dz = data.cycle_shifts.get("pelvis_tx"), data.cycle_shifts.get("pelvis_tz")
    if dx is not None and dz is not None:
        return np.array([dx, dz], dtype=float)
    if data.speed is not None:
        return np.array([data.speed[0], data.speed[2]], dtype=float) * data.duration
    return np.zeros(2)


@dataclass
class ComparisonSeries:
    """Simulation and data of one cycle on the simulation's nodes, for tables and figures.

    Node arrays have all ``n`` nodes of the result (the statistics use the first
    ``n_distinct``); data arrays at the nodes have ``n_distinct`` rows (phase ``j / N``).

    Attributes:
        time: (n,) node times [s]; ``duration`` the cycle duration [s].
        n_distinct: N, the number of distinct nodes of the cycle.
        dof_names: the 33 DOF names (columns of ``moments``).
        moments: (n, 33) simulated net generalized forces [N·m | N] (module docstring).
        moment_source: how ``moments`` were obtained.
        data_moment_names: DOF name -> name of the data's moment row (``pelvis_tx`` ->
            ``pelvis_tx_force``), for the DOFs the data have.
        data_moment_mean, data_moment_sd: DOF name -> (N,) data at the nodes [N·m | N].
        translations: (n, 3) simulated pelvis translations relative to node 0 in the
            chord frame (if ``aligned``) [m].
        data_translation_mean, data_translation_sd: (N, 3) the same for the data at the
            nodes [m] (data with no translations: None).
        data_phase: (k,) the data's own phase grid [-]; ``data_translation_grid_mean``,
            ``data_translation_grid_sd`` (k, 3) relative translations on it [m] and
            ``data_translation_shift`` (3,) their cycle drift (for plotting bands).
        pelvis_height, data_pelvis_height_mean, data_pelvis_height_sd: absolute pelvis_ty
            [m], (n,) and (N,).
        pelvis_xz: (n, 2) simulated pelvis (tx, tz) [m, world].
        data_path_xz: (k + 1, 2) the data's pelvis path over the cycle (incl. the end)
            mapped into the simulation's world frame: rotated and shifted so that its start
            and chord direction coincide with the simulation's [m]; None without data.
        sim_heading, data_heading: chord directions ψ [rad] (0 if not ``aligned``).
        aligned: whether the horizontal translations are in the chord frames.
    """

    time: NDArray[np.float64]
    duration: float
    n_distinct: int
    dof_names: tuple[str, ...]
    moments: NDArray[np.float64]
    moment_source: str
    data_moment_names: dict[str, str]
    data_moment_mean: dict[str, NDArray[np.float64]]
    data_moment_sd: dict[str, NDArray[np.float64]]
    translations: NDArray[np.float64]
    data_translation_mean: NDArray[np.float64] | None
    data_translation_sd: NDArray[np.float64] | None
    data_phase: NDArray[np.float64]
    data_translation_grid_mean: NDArray[np.float64] | None
    data_translation_grid_sd: NDArray[np.float64] | None
    data_translation_shift: NDArray[np.float64] | None
    pelvis_height: NDArray[np.float64]
    data_pelvis_height_mean: NDArray[np.float64] | None
    data_pelvis_height_sd: NDArray[np.float64] | None
    pelvis_xz: NDArray[np.float64]
    data_path_xz: NDArray[np.float64] | None
    sim_heading: float
    data_heading: float
    aligned: bool

    @property
    def percent(self) -> NDArray[np.float64]:
        """(n,) % of the cycle of the nodes."""
        return 100.0 * (self.time - self.time[0]) / self.duration


def comparison_series(
    result: Any,
    model: RunmadModel,
    data: Any,
    *,
    moments: ArrayLike | None = None,
    align_heading: bool = True,
) -> ComparisonSeries:
    """Simulation and measured data of one cycle side by side (module docstring).

    Args:
        result: a solved cycle (:class:`runmad_drake.io.results.Result`: ``time`` (n,)
            [s] on a uniform grid, ``x`` (n, 250), ``u`` (n, 102), ``duration`` [s]).
        model: the loaded model (``load_runmad()``).
        data: :class:`runmad_drake.data.tracking.TrackingData` (e.g.
            ``load_bundled("curved")``) with ``moment`` and/or ``translation`` variables.
        moments: optional (n, 33) simulated generalized forces [N·m | N]; default
            ``joint_moments(model, x, u).total`` (muscle + passive + arm).
        align_heading: express horizontal translations in each one's chord frame.

    Raises:
        ValueError: a static result (one node or zero duration), or nodes not equally
            spaced in phase.
    """
    t = np.asarray(result.time, dtype=float).reshape(-1)
    x = np.asarray(result.x, dtype=float)
    T = float(result.duration)
    n = t.size
    if n < 2 or not T > 0:
        raise ValueError("moment comparison needs a cycle (>= 2 nodes, duration > 0)")
    phase = (t - t[0]) / T
    has_end = abs(phase[-1] - 1.0) < _PHASE_TOL
    N = n - 1 if has_end else n
    if not np.allclose(phase[:N], np.arange(N) / N, atol=_PHASE_TOL, rtol=0.0):
        raise ValueError("moment comparison needs nodes equally spaced in phase (j / N)")
    dof_names = tuple(model.dof_names)
    if moments is None:
        mom = joint_moments(model, x, result.u).total
        source = "muscle + passive + arm (analysis.joint_moments(...).total)"
    else:
        mom = np.asarray(moments, dtype=float)
        source = "given"
        if mom.shape != (n, len(dof_names)):
            raise ValueError(f"moments must have shape ({n}, {len(dof_names)}), got {mom.shape}")
    rs = data.resample(N)

    names: dict[str, str] = {}
    m_mean: dict[str, NDArray[np.float64]] = {}
    m_sd: dict[str, NDArray[np.float64]] = {}
    for dof in dof_names:
        dname = _data_moment_name(data, dof)
        if dname is None:
            continue
        v = rs[("moment", dname)]
        f = moment_unit_factor(v.unit)
        names[dof] = dname
        m_mean[dof] = f * v.mean
        m_sd[dof] = f * np.sqrt(v.var)

    q = x[:, layout.Q]
    p_sim = q[:, [layout.I_TX, layout.I_TY, layout.I_TZ]]
    if has_end:
        chord_sim = p_sim[-1, [0, 2]] - p_sim[0, [0, 2]]
    else:
        chord_sim = x[:N, layout.QDOT][:, [layout.I_TX, layout.I_TZ]].mean(axis=0) * T
    if not align_heading:
        chord_sim = np.zeros(2)
    trans, _, psi_sim = chord_frame(p_sim, chord_sim)

    have_t = all(("translation", nm) in data for nm in TRANSLATION_NAMES)
    d_mean = d_sd = g_mean = g_sd = g_shift = path = h_mean = h_sd = None
    psi_data = 0.0
    if have_t:
        chord_data = _data_chord(data) if align_heading else np.zeros(2)
        sel = rs.select("translation", TRANSLATION_NAMES)
        rel, var, psi_data = chord_frame(sel.mean, chord_data, sel.var)
        d_mean, d_sd = rel, np.sqrt(var)
        h_mean, h_sd = sel.mean[:, 1].copy(), sel.sd[:, 1].copy()
        full = data.select("translation", TRANSLATION_NAMES)
        g_mean, gvar, _ = chord_frame(full.mean, chord_data, full.var)
        g_sd = np.sqrt(gvar)
        shift = np.array([data.cycle_shift("translation", nm) for nm in TRANSLATION_NAMES])
        g_shift = chord_frame(np.vstack([np.zeros(3), shift]), chord_data)[0][1]
        # the measured path in the simulation's world frame (start and chord direction)
        raw = data.select("translation", ("pelvis_tx", "pelvis_tz")).mean
        raw = np.vstack([raw, raw[0] + shift[[0, 2]]]) if not data.includes_end else raw
        flat = np.column_stack([raw[:, 0], np.zeros(len(raw)), raw[:, 1]])
        rel_xz = chord_frame(flat, chord_data)[0]
        c, s = math.cos(psi_sim), math.sin(psi_sim)
        path = np.column_stack(
            [
                p_sim[0, 0] + c * rel_xz[:, 0] + s * rel_xz[:, 2],
                p_sim[0, 2] - s * rel_xz[:, 0] + c * rel_xz[:, 2],
            ]
        )
    return ComparisonSeries(
        time=t,
        duration=T,
        n_distinct=N,
        dof_names=dof_names,
        moments=mom,
        moment_source=source,
        data_moment_names=names,
        data_moment_mean=m_mean,
        data_moment_sd=m_sd,
        translations=trans,
        data_translation_mean=d_mean,
        data_translation_sd=d_sd,
        data_phase=np.asarray(data.phase, dtype=float),
        data_translation_grid_mean=g_mean,
        data_translation_grid_sd=g_sd,
        data_translation_shift=g_shift,
        pelvis_height=p_sim[:, 1].copy(),
        data_pelvis_height_mean=h_mean,
        data_pelvis_height_sd=h_sd,
        pelvis_xz=p_sim[:, [0, 2]].copy(),
        data_path_xz=path,
        sim_heading=float(psi_sim),
        data_heading=float(psi_data),
        aligned=bool(align_heading),
    )


def _stats(sim: NDArray, mean: NDArray, sd: NDArray) -> tuple[float, float, NDArray]:
    err = sim - mean
    inside = np.abs(err) <= sd
    return float(np.sqrt(np.mean(err**2))), float(np.mean(inside)), inside


def summarize_comparison(series: ComparisonSeries) -> dict[str, Any]:
    """RMS differences and ±1 SD fractions of a :class:`ComparisonSeries` (JSON-able).

    Returns:
        A dict with

        * ``moments``: per joint DOF (all but the six pelvis DOFs) the data have:
          ``rms_Nm`` [N·m], ``rms_Nm_per_kg`` [N·m/kg] (÷ ``constants.BODY_MASS``),
          ``within_1sd`` [-], ``data_sd_mean_Nm`` (mean SD of the data) [N·m];
          ``moments_rms_Nm_per_kg_mean`` (mean over joints), ``moments_within_1sd``
          (pooled over joints and nodes);
        * ``pelvis_residuals``: per pelvis row of the data (name as in the data, e.g.
          ``pelvis_tx_force``): ``rms`` (of simulation − data), ``unit`` (``N·m`` or
          ``N``), ``within_1sd``, ``data_rms`` (RMS of the data mean itself);
        * ``translations``: ``pelvis_tx/ty/tz``: ``rms_m`` [m], ``within_1sd`` [-]
          (relative to the first node, chord frame); ``translations_within_1sd``
          (pooled); ``pelvis_height_rms_m`` (absolute pelvis_ty) [m];
        * ``n_nodes`` (N), ``body_mass_kg``, ``moment_source``, ``translation_frame``,
          ``sim_heading_rad``, ``data_heading_rad``.
    """
    N = series.n_distinct
    out: dict[str, Any] = {
        "n_nodes": N,
        "body_mass_kg": constants.BODY_MASS,
        "moment_source": series.moment_source,
        "moment_sign_convention": "generalized force along the positive coordinate "
        "(OpenSim inverse dynamics)",
        "moments": {},
        "pelvis_residuals": {},
        "translations": {},
    }
    inside_m: list[NDArray] = []
    per_kg: list[float] = []
    for j, dof in enumerate(series.dof_names):
        if dof not in series.data_moment_mean:
            continue
        mean, sd = series.data_moment_mean[dof], series.data_moment_sd[dof]
        rms, within, inside = _stats(series.moments[:N, j], mean, sd)
        if dof in PELVIS_DOFS:
            out["pelvis_residuals"][series.data_moment_names[dof]] = {
                "rms": rms,
                "unit": "N" if dof in TRANSLATION_NAMES else "N·m",
                "within_1sd": within,
                "data_rms": float(np.sqrt(np.mean(mean**2))),
            }
            continue
        out["moments"][dof] = {
            "rms_Nm": rms,
            "rms_Nm_per_kg": rms / constants.BODY_MASS,
            "within_1sd": within,
            "data_sd_mean_Nm": float(np.mean(sd)),
        }
        inside_m.append(inside)
        per_kg.append(rms / constants.BODY_MASS)
    out["moments_rms_Nm_per_kg_mean"] = float(np.mean(per_kg)) if per_kg else None
    out["moments_within_1sd"] = float(np.mean(inside_m)) if inside_m else None
    inside_t: list[NDArray] = []
    if series.data_translation_mean is not None and series.data_translation_sd is not None:
        for i, name in enumerate(TRANSLATION_NAMES):
            rms, within, inside = _stats(
                series.translations[:N, i],
                series.data_translation_mean[:, i],
                series.data_translation_sd[:, i],
            )
            out["translations"][name] = {"rms_m": rms, "within_1sd": within}
            inside_t.append(inside)
        assert series.data_pelvis_height_mean is not None
        err = series.pelvis_height[:N] - series.data_pelvis_height_mean
        out["pelvis_height_rms_m"] = float(np.sqrt(np.mean(err**2)))
    else:
        out["pelvis_height_rms_m"] = None
    out["translations_within_1sd"] = float(np.mean(inside_t)) if inside_t else None
    out["translation_frame"] = (
        "relative to the first node; horizontal axes along/right of the cycle chord"
        if series.aligned
        else "relative to the first node; world/lab axes"
    )
    out["sim_heading_rad"] = series.sim_heading
    out["data_heading_rad"] = series.data_heading
    return out
