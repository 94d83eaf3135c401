"""Gait metrics (runmad_drake.analysis.gait) against independent computations, and the
argument parsing and report of benchmarks/any_circle.py."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.tree import BodyIndex

from runmad_drake import constants, layout
from runmad_drake.analysis import loads as analysis
from runmad_drake.analysis.gait import gait_metrics, stance_phases
from runmad_drake.constants import STANCE_THRESHOLD_BW
from runmad_drake.io.results import Result, SolverInfo

DATA = Path(__file__).resolve().parents[1] / "data"
STRAIGHT = DATA / "straight_N10.npz"
CURVED = DATA / "curved_predict_N8.npz"
EXAMPLE = Path(__file__).resolve().parents[2] / "benchmarks" / "any_circle.py"


@pytest.fixture(scope="module")
def straight():
    return Result.load(STRAIGHT)


@pytest.fixture(scope="module")
def curved():
    return Result.load(CURVED)


@pytest.fixture(scope="module")
def metrics(model, dyn, straight, curved):
    return {
        "straight": gait_metrics(straight, model, dyn),
        "curved": gait_metrics(curved, model, dyn),
    }


@pytest.fixture(scope="module")
def any_circle():
    spec = importlib.util.spec_from_file_location("any_circle", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _direct_stance(model, result, side_index):
    """Stance mask from the vertical GRF of the analysis module (another code path)."""
    N = result.n_nodes - 1
    gr = analysis.ground_reactions(model, result.x[:N])
    return gr.force_bw[:, side_index, 1] > STANCE_THRESHOLD_BW


def _pose_result(model, q, n=9, duration=0.8, radius=None, turn="left", theta=0.3):
    """A result holding the pose ``q`` (33,) at ``n`` nodes, standing still (straight) or
    placed on a circle (each node rotated about the origin by θ k / (n − 1))."""
    x = np.zeros((n, layout.N_STATES))
    x[:, layout.Q] = q
    x[:, layout.S] = 1.0
    problem = {"name": "pose"}
    if radius is not None:
        sgn = 1 if turn == "left" else -1
        a = sgn * theta * np.arange(n) / (n - 1)
        x[:, layout.Q.start + 3] = -radius * np.cos(a)
        x[:, layout.Q.start + 5] = radius * np.sin(a)
        x[:, layout.Q.start + 0] = -sgn * math.pi / 2 + a
        problem["radius"] = radius
    return Result(
        time=np.linspace(0, duration, n),
        x=x,
        u=np.zeros((n, layout.N_CONTROLS)),
        duration=duration,
        problem=problem,
        solver=SolverInfo(status="synthetic", success=True),
    )


def _grounded_default_pose(model, penetration=0.005):
    q = np.zeros(layout.N_DOF)
    i = model.dof_names.index("pelvis_ty")
    q[i] = 1.0
    q[i] += -penetration - model.contact_points_in_world(q)[:, 1].min()
    return q


# ------------------------------------------------------------------ stance
def test_stance_phases_synthetic_wrap():
    f = np.array([1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])  # T = 1, h = 0.1
    st = stance_phases(f, 1.0, 0.5)
    assert st["nodes"] == 3 and st["fraction_nodes"] == pytest.approx(0.3)
    (ph,) = st["phases"]
    assert ph["wraps"] and ph["nodes"] == 3
    assert ph["touchdown_s"] == pytest.approx(0.85)
    assert ph["toe_off_s"] == pytest.approx(0.15)
    assert st["time_s"] == pytest.approx(0.3) and st["fraction"] == pytest.approx(0.3)
    # two phases, one not wrapping; full and empty stance
    st2 = stance_phases([0, 1, 0, 0, 1, 1, 0, 0], 0.8, 0.5)
    assert len(st2["phases"]) == 2 and st2["time_s"] == pytest.approx(0.1 + 0.2)
    assert stance_phases(np.ones(5), 0.5, 0.5)["time_s"] == 0.5
    assert stance_phases(np.zeros(5), 0.5, 0.5)["time_s"] == 0.0


@pytest.mark.parametrize("which", ["straight", "curved"])
def test_stance_against_direct_count(which, model, metrics, straight, curved):
    res = straight if which == "straight" else curved
    m = metrics[which]
    N = res.n_nodes - 1
    h = res.duration / N
    for i, side in enumerate("rl"):
        direct = _direct_stance(model, res, i)
        st = m["legs"][side]["stance"]
        assert st["mask"] == direct.tolist()
        assert st["fraction_nodes"] == pytest.approx(direct.mean())
        # interpolated crossings: within one interval of the node count on each side
        assert (st["nodes"] - 1) * h < st["time_s"] < (st["nodes"] + 1) * h
        assert st["fraction"] == pytest.approx(st["time_s"] / res.duration)
    assert m["duration_s"] == pytest.approx(res.duration)
    assert m["cadence_steps_per_min"] == pytest.approx(120 / res.duration)
    assert m["mean_pelvis_speed_m_s"] == pytest.approx(res.speed, rel=1e-6)


# ------------------------------------------------------------------ step width
@pytest.mark.parametrize("which", ["straight", "curved"])
def test_step_width_against_independent_path(which, model, metrics, straight, curved):
    """Force-weighted mean contact point coordinate per foot from analysis.ground_reactions
    (point forces and RunmadModel.contact_points_in_world frames), and a loose plausibility
    check against the calcaneus origins (Drake body poses)."""
    res = straight if which == "straight" else curved
    m = metrics[which]
    N = res.n_nodes - 1
    gr = analysis.ground_reactions(model, res.x[:N])
    cp = model.contact_points
    pos, calcn = {}, {}
    for i, side in enumerate("rl"):
        mask = gr.force_bw[:, i, 1] > STANCE_THRESHOLD_BW
        idx = cp.foot_indices(side)
        pts = np.array([model.contact_points_in_world(res.q[k]) for k in range(N)])[:, idx]
        fy = np.maximum(gr.point_forces[:, idx, 1], 0.0)[mask]
        if which == "curved":
            c = np.hypot(pts[..., 0], pts[..., 2])[mask]
        else:
            c = pts[..., 2][mask]  # heading +x: lateral = z
        pos[side] = (fy * c).sum() / fy.sum()
        o = np.array([model.body_origins_in_world(res.q[k])[f"calcn_{side}"] for k in range(N)])
        calcn[side] = (np.hypot(o[:, 0], o[:, 2]) if which == "curved" else o[:, 2])[mask].mean()
        assert m["legs"][side]["position_m"] == pytest.approx(pos[side], abs=1e-9)
    assert m["step_width_m"] == pytest.approx(pos["r"] - pos["l"], abs=1e-9)
    assert abs(m["step_width_m"] - (calcn["r"] - calcn["l"])) < 0.05
    assert 0.0 < m["step_width_m"] < 0.3


def test_step_width_mirrored_and_shifted_pose(model, dyn):
    """A mirror-symmetric double-stance pose: the feet's lateral positions are ±w/2 and the
    step width is 2 ℓ_r; shifting the pelvis by Δz moves both feet by Δz, not the width."""
    q = _grounded_default_pose(model)
    m0 = gait_metrics(_pose_result(model, q), model, dyn)
    lr, ll = m0["legs"]["r"]["position_m"], m0["legs"]["l"]["position_m"]
    assert m0["legs"]["r"]["stance"]["fraction"] == 1.0
    assert ll == pytest.approx(-lr, abs=1e-9)
    assert m0["step_width_m"] == pytest.approx(2 * lr, abs=1e-9)
    q2 = q.copy()
    q2[model.dof_names.index("pelvis_tz")] += 0.1
    m1 = gait_metrics(_pose_result(model, q2), model, dyn)
    assert m1["legs"]["r"]["position_m"] == pytest.approx(lr + 0.1, abs=1e-9)
    assert m1["step_width_m"] == pytest.approx(m0["step_width_m"], abs=1e-9)
    # symmetric pose: no whole-body lean; mirrored hip moments
    assert m0["lean_right_deg"]["whole_body"] == pytest.approx(0.0, abs=1e-6)
    hr, hl = m0["legs"]["r"]["hip_adduction_moment"], m0["legs"]["l"]["hip_adduction_moment"]
    assert hr["max_Nm"] == pytest.approx(hl["max_Nm"], rel=1e-6, abs=1e-6)


def test_curved_result_rotated_about_centre_is_invariant(model, dyn, curved, metrics):
    """Rotating the whole curved cycle about the circle centre changes no metric."""
    b = 0.7
    x = curved.x.copy()
    tx, tz = x[:, 3].copy(), x[:, 5].copy()
    c, s = math.cos(b), math.sin(b)
    x[:, 3], x[:, 5] = c * tx + s * tz, -s * tx + c * tz  # R_y(b) on (x, z)
    vx, vz = x[:, 33 + 3].copy(), x[:, 33 + 5].copy()
    x[:, 33 + 3], x[:, 33 + 5] = c * vx + s * vz, -s * vx + c * vz
    x[:, 0] += b
    rot = Result(
        time=curved.time, x=x, u=curved.u, duration=curved.duration, problem=curved.problem
    )
    m = gait_metrics(rot, model, dyn)
    ref = metrics["curved"]
    assert m["step_width_m"] == pytest.approx(ref["step_width_m"], abs=1e-7)
    for k, v in ref["lean_deg"].items():
        assert m["lean_deg"][k] == pytest.approx(v, abs=1e-6)


# ------------------------------------------------------------------ lean
def test_lean_sign_on_constructed_pose(model, dyn):
    """Positive obliquity/bending lean the pelvis/torso to the runner's right (checked
    with Drake's torso pose); on a left turn that is an outward (negative) lean."""
    q = np.zeros(layout.N_DOF)
    q[model.dof_names.index("pelvis_ty")] = 1.0
    phi, bend = 0.1, 0.05
    q[model.dof_names.index("pelvis_obliquity")] = phi
    q[model.dof_names.index("lumbar_bending")] = bend
    m = gait_metrics(_pose_result(model, q), model, dyn)  # straight, heading +x
    lr = m["lean_right_deg"]
    assert lr["pelvis_obliquity"] == pytest.approx(math.degrees(phi))
    assert lr["lumbar_bending"] == pytest.approx(math.degrees(bend))
    assert lr["trunk"] == pytest.approx(math.degrees(phi + bend))
    assert lr["torso_axis"] == pytest.approx(math.degrees(phi + bend), abs=1e-9)
    assert m["lean_deg"] == lr  # straight: raw right-positive
    ctx = model.plant.CreateDefaultContext()
    model.set_state(ctx, q)
    up = model.plant.EvalBodyPoseInWorld(ctx, model.plant.GetBodyByName("pelvis")).rotation()
    assert up.matrix()[2, 1] > 0  # the pelvis's up axis tilts toward +z (right)
    # on a left-turn circle (centre on the left): obliquity −φ leans into the turn
    for turn, sign in (("left", -1), ("right", 1)):
        q2 = q.copy()
        q2[model.dof_names.index("pelvis_obliquity")] = sign * phi
        q2[model.dof_names.index("lumbar_bending")] = sign * bend
        mc = gait_metrics(_pose_result(model, q2, radius=4.0, turn=turn), model, dyn, turn)
        assert mc["lean_convention"].startswith("positive = into the turn")
        assert mc["lean_deg"]["pelvis_obliquity"] == pytest.approx(math.degrees(phi))
        assert mc["lean_deg"]["trunk"] == pytest.approx(math.degrees(phi + bend))
        # the torso origin sits slightly off the pelvis's polar angle: 0.01° tolerance
        assert mc["lean_deg"]["torso_axis"] == pytest.approx(math.degrees(phi + bend), abs=0.01)
        assert mc["inside_leg"] == ("l" if turn == "left" else "r")


