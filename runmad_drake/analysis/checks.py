"""What a result is: its physics (ground reaction against body weight, speed, stance) and
how well it tracks data. Whether it is an accepted running gait:
:mod:`runmad_drake.analysis.acceptance`."""

from __future__ import annotations

from typing import Any

import numpy as np

from runmad_drake import layout
from runmad_drake.analysis.gait import stance_phases
from runmad_drake.analysis.loads import contact_body_loads, ground_reactions
from runmad_drake.data.names import GRF_NAMES
from runmad_drake.io.results import Result


def physical_checks(result: Result, model, dynamics) -> dict[str, Any]:
    """Physics of a solution: GRF vs body weight, pelvis speed, stance phases, symmetry,
    and where the motion leaves the muscle polynomials' fit range
    (``fit_range_excursions_deg``: :func:`fit_range_excursions`).

    Returns a JSON-serialisable dict (used in ``summary.json`` and by tests).
    """
    q, qd = result.x[:, layout.Q], result.x[:, layout.QDOT]
    out: dict[str, Any] = {"fit_range_excursions_deg": fit_range_excursions(model, q)}
    fy = ground_reactions(model, result.x).grf_bw[:, [1, 4]]
    if result.n_nodes == 1:
        out["vertical_grf_bw"] = float(fy.sum())
        out["load_split_bw"] = contact_body_loads(dynamics, q[0], qd[0])
        names = model.dof_names
        pairs = [(n, n[:-2] + "_l") for n in names if n.endswith("_r")]
        out["max_left_right_difference_deg"] = float(
            max(abs(np.rad2deg(q[0, names.index(a)] - q[0, names.index(b)])) for a, b in pairs)
        )
        out["pelvis_height_m"] = float(q[0, names.index("pelvis_ty")])
        return out
    # running: mean vertical GRF over the cycle (the N distinct nodes), speed, stance
    N = result.n_nodes - 1
    out["mean_vertical_grf_bw"] = float(fy[:N].sum(axis=1).mean())
    i_tx = model.dof_names.index("pelvis_tx")
    i_tz = model.dof_names.index("pelvis_tz")
    dist = np.hypot(q[-1, i_tx] - q[0, i_tx], q[-1, i_tz] - q[0, i_tz])
    out["mean_pelvis_speed_m_s"] = float(dist / result.duration)
    out["stance_fraction"] = {
        foot: stance_phases(fy[:N, k], result.duration)["fraction_nodes"]
        for k, foot in enumerate(("r", "l"))
    }
    out["duration_s"] = float(result.duration)
    return out


def fit_range_excursions(
    model, q: np.ndarray, fit_range: np.ndarray | None = None
) -> dict[str, float]:
    """How far a motion leaves the range the muscle path polynomials were fitted over.

    Outside its fit range a coordinate's polynomial powers are continued linearly (as the
    toolbox's model does), so muscle lengths, moment arms and moments there are
    extrapolations.

    Args:
        model: the loaded model (its names; ``dofs.fit_range`` (33, 2) [rad]).
        q: (n, 33) coordinates [rad, m].
        fit_range: (33, 2) other ranges [rad] (NaN where none), default the model's.

    Returns:
        ``{coordinate: largest excursion beyond its fit range [deg]}`` for the coordinates
        that leave it (positive numbers; empty when the motion stays inside).
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    fr = model.dofs.fit_range if fit_range is None else np.asarray(fit_range, dtype=float)
    fitted = np.isfinite(fr).all(axis=1)
    lo = np.where(fitted, fr[:, 0], -np.inf)
    hi = np.where(fitted, fr[:, 1], np.inf)
    beyond = np.maximum((lo - q).max(axis=0), (q - hi).max(axis=0))
    return {
        name: float(np.rad2deg(b))
        for name, b in zip(model.dof_names, beyond, strict=True)
        if np.isfinite(b) and b > 0
    }


#: Limits of the running-gait checks (:mod:`runmad_drake.analysis.acceptance`): mean
#: vertical GRF 1 BW ± 2 % (a periodic cycle carries the body weight exactly) and each
#: foot's stance fraction (running at 3–5 m/s: about 25–40 % of the cycle, with margin).
RUNNING_GRF_TOLERANCE_BW = 0.02
RUNNING_STANCE_RANGE = (0.2, 0.45)


def tracking_quality(result: Result, model, dynamics, data) -> dict[str, Any]:
    """How well a running result tracks ``data``: per tracked angle the RMS difference to
    the measured mean [deg], per GRF component [% BW], and the fraction of samples within
    ±1 SD (angles and GRFs separately). Evaluated at the ``N`` distinct nodes against the
    data resampled to them (periodically). JSON-serialisable."""
    N = result.n_nodes - 1
    rs = data.resample(N)
    q = result.x[:N, layout.Q]
    out: dict[str, Any] = {"angles_rms_deg": {}, "grf_rms_percent_bw": {}}
    inside_a, inside_g = [], []
    for j, name in enumerate(model.dof_names):
        if ("angle", name) not in rs:
            continue
        v = rs[("angle", name)]
        err = q[:, j] - v.mean
        out["angles_rms_deg"][name] = float(np.rad2deg(np.sqrt(np.mean(err**2))))
        inside_a.append(np.abs(err) <= np.sqrt(v.var))
    grf = ground_reactions(model, result.x[:N]).grf_bw
    for j, name in enumerate(GRF_NAMES):
        if ("GRF", name) not in rs:
            continue
        v = rs[("GRF", name)]
        err = grf[:, j] - v.mean
        out["grf_rms_percent_bw"][name] = float(100 * np.sqrt(np.mean(err**2)))
        inside_g.append(np.abs(err) <= np.sqrt(v.var))
    out["angles_within_1sd"] = float(np.mean(inside_a)) if inside_a else None
    out["grf_within_1sd"] = float(np.mean(inside_g)) if inside_g else None
    return out
