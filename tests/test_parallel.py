"""Worker processes for the dynamics' AutoDiff node passes: the split of a batch between
processes must change nothing (bit for bit, against the serial path of a separate dynamics
object), failures must surface as errors, and workers must stop."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from test_dynamics import random_node

from runmad_drake.data.tracking import load_bundled
from runmad_drake.dynamics import layout
from runmad_drake.dynamics.parallel import NodeWorkers
from runmad_drake.dynamics.residual import RunmadDynamics
from runmad_drake.pipeline import JobSettings, solve_problem
from runmad_drake.problems.running import RunningSettings, build_running


def _batch(model, n: int, seed: int):
    rng = np.random.default_rng(seed)
    serial = RunmadDynamics(model)
    nodes = [random_node(model, rng) for _ in range(n)]
    X, Xd, U = (np.array([nd[i] for nd in nodes]) for i in range(3))
    for k in range(n):  # feet on the ground: contact forces and their derivatives nonzero
        q = X[k, layout.Q]
        q[model.dof_names.index("pelvis_ty")] -= serial.contact_kinematics(q, 0 * q).p[:, 1].min()
    return serial, X, Xd, U


@pytest.mark.parametrize(("n", "processes"), [(7, 3), (1, 2), (2, 2)])
def test_parallel_residual_and_jacobian_equal_the_serial_path(model, n, processes):
    serial, X, Xd, U = _batch(model, n, seed=n)
    parallel = RunmadDynamics(model)
    parallel.set_processes(processes)
    try:
        assert parallel.processes == processes
        f_par, J_par = parallel.residual_and_jacobian(X, Xd, U)
        f_ser, J_ser = serial.residual_and_jacobian(X, Xd, U)
        np.testing.assert_array_equal(f_par, f_ser)
        np.testing.assert_array_equal(J_par, J_ser)
        # the foot forces of the worker's nodes are remembered in this process too
        for k in range(n):
            q, qd = X[k, layout.Q], X[k, layout.QDOT]
            assert parallel._grf_cache[parallel._grf_key(q, qd)][1] is not None
            g_par, dg_par = parallel.grf_and_jacobian(q, qd)
            g_ser, dg_ser = serial.grf_and_jacobian(q, qd)
            np.testing.assert_array_equal(g_par, g_ser)
            np.testing.assert_array_equal(dg_par, dg_ser)
    finally:
        parallel.close()
    assert parallel.processes == 1


def test_worker_errors_are_raised_and_workers_stop(model):
    workers = NodeWorkers(model, 2)
    procs = list(workers._procs)
    try:

        def local(q, qd, qdd):
            return tuple(np.zeros((q.shape[0], 1)) for _ in range(4))

        bad = np.zeros((4, 5))  # not 33 columns: the worker's reshape fails
        with pytest.raises(RuntimeError, match="dynamics worker failed: ValueError"):
            workers.multibody_ad_batch(bad, bad, bad, local)
        assert not workers.usable and all(p.poll() is not None for p in procs)
        with pytest.raises(RuntimeError, match="stopped after a failed batch"):
            workers.multibody_ad_batch(bad, bad, bad, local)
    finally:
        workers.close()
    workers.close()  # idempotent
    # a normal close: the workers exit cleanly at the end of their input
    fresh = NodeWorkers(model, 2)
    procs = list(fresh._procs)
    fresh.close()
    assert all(p.returncode == 0 for p in procs)


def test_the_workers_evaluate_their_chunks(model, monkeypatch):
    """The worker really computes its nodes: with the local pass faked to zeros, the
    worker's chunk still equals the serial rows."""
    serial, X, Xd, U = _batch(model, 4, seed=11)
    q, qd, qdd = X[:, layout.Q], X[:, layout.QDOT], Xd[:, layout.QDOT]
    expected = serial.multibody_ad_batch(q, qd, qdd)
    workers = NodeWorkers(model, 2)
    try:

        def zeros(q, qd, qdd):
            return tuple(np.zeros((q.shape[0],) + e.shape[1:]) for e in expected)

        out = workers.multibody_ad_batch(q, qd, qdd, zeros)
    finally:
        workers.close()
    for got, want in zip(out, expected, strict=True):
        np.testing.assert_array_equal(got[2:], want[2:])  # the worker's chunk
        assert not np.any(got[:2])  # this process's (faked) chunk


