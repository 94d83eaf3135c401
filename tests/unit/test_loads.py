"""Trajectory post-processing (runmad_drake.analysis.loads) against independent paths."""

from __future__ import annotations

import numpy as np
import pytest

from runmad_drake import constants, layout
from runmad_drake.analysis import loads as analysis
from runmad_drake.dynamics import muscles
from runmad_drake.dynamics.residual import RunmadDynamics
from runmad_drake.simulation import systems


def random_state(model, rng, penetration=0.004):
    lo, hi = model.dofs.bounds["running"].T
    q = 0.5 * (lo + (hi - lo) * rng.random(layout.N_DOF)) + 0.5 * model.dofs.default
    i = model.dof_names.index("pelvis_ty")
    q[i] = 1.0
    q[i] += -penetration - model.contact_points_in_world(q)[:, 1].min()
    x = np.concatenate(
        [
            q,
            rng.uniform(-1.0, 1.0, layout.N_DOF),
            rng.uniform(0.7, 1.3, layout.N_MUSCLES),
            rng.uniform(0.05, 0.9, layout.N_MUSCLES),
        ]
    )
    u = np.concatenate(
        [rng.uniform(0, 1, layout.N_MUSCLES), rng.uniform(-2, 2, layout.N_ARM_TORQUES)]
    )
    return x, u


def test_cop_of_vertical_forces_is_weighted_mean():
    p = np.array([[0.1, 0.0, 0.0], [0.3, 0.0, 0.1]])
    f = np.array([[0.0, 300.0, 0.0], [0.0, 100.0, 0.0]])
    cop, t = analysis.center_of_pressure(p, f)
    np.testing.assert_allclose(cop, [0.15, 0.0, 0.025], atol=1e-15)
    assert t == pytest.approx(0.0, abs=1e-12)


def test_cop_line_of_action_and_free_moment():
    """A force at height h pierces y = 0 at p − h F/F_y; a horizontal couple about the
    vertical adds a free moment −2 d f and does not move the CoP."""
    r = np.array([0.2, 0.03, -0.1])
    F = np.array([40.0, 500.0, -25.0])
    d, fc = 0.05, 30.0
    base = np.array([0.4, 0.0, 0.2])
    p = np.array([r, base + [0, 0, -d], base + [0, 0, d]])
    f = np.array([F, [fc, 0, 0], [-fc, 0, 0]])
    cop, t = analysis.center_of_pressure(p, f)
    np.testing.assert_allclose(cop, r - r[1] * F / F[1], atol=1e-14)
    assert t == pytest.approx(-2 * d * fc, rel=1e-12)
    # below the threshold: NaN
    cop, t = analysis.center_of_pressure(p, f * 0.01, threshold=20.0)
    assert np.all(np.isnan(cop)) and np.isnan(t)


