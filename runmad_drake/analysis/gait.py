"""Gait metrics of a solved periodic running cycle: stance, step width, lean, hip moments.

These are the quantities of the any-circle study (``benchmarks/any_circle.py``): stance time,
step width, lean and the inside/outside-leg hip adduction moment, for straight running and
for running on a circle centred at the origin.

Frames and sign conventions
---------------------------
World: x forward, y up, z right (the model's convention); ground plane y = 0. A curved
result runs on a circle of radius ``r`` about the vertical axis through the origin
(:mod:`runmad_drake.transcription.curve`). Its **radial distance** is
``ρ = √(x² + z²)`` [m]. For a **left** turn (``s = +1``, counter-clockwise seen from
above) the centre is on the runner's left, so the runner's right points outward; for a
**right** turn (``s = −1``) the runner's right points inward. The **lateral coordinate**
``ℓ`` [m] of a point (positive = the runner's right) is therefore

* curve: ``ℓ = s · ρ`` (up to a constant, which cancels in every difference below);
* straight: ``ℓ = p · e_right`` with ``e_right = R_y(ψ) e_z = (sin ψ, 0, cos ψ)`` and the
  heading ``ψ = atan2(−Δz, Δx)`` of the pelvis displacement over the cycle (``+z`` when
  the pelvis does not move).

**Inside leg** = left for a left turn, right for a right turn (for straight running the
``turn`` argument still names which leg is reported as "inside", so that a straight cycle
can sit in the same table as the curves of a chain).

Lean sign, derived from the model (``models/runmad.sdf``): the pelvis is rotated by
``pelvis_rotation`` about the world's y, then by ``pelvis_obliquity`` about the resulting
(yawed) x axis, then by ``pelvis_tilt`` about z. A rotation by φ about the forward axis
x maps the pelvis's up axis ``e_y`` to ``(0, cos φ, sin φ)``: **positive obliquity tilts
the pelvis's up axis toward its +z, the runner's right** (and lowers the right hip).
``lumbar_bending`` is the same rotation (about the x axis of the lumbar frame) of the
torso relative to the pelvis, so positive bending also leans the trunk to the right. The
raw means are thus *right-positive*; leaning **into the turn** (toward the circle centre)
is ``−s ×`` the right-positive value: for a left turn, negative obliquity is an inward
lean. (Checked numerically in ``tests/unit/test_gait_metrics.py`` with Drake's body poses.)

Cycle nodes
-----------
A result with ``n`` nodes whose last node is at ``t = duration`` (the first node of the
next cycle: shifted for straight, rotated by θ for curved running) has ``N = n − 1``
distinct nodes ``k = 0..N−1`` at ``t_k = k h``, ``h = T / N``; every cycle mean here is
the mean over these ``N`` nodes (the periodic rectangle rule). A result without its end
node uses all ``n`` nodes.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from runmad_drake import constants, layout
from runmad_drake.transcription.curve import turn_sign

__all__ = [
    "center_of_mass",
    "cycle_node_count",
    "gait_metrics",
    "stance_phases",
]


_SIDES = ("r", "l")


def cycle_node_count(result) -> int:
    """Number ``N`` of distinct nodes of one cycle of ``result``.

    ``n − 1`` when the last node is at ``t = duration`` (``result.includes_end``), else
    ``n``.

    Raises:
        ValueError: fewer than 3 distinct nodes or a zero duration (not a running cycle).
    """
    n = int(result.n_nodes) - (1 if result.includes_end else 0)
    if n < 3 or not result.duration > 0:
        raise ValueError(
            f"gait metrics need a running cycle with >= 3 distinct nodes and duration > 0 s, "
            f"got {n} nodes and duration {result.duration:g} s"
        )
    return n


def stance_phases(
    fy: ArrayLike, duration: float, threshold: float = constants.STANCE_THRESHOLD_BW
) -> dict[str, Any]:
    """Stance phases of one foot from its vertical GRF at the ``N`` nodes of one cycle.

    The cycle is periodic: node ``N − 1`` is followed by node 0 of the next cycle, so a
    stance phase may wrap around the cycle end. The foot is in stance at node ``k`` when
    ``fy[k] > threshold`` (node count); touchdown and toe-off times are the threshold
    crossings of the linear interpolation of ``fy`` between neighbouring nodes, which
    makes the stance time a continuous function of the solution (a node count jumps by
    ``h = T / N``).

    Args:
        fy: (N,) vertical GRF of the foot at ``t_k = k T / N`` [BW].
        duration: cycle duration ``T`` [s].
        threshold: stance threshold [BW].

    Returns:
        A dict with ``time_s`` (total stance time over the cycle from the interpolated
        crossings [s]), ``fraction`` (``time_s / T``), ``nodes`` (number of nodes in
        stance), ``fraction_nodes`` (``nodes / N``), ``mask`` (N,) bool list (stance
        nodes), and ``phases``: a list, one per contiguous stance phase, of dicts with
        ``touchdown_s`` and ``toe_off_s`` (in [0, T) [s]; ``None`` for stance over the
        whole cycle), ``duration_s`` [s], ``nodes`` and ``wraps`` (the phase contains the
        cycle end).
    """
    f = np.asarray(fy, dtype=float).reshape(-1)
    N = f.size
    T = float(duration)
    h = T / N
    above = f > threshold
    out: dict[str, Any] = {
        "nodes": int(above.sum()),
        "fraction_nodes": float(above.mean()),
        "mask": [bool(v) for v in above],
        "phases": [],
    }
    if above.all() or not above.any():
        full = bool(above.all())
        if full:
            out["phases"].append(
                {
                    "touchdown_s": None,
                    "toe_off_s": None,
                    "duration_s": T,
                    "nodes": N,
                    "wraps": True,
                }
            )
        out["time_s"] = T if full else 0.0
        out["fraction"] = 1.0 if full else 0.0
        return out
    prev = np.roll(above, 1)
    nxt = np.roll(above, -1)
    rises = np.flatnonzero(above & ~prev)  # first stance node of a phase
    falls = np.flatnonzero(above & ~nxt)  # last stance node of a phase
    total = 0.0
    for k in rises:
        # the phase's last node: the first fall at or after k (cyclically)
        j = int(falls[falls >= k][0]) if np.any(falls >= k) else int(falls[0])
        km = (k - 1) % N
        t_on = (k - 1) * h + h * (threshold - f[km]) / (f[k] - f[km])
        jp = (j + 1) % N
        t_off = j * h + h * (f[j] - threshold) / (f[j] - f[jp])
        dur = (t_off - t_on) % T
        n_nodes = (j - k) % N + 1
        total += dur
        out["phases"].append(
            {
                "touchdown_s": float(t_on % T),
                "toe_off_s": float(t_off % T),
                "duration_s": float(dur),
                "nodes": int(n_nodes),
                "wraps": bool(j < k or t_on < 0 or t_off >= T),
            }
        )
    out["time_s"] = float(total)
    out["fraction"] = float(total / T)
    return out


def center_of_mass(model, q: ArrayLike) -> NDArray[np.float64]:
    """Whole-body centre of mass (n, 3) [m, world] at the coordinates ``q`` (n, 33).

    Drake's ``MultibodyPlant.CalcCenterOfMassPositionInWorld`` with the positions set
    through the model's full coordinate map (:meth:`RunmadModel.set_state`).
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    out = np.empty((q.shape[0], 3))
    for k in range(q.shape[0]):
        model.set_state(ctx, q[k])
        out[k] = plant.CalcCenterOfMassPositionInWorld(ctx)
    return out