def test_whole_body_lean_against_hand_computation(model, curved, metrics):
    """COM from the bodies' masses and COM offsets (Drake poses), COP from the analysis
    module's point forces: lean = atan2(ρ_cop − ρ_com, y_com), positive inward."""
    N = curved.n_nodes - 1
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    bodies = [plant.get_body(BodyIndex(i)) for i in range(1, plant.num_bodies())]
    com = np.zeros((N, 3))
    mass = 0.0
    for k in range(N):
        model.set_state(ctx, curved.q[k])
        tot = np.zeros(3)
        mass = 0.0
        for b in bodies:
            mb = b.default_mass()
            if mb == 0:
                continue
            X = plant.EvalBodyPoseInWorld(ctx, b)
            tot += mb * (X @ b.default_com())
            mass += mb
        com[k] = tot / mass
    assert mass == pytest.approx(model.total_mass)
    gr = analysis.ground_reactions(model, curved.x[:N])
    w = np.zeros((N, 16))
    for i, side in enumerate("rl"):
        mask = gr.force_bw[:, i, 1] > STANCE_THRESHOLD_BW
        idx = model.contact_points.foot_indices(side)
        w[np.ix_(mask, idx)] = np.maximum(gr.point_forces[np.ix_(mask, idx, [1])][..., 0], 0)
    rho_cop = (w * np.hypot(gr.points[..., 0], gr.points[..., 2])).sum() / w.sum()
    rho_com = np.hypot(com[:, 0], com[:, 2]).mean()
    lean = math.degrees(math.atan2(rho_cop - rho_com, com[:, 1].mean()))
    m = metrics["curved"]
    assert m["lean_deg"]["whole_body"] == pytest.approx(lean, abs=1e-8)
    assert m["com"]["radial_m"]["com"] == pytest.approx(rho_com, abs=1e-10)
    # a steady turn leans about atan(v² / (g r)) into it (11.5° here)
    v, r = curved.speed, curved.problem["radius"]
    assert abs(lean - math.degrees(math.atan(v * v / (constants.GRAVITY * r)))) < 3.0