def test_an_interrupted_batch_stops_the_workers_and_falls_back_to_serial(model, monkeypatch):
    """A KeyboardInterrupt half-way through a batch leaves replies unread: the workers are
    killed at once, and the dynamics goes on serially with correct rows."""
    serial, X, Xd, U = _batch(model, 6, seed=12)
    parallel = RunmadDynamics(model)
    parallel.set_processes(2)
    procs = list(parallel._workers._procs)

    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(parallel, "multibody_ad_batch", interrupted)
    with pytest.raises(KeyboardInterrupt):
        parallel.residual_and_jacobian(X, Xd, U)
    monkeypatch.undo()
    assert parallel.processes == 1 and all(p.poll() is not None for p in procs)
    X2 = X.copy()
    X2[:, layout.Q] += 0.01  # other nodes: stale replies would show up here
    np.testing.assert_array_equal(
        parallel.residual_and_jacobian(X2, Xd, U)[1], serial.residual_and_jacobian(X2, Xd, U)[1]
    )


def test_a_dead_worker_is_an_error_then_serial(model):
    serial, X, Xd, U = _batch(model, 4, seed=13)
    parallel = RunmadDynamics(model)
    parallel.set_processes(2)
    parallel._workers._procs[0].kill()
    parallel._workers._procs[0].wait()
    with pytest.raises(RuntimeError, match="worker"):
        parallel.residual_and_jacobian(X, Xd, U)
    assert parallel.processes == 1
    np.testing.assert_array_equal(
        parallel.residual_and_jacobian(X, Xd, U)[0], serial.residual_and_jacobian(X, Xd, U)[0]
    )


def test_workers_need_a_model_from_load_runmad(model):
    with pytest.raises(ValueError, match="load_runmad"):
        NodeWorkers(copy.copy(model), 2)
    with pytest.raises(ValueError, match="processes >= 2"):
        NodeWorkers(model, 1)
    with pytest.raises(ValueError, match="processes must be >= 1"):
        RunmadDynamics(model).set_processes(0)


def test_solve_with_two_processes_takes_the_same_iterates(model, dynamics):
    """IPOPT is deterministic given identical evaluations: the same iterates, bit for bit,
    and the dynamics is serial again afterwards."""
    problem = build_running(model, dynamics, load_bundled("straight"), RunningSettings(4))
    out = {}
    for processes in (1, 2):
        job = JobSettings(
            seed=1, max_iter=5, progress=False, processes=processes, random_attempts=1
        )
        out[processes] = solve_problem(problem, job)[1]
        assert dynamics.processes == 1
    np.testing.assert_array_equal(out[1].x, out[2].x)
    assert out[1].iterations == out[2].iterations == 5 + 5  # soft stage + exact stage
    with pytest.raises(ValueError, match="JobSettings.processes"):
        solve_problem(problem, JobSettings(processes=0, progress=False))


def test_default_processes_use_workers_only_for_the_drake_path(model, monkeypatch):
    """On a machine with many CPUs the default (processes=None) starts a worker for the
    Drake AutoDiff path, never for the symbolic path (50 nodes in ~10 ms: sending them to a
    worker would cost more); an explicit number is always honoured."""
    from runmad_drake import pipeline

    monkeypatch.setattr(pipeline.os, "cpu_count", lambda: 8)
    data = load_bundled("straight")
    for path, expected in (("symbolic", 1), ("drake", 2)):
        problem = build_running(
            model, RunmadDynamics(model, path), data, RunningSettings(n_intervals=12)
        )
        assert pipeline.processes_for(problem, JobSettings(processes=None)) == expected
        assert pipeline.processes_for(problem, JobSettings(processes=2)) == 2
