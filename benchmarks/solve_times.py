"""Solve times of the paper's three problems from random initial guesses, per backend.

Usage::

    # the three problems from random guesses (fixed seeds) with each backend
    python benchmarks/solve_times.py [--nodes 50] [--solvers ipopt-mumps,ipopt,snopt] \
        [--problems standing,straight,curved] [--max-iter 5000] \
        [--iteration-cap ipopt=30,snopt=30] [--jobs 2] [--tag solve_times]
    # the same, once per seed of the running problems' random starts, with a summary
    python benchmarks/solve_times.py ... --seeds 0,1,2,3
    # s/iteration of straight running versus N (first iterations from the data guess)
    python benchmarks/solve_times.py --scaling 25,50,100 [--scaling-iterations 40]

Every solve runs in a fresh subprocess (``--one``), so the peak memory (max RSS) is the
solve's own. ``--jobs K`` runs K of an uncapped backend's solves at a time (each with
``cpu_count / K`` BLAS threads); the table then gives both the sum of the solve times and
the wall clock of the group. Per run: wall time, iterations, s/iteration, and the split
of the time into

* *linear solver*: IPOPT's ``StdAugSystemSolverMultiSolve`` (MUMPS or SPRAL
  factorisations and back-solves, including the limited-memory low-rank updates);
* *evaluations*: our numpy/Drake evaluation of objective, constraints and derivatives;
* *overhead*: function-evaluation time seen by IPOPT minus our evaluation (casadi
  callback plumbing, Python);
* *IPOPT other*: the rest of IPOPT's algorithm (line search, updates, convergence tests),

from IPOPT's ``print_timing_statistics`` (``ipopt-mumps`` and ``ipopt``; SNOPT reports no
split). ``--iteration-cap`` limits the slow backends to a few iterations: their
s/iteration at N = 50 is measured, their full solve time is extrapolated in the table
(marked). Writes ``benchmarks/results/<tag>.md`` and ``.json`` (atomic writes).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from statistics import median

from runmad_drake.cli import CLI_SYMMETRY, band_argument
from runmad_drake.constants import SYMMETRIES
from runmad_drake.pipeline import RANDOM_INITS
from runmad_drake.problems.standing import DEFAULT_SEED as STANDING_DEFAULT_SEED
from runmad_drake.solvers.options import MUMPS_BLAS

RESULTS = Path(__file__).resolve().parent / "results"
#: Paper (Nitschke et al. 2020, MATLAB + IPOPT): all three problems, random guesses [min].
PAPER_TOTAL_MIN = 77.0
#: Default random seed per problem (standing: the package's default standing seed).
SEEDS = {"standing": STANDING_DEFAULT_SEED, "straight": 0, "curved": 0}
#: Problems that take the impulse bands.
RUNNING_PROBLEMS = ("straight", "curved")


def build(
    name: str,
    model,
    dyn,
    nodes: int,
    impulse_band: tuple[float, float] | None = None,
    foot_impulse_band: tuple[float, float] | None = None,
    symmetry: str = "full",
    duration_bounds: str | None = None,
):
    """The problem ``name`` at ``nodes`` intervals (running problems: with the vertical
    impulse bands [BW] ``impulse_band`` (both feet) and ``foot_impulse_band`` (each
    foot), if given; straight running as the whole cycle or, ``symmetry="half"``, its
    symmetric half; ``duration_bounds`` ``"auto"``: ``runmad run``'s bounds of the cycle
    duration, else the paper's)."""
    bands = {"vertical_impulse_band": impulse_band, "foot_impulse_band": foot_impulse_band}
    from runmad_drake.data.tracking import load_bundled

    if name == "standing":
        from runmad_drake.problems.standing import build_standing

        return build_standing(model, dyn)
    if name == "straight":
        from runmad_drake.problems.running import (
            RunningSettings,
            build_running,
            recommended_duration_bounds,
        )

        data = load_bundled("straight")
        if duration_bounds == "auto":
            bands["duration_bounds"] = recommended_duration_bounds(data)
        settings = RunningSettings(n_intervals=nodes, symmetry=symmetry, **bands)
        return build_running(model, dyn, data, settings)
    if name == "curved":
        from runmad_drake.problems import curved

        settings = curved.CurvedSettings(n_intervals=nodes, **bands)
        return curved.build_curved(model, dyn, None, settings)
    raise ValueError(f"unknown problem {name!r}")


def time_split(sr) -> dict:
    """Linear solver / evaluations / overhead / IPOPT other [s] of one solve."""
    timing = getattr(sr.ipopt_report, "timing", None) or {}
    details = sr.details or {}
    ours = details.get("eval_time_s")
    out = {
        "linear_solver_s": None,
        "evaluations_s": ours,
        "overhead_s": None,
        "ipopt_other_s": None,
    }
    if not timing:
        return out
    total = timing.get("OverallAlgorithm")
    linear = timing.get("StdAugSystemSolverMultiSolve")
    fe = timing.get("Function Evaluations")
    out["linear_solver_s"] = linear
    if ours is None:
        out["evaluations_s"] = fe
    elif fe is not None:
        out["overhead_s"] = max(fe - ours, 0.0)
    if total is not None and linear is not None and fe is not None:
        out["ipopt_other_s"] = max(total - linear - fe, 0.0)
    return out


def run_one(
    name: str,
    solver: str,
    nodes: int,
    seed: int,
    max_iter: int,
    init: str = "random",
    coarse_nodes: int | None = None,
    staged: bool = True,
    impulse_band: tuple[float, float] | None = None,
    foot_impulse_band: tuple[float, float] | None = None,
    multibody: str | None = None,
    warm_start: str | None = None,
    save_to: str | None = None,
    start_label: str | None = None,
    stage_wall_limit_s: float | None = None,
    mumps_blas: str | None = None,
    symmetry: str = "full",
    duration_bounds: str | None = None,
) -> dict:
    """Solve one problem with one backend (in this process) and return the measurements.

    ``staged``: the package's default pipeline for a random start (soft-dynamics first
    stage, then the exact problem; ``coarse_nodes`` first if given, restart when stalled,
    standing's multi-start), as ``runmad run`` does. ``staged=False``: one IPOPT/SNOPT call
    on the problem itself from one random guess
    (for iteration-capped s/iteration measurements and the scaling study). ``impulse_band``,
    ``foot_impulse_band``: see :func:`build`. ``multibody``: ``RunmadDynamics``'s
    evaluation path of the multibody rows (None: the package default). Running problems
    get the gait checks of ``runmad run`` (``gait_check``: "pass" or what failed).
    ``warm_start``: a saved result (``.npz``) to start from instead of ``init`` (the
    package's warm start: resampled, moved onto the circle for curved running, small
    barrier), recorded as ``start_label`` (default: the file's stem); ``save_to``: save
    the solution there (for a later row's ``warm_start``). ``stage_wall_limit_s``: IPOPT's
    ``max_wall_time`` for each stage (a stage that reaches it ends with
    ``Maximum_WallTime_Exceeded`` and its last iterate). ``mumps_blas``:
    ``SolverOptions.mumps_blas`` of an ipopt-mumps solve (None: the package default).
    ``symmetry``: straight running's ``RunningSettings.symmetry``. A running row carries
    its tracking quality (:func:`~runmad_drake.analysis.checks.tracking_quality`)."""
    from runmad_drake.analysis.acceptance import running_verdict
    from runmad_drake.analysis.checks import tracking_quality
    from runmad_drake.dynamics import RunmadDynamics
    from runmad_drake.model import load_runmad
    from runmad_drake.pipeline import JobSettings, solve_problem

    model = load_runmad()
    dyn = RunmadDynamics(model) if multibody is None else RunmadDynamics(model, multibody)
    t0 = time.perf_counter()
    problem = build(
        name, model, dyn, nodes, impulse_band, foot_impulse_band, symmetry, duration_bounds
    )
    build_s = time.perf_counter() - t0
    opts = {"print_timing_statistics": True} if solver != "snopt" else {}
    if stage_wall_limit_s is not None:
        opts["max_wall_time_s"] = float(stage_wall_limit_s)
    if mumps_blas is not None:
        opts["mumps_blas"] = mumps_blas
    job = JobSettings(
        solver=solver,
        init=init,
        seed=seed,
        max_iter=max_iter,
        progress=False,
        restart_when_stalled=staged,
        coarse_nodes=coarse_nodes if staged else None,
        soft_start_weight=JobSettings.soft_start_weight if staged else None,
        # one random start per seed for the running problems (their multi-start tries
        # the next seed, which --seeds measures as a group of its own); standing keeps
        # its multi-start
        random_attempts=JobSettings.random_attempts if staged and name == "standing" else 1,
        options=opts,
    )
    t0 = time.perf_counter()
    start = None
    if warm_start is not None:
        from runmad_drake.io.results import Result

        start = Result.load(warm_start)
    result, sr = solve_problem(problem, job, initial_result=start)
    wall = time.perf_counter() - t0
    if save_to is not None:
        result.save(save_to, protect_success=False)
    gait = quality = None
    if name in RUNNING_PROBLEMS and staged:  # the verdict of `runmad run` / `runmad curve`
        failures = running_verdict(result, model, dyn, problem.data).failures
        gait = "; ".join(failures) if failures else "pass"
        if problem.data is not None:
            quality = tracking_quality(result, model, dyn, problem.data)
    row = {
        "problem": name,
        "solver": solver,
        "init": init if warm_start is None else f"warm: {start_label or Path(warm_start).stem}",
        "seed": seed,
        "nodes": 1 if name == "standing" else nodes,
        "status": sr.status,
        "success": bool(sr.success),
        "iterations": int(sr.iterations),
        "max_iter": max_iter,
        "staged": staged,
        "stage_wall_limit_s": stage_wall_limit_s,
        "multibody": dyn.multibody,
        "gait_check": gait,
        "symmetry": symmetry,
        "duration_bounds": None if name != "straight" else list(problem.settings.duration_bounds),
        "tracking": quality,
        "coarse_nodes": coarse_nodes if staged else None,
        "impulse_band": None if impulse_band is None else list(impulse_band),
        "foot_impulse_band": None if foot_impulse_band is None else list(foot_impulse_band),
        "stages": {
            k: v for k, v in (sr.details or {}).items() if k in ("soft_start", "coarse", "restarts")
        },
        "build_s": build_s,
        "wall_time_s": wall,
        "s_per_iteration": wall / max(1, sr.iterations),
        "objective": float(sr.objective),
        "constraint_violation": float(sr.constraint_violation),
        "peak_rss_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "blas": blas_text((sr.details or {}).get("blas")),
    }
    row.update(time_split(sr))
    return row


def blas_text(blas: dict | None) -> str | None:
    """``SolveResult.details["blas"]`` (ipopt-mumps) in a few words; None for the other
    backends."""
    if not blas:
        return None
    if blas["library"] == "casadi":
        return blas["description"]
    return (
        f"scipy-openblas32 {blas.get('version', '')} ({blas.get('core', '?')} kernels, "
        f"{blas['threads']} thread{'s' if blas['threads'] != 1 else ''})"
    )


def timeout_row(spec: dict, timeout_s: float) -> dict:
    """The row of a ``--one`` run (its :func:`run_one` arguments ``spec``) stopped after
    ``timeout_s`` without finishing."""
    keys = ("linear_solver_s", "evaluations_s", "overhead_s", "ipopt_other_s")
    name = spec["name"]
    return {
        "problem": name, "solver": spec["solver"], "init": spec.get("init", "random"),
        "seed": spec["seed"], "nodes": 1 if name == "standing" else spec["nodes"],
        "status": f"stopped after {timeout_s:.0f} s",
        "success": False, "iterations": None, "max_iter": spec["max_iter"],
        "staged": spec.get("staged", True), "coarse_nodes": spec.get("coarse_nodes"),
        "impulse_band": spec.get("impulse_band"),
        "foot_impulse_band": spec.get("foot_impulse_band"), "stages": {}, "build_s": None,
        "multibody": spec.get("multibody"), "gait_check": None,
        "wall_time_s": float(timeout_s), "s_per_iteration": None, "objective": None,
        "constraint_violation": None, "peak_rss_MiB": None, **dict.fromkeys(keys),
    }  # fmt: skip


def _end_with_parent() -> None:
    """In a solve's child process (Linux): end it when its parent ends (a Dask worker that
    is stopped or killed leaves no solve behind)."""
    import ctypes
    import signal

    pr_set_pdeathsig = 1
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL)