def _num(v: float) -> float | None:
    """A finite float, or ``None`` (JSON has no NaN/inf)."""
    v = float(v)
    return v if math.isfinite(v) else None


def _radius(result) -> float:
    r = (result.problem or {}).get("radius")
    return math.inf if r is None else float(r)


def _check_turn_direction(q: NDArray[np.float64], s: int, turn: str) -> None:
    """Raise when the pelvis circles the origin the other way than ``turn`` says."""
    alpha = np.unwrap(np.arctan2(q[:, layout.I_TZ], -q[:, layout.I_TX]))  # polar angle, + = left
    d = float(alpha[-1] - alpha[0])
    if d * s < 0:
        actual = "left" if d > 0 else "right"
        raise ValueError(
            f"turn={turn!r} but the result's pelvis turns {actual} about the circle centre "
            f"(polar angle change {d:+.3f} rad over the cycle): pass turn={actual!r}"
        )


def gait_metrics(result, model, dynamics, turn: str = "left") -> dict[str, Any]:
    """Gait metrics of a solved periodic running cycle (straight or on a circle).

    See the module docstring for the frames, the lateral coordinate ``ℓ`` (positive =
    the runner's right), the lean sign and the cycle nodes. With ``N`` distinct nodes,
    ``T`` the duration, ``F_y`` vertical forces, and the stance threshold
    :data:`~runmad_drake.constants.STANCE_THRESHOLD_BW` = 0.05 BW:

    * ``duration_s`` [s]: ``T``. ``cadence_steps_per_min`` [steps/min]: ``120 / T`` (a
      cycle is two steps).
    * ``mean_pelvis_speed_m_s`` [m/s]: the pelvis chord over the cycle divided by ``T``
      (``‖(tx, tz)_end − (tx, tz)_0‖ / T``; on a circle this is the prescribed speed norm,
      chord = ‖v‖ T); ``pelvis_path_speed_m_s`` [m/s]: the mean over the nodes of the
      horizontal pelvis speed ``√(ṫx² + ṫz²)``.
    * ``legs[side]["stance"]`` (side ``"r"``/``"l"``): :func:`stance_phases` of the foot's
      vertical GRF (:func:`~runmad_drake.analysis.loads.ground_reactions`, [BW]):
      ``time_s`` [s] (interpolated crossings), ``fraction`` [-], node count ``nodes``
      and ``fraction_nodes`` (``nodes / N``) and the phases (stance phases that wrap
      around the cycle end are one phase).
    * ``legs[side]["position_m"]`` [m]: the foot's cycle-averaged centre of pressure
      coordinate: the mean of its contact points' radial distance ``ρ`` (curve) or
      lateral coordinate ``ℓ`` (straight), each point weighted by its own vertical
      contact force ``max(F_y, 0)`` [N] (the same ground reactions), over the foot's
      stance nodes. For points on the ground this is the force-weighted time mean of the
      foot's centre of pressure.
    * ``step_width_m`` [m]: curve: ``ρ_outside − ρ_inside``; straight: ``ℓ_r − ℓ_l``
      (lateral distance right minus left). Both equal ``ℓ_r − ℓ_l`` (module docstring),
      so the value is continuous from a large radius to ``r = ∞`` for a left turn.
    * ``lean_right_deg`` [deg], right-positive (positive = leaning toward the runner's
      right): ``pelvis_obliquity``, ``lumbar_bending`` (their cycle means), ``trunk``
      (the mean of their sum), ``torso_axis`` (the mean angle from vertical of the
      torso's y axis, in the plane of the vertical and the runner's right, via Drake's
      body pose: a check of ``trunk``), ``whole_body``: the angle from vertical of the
      line from the mean centre of pressure of both feet (weights as for the foot
      positions, at height 0) to the mean whole-body centre of mass (the node mean of
      :func:`center_of_mass`, coordinates ``ℓ`` and ``y``): ``atan2(ℓ_com − ℓ_cop,
      y_com)``.
    * ``lean_toward_turn_deg`` [deg]: the same, positive = leaning toward the ``turn``
      side (``−s ×`` right-positive); for a curve this is the lean **into the turn**
      (toward the centre). ``lean_deg`` is the headline: ``lean_toward_turn_deg`` for a
      curve, ``lean_right_deg`` (the raw signed means) for straight running;
      ``lean_convention`` says which.
    * ``legs[side]["hip_adduction_moment"]``: ``max_Nm``/``min_Nm`` [N·m] and
      ``max_Nm_per_kg``/``min_Nm_per_kg`` [N·m/kg] (divided by
      ``constants.BODY_MASS``), with their times ``t_max_s``/``t_min_s`` [s], of the net
      joint moment ``hip_adduction_<side>`` (muscle + passive + arm,
      :func:`runmad_drake.analysis.loads.joint_moments` ``.total``, positive =
      adduction of that leg, both sides mirrored) over the stance nodes of that leg. The
      abduction peak of stance is the minimum (negative).
    * ``inside_leg`` / ``outside_leg`` (``"l"``/``"r"``) and ``inside`` / ``outside``:
      copies of ``legs[inside_leg]`` / ``legs[outside_leg]`` with a ``leg`` key.
    * ``com``: ``mean_height_m`` (``y_com``), ``lateral_m`` (``ℓ_com − ℓ_cop`` [m]),
      ``radial_m`` (curve: ``ρ_com``, ``ρ_cop``).

    Args:
        result: a solved periodic running :class:`~runmad_drake.io.results.Result`:
            ``time`` (n,), ``x`` (n, 250), ``u`` (n, 102), ``duration``; the radius is
            ``result.problem["radius"]`` [m] (missing, ``None`` or inf = straight).
        model: the :class:`~runmad_drake.model.runmad.RunmadModel`.
        dynamics: the :class:`~runmad_drake.dynamics.residual.RunmadDynamics` of ``model``.
        turn: ``"left"`` or ``"right"``; for a curve it must match the direction the
            pelvis circles the origin.

    Returns:
        A JSON-serialisable dict (floats, ints, strings, lists, ``None`` for undefined
        values such as the moment of a leg that never touches the ground).

    Raises:
        ValueError: unknown ``turn``, a curve run the other way, or not a running cycle.
    """
    from runmad_drake.analysis.loads import ground_reactions, joint_moments

    s = turn_sign(turn)
    N = cycle_node_count(result)
    T = float(result.duration)
    h = T / N
    x = np.asarray(result.x, dtype=float)
    X = x[:N]
    q, qd = X[:, layout.Q], X[:, layout.QDOT]
    radius = _radius(result)
    curved = math.isfinite(radius)
    names = list(model.dof_names)
    inside = "l" if turn == "left" else "r"
    outside = "r" if inside == "l" else "l"

    # pelvis displacement over the cycle (end node if present, else the mean velocity)
    if result.includes_end:
        disp = x[-1, [layout.I_TX, layout.I_TZ]] - x[0, [layout.I_TX, layout.I_TZ]]
    else:
        disp = qd[:, [layout.I_TX, layout.I_TZ]].mean(axis=0) * T
    if curved:
        qq = x[: N + 1, layout.Q] if result.includes_end else q
        _check_turn_direction(qq, s, turn)

        def lateral(p: NDArray[np.float64]) -> NDArray[np.float64]:
            return s * np.hypot(p[..., 0], p[..., 2])

    else:
        psi = math.atan2(-disp[1], disp[0]) if np.hypot(*disp) > 1e-9 else 0.0
        e_right = np.array([math.sin(psi), 0.0, math.cos(psi)])

        def lateral(p: NDArray[np.float64]) -> NDArray[np.float64]:
            return p @ e_right

    # ---------------------------------------------------------------- ground contact
    loads = ground_reactions(model, X)
    grf = loads.grf_bw  # (N, 6) [BW]
    ell = lateral(loads.points)  # (N, 16)
    fy_pt = np.maximum(loads.point_forces[..., 1], 0.0)  # (N, 16) [N]
    point_idx = dict(zip(_SIDES, loads.foot_points, strict=True))
    jm = joint_moments(model, X, np.asarray(result.u, dtype=float)[:N]).total  # (N, 33)
    legs: dict[str, dict[str, Any]] = {}
    w_all = np.zeros_like(fy_pt)
    for i, side in enumerate(_SIDES):
        st = stance_phases(grf[:, 3 * i + 1], T)
        mask = np.array(st["mask"], dtype=bool)
        w = np.zeros_like(fy_pt)
        w[np.ix_(mask, point_idx[side])] = fy_pt[np.ix_(mask, point_idx[side])]
        w_all += w
        pos = float((w * ell).sum() / w.sum()) if w.sum() > 0 else math.nan
        if curved:
            pos *= s  # back to the radial distance ρ
        col = jm[:, names.index(f"hip_adduction_{side}")]
        if mask.any():
            idx = np.flatnonzero(mask)
            kmax, kmin = idx[np.argmax(col[idx])], idx[np.argmin(col[idx])]
            hip = {
                "max_Nm": float(col[kmax]),
                "min_Nm": float(col[kmin]),
                "max_Nm_per_kg": float(col[kmax] / constants.BODY_MASS),
                "min_Nm_per_kg": float(col[kmin] / constants.BODY_MASS),
                "t_max_s": float(kmax * h),
                "t_min_s": float(kmin * h),
            }
        else:
            hip = dict.fromkeys(
                ("max_Nm", "min_Nm", "max_Nm_per_kg", "min_Nm_per_kg", "t_max_s", "t_min_s")
            )
        legs[side] = {
            "stance": st,
            "position_m": _num(pos),
            "hip_adduction_moment": hip,
        }
    p_r, p_l = legs["r"]["position_m"], legs["l"]["position_m"]
    if p_r is None or p_l is None:
        step_width = None
    elif curved:
        step_width = legs[outside]["position_m"] - legs[inside]["position_m"]
    else:
        step_width = p_r - p_l

    # ---------------------------------------------------------------- lean
    com = center_of_mass(model, q)  # (N, 3)
    ell_com = float(lateral(com).mean())
    y_com = float(com[:, 1].mean())
    ell_cop = float((w_all * ell).sum() / w_all.sum()) if w_all.sum() > 0 else math.nan
    whole = math.degrees(math.atan2(ell_com - ell_cop, y_com))
    obl = q[:, names.index("pelvis_obliquity")]
    bend = q[:, names.index("lumbar_bending")]
    torso = _torso_axis_lean(model, q, lateral, curved, s)
    right = {
        "pelvis_obliquity": math.degrees(float(obl.mean())),
        "lumbar_bending": math.degrees(float(bend.mean())),
        "trunk": math.degrees(float((obl + bend).mean())),
        "torso_axis": torso,
        "whole_body": whole,
    }
    toward = {k: -s * v for k, v in right.items()}

    speed_chord = float(np.hypot(*disp) / T)
    path_speed = float(np.hypot(qd[:, layout.I_TX], qd[:, layout.I_TZ]).mean())
    out: dict[str, Any] = {
        "radius_m": float(radius) if curved else None,
        "straight": not curved,
        "turn": turn,
        "inside_leg": inside,
        "outside_leg": outside,
        "n_nodes": int(N),
        "duration_s": T,
        "cadence_steps_per_min": 120.0 / T,
        "mean_pelvis_speed_m_s": speed_chord,
        "pelvis_path_speed_m_s": path_speed,
        "stance_threshold_bw": constants.STANCE_THRESHOLD_BW,
        "legs": legs,
        "step_width_m": _num(step_width) if step_width is not None else None,
        "step_width_definition": (
            "radial distance outside minus inside foot" if curved else "lateral right minus left"
        ),
        "lean_right_deg": {k: _num(v) for k, v in right.items()},
        "lean_toward_turn_deg": {k: _num(v) for k, v in toward.items()},
        "lean_convention": (
            "positive = into the turn (toward the centre)"
            if curved
            else "positive = toward the runner's right (straight, raw)"
        ),
        "com": {
            "mean_height_m": y_com,
            "lateral_m": _num(ell_com - ell_cop),
            "radial_m": ({"com": _num(s * ell_com), "cop": _num(s * ell_cop)} if curved else None),
        },
    }
    out["lean_deg"] = dict(out["lean_toward_turn_deg"] if curved else out["lean_right_deg"])
    out["inside"] = {"leg": inside, **legs[inside]}
    out["outside"] = {"leg": outside, **legs[outside]}
    return out


def _torso_axis_lean(model, q: NDArray[np.float64], lateral, curved: bool, s: int) -> float:
    """Mean angle from vertical of the torso's y axis toward the runner's right [deg].

    The runner's right at a node: curve ``s · (x, 0, z) / ρ`` at the torso origin;
    straight the ``lateral`` direction (constant).
    """
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    torso = plant.GetBodyByName("torso")
    ang = np.empty(q.shape[0])
    for k in range(q.shape[0]):
        model.set_state(ctx, q[k])
        X = plant.EvalBodyPoseInWorld(ctx, torso)
        up = X.rotation().matrix()[:, 1]
        if curved:
            o = X.translation()
            e = s * np.array([o[0], 0.0, o[2]]) / math.hypot(o[0], o[2])
            lat = float(up @ e)
        else:
            lat = float(lateral(up))
        ang[k] = math.atan2(lat, up[1])
    return math.degrees(float(ang.mean()))