# ------------------------------------------------------------------ hip moments
@pytest.mark.parametrize("which", ["straight", "curved"])
def test_hip_adduction_against_direct_max(which, model, metrics, straight, curved):
    res = straight if which == "straight" else curved
    m = metrics[which]
    N = res.n_nodes - 1
    tau = analysis.joint_moments(model, res.x[:N], res.u[:N]).total
    for i, side in enumerate("rl"):
        mask = _direct_stance(model, res, i)
        col = tau[mask, model.dof_names.index(f"hip_adduction_{side}")]
        hip = m["legs"][side]["hip_adduction_moment"]
        assert hip["max_Nm"] == pytest.approx(col.max(), rel=1e-12)
        assert hip["min_Nm"] == pytest.approx(col.min(), rel=1e-12)
        assert hip["max_Nm_per_kg"] == pytest.approx(col.max() / constants.BODY_MASS)
    assert m["inside"]["leg"] == "l" and m["outside"]["leg"] == "r"
    assert m["inside"]["hip_adduction_moment"] == m["legs"]["l"]["hip_adduction_moment"]


def test_json_and_turn_check(model, dyn, curved, metrics):
    for m in metrics.values():
        json.dumps(m, allow_nan=False)
    assert metrics["curved"]["radius_m"] == pytest.approx(3.7343086)
    assert metrics["straight"]["radius_m"] is None
    with pytest.raises(ValueError, match="turns left"):
        gait_metrics(curved, model, dyn, turn="right")
    with pytest.raises(ValueError, match="turn must be"):
        gait_metrics(curved, model, dyn, turn="up")


