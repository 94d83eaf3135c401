"""Run a study (:mod:`.spec`) on a Dask cluster: one task per grid point, a chain of
dependent tasks per warm-start chain.

* **Output**: the study folder holds one output folder per task (the usual layout of
  ``runmad run``, written atomically by the command itself) with ``task.json`` (its
  command line, digest, exit status, the result's SHA-256 and its row), and the study
  table ``study.csv`` / ``study.md`` with ``study.png`` (metrics against each numeric
  grid axis), rewritten atomically as tasks finish.
* **Resumable**: a task whose folder holds a ``task.json`` of the same digest and the
  result it names (same checksum) is not run again; a changed spec runs what changed and
  every task that starts from it (an earlier run's folder is kept as
  ``<task>.previous``).
* **Fault tolerant**: a task on a worker that dies is run again on another (the
  scheduler's ``allowed-failures``); a task that raises is recorded with its error and the
  study goes on; a task whose start failed is recorded as not run.
* **Interrupted** (Ctrl-C, SIGTERM): finished tasks stay, running ones are stopped (their
  workers restarted), the table says so and the same command resumes.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import shutil
import time
import traceback
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from runmad_drake.cli.spec import Study, Task
from runmad_drake.io.atomic import atomic_write_text
from runmad_drake.study.cluster import require_single_thread, stop_tasks

#: The row fields of the study table (then the grid's columns, then the gait metrics).
COLUMNS = ("task", "state", "exit", "status", "accepted", "iterations", "wall_time_s",
           "objective", "result_sha256", "why")  # fmt: skip
#: Gait metrics of a running task's row (from ``analysis.gait.gait_metrics``).
METRICS = ("duration_s", "stance_r_s", "stance_l_s", "step_width_m", "lean_whole_body_deg",
           "hip_add_min_r_Nm_kg", "hip_add_min_l_Nm_kg")  # fmt: skip
#: ``task.json`` of a task folder.
TASK_FILE = "task.json"


def sha256(path: Path) -> str:
    """SHA-256 of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def finished_row(folder: Path, digest: str) -> dict | None:
    """The row of a task folder that already holds this digest's complete result, else
    None."""
    try:
        record = json.loads((folder / TASK_FILE).read_text())
    except (OSError, ValueError):
        return None
    result = folder / "result.npz"
    if record.get("digest") != digest or not result.is_file():
        return None
    if record.get("row", {}).get("result_sha256") != sha256(result):
        return None
    return {**record["row"], "state": "done earlier"}


def _gait_values(result) -> dict[str, float | None]:
    """The study table's gait metrics of a running cycle (``analysis.gait.gait_metrics``)."""
    from runmad_drake.analysis.gait import gait_metrics
    from runmad_drake.dynamics import RunmadDynamics
    from runmad_drake.model import load_runmad

    model = load_runmad()
    turn = result.problem.get("settings", {}).get("turn", "left")
    m = gait_metrics(result, model, RunmadDynamics(model), turn)
    legs = m["legs"]
    return {
        "duration_s": m["duration_s"],
        "stance_r_s": legs["r"]["stance"]["time_s"],
        "stance_l_s": legs["l"]["stance"]["time_s"],
        "step_width_m": m["step_width_m"],
        "lean_whole_body_deg": m["lean_deg"]["whole_body"] if "lean_deg" in m else None,
        "hip_add_min_r_Nm_kg": legs["r"]["hip_adduction_moment"]["min_Nm_per_kg"],
        "hip_add_min_l_Nm_kg": legs["l"]["hip_adduction_moment"]["min_Nm_per_kg"],
    }