def test_ground_reactions_match_contact_forces(model):
    dyn = RunmadDynamics(model)
    rng = np.random.default_rng(3)
    xs = np.array([random_state(model, rng)[0] for _ in range(3)])
    gr = analysis.ground_reactions(model, xs)
    for k, x in enumerate(xs):
        q, qd = x[layout.Q], x[layout.QDOT]
        Fc = dyn.contact_forces(q, qd)
        np.testing.assert_allclose(gr.point_forces[k], Fc, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(gr.points[k], model.contact_points_in_world(q), atol=1e-14)
        right = [i for i, b in enumerate(model.contact_points.bodies) if b.endswith("_r")]
        left = [i for i, b in enumerate(model.contact_points.bodies) if b.endswith("_l")]
        np.testing.assert_allclose(gr.force[k, 0], Fc[right].sum(0), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(gr.force[k, 1], Fc[left].sum(0), rtol=1e-12, atol=1e-9)
        grf_bw, _ = dyn.grf_and_jacobian(q, qd)
        np.testing.assert_allclose(gr.force_bw[k].ravel(), grf_bw, rtol=1e-10, atol=1e-12)
    assert np.allclose(gr.force_bw * constants.BODY_WEIGHT, gr.force)
    # CoP of a loaded foot lies under that foot (within the convex hull in x-z, roughly)
    for k in range(3):
        for foot, idx in ((0, right), (1, left)):
            if gr.force[k, foot, 1] > analysis.COP_FORCE_THRESHOLD:
                pts = gr.points[k, idx]
                assert pts[:, 0].min() - 0.05 < gr.cop[k, foot, 0] < pts[:, 0].max() + 0.05
                assert pts[:, 2].min() - 0.05 < gr.cop[k, foot, 2] < pts[:, 2].max() + 0.05


def test_muscle_moments_are_minus_moment_arm_times_force(model):
    rng = np.random.default_rng(4)
    x, u = random_state(model, rng)
    jm = analysis.joint_moments(model, x, u)
    mq = analysis.muscle_quantities(model, x)
    paths = muscles.MusclePaths(
        model.dof_names, model.muscle_records, model.sidecar["fit_range_rad"]
    )
    q = x[layout.Q]
    h = 1e-6
    J = np.empty((layout.N_MUSCLES, layout.N_DOF))
    for j in range(layout.N_DOF):
        e = np.zeros(layout.N_DOF)
        e[j] = h
        J[:, j] = (paths.lengths(q + e) - paths.lengths(q - e)) / (2 * h)
    np.testing.assert_allclose(jm.muscle[0], -J.T @ mq.force[0], rtol=1e-6, atol=1e-6)
    # arm torques only on the arm DOFs, 10 N·m per unit control
    arm_dofs = np.flatnonzero(model.dofs.torque_actuated)
    np.testing.assert_allclose(jm.arm[0, arm_dofs], 10.0 * u[layout.M])
    assert np.all(jm.arm[0, ~model.dofs.torque_actuated] == 0)
    np.testing.assert_allclose(jm.total, jm.muscle + jm.passive + jm.arm)


def test_muscle_quantities(model):
    rng = np.random.default_rng(5)
    x, _ = random_state(model, rng)
    mq = analysis.muscle_quantities(model, x)
    p = muscles.MuscleParameters.from_records(model.muscle_records)
    s, a = x[layout.S], x[layout.A]
    # geometry: l_CE cos φ = s l_CE,opt
    np.testing.assert_allclose(mq.l_ce[0] * np.cos(mq.pennation[0]), s * p.lopt, rtol=1e-12)
    # ṡ from the forward dynamics satisfies the contraction residual
    f = muscles.contraction_residual(mq.l_mtu[0], s, mq.sdot[0], a, p)
    assert np.abs(f).max() < 1e-9
    # CE power = −F_CE v_CE by hand
    fce = muscles.ce_force(s, mq.sdot[0], a, p)
    np.testing.assert_allclose(mq.ce_power[0], -fce * mq.v_ce[0], rtol=1e-12, atol=1e-12)
    # time-gradient path
    t = np.array([0.0, 0.01, 0.02])
    X = np.array([x, x, x])
    X[:, layout.S] += np.outer(t, np.full(layout.N_MUSCLES, 0.5))
    mq2 = analysis.muscle_quantities(model, X, time=t)
    np.testing.assert_allclose(mq2.sdot, 0.5)


def test_net_joint_moments_equal_actuator_moments(model):
    """At a forward-dynamics-consistent state the inverse-dynamics moments (Drake ID with
    point Jacobians for the contact) equal muscle + passive + arm moments, and the pelvis
    residuals vanish."""
    rng = np.random.default_rng(6)
    x, u = random_state(model, rng)
    q, qd, s, a = x[layout.Q], x[layout.QDOT], x[layout.S], x[layout.A]
    diagram, h = systems.build_forward_diagram(
        model, excitation=u[layout.E], arm_torque=u[layout.M]
    )
    ctx = diagram.CreateDefaultContext()
    systems.set_initial_state(model, diagram, h, ctx, q, qd, s, a)
    vdot = h.plant.get_generalized_acceleration_output_port().Eval(
        h.plant.GetMyContextFromRoot(ctx)
    )
    qdd = vdot[model.dof_position_index]
    net = analysis.net_joint_moments(model, x, qddot=qdd)[0]
    jm = analysis.joint_moments(model, x, u)
    np.testing.assert_allclose(net, jm.total[0], rtol=1e-8, atol=1e-6)
    assert np.abs(net[:6]).max() < 1e-6


def test_external_load_is_equivalent_to_the_point_forces():
    """An exported load (force at a point plus a torque) has the point forces' resultant and
    moment about the origin in every row; where F_y >= 20 N the point is the centre of
    pressure and the torque a free moment only; in swing the point is finite and between
    the contact points (an independent sum over random point forces)."""
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.1, 0.1, (4, 16, 3))
    pts[..., 1] = rng.uniform(-0.005, 0.0, (4, 16))
    f = rng.uniform(-50, 50, (4, 16, 3))
    f[..., 1] = rng.uniform(0, 300, (4, 16))
    f[3] *= 1e-4  # swing: below the CoP threshold
    right, left = np.arange(8), np.arange(8, 16)
    nan = np.full((4, 2, 3), np.nan)
    bodies = {"calcn_r": right[:5], "toes_r": right[5:], "calcn_l": left[:5], "toes_l": left[5:]}
    gr = analysis.GroundReactions(
        pts, f, nan, nan, nan, nan[..., 0], nan[:, 0], nan[:, 0, 0], (right, left), bodies
    )
    segments = gr.segment_loads()
    assert list(segments) == list(bodies)
    for foot, idx in enumerate((right, left)):
        force, point, torque = gr.foot_load(foot)
        np.testing.assert_allclose(force, f[:, idx].sum(axis=1))
        moment0 = np.cross(pts[:, idx], f[:, idx]).sum(axis=1)
        np.testing.assert_allclose(np.cross(point, force) + torque, moment0, atol=1e-9)
        np.testing.assert_allclose(point[:, 1], 0.0)
        cop, free = analysis.center_of_pressure(pts[:, idx], f[:, idx])
        np.testing.assert_allclose(point[:3], cop[:3], atol=1e-12)  # stance: the CoP
        np.testing.assert_allclose(torque[:3, [0, 2]], 0.0, atol=1e-9)  # only a free moment
        np.testing.assert_allclose(torque[:3, 1], free[:3], atol=1e-9)
        ground, swing = pts[3, idx][:, [0, 2]], point[3, [0, 2]]
        assert np.all(swing >= ground.min(0)) and np.all(swing <= ground.max(0))
        # the two segments of a foot add up to the foot's load
        side = "rl"[foot]
        seg = [segments[f"{b}_{side}"] for b in ("calcn", "toes")]
        np.testing.assert_allclose(sum(s[0] for s in seg), force, atol=1e-9)
        np.testing.assert_allclose(
            sum(np.cross(s[1], s[0]) + s[2] for s in seg), moment0, atol=1e-9
        )


def test_external_load_point_is_continuous_through_touchdown():
    """A foot landing (its contact forces growing from 1e-6 to 1 of a stance's) moves the
    exported point smoothly from its contact points' middle to the centre of pressure: no
    jump between two of 2000 steps (the old export jumped to the origin below 1 N)."""
    rng = np.random.default_rng(4)
    pts = rng.uniform(-0.1, 0.1, (1, 8, 3))
    pts[..., 0] += 1.5  # the foot 1.5 m ahead of the origin
    pts[..., 1] = rng.uniform(-0.005, 0.0, (1, 8))
    f = rng.uniform(-30, 30, (1, 8, 3))
    f[..., 1] = rng.uniform(50, 200, (1, 8))
    scale = np.geomspace(1e-6, 1.0, 2000)[:, None, None]
    force, point, torque = analysis.external_load(np.repeat(pts, 2000, 0), scale * f)
    steps = np.linalg.norm(np.diff(point, axis=0), axis=1)
    assert steps.max() < 2e-3, steps.max()
    assert np.all(np.isfinite(point)) and np.all(np.isfinite(torque))
    moment0 = np.cross(pts, scale * f).sum(axis=1)
    np.testing.assert_allclose(np.cross(point, force) + torque, moment0, atol=1e-9)


def _cycle(qd: np.ndarray, time: np.ndarray, duration: float, periodic: bool, problem=None):
    from runmad_drake.io.results import Result

    n = qd.shape[0]
    x = np.zeros((n, layout.N_STATES))
    x[:, layout.QDOT] = qd
    return Result(time=time, x=x, u=np.zeros((n, layout.N_CONTROLS)), duration=duration,
                  periodic=periodic, problem=problem or {})  # fmt: skip


def test_scheme_accelerations_are_the_backward_euler_rates():
    """Rows 1..n-1 are (q̇_k − q̇_{k−1})/h; row 0 of a cycle with its end node is the last
    row, of a periodic cycle without it the step round from the last node, of an open
    trajectory row 1's; a static pose has none."""
    rng = np.random.default_rng(5)
    h, n = 0.02, 6
    qd = rng.normal(size=(n, 33))
    qd[-1] = qd[0]  # the end node is node 0 again
    t = h * np.arange(n)
    qdd = analysis.scheme_accelerations(_cycle(qd, t, t[-1], periodic=True))
    np.testing.assert_allclose(qdd[1:], np.diff(qd, axis=0) / h, rtol=1e-12)
    np.testing.assert_array_equal(qdd[0], qdd[-1])
    # without the end node: node 0 follows node n-2 after one more step h
    open_end = _cycle(qd[:-1], t[:-1], t[-1], periodic=True)
    np.testing.assert_allclose(analysis.scheme_accelerations(open_end)[0], (qd[0] - qd[-2]) / h)
    free = analysis.scheme_accelerations(_cycle(qd, t, t[-1], periodic=False))
    np.testing.assert_array_equal(free[0], free[1])
    assert not analysis.scheme_accelerations(_cycle(qd[:1], t[:1], 0.0, False)).any()


def test_scheme_accelerations_on_a_circle_turn_the_pelvis_rates_back():
    """A curved cycle ends at node 0 turned by the heading θ it gained: row 0 is the last
    row with the pelvis_tx/tz rates turned back by −θ (an independent rotation matrix)."""
    rng = np.random.default_rng(6)
    h, n, theta = 0.05, 5, 0.6
    qd = rng.normal(size=(n, 33))
    x = np.zeros((n, layout.N_STATES))
    x[:, layout.Q][:, layout.I_ROT] = np.linspace(-1.0, -1.0 + theta, n)
    x[:, layout.QDOT] = qd
    from runmad_drake.io.results import Result

    r = Result(time=h * np.arange(n), x=x, u=np.zeros((n, layout.N_CONTROLS)),
               duration=h * (n - 1), periodic=False, problem={"radius": 4.0})  # fmt: skip
    qdd = analysis.scheme_accelerations(r)
    last = (qd[-1] - qd[-2]) / h
    c, s = np.cos(theta), np.sin(theta)
    R_back = np.array([[c, -s], [s, c]])  # R_y(-θ) on (x, z)
    np.testing.assert_allclose(qdd[0, [layout.I_TX, layout.I_TZ]],
                               R_back @ last[[layout.I_TX, layout.I_TZ]], rtol=1e-12)  # fmt: skip
    others = np.setdiff1d(np.arange(33), [layout.I_TX, layout.I_TZ])
    np.testing.assert_allclose(qdd[0, others], last[others], rtol=1e-12)