def run_subprocess(
    spec: dict, timeout_s: float | None = None, env: dict[str, str] | None = None
) -> dict:
    """Run ``solve_times.py --one <spec as JSON>`` (the keyword arguments of
    :func:`run_one`) in a fresh interpreter (environment ``env``, default this one's) and
    return its JSON row (a :func:`timeout_row` if it runs longer than ``timeout_s``)."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--one", json.dumps(spec)]
    try:
        out = subprocess.run(
            cmd, check=True, capture_output=True, text=True, timeout=timeout_s, env=env,
            preexec_fn=_end_with_parent,
        )  # fmt: skip
    except subprocess.TimeoutExpired:
        return timeout_row(spec, float(timeout_s))
    for line in reversed(out.stdout.splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    raise RuntimeError(f"no result from {' '.join(cmd)}:\n{out.stdout}\n{out.stderr}")


def _threads(jobs: int) -> int:
    """BLAS threads per solve when ``jobs`` solves share this machine's cores."""
    return max(1, (os.cpu_count() or 1) // jobs)


def worker_path() -> dict[str, str]:
    """The environment that lets Dask workers import this folder's scripts (``PYTHONPATH``
    with ``benchmarks/`` first)."""
    here = str(Path(__file__).resolve().parent)
    return {"PYTHONPATH": os.pathsep.join(filter(None, [here, os.environ.get("PYTHONPATH")]))}


def run_concurrently(
    specs: list[dict], jobs: int, timeout_s: float | None = None
) -> tuple[list[dict], float]:
    """Run the :func:`run_subprocess` solves ``specs`` ``jobs`` at a time on a local Dask
    cluster of ``jobs`` workers (:func:`runmad_drake.study.cluster.open_client`; each solve
    in a fresh subprocess of its worker, so that its peak memory is its own, with
    ``cpu_count // jobs`` BLAS threads, ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS``,
    unless set) and return their rows in the order of ``specs`` and the wall time from
    the first start to the last end [s]. The longest (running) problems start first."""
    from runmad_drake.study.cluster import open_client

    env = dict(os.environ)
    for key in _THREAD_VARIABLES:
        env.setdefault(key, str(_threads(jobs)))
    order = sorted(range(len(specs)), key=lambda i: specs[i]["name"] == "standing")
    t0 = time.perf_counter()
    with open_client(jobs, worker_env=worker_path()) as client:
        futures = {i: client.submit(run_subprocess, specs[i], timeout_s, env, pure=False)
                   for i in order}  # fmt: skip
        rows = [futures[i].result() for i in range(len(specs))]
    wall = time.perf_counter() - t0
    for row in rows:
        print(json.dumps(row), flush=True)
    return rows, wall


def _fmt(v, spec: str = ".1f") -> str:
    return "" if v is None else format(v, spec)


def stages_text(row: dict) -> str:
    """The stages of a staged run, e.g. ``soft N=25: 1500 → N=25: 3843 → N=50: 1690``."""
    st = row.get("stages") or {}
    if not st:
        return "one stage" + _bands_text(row)
    coarse, soft = st.get("coarse"), st.get("soft_start")
    # coarse wraps soft: soft is a stage of the coarse problem when both are present
    parts = []
    n_coarse = coarse["n_intervals"] if coarse else row["nodes"]
    rest = row["iterations"]
    if soft:
        parts.append(f"soft N={soft.get('n_intervals', n_coarse)}: {soft['iterations']}")
    if coarse:
        parts.append(f"N={n_coarse}: {coarse['iterations'] - (soft or {}).get('iterations', 0)}")
        rest -= coarse["iterations"]
    elif soft:
        rest -= soft["iterations"]
    parts.append(f"N={row['nodes']}: {rest}")
    return " → ".join(parts) + _bands_text(row)


def _bands_text(row: dict) -> str:
    """`` (impulse band 0.98–1.02 BW, per foot 0.4–0.6 BW)`` of a row, or ``""``."""
    bands = [
        f"{label} {b[0]:g}–{b[1]:g} BW"
        for label, b in (("impulse band", row.get("impulse_band")),
                         ("per foot", row.get("foot_impulse_band")))
        if b
    ]  # fmt: skip
    return f" ({', '.join(bands)})" if bands else ""


def final_stage_s_per_iteration(row: dict) -> float | None:
    """s/iteration of the last stage (the problem at its own N): total minus the coarse
    (or soft) stage, so it includes the last stage's set-up (the rebuild: seconds against
    minutes). ``None`` if unknown."""
    if row["iterations"] is None:
        return None
    st = row.get("stages") or {}
    first = st.get("coarse") or st.get("soft_start")
    if not first:
        return row["s_per_iteration"]
    its = row["iterations"] - first["iterations"]
    return (row["wall_time_s"] - first["wall_time_s"]) / its if its > 0 else None


def _start_text(r: dict) -> str:
    """``random (seed 0)``, ``data`` or ``warm: <result>``, and ``, half cycle`` for the
    symmetric half cycle."""
    init = str(r.get("init", "random"))
    text = f"{init} (seed {r['seed']})" if init in RANDOM_INITS else init
    return text + (", half cycle" if r.get("symmetry") == "half" else "")


def _capped(r: dict) -> bool:
    return not r["success"] and (r["iterations"] is None or r["iterations"] >= r["max_iter"])


def markdown(rows: list[dict], concurrent: dict[str, dict] | None = None) -> str:
    """The solve-time table of ``rows`` as Markdown, with a per-backend total (the sum of
    the solves' wall times, and, for a backend in ``concurrent`` (``{solver: {"jobs",
    "wall_s", "blas_threads"}}``), the wall clock of its solves run side by side)."""
    return rows_table(rows) + "\n" + "\n".join(totals(rows, concurrent)) + "\n"


def rows_table(rows: list[dict]) -> str:
    """One Markdown table row per solve (status, gait check, iterations, stages, times,
    the time split, objective, violation, peak memory)."""
    head = (
        "| problem | start | N | backend | multibody rows | status | running gait | "
        "iterations | stages | wall time [s] | "
        "s/iteration "
        "| s/iteration at N | linear solver [s] | evaluations [s] | overhead [s] | "
        "IPOPT other [s] | objective | max violation | peak RSS [MiB] |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        its = "" if r["iterations"] is None else str(r["iterations"])
        lines.append(
            f"| {r['problem']} | {_start_text(r)} | {r['nodes']} | {r['solver']} | "
            f"{r.get('multibody') or ''} | {r['status']} | {r.get('gait_check') or ''} | "
            f"{its}{' (cap)' if _capped(r) and its else ''} | "
            f"{stages_text(r) if its else _bands_text(r).strip()} | "
            f"{r['wall_time_s']:.1f} | {_fmt(r['s_per_iteration'], '.3f')} | "
            f"{_fmt(final_stage_s_per_iteration(r), '.3f')} | {_fmt(r['linear_solver_s'])} | "
            f"{_fmt(r['evaluations_s'])} | {_fmt(r['overhead_s'])} | "
            f"{_fmt(r['ipopt_other_s'])} | {_fmt(r['objective'], '.6g')} | "
            f"{_fmt(r['constraint_violation'], '.1e')} | {_fmt(r['peak_rss_MiB'], '.0f')} |"
        )
    return head + "\n".join(lines) + "\n"


def totals(
    rows: list[dict], concurrent: dict[str, dict] | None = None, paper: bool = True
) -> list[str]:
    """The per-backend total lines of :func:`markdown` (``* ipopt-mumps: … min …``)."""
    foot = []
    reference = {r["problem"]: r for r in rows if r["solver"] == rows[0]["solver"]}
    warm = [r for r in rows if _warm(r)]
    rows = [r for r in rows if r not in warm]
    for solver in dict.fromkeys(r["solver"] for r in rows):
        mine = [r for r in rows if r["solver"] == solver]
        total = sum(r["wall_time_s"] for r in mine)
        capped = [r for r in mine if _capped(r)]
        text = f"* {solver}: {total / 60:.1f} min for {len(mine)} problems"
        if capped and solver != rows[0]["solver"]:
            # extrapolate: the reference backend's iteration counts at this backend's s/it
            known = [
                r
                for r in mine
                if r["s_per_iteration"] and (reference.get(r["problem"]) or {}).get("iterations")
            ]
            est = sum(r["s_per_iteration"] * reference[r["problem"]]["iterations"] for r in known)
            text += (
                f" (iteration-capped; at {rows[0]['solver']}'s iteration counts: "
                f"~{est / 60:.0f} min for {', '.join(r['problem'] for r in known) or 'none'})"
            )
        ok = all(r["success"] for r in mine)
        side = (concurrent or {}).get(solver)
        if side:
            text = (
                f"* {solver}: **{side['wall_s'] / 60:.1f} min wall clock** for {len(mine)} "
                f"problems, {side['jobs']} solves at a time ({side['blas_threads']} BLAS "
                f"thread each); the solves' own wall times, measured side by side, add up "
                f"to {total / 60:.1f} min"
            )
        blas = sorted({r["blas"] for r in mine if r.get("blas")})
        if blas:
            text += f"; MUMPS's BLAS: {', '.join(blas)}"
        foot.append(text + ("" if ok else "; not all converged"))
    for w in warm:  # chained: the random-start rows before it, this row instead of its own
        base = [r for r in rows if r["solver"] == w["solver"] and r["problem"] != w["problem"]]
        total = sum(r["wall_time_s"] for r in base) + w["wall_time_s"]
        names = " + ".join([r["problem"] for r in base] + [f"{w['problem']} ({_start_text(w)})"])
        ok = all(r["success"] for r in [*base, w])
        foot.append(
            f"* {w['solver']}, chained ({names}): {total / 60:.1f} min"
            + ("" if ok else "; not all converged")
        )
    if paper:
        foot.append(f"* paper (MATLAB + IPOPT): {PAPER_TOTAL_MIN:.0f} min for all three")
    return foot


def _cell(r: dict) -> str:
    """A solve in a few words: ``converged, pass, 1400 it, 482.8 s``."""
    parts = ["converged" if r["success"] else r["status"]]
    gait = r.get("gait_check")
    if gait:
        parts.append(gait if gait == "pass" else f"**gait fails**: {gait}")
    if r["iterations"] is not None:
        parts.append(f"{r['iterations']} it")
    parts.append(f"{r['wall_time_s']:.1f} s")
    return ", ".join(parts)


def group_passes(group_rows: list[dict]) -> bool:
    """Every solve of a group converged and every running gait passed its checks."""
    return bool(group_rows) and all(
        r["success"] and (r["problem"] not in RUNNING_PROBLEMS or r.get("gait_check") == "pass")
        for r in group_rows
    )


def seeds_markdown(rows: list[dict], groups: list[dict]) -> str:
    """``--seeds``: per uncapped backend a table of the groups (one per seed: each
    problem's outcome, the group's wall clock, whether it passes), how many groups pass
    and their wall clocks; then every solve's row and each group's totals."""

    def of_group(g: dict) -> list[dict]:
        return [r for r in rows if r["solver"] == g["solver"] and r.get("group_seed") == g["seed"]]

    out = []
    problems = list(dict.fromkeys(r["problem"] for r in rows))
    for solver in dict.fromkeys(g["solver"] for g in groups if not g["capped"]):
        mine = [g for g in groups if g["solver"] == solver]
        out.append(f"**{solver}**, one group per seed ({mine[0]['jobs']} solves at a time):\n")
        out.append(
            "| seed | " + " | ".join(problems) + " | group wall clock [min] | passes |\n"
            "|---|" + "---|" * len(problems) + "---|---|"
        )
        walls, passing = [], []
        for g in mine:
            by_problem = {r["problem"]: r for r in of_group(g) if not _warm(r)}
            ok = group_passes(list(by_problem.values()))
            walls.append(g["wall_s"] / 60)
            if ok:
                passing.append(g["wall_s"] / 60)
            cells = [_cell(by_problem[p]) if p in by_problem else "" for p in problems]
            out.append(
                f"| {g['seed']} | " + " | ".join(cells)
                + f" | {g['wall_s'] / 60:.1f} | {'yes' if ok else 'no'} |"
            )  # fmt: skip
        text = f"\n* {len(passing)} of {len(mine)} groups pass (every solve converged, every "
        text += "running gait passes its checks); group wall clock: "
        text += f"median {median(walls):.1f} min, range {min(walls):.1f}–{max(walls):.1f} min"
        if passing:
            text += f"; passing groups: median {median(passing):.1f} min"
        out.append(text + "\n")
    out.append(rows_table(rows))
    for g in groups:
        lines = totals(of_group(g), {g["solver"]: g} if g["jobs"] > 1 else None, paper=False)
        reference = next((h for h in groups if not h["capped"] and h["seed"] == g["seed"]), None)
        if g["capped"] and reference is not None:  # extrapolated at the reference's counts
            lines = totals(of_group(reference) + of_group(g), paper=False)
            lines = [line for line in lines if line.startswith(f"* {g['solver']}:")]
        label = "" if g["seed"] is None else f"seed {g['seed']}: "
        out.extend(line.replace("* ", f"* {label}", 1) for line in lines)
    out.append(f"* paper (MATLAB + IPOPT): {PAPER_TOTAL_MIN:.0f} min for all three")
    return "\n".join(out) + "\n"


def _warm(r: dict) -> bool:
    """A row warm-started from another solve (``--chain``), not a random start."""
    return str(r.get("init", "")).startswith("warm")


def scaling_markdown(rows: list[dict]) -> str:
    """The s/iteration-versus-N table."""
    head = (
        "| N | iterations | s/iteration | linear solver s/it | evaluations s/it | "
        "peak RSS [MiB] |\n|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        it = max(1, r["iterations"])
        ls = r["linear_solver_s"]
        ev = r["evaluations_s"]
        lines.append(
            f"| {r['nodes']} | {r['iterations']} | {r['s_per_iteration']:.3f} | "
            f"{'' if ls is None else f'{ls / it:.3f}'} | {'' if ev is None else f'{ev / it:.3f}'} "
            f"| {r['peak_rss_MiB']:.0f} |"
        )
    return head + "\n".join(lines) + "\n"


def _commit() -> str | None:
    """The checkout's short commit hash (None outside a git checkout)."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True, text=True, check=True, cwd=Path(__file__).resolve().parent,
        )  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return None
    return out.stdout.strip() or None


#: Environment variables that set BLAS/OpenMP threads (recorded with the results).
_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")


def _meta() -> dict:
    return {
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "load_average_at_end": [round(v, 2) for v in os.getloadavg()],
        "command": " ".join(["python", *sys.argv]),
        "commit": _commit(),
        "environment": {k: os.environ[k] for k in _THREAD_VARIABLES if k in os.environ},
    }


def _write(tag: str, title: str, rows: list[dict], table: str, extra: dict | None = None) -> None:
    from runmad_drake.io.atomic import atomic_write_text

    RESULTS.mkdir(exist_ok=True)
    meta = _meta()
    doc = {"meta": meta, "rows": rows, **(extra or {})}
    atomic_write_text(RESULTS / f"{tag}.json", json.dumps(doc, indent=1))
    atomic_write_text(RESULTS / f"{tag}.md", f"# {title}\n\n{json.dumps(meta)}\n\n{table}")
    print(table)


def _caps(text: str) -> dict[str, int]:
    out = {}
    for part in filter(None, text.split(",")):
        k, v = part.split("=")
        out[k.strip()] = int(v)
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=50)
    ap.add_argument("--solvers", default="ipopt-mumps")
    ap.add_argument("--problems", default="standing,straight,curved")
    ap.add_argument("--max-iter", type=int, default=5000)
    ap.add_argument(
        "--iteration-cap",
        default="ipopt=30,snopt=30",
        help="per-backend iteration limit for the slow backends (s/iteration only)",
    )
    ap.add_argument("--seed", type=int, default=None, help="default: per problem")
    ap.add_argument(
        "--seeds",
        default=None,
        metavar="S,S,...",
        help="uncapped backends: run the whole group once per seed (the running problems' "
        "random starts; standing keeps its own multi-start seed) and add a per-seed "
        "summary; capped backends run the first seed only",
    )
    ap.add_argument("--tag", default=None)
    ap.add_argument("--scaling", default=None, help="comma-separated N for the scaling study")
    ap.add_argument("--scaling-iterations", type=int, default=40)
    ap.add_argument(
        "--coarse-nodes",
        type=int,
        default=25,
        help="uncapped runs: solve at this N first (0: off), as `runmad run --coarse-nodes`",
    )
    ap.add_argument(
        "--timeout",
        type=float,
        default=None,
        help="stop a capped (slow-backend) run after this many seconds and record that",
    )
    ap.add_argument(
        "--impulse-band",
        default=None,
        metavar="LO,HI",
        help="running problems: the vertical impulse band [BW], as `runmad run --impulse-band`",
    )
    ap.add_argument(
        "--foot-impulse-band",
        default=None,
        metavar="LO,HI",
        help="running problems: each foot's band [BW], as `runmad run --foot-impulse-band`",
    )
    ap.add_argument(
        "--band-problems",
        default="straight",
        help="problems the bands apply to (comma-separated; default straight, as the CLI: "
        "`runmad run` has them on, `runmad curve` off)",
    )
    ap.add_argument(
        "--multibody",
        default=None,
        choices=("symbolic", "drake"),
        help="evaluation path of the multibody rows (default: the package's, symbolic)",
    )
    ap.add_argument(
        "--chain",
        action="store_true",
        help="also solve curved running warm-started from the straight row's solution "
        "(uncapped backends)",
    )
    ap.add_argument(
        "--stage-wall-limit",
        type=float,
        default=None,
        metavar="S",
        help="uncapped runs: wall-time limit of each IPOPT stage [s] (IPOPT max_wall_time)",
    )
    ap.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="uncapped backends: solve this many problems at a time, each in its own "
        "process with cpu_count/jobs BLAS threads (the table's total then also gives the "
        "wall clock of the group)",
    )
    ap.add_argument(
        "--mumps-blas",
        choices=list(MUMPS_BLAS),
        default=None,
        help="ipopt-mumps: SolverOptions.mumps_blas (default: the package's, scipy-openblas)",
    )
    ap.add_argument(
        "--init",
        choices=("random", "data"),
        default="random",
        help="start of the running problems: random (the paper's robustness case, default) "
        "or data (the default route of `runmad run` / `runmad curve`); standing always "
        "starts random (its multi-start)",
    )
    ap.add_argument(
        "--keep-results",
        default=None,
        metavar="DIR",
        help="save every solve's result.npz in DIR (named problem_init_seed.npz)",
    )
    ap.add_argument(
        "--symmetry",
        choices=SYMMETRIES,
        default=CLI_SYMMETRY,
        help=f"straight running as the whole cycle or its symmetric half (default "
        f"{CLI_SYMMETRY}, as `runmad run`)",
    )
    ap.add_argument(
        "--duration-bounds",
        choices=("auto", "paper"),
        default="auto",
        help="straight running's bounds of the cycle duration: auto (as `runmad run`: the "
        "data's cycle 75-125 %%) or paper (0.2-2 s)",
    )
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.one is not None:  # child process: one solve (run_one's arguments), one JSON line
        spec = json.loads(args.one)
        for key in ("impulse_band", "foot_impulse_band"):
            if spec.get(key) is not None:
                spec[key] = tuple(spec[key])
        print(json.dumps(run_one(**spec)), flush=True)
        return 0
    bands = {}
    for key, text in (("impulse_band", args.impulse_band), ("foot_impulse_band",
                      args.foot_impulse_band)):  # fmt: skip
        flag = "--" + key.replace("_", "-")
        try:  # the CLI's parser: "LO,HI" with 0 <= LO <= HI, or "none"
            band = None if text is None else band_argument(flag)(text)
        except argparse.ArgumentTypeError as exc:
            ap.error(str(exc))
        bands[key] = None if band is None else list(band)
    if args.jobs < 1:
        ap.error(f"--jobs must be >= 1 (got {args.jobs})")
    seeds = [args.seed]
    if args.seeds is not None:
        if args.seed is not None:
            ap.error("--seed and --seeds exclude each other")
        try:
            seeds = [int(v) for v in args.seeds.split(",")]
        except ValueError:
            ap.error(f"--seeds: expected comma-separated integers >= 0 (got {args.seeds!r})")
        if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
            ap.error(f"--seeds: expected distinct integers >= 0 (got {args.seeds!r})")
        if args.scaling:
            ap.error("--seeds does not apply to --scaling (from the data guess)")
    band_problems = [p for p in args.band_problems.split(",") if p]
    for p in band_problems:
        if p not in RUNNING_PROBLEMS:
            ap.error(f"--band-problems: {p!r} is not one of {list(RUNNING_PROBLEMS)}")

    if args.scaling:
        rows = []
        for n in (int(v) for v in args.scaling.split(",")):
            row = run_subprocess(
                {"name": "straight", "solver": "ipopt-mumps", "nodes": n, "seed": 0,
                 "max_iter": args.scaling_iterations, "init": "data", "staged": False,
                 "multibody": args.multibody}
            )  # fmt: skip
            rows.append(row)
            print(json.dumps(row), flush=True)
        tag = args.tag or "scaling"
        _write(
            tag,
            "Straight running: s/iteration versus N (ipopt-mumps, data guess)",
            rows,
            scaling_markdown(rows),
        )
        return 0

    caps = _caps(args.iteration_cap)
    rows: list[dict] = []
    groups: list[dict] = []  # one per (solver, seed) run side by side
    problems = args.problems.split(",")
    tag = args.tag or "solve_times"
    start = "random initial guesses" if args.init == "random" else "the tracked data"
    title = f"Solve times from {start}, N = {args.nodes}"
    with tempfile.TemporaryDirectory(prefix="runmad_bench_") as tmp:
        for solver in args.solvers.split(","):
            capped = solver in caps
            chain = args.chain and not capped and {"straight", "curved"} <= set(problems)
            for seed_arg in seeds[:1] if capped else seeds:
                saved = os.path.join(tmp, f"straight_{solver}_{seed_arg}.npz")
                specs = []
                for name in problems:
                    seed = SEEDS.get(name, 0) if seed_arg is None else seed_arg
                    if args.seeds is not None and name == "standing":
                        seed = SEEDS["standing"]
                    max_iter = min(args.max_iter, caps.get(solver, args.max_iter))
                    spec = {
                        "name": name, "solver": solver, "nodes": args.nodes, "seed": seed,
                        "max_iter": max_iter, "staged": not capped,
                        "init": "random" if name == "standing" else args.init,
                        "coarse_nodes": None if capped else (args.coarse_nodes or None),
                        "multibody": args.multibody,
                        **(bands if name in band_problems else {}),
                    }  # fmt: skip
                    if name == "straight":
                        spec["symmetry"] = args.symmetry
                        spec["duration_bounds"] = args.duration_bounds
                    if not capped and args.stage_wall_limit is not None:
                        spec["stage_wall_limit_s"] = args.stage_wall_limit
                    if solver == "ipopt-mumps" and args.mumps_blas is not None:
                        spec["mumps_blas"] = args.mumps_blas
                    if args.keep_results is not None:
                        os.makedirs(args.keep_results, exist_ok=True)
                        spec["save_to"] = os.path.join(
                            args.keep_results, f"{name}_{spec['init']}_{seed}_{solver}.npz"
                        )
                    if chain and name == "straight":
                        spec["save_to"] = saved
                    specs.append(spec)
                timeout = args.timeout if capped else None
                jobs = 1 if capped else args.jobs
                if jobs > 1:
                    new_rows, wall = run_concurrently(specs, jobs, timeout)
                else:
                    t0 = time.perf_counter()
                    new_rows = []
                    for spec in specs:
                        new_rows.append(run_subprocess(spec, timeout_s=timeout))
                        print(json.dumps(new_rows[-1]), flush=True)
                    wall = time.perf_counter() - t0
                if chain:
                    warm = {**specs[problems.index("curved")], "warm_start": saved,
                            "start_label": "the straight solution above"}  # fmt: skip
                    new_rows.append(run_subprocess(warm))
                    print(json.dumps(new_rows[-1]), flush=True)
                if args.seeds is not None:  # which group a row belongs to
                    for row in new_rows:
                        row["group_seed"] = seed_arg
                rows.extend(new_rows)
                groups.append({
                    "solver": solver, "seed": seed_arg, "jobs": jobs, "wall_s": wall,
                    "blas_threads": int(os.environ.get("OPENBLAS_NUM_THREADS", _threads(jobs))),
                    "capped": capped,
                })  # fmt: skip
                if args.seeds is not None:  # keep what has run if a later group is stopped
                    _write(tag, title + " (partial)", rows, seeds_markdown(rows, groups),
                           {"groups": groups})  # fmt: skip
    if args.seeds is not None:
        _write(tag, title, rows, seeds_markdown(rows, groups), {"groups": groups})
        return 0
    concurrent = {
        g["solver"]: {k: g[k] for k in ("jobs", "wall_s", "blas_threads")}
        for g in groups
        if g["jobs"] > 1
    }
    _write(tag, title, rows, markdown(rows, concurrent), {"concurrent": concurrent})
    return 0


if __name__ == "__main__":
    sys.exit(main())