def run_task(task: Task, folder: str, start: str | None, upstream: dict | None = None) -> dict:
    """Run one task (on a worker): ``runmad`` in this process, then its row and
    ``task.json``. ``upstream``: the row of the task this one starts from (a chain), which
    must have converged."""
    folder_p = Path(folder)
    base = {"task": task.id, **task.params}
    if upstream is not None and not upstream.get("success"):
        why = f"not run: its start {upstream['task']} did not converge ({upstream.get('why')})"
        return {**base, "state": "not run", "why": why}
    from runmad_drake.cli.commands import EXIT_INTERRUPTED, main
    from runmad_drake.io.results import Result

    require_single_thread("a study's task")  # its output capture is per process

    argv = task.argv(folder_p, None if start is None else Path(start))
    if folder_p.exists():  # an earlier spec's complete run is kept aside; a cut-off one goes
        if (folder_p / TASK_FILE).is_file():
            previous = folder_p.with_name(folder_p.name + ".previous")
            if previous.exists():
                shutil.rmtree(previous)
            folder_p.rename(previous)
        else:
            shutil.rmtree(folder_p)
    t0 = time.time()
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        status = main([*argv, "--quiet", "--no-animation"])
    lines = buf.getvalue().strip().splitlines()
    row = {**base, "state": "finished", "exit": status, "wall_clock_s": time.time() - t0}
    result_file = folder_p / "result.npz"
    if status == EXIT_INTERRUPTED:  # no task.json: the next run solves it again
        return {**row, "state": "interrupted", "why": lines[-1] if lines else "interrupted"}
    if status == 2 or not result_file.is_file():
        return {**row, "state": "failed", "why": lines[-1] if lines else f"exit status {status}"}
    summary = json.loads((folder_p / "summary.json").read_text())
    result = Result.load(result_file)
    failures = summary.get("check_failures") or []
    row.update(
        status=summary["status"],
        success=bool(summary["success"]),
        accepted=status == 0,
        iterations=summary["iterations"],
        wall_time_s=summary["wall_time_s"],
        objective=summary["objective"],
        result_sha256=sha256(result_file),
        why="; ".join(failures) if status else "",
    )
    if result.n_nodes > 1:
        row.update(_gait_values(result))
    record = {"digest": task.digest, "argv": argv, "row": row}
    atomic_write_text(folder_p / TASK_FILE, json.dumps(record, indent=1))
    return row


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:.4g}"
    return str(v)


def write_table(study: Study, rows: dict[str, dict]) -> None:
    """``study.csv``, ``study.md`` and ``study.png`` of the rows so far (atomic writes)."""
    keys = list(study.grid)
    cols = ["task", *keys, *COLUMNS[1:], *METRICS]
    ordered = [rows.get(t.id, {"task": t.id, **t.params, "state": "pending"}) for t in study.tasks]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore")
    writer.writeheader()
    for r in ordered:
        writer.writerow({k: r.get(k) for k in cols})
    study.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(study.out / "study.csv", buf.getvalue())
    done = sum(r.get("state") in ("finished", "done earlier") for r in ordered)
    accepted = sum(bool(r.get("accepted")) for r in ordered)
    md = [f"# Study {study.path.name}", "",
          f"{done} of {len(ordered)} tasks finished, {accepted} accepted; one folder per task "
          f"in `{study.out}`.", "",
          "| " + " | ".join(cols) + " |", "|---" * len(cols) + "|"]  # fmt: skip
    md += [
        "| " + " | ".join(_cell(r.get(k)).replace("|", "/") for k in cols) + " |" for r in ordered
    ]
    atomic_write_text(study.out / "study.md", "\n".join(md) + "\n")
    _figure(study, ordered)


def _number(v: Any) -> float | None:
    if isinstance(v, bool):
        return None
    if isinstance(v, int | float):
        return float(v)
    if isinstance(v, str) and v.strip().lower() in ("inf", "infinity"):
        return math.inf
    return None


def _axis_value(axis: str, value) -> float:
    """A grid value on the figure's axis: a radius as its curvature ``1 / r`` [1/m]."""
    v = _number(value)
    return (0.0 if math.isinf(v) else 1.0 / v) if axis == "radius" else v


def _figure(study: Study, rows: list[dict]) -> None:
    """``study.png``: the objective and the gait metrics against each numeric grid axis
    (radius as curvature 1/r), accepted tasks only."""
    axes = [k for k, vs in study.grid.items() if len(vs) > 1 and all(_number(v) is not None
            for v in vs)]  # fmt: skip
    good = [r for r in rows if r.get("accepted")]
    if not axes or not good:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = ["objective", *METRICS]
    fig, grid = plt.subplots(len(shown), len(axes), figsize=(4 * len(axes), 1.8 * len(shown)),
                             squeeze=False, sharex="col")  # fmt: skip
    for j, axis in enumerate(axes):
        pts = sorted(
            (_axis_value(axis, r.get(axis)), r) for r in good if _number(r.get(axis)) is not None
        )
        for i, name in enumerate(shown):
            ax = grid[i][j]
            xs = [x for x, r in pts if r.get(name) is not None]
            ys = [r[name] for _, r in pts if r.get(name) is not None]
            ax.plot(xs, ys, "o-")
            ax.set_ylabel(name, fontsize=7)
        grid[-1][j].set_xlabel("curvature 1/r [1/m]" if axis == "radius" else axis)
    fig.tight_layout()
    tmp = study.out / ".study.png.tmp"
    fig.savefig(tmp, dpi=80, format="png")
    plt.close(fig)
    tmp.replace(study.out / "study.png")