# ------------------------------------------------------------------ benchmarks/any_circle.py
def test_any_circle_arguments(any_circle, capsys):
    a = any_circle.parse_args(["--init", str(STRAIGHT)])
    assert a.radii == [math.inf, 20.0, 10.0, 5.0, 3.0]
    assert (a.speed, a.nodes, a.turn, a.max_iter) == (2.733, 25, "left", 1500)
    cases = [
        (["--radii", "inf,abc"], "--radii: radius 'abc' is not a number"),
        (["--radii", "10,-3"], "--radii: radius must be a number > 0 m"),
        (["--radii", "0.5"], "--radii: radius 0.5 m is too small"),
        (["--radii", "5,5"], "--radii: radii must be distinct"),
        (["--speed", "20"], "--speed: speed norm must be in [0.5, 10]"),
        (["--nodes", "1"], "--nodes: n_intervals must be an integer >= 2"),
    ]
    for extra, msg in cases:
        with pytest.raises(SystemExit) as e:
            any_circle.parse_args(["--init", str(STRAIGHT), *extra])
        assert e.value.code == 2
        assert msg in capsys.readouterr().err
    with pytest.raises(SystemExit):
        any_circle.parse_args([])  # --init is required
    assert "--init" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        any_circle.parse_args(["--init", "missing.npz"])
    assert "--init: result file not found" in capsys.readouterr().err


