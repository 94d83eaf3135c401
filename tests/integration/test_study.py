"""Many solves on Dask (runmad_drake.study, runmad sweep): a real 2-worker LocalCluster on
this machine solving tiny problems from the golden warm starts (a few iterations each).

* a sweep runs to a complete study table, runs nothing the second time, and only the
  task whose result was deleted the third; the workers, started at once on an empty
  model cache, build the compiled dynamics once, with no temporary file left;
* a chain starts each task from the previous one's result;
* a worker killed mid-task (by its pid): the study still completes, every result is
  loadable and matches its checksum in the table;
* parallel random starts: a stopped start's worker process is gone within seconds; the
  kept start equals the same seed solved alone;
* ``--cluster slurm``: dask-jobqueue's job script holds the requested resources and this
  interpreter.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import psutil
import pytest

from runmad_drake.cli import main
from runmad_drake.cli.spec import SpecError, load_study
from runmad_drake.cli.sweep import run_study, sha256
from runmad_drake.io.results import Result
from runmad_drake.pipeline import JobSettings, solve_problem
from runmad_drake.problems.running import RunningSettings
from runmad_drake.study.cluster import (
    JobQueueSettings,
    jobqueue_cluster,
    open_client,
    stop_tasks,
    worker_pids,
)
from runmad_drake.study.starts import (
    ProblemSpec,
    solve_parallel_starts,
    solve_start,
    start_settings,
)

DATA = Path(__file__).resolve().parents[1] / "data"
GOLDEN = DATA / "straight_N10.npz"


def write_spec(path: Path, body: str) -> Path:
    path.write_text(body)
    return path


TINY = f"""
[study]
command = "run"
out = "study"

[options]
nodes = 10
init = "{GOLDEN}"
max-iter = {{iterations}}
no-figures = true

[grid]
speed = [3.9, 4.0]
"""


#: Two speeds in a chain from the golden result.
CHAIN = """
[study]
command = "run"

[options]
nodes = 10
max-iter = {max_iter}
no-figures = true

[grid]
speed = [4.0, 3.9]