def run_study(
    study: Study, client, say: Callable[[str], None] = print, retries: int = 0
) -> dict[str, dict]:
    """Run the tasks of ``study`` that have no valid result on ``client``'s cluster and
    write the study table as they finish.

    Returns:
        ``{task id: row}`` of every task. Raises ``KeyboardInterrupt`` (after writing the
        table) when stopped.
    """
    from distributed import as_completed

    rows: dict[str, dict] = {}
    futures: dict[str, Any] = {}
    for t in study.tasks:  # in order: a chain's start before what it starts
        folder = study.out / t.id
        row = finished_row(folder, t.digest)
        if row is not None and (t.after is None or t.after in rows):
            rows[t.id] = row
            continue
        start = None if t.after is None else str(study.out / t.after / "result.npz")
        # the start: a task of this run, or one done earlier (its row)
        upstream = futures[t.after] if t.after in futures else rows.get(t.after)
        key = f"task-{t.id}-{uuid.uuid4().hex}"
        futures[t.id] = client.submit(run_task, t, str(folder), start, upstream, key=key,
                                      retries=retries)  # fmt: skip
    todo = len(futures)
    say(f"{len(study.tasks)} tasks: {len(rows)} done earlier, {todo} to run")
    write_table(study, rows)
    if not futures:
        return rows
    ids = {f.key: tid for tid, f in futures.items()}
    t0, n_done = time.time(), 0
    try:
        for future in as_completed(list(futures.values())):
            tid = ids[future.key]
            try:
                row = future.result()
            except Exception as exc:  # a task that raised: recorded, the study goes on
                task = study.task(tid)
                detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
                row = {"task": tid, **task.params, "state": "failed", "why": detail}
                if task.after is not None and rows.get(task.after, {}).get("state") in (
                    "failed",
                    "not run",
                ):  # its start raised: Dask passed the error on
                    row.update(state="not run", why=f"not run: its start {task.after} failed")
            rows[tid] = row
            n_done += 1
            eta = (time.time() - t0) / n_done * (todo - n_done)
            say(f"[{n_done}/{todo}] {tid}: {_summary(row)}"
                + (f" · about {eta / 60:.0f} min to go" if n_done < todo else ""))  # fmt: skip
            write_table(study, rows)
    except KeyboardInterrupt:
        stop_tasks(client, list(futures.values()))  # running tasks end on any cluster
        write_table(study, rows)
        say(f"stopped: {n_done} of {todo} tasks finished and kept; run the same command "
            "again to resume")  # fmt: skip
        raise
    return rows


def _summary(row: dict) -> str:
    if row.get("state") != "finished":
        return f"{row.get('state')}: {row.get('why')}"
    verdict = "accepted" if row.get("accepted") else f"not accepted ({row.get('why')})"
    return (f"{row.get('status')}, {row.get('iterations')} it, "
            f"{row.get('wall_time_s', 0):.0f} s, {verdict}")  # fmt: skip


def cmd_sweep(args) -> int:
    """``runmad sweep SPEC``: run the study file on a Dask cluster (module docstring)."""
    from runmad_drake.cli.commands import UserError
    from runmad_drake.cli.spec import SpecError, load_study
    from runmad_drake.study import cluster

    try:
        study = load_study(args.spec, args.out)
    except SpecError as exc:
        raise UserError(str(exc)) from None
    if args.scheduler is not None and (args.cluster is not None or args.workers is not None):
        raise UserError("--scheduler uses a running cluster: give it without --cluster/--workers")
    jobqueue = None
    if args.cluster is not None:
        jobqueue = study.cluster or cluster.JobQueueSettings()
        jobqueue.kind = args.cluster
        jobqueue.validate()
    if args.dry_run:
        for t in study.tasks:
            done = finished_row(study.out / t.id, t.digest) is not None
            start = None if t.after is None else study.out / t.after / "result.npz"
            line = " ".join(t.argv(study.out / t.id, start))
            print(f"{'done ' if done else 'to run'} {t.id}: runmad {line}")
        if jobqueue is not None:
            batch = cluster.jobqueue_cluster(jobqueue)
            try:
                print(batch.job_script())
            finally:
                batch.close()
        return 0
    with cluster.open_client(args.workers, args.scheduler, jobqueue) as client:
        link = cluster.dashboard_address(client)
        print(f"study {args.spec}: {len(study.tasks)} tasks into {study.out}/"
              + (f" · dashboard {link}" if link else ""), flush=True)  # fmt: skip
        rows = run_study(study, client, say=lambda line: print(line, flush=True))
    bad = [r for r in rows.values() if not r.get("accepted")]
    print(f"study table: {study.out / 'study.md'} ({len(rows) - len(bad)} of {len(rows)} "
          "accepted)")  # fmt: skip
    return 1 if bad else 0