def test_any_circle_report(any_circle, tmp_path, straight, curved, metrics):
    args = any_circle.parse_args(
        ["--init", str(STRAIGHT), "--straight-result", str(STRAIGHT), "--out", str(tmp_path)]
    )
    rows = [
        any_circle.make_row(
            "straight (ref.)", None, straight, metrics["straight"], failures=[], role="reference"
        ),
        any_circle.make_row(
            "∞", math.inf, straight, metrics["straight"], failures=[], role="chain"
        ),
        any_circle.make_row(
            "3.73", 3.7343, curved, metrics["curved"], failures=["the lean"], role="chain"
        ),
    ]
    any_circle.write_report(rows, args)
    data = json.loads((tmp_path / "any_circle.json").read_text())
    assert [r["label"] for r in data["rows"]] == ["straight (ref.)", "∞", "3.73"]
    agree = data["straight_agreement"]["metrics"]
    assert all(e["agrees"] and e["difference"] == 0 for e in agree.values())
    md = (tmp_path / "any_circle.md").read_text()
    assert md.count("\n| ") == 4  # header + 3 rows
    assert "agree within the tolerance" in md
    # a rejected radius is listed with its reason and left out of the smoothness check
    assert "only 1 accepted radius" in md and "Not accepted (excluded): 3.73 (the lean)" in md
    assert [r["accepted"] for r in data["rows"]] == [True, True, False]
    assert "Caution: the reference runs at 4.001 m/s" not in md  # same result, same speed


def test_smoothness_check(any_circle):
    def row(r, v):
        vals = dict.fromkeys((k for k, _, _ in any_circle.METRICS), None)
        vals["lean_whole_body_deg"] = v
        return {
            "label": str(r),
            "radius_m": r,
            "curvature_1_m": 0.0 if r is None else 1 / r,
            "success": True,
            "accepted": True,
            "role": "chain",
            "values": vals,
        }

    sm = any_circle.smoothness([row(None, 0.0), row(20, 1.0), row(10, 2.1), row(5, 4.0)])
    e = sm["metrics"]["lean_whole_body_deg"]
    assert e["monotonic"] and e["max_reversal"] == 0 and e["max_step"] == pytest.approx(1.9)
    sm = any_circle.smoothness([row(None, 0.0), row(20, 3.0), row(10, 1.0), row(5, 4.0)])
    e = sm["metrics"]["lean_whole_body_deg"]
    assert not e["monotonic"] and e["max_reversal"] == pytest.approx(2.0)
    assert sm["metrics"]["step_width_m"]["monotonic"] is None