[chain]
along = "speed"
first = "{golden}"
"""


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    """Two single-threaded worker processes with an empty model cache of their own."""
    cache = tmp_path_factory.mktemp("cache")
    with open_client(2, worker_env={"RUNMAD_DRAKE_CACHE": str(cache)}) as c:
        c.cache_dir = cache
        yield c


def rows_of(study_dir: Path) -> list[dict]:
    with open(study_dir / "study.csv") as f:
        return list(csv.DictReader(f))


def test_a_sweep_runs_resumes_and_reruns_only_what_is_missing(client, tmp_path):
    study = load_study(write_spec(tmp_path / "tiny.toml", TINY.format(iterations=3)))
    said: list[str] = []
    rows = run_study(study, client, say=said.append)
    assert said[0] == "2 tasks: 0 done earlier, 2 to run"
    table = rows_of(study.out)
    assert [r["task"] for r in table] == ["speed=3.9", "speed=4.0"]
    for r in table:
        assert r["state"] == "finished" and r["iterations"] == "3"
        folder = study.out / r["task"]
        assert sha256(folder / "result.npz") == r["result_sha256"]
        assert Result.load(folder / "result.npz").speed == pytest.approx(float(r["speed"]))
    assert rows["speed=4.0"]["objective"] != rows["speed=3.9"]["objective"]
    # both workers built the compiled dynamics at once into the empty cache: one library
    assert [p.suffix for p in client.cache_dir.iterdir()] == [".so"]
    # the same spec again: nothing runs
    said.clear()
    again = run_study(study, client, say=said.append)
    assert said[0] == "2 tasks: 2 done earlier, 0 to run"
    assert {r["state"] for r in again.values()} == {"done earlier"}
    # one result deleted: only that task runs
    first_x = Result.load(study.out / "speed=4.0" / "result.npz").x
    (study.out / "speed=4.0" / "result.npz").unlink()
    said.clear()
    third = run_study(study, client, say=said.append)
    assert said[0] == "2 tasks: 1 done earlier, 1 to run"
    assert third["speed=4.0"]["state"] == "finished"
    # the same solve again (the file differs in its wall times only)
    np.testing.assert_array_equal(Result.load(study.out / "speed=4.0" / "result.npz").x, first_x)
    assert (study.out / "study.md").read_text().count("| speed=") == 2
    # a changed spec runs again what changed (the earlier folder kept aside)
    study2 = load_study(write_spec(tmp_path / "tiny.toml", TINY.format(iterations=4)))
    said.clear()
    run_study(study2, client, say=said.append)
    assert said[0] == "2 tasks: 0 done earlier, 2 to run"
    assert (study.out / "speed=3.9.previous" / "result.npz").is_file()


def test_a_chain_starts_each_task_from_the_previous_result(client, tmp_path):
    spec = write_spec(tmp_path / "chain.toml", CHAIN.format(max_iter=400, golden=GOLDEN))
    study = load_study(spec)
    first, second = study.tasks
    assert first.options["init"] == str(GOLDEN) and second.after == first.id
    rows = run_study(study, client, say=lambda line: None)
    assert all(r["state"] == "finished" and r["success"] for r in rows.values()), rows
    record = json.loads((study.out / second.id / "task.json").read_text())
    i = record["argv"].index("--init")
    assert record["argv"][i + 1] == str(study.out / first.id / "result.npz")


def test_a_chain_does_not_start_from_a_start_that_did_not_converge(client, tmp_path):
    spec = write_spec(tmp_path / "chain.toml", CHAIN.format(max_iter=1, golden=GOLDEN))
    study = load_study(spec)
    for _ in range(2):  # the first run, then a resume: the second task is never started
        rows = run_study(study, client, say=lambda line: None)
        first, second = (rows[t.id] for t in study.tasks)
        assert first["state"] in ("finished", "done earlier") and not first["success"]
        assert second["state"] == "not run" and "did not converge" in second["why"]
        assert not (study.out / study.tasks[1].id).exists()


def test_an_interrupted_study_keeps_what_finished_and_resumes(client, tmp_path):
    """Ctrl-C after the first finished task: the table keeps it, the message says how to
    resume, and the same study again runs only the rest."""
    spec = write_spec(tmp_path / "stop.toml", TINY.format(iterations=3).replace(
        "speed = [3.9, 4.0]", "speed = [3.8, 3.9, 4.0, 4.1]"))  # fmt: skip
    study = load_study(spec)
    said: list[str] = []

    def say(line: str) -> None:
        said.append(line)
        if line.startswith("[1/"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(study, client, say=say)
    assert said[-1].startswith("stopped: 1 of 4 tasks finished and kept; run the same command")
    finished = [r for r in rows_of(study.out) if r["state"] == "finished"]
    assert len(finished) == 1
    said.clear()
    rows = run_study(study, client, say=said.append)
    assert said[0].startswith("4 tasks: ") and " 0 done earlier" not in said[0]
    assert all(r["state"] in ("finished", "done earlier") for r in rows.values())


def test_a_killed_worker_loses_no_task(client, tmp_path):
    study = load_study(write_spec(tmp_path / "kill.toml", TINY.format(iterations=60)))
    pids = worker_pids(client)
    killed: list[int] = []

    def kill_one_busy_worker():
        deadline = time.time() + 120
        while time.time() < deadline and not killed:
            busy = [w for w, keys in client.processing().items() if keys]
            if busy:
                time.sleep(3.0)  # mid-task: the model is built, IPOPT iterates
                pid = pids[busy[0]]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
            time.sleep(0.2)

    watcher = threading.Thread(target=kill_one_busy_worker)
    watcher.start()
    rows = run_study(study, client, say=lambda line: None)
    watcher.join()
    assert killed and not psutil.pid_exists(killed[0])
    assert all(r["state"] == "finished" for r in rows.values()), rows
    for r in rows_of(study.out):
        result = study.out / r["task"] / "result.npz"
        Result.load(result)  # complete and loadable
        assert sha256(result) == r["result_sha256"]


def test_a_stopped_start_leaves_no_process(client):
    """A random start of straight running (minutes of IPOPT) stopped mid-solve: its
    worker process ends within seconds and the worker comes back."""
    spec = ProblemSpec("running", RunningSettings(20), _straight())
    job = JobSettings(init="random", seed=0)
    before = worker_pids(client)
    future = client.submit(solve_start, spec, job, 0, key="long-start")
    deadline = time.time() + 60
    while time.time() < deadline and not any(client.processing().values()):
        time.sleep(0.1)
    time.sleep(2.0)
    busy = [w for w, keys in client.processing().items() if keys]
    assert busy, "the start never ran"
    stopped = stop_tasks(client, [future])
    assert stopped == busy
    pid = before[busy[0]]
    t0 = time.time()
    while psutil.pid_exists(pid) and time.time() - t0 < 10:
        time.sleep(0.1)
    assert not psutil.pid_exists(pid), "the stopped start's process is still running"
    client.wait_for_workers(2, timeout=300)


def test_parallel_starts_keep_the_first_accepted_and_equal_a_single_start(client):
    spec = ProblemSpec("standing")
    job = JobSettings(init="random", seed=10)
    seen: list[dict] = []
    result, outcomes = solve_parallel_starts(
        client, spec, job, 2, 2, "first", on_start_done=seen.append
    )
    kept = result.problem["random_start"]
    assert kept["policy"] == "first" and kept["parallel_starts"] == 2
    assert outcomes == seen and outcomes[0]["accepted"] and kept["seed"] == outcomes[0]["seed"]
    # every start of the round is recorded: finished, or stopped when the first was accepted
    assert sorted(a["seed"] for a in kept["attempts"]) == [10, 11]
    assert all(a["status"] == "stopped" for a in kept["attempts"][len(outcomes) :])
    alone, _ = solve_problem(spec.build(), start_settings(job, kept["seed"]))
    np.testing.assert_array_equal(result.x, alone.x)
    np.testing.assert_array_equal(result.u, alone.u)
    assert {"seed", "status", "iterations", "wall_time_s", "objective", "rejected_because"} <= set(
        outcomes[0]
    )


def test_parallel_starts_best_waits_for_all(client):
    spec = ProblemSpec("standing")
    result, outcomes = solve_parallel_starts(
        client, spec, JobSettings(init="random", seed=10), 2, 2, "best"
    )
    assert sorted(o["seed"] for o in outcomes) == [10, 11]
    accepted = [o for o in outcomes if o["accepted"]]
    assert (
        result.problem["random_start"]["seed"]
        == min(accepted, key=lambda o: o["objective"])["seed"]
    )


def test_the_slurm_job_script_holds_the_resources_and_this_python():
    settings = JobQueueSettings(queue="compute", account="lab", cores=4, memory="16GB",
                                walltime="02:00:00", job_extra=["--constraint=intel"])  # fmt: skip
    cluster = jobqueue_cluster(settings)
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    for line in ("#SBATCH -p compute", "#SBATCH -A lab", "#SBATCH --cpus-per-task=4",
                 "#SBATCH -t 02:00:00", "#SBATCH --mem=15G", "#SBATCH --constraint=intel",
                 "export OPENBLAS_NUM_THREADS=1"):  # fmt: skip
        assert line in script
    assert f"{sys.executable} -m distributed.cli.dask_worker" in script
    assert "--nthreads 1" in script and "--nworkers 4" in script


@pytest.mark.parametrize(
    ("body", "fragment"),
    [
        ('[study]\ncommand = "jump"\n', "command must be one of"),
        ('[study]\ncommand = "run"\n[grid]\nout = ["a"]\n', "must not set ['out']"),
        ('[study]\ncommand = "run"\n[grid]\nnodes = [1]\n', "task nodes=1: --nodes must be >= 2"),
        ('[study]\ncommand = "run"\n[grid]\nnodes = []\n', "nodes is an empty list"),
        ('[study]\ncommand = "run"\n[chain]\nalong = "radius"\n', "along must name a [grid] key"),
        ('[study]\ncommand = "run"\n[plan]\n', "unknown table"),
        ('[study]\ncommand = "run"\n[cluster]\ncores = 0\n', "cores must be an integer >= 1"),
        ('[study]\ncommand = "run"\n[cluster]\ncpus = 4\n', "[cluster] has unknown keys ['cpus']"),
        ('[study]\ncommand = "run"\nouts = "x"\n', "[study] has unknown keys ['outs']"),
        (
            '[study]\ncommand = "run"\n[grid]\nnodes = [11]\n',
            "task nodes=11: --nodes must be even with --symmetry half",
        ),
        ('chain = 3\n[study]\ncommand = "run"\n', "chain must be a table"),
    ],
)
def test_bad_specs_are_refused_naming_the_key(tmp_path, body, fragment):
    with pytest.raises(SpecError, match=None) as err:
        load_study(write_spec(tmp_path / "bad.toml", body))
    assert fragment in str(err.value) and "bad.toml" in str(err.value)


def test_the_cli_lists_the_tasks_without_solving(tmp_path, capsys):
    spec = write_spec(tmp_path / "tiny.toml", TINY.format(iterations=3))
    assert main(["sweep", str(spec), "--dry-run"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 2 and all(line.startswith("to run speed=") for line in out)
    with pytest.raises(SystemExit) as exit_:  # argparse: the one-line usage error
        main(["sweep", str(tmp_path / "missing.toml")])
    assert exit_.value.code == 2


def _straight():
    from runmad_drake.data.tracking import load_bundled

    return load_bundled("straight")


def test_problem_specs_rebuild_once_per_process():
    spec = ProblemSpec("standing")
    assert spec.build() is spec.build()
    assert replace(spec, knee="spline").build() is spec.build()
