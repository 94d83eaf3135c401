"""Prediction on any circle: a chain of radii at one speed, with a gait table.

Solves the predicted curved running (straight running data tracked on the circle,
:func:`runmad_drake.problems.curved.build_curved` in mode ``"predict"``) on each radius of
``--radii`` in turn, at one speed, as one study of ``runmad sweep``'s engine
(:mod:`runmad_drake.cli.sweep`, its spec written to ``--out``/``any_circle.toml``): a chain
that starts each radius from the previous radius' converged result, the first from
``--init`` (a straight-running result); the pipeline re-places a previous result on the
new circle (:func:`runmad_drake.problems.curved.guess_from_result`). The same study from
the command line: ``runmad sweep examples/any_circle.toml``.

Example (the run of ``benchmarks/results/any_circle_n25.md``; hours of IPOPT on one core)::

    python benchmarks/any_circle.py --init out/straight/result.npz \\
        --radii inf,20,10,5,3 --speed 2.733 --nodes 25 --turn left --max-iter 1500 \\
        --straight-result out/straight_2733/result.npz --out out/any_circle

Outputs in ``--out``:

* ``radius=<r>/`` (``radius=inf``, ``radius=20``, ...): the output folder of each solve
  (``runmad curve``'s, no animation), the study table ``study.md`` / ``study.csv``;
* ``any_circle.md`` and ``any_circle.json``, rewritten atomically after every radius: one
  row per radius (status, the verdict of
  :func:`runmad_drake.analysis.acceptance.running_verdict`, iterations, wall time,
  objective and the gait metrics of :func:`runmad_drake.analysis.gait.gait_metrics`:
  stance time per leg, step width, pelvis/trunk/whole-body lean, inside/outside hip
  adduction moment), an optional reference row for ``--straight-result`` and a paragraph
  that checks, from the numbers, that the metrics vary smoothly with the curvature
  ``κ = 1/r`` and that ``r = ∞`` agrees with the straight solution (criteria:
  :data:`TOLERANCES`).

Running it again resumes: a radius whose result exists for the same settings is not solved
again. Only accepted radii enter the checks; a rejected one is listed with its reasons.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from runmad_drake.io.atomic import atomic_write_text

#: Metrics of the table and the smoothness check: key, label, unit, getter from the
#: :func:`gait_metrics` dict. Leans are positive toward the ``--turn`` side (for a curve:
#: into the turn), so that the straight rows continue the curves.
METRICS: tuple[tuple[str, str, str], ...] = (
    ("stance_inside_s", "stance inside", "s"),
    ("stance_outside_s", "stance outside", "s"),
    ("step_width_m", "step width", "m"),
    ("lean_pelvis_deg", "pelvis lean", "deg"),
    ("lean_trunk_deg", "trunk lean", "deg"),
    ("lean_whole_body_deg", "whole-body lean", "deg"),
    ("hip_add_max_inside_Nm_kg", "hip add. max inside", "N·m/kg"),
    ("hip_add_max_outside_Nm_kg", "hip add. max outside", "N·m/kg"),
    ("hip_add_min_inside_Nm_kg", "hip add. min inside", "N·m/kg"),
    ("hip_add_min_outside_Nm_kg", "hip add. min outside", "N·m/kg"),
)

#: The "stated amount" of the checks, per unit: a change between neighbouring radii, a
#: reversal of the trend, or a difference between r = ∞ and the straight reference up to
#: this size counts as agreement / no reversal.
TOLERANCES: dict[str, float] = {"s": 0.01, "m": 0.01, "deg": 1.0, "N·m/kg": 0.1}


def _radius(text: str) -> float:
    """One radius [m] from the command line (``inf`` = straight)."""
    t = text.strip().lower()
    if t in ("inf", "infinity", "straight", "∞"):
        return math.inf
    try:
        return float(t)
    except ValueError:
        raise ValueError(f"radius {text!r} is not a number of metres or 'inf'") from None


def parse_radii(text: str) -> list[float]:
    """Comma-separated radii [m] (``inf`` allowed) → list; raises ``ValueError`` naming
    the bad item."""
    items = [t for t in text.split(",") if t.strip()]
    if not items:
        raise ValueError("give at least one radius")
    radii = [_radius(t) for t in items]
    for r in radii:
        if math.isnan(r) or not r > 0:
            raise ValueError(f"radius must be a number > 0 m (or inf), got {r!r}")
    if len(set(radii)) != len(radii):
        raise ValueError(f"radii must be distinct, got {text!r}")
    return radii


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser (see the module docstring)."""
    ap = argparse.ArgumentParser(
        prog="any_circle.py", description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    ap.add_argument("--radii", default="inf,20,10,5,3", help="m, comma-separated, 'inf' allowed")
    ap.add_argument("--speed", type=float, default=2.733, help="speed norm [m/s]")
    ap.add_argument("--nodes", type=int, default=25, help="number of intervals N")
    ap.add_argument("--turn", choices=("left", "right"), default="left")
    ap.add_argument("--max-iter", type=int, default=1500)
    ap.add_argument("--solver", default="ipopt-mumps", choices=("ipopt-mumps", "ipopt", "snopt"))
    ap.add_argument(
        "--init", type=Path, default=None, help="straight running result .npz (first start)"
    )
    ap.add_argument(
        "--spec",
        type=Path,
        default=None,
        help="report on this study file's chain instead (e.g. examples/any_circle.toml; "
        "its radii, speed and N; --out: its study folder)",
    )
    ap.add_argument(
        "--straight-result",
        type=Path,
        default=None,
        help="straight running result .npz shown as the reference row",
    )
    ap.add_argument("--out", type=Path, default=Path("out/any_circle"))
    ap.add_argument(
        "--workers", type=int, default=None, help="Dask worker processes (default: the cores)"
    )
    ap.add_argument(
        "--report-only",
        action="store_true",
        help="with --spec: write the report of the study folder as it is, solving nothing",
    )
    return ap


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Parse and validate the arguments; errors exit with status 2 and a message naming the
    option and the field (e.g. ``--radii: radius must be a number > 0 m``)."""
    from runmad_drake.data.tracking import load_bundled
    from runmad_drake.transcription.curve import check_radius

    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        args.radii = parse_radii(args.radii)
    except ValueError as exc:
        ap.error(f"--radii: {exc}")
    if args.max_iter < 1:
        ap.error(f"--max-iter: must be an integer >= 1, got {args.max_iter}")
    for r in args.radii:
        s = curved_settings(args, r)
        try:
            s.validate()
        except ValueError as exc:
            msg = str(exc)
            opt = {"radius": "--radii", "speed": "--speed", "n_intervals": "--nodes"}.get(
                msg.split()[0], "--radii"
            )
            ap.error(f"{opt}: {msg}")
    # the geometric bound r > chord / 2 (chord = speed × the curved data's duration)
    T = float(load_bundled("curved").duration)
    for r in args.radii:
        try:
            check_radius(r, args.speed * T)
        except ValueError as exc:
            ap.error(f"--radii: {exc}")
    if (args.init is None) == (args.spec is None):
        ap.error("give either --init (a straight-running result to start the chain) or --spec")
    for opt, p in (("--init", args.init), ("--straight-result", args.straight_result),
                   ("--spec", args.spec)):  # fmt: skip
        if p is not None and not p.is_file():
            ap.error(f"{opt}: result file not found: {str(p)!r}")
    return args


# ------------------------------------------------------------------------ the table
def _label(r: float | None) -> str:
    return "∞" if r is None or math.isinf(r) else f"{r:g}"


def _dirname(r: float) -> str:
    return f"r{r:g}"


def flat_metrics(m: dict[str, Any] | None) -> dict[str, float | None]:
    """The table's metrics (:data:`METRICS` keys) from a :func:`gait_metrics` dict."""
    if not m:
        return dict.fromkeys(k for k, _, _ in METRICS)
    lean = m["lean_toward_turn_deg"]
    ins, out = m["inside"], m["outside"]
    return {
        "stance_inside_s": ins["stance"]["time_s"],
        "stance_outside_s": out["stance"]["time_s"],
        "step_width_m": m["step_width_m"],
        "lean_pelvis_deg": lean["pelvis_obliquity"],
        "lean_trunk_deg": lean["trunk"],
        "lean_whole_body_deg": lean["whole_body"],
        "hip_add_max_inside_Nm_kg": ins["hip_adduction_moment"]["max_Nm_per_kg"],
        "hip_add_max_outside_Nm_kg": out["hip_adduction_moment"]["max_Nm_per_kg"],
        "hip_add_min_inside_Nm_kg": ins["hip_adduction_moment"]["min_Nm_per_kg"],
        "hip_add_min_outside_Nm_kg": out["hip_adduction_moment"]["min_Nm_per_kg"],
    }


def make_row(
    label: str,
    radius: float | None,
    result,
    metrics: dict[str, Any] | None,
    *,
    failures: list[str],
    **extra,
) -> dict[str, Any]:
    """One table row (JSON-serialisable); ``radius`` None or inf = straight; ``failures``:
    the verdict's failed checks (:func:`runmad_drake.analysis.acceptance.running_verdict`),
    empty for an accepted gait."""
    r = None if radius is None or math.isinf(radius) else float(radius)
    si = result.solver
    row = {
        "label": label,
        "radius_m": r,
        "curvature_1_m": 0.0 if r is None else 1.0 / r,
        "status": si.status,
        "success": bool(si.success),
        "accepted": not failures,
        "failures": list(failures),
        "iterations": int(si.iterations),
        "wall_time_s": float(si.wall_time) if math.isfinite(si.wall_time) else None,
        "objective": float(si.objective) if math.isfinite(si.objective) else None,
        "constraint_violation": (
            float(si.constraint_violation) if math.isfinite(si.constraint_violation) else None
        ),
        "speed_m_s": float(result.speed),
        "n_intervals": int(result.n_nodes - 1),
        "duration_s": float(result.duration),
        "values": flat_metrics(metrics),
        "metrics": metrics,
    }
    row.update(extra)
    return row


def _fmt(v: float | None, digits: int = 3) -> str:
    return "–" if v is None else f"{v:.{digits}f}"


def smoothness(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Smoothness of each metric over the accepted chain rows, ordered by ``κ = 1/r``.

    Per metric (:data:`METRICS`): the values, ``max_step`` (largest change between
    neighbours), ``max_reversal`` (largest change against the overall trend ``v(κ_max) −
    v(κ_min)``; 0 for a monotonic sequence), ``max_kink`` (largest deviation of an
    interior value from the linear interpolation in κ of its two neighbours), the
    tolerance of its unit (:data:`TOLERANCES`) and ``monotonic`` (``max_reversal ≤ tol``).
    """
    chain = [r for r in rows if r.get("role") == "chain" and r["accepted"]]
    chain.sort(key=lambda r: r["curvature_1_m"])
    out: dict[str, Any] = {
        "radii": [r["radius_m"] for r in chain],
        "excluded": [
            f"{r['label']} ({'; '.join(r['failures'])})"
            for r in rows
            if r.get("role") == "chain" and not r["accepted"]
        ],
        "metrics": {},
    }
    kap = [r["curvature_1_m"] for r in chain]
    for key, _, unit in METRICS:
        vals = [r["values"][key] for r in chain]
        ok = [(k, v) for k, v in zip(kap, vals, strict=True) if v is not None]
        tol = TOLERANCES[unit]
        entry: dict[str, Any] = {"values": vals, "unit": unit, "tol": tol}
        if len(ok) >= 2:
            ks, vs = zip(*ok, strict=True)
            steps = [b - a for a, b in zip(vs, vs[1:], strict=False)]
            trend = math.copysign(1.0, vs[-1] - vs[0]) if vs[-1] != vs[0] else 0.0
            reversal = max((max(0.0, -trend * d) if trend else abs(d)) for d in steps)
            kinks = [
                abs(
                    vs[i]
                    - (
                        vs[i - 1]
                        + (vs[i + 1] - vs[i - 1]) * (ks[i] - ks[i - 1]) / (ks[i + 1] - ks[i - 1])
                    )
                )
                for i in range(1, len(vs) - 1)
            ]
            entry.update(
                max_step=max(abs(d) for d in steps),
                max_reversal=reversal,
                max_kink=max(kinks) if kinks else None,
                monotonic=reversal <= tol,
            )
        else:
            entry.update(max_step=None, max_reversal=None, max_kink=None, monotonic=None)
        out["metrics"][key] = entry
    return out


def straight_agreement(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """Differences ``r = ∞ (chain) − straight reference`` per metric against
    :data:`TOLERANCES`; ``None`` without both rows (or when the chain's r = ∞ was rejected)."""
    inf = [r for r in rows if r.get("role") == "chain" and r["radius_m"] is None and r["accepted"]]
    ref = [r for r in rows if r.get("role") == "reference"]
    if not inf or not ref:
        return None
    a, b = inf[0], ref[0]
    out: dict[str, Any] = {
        "speed_m_s": [a["speed_m_s"], b["speed_m_s"]],
        "n_intervals": [a["n_intervals"], b["n_intervals"]],
        "duration_s": [a["duration_s"], b["duration_s"]],
        "metrics": {},
    }
    for key, _, unit in METRICS:
        va, vb = a["values"][key], b["values"][key]
        d = None if va is None or vb is None else va - vb
        out["metrics"][key] = {
            "difference": d,
            "tol": TOLERANCES[unit],
            "agrees": None if d is None else abs(d) <= TOLERANCES[unit],
        }
    return out


def _verdict_text(sm: dict[str, Any], agree: dict[str, Any] | None, speed: float) -> str:
    """The final paragraph, from the computed checks."""
    lines = []
    n = len(sm["radii"])
    lab = {k: f"{lbl} [{u}]" for k, lbl, u in METRICS}
    if n < 2:
        word = "radius" if n == 1 else "radii"
        lines.append(f"Smoothness: only {n} accepted {word} so far; nothing to compare.")
    else:
        mono = [k for k, e in sm["metrics"].items() if e["monotonic"]]
        non = [k for k, e in sm["metrics"].items() if e["monotonic"] is False]
        lines.append(
            f"Smoothness over the {n} accepted radii "
            f"({', '.join(_label(r) for r in sm['radii'])} m, ordered by curvature κ = 1/r): "
            f"{len(mono)} of {len(mono) + len(non)} metrics change monotonically with κ "
            "(no reversal of the overall trend larger than the tolerance: "
            + ", ".join(f"{v:g} {u}" for u, v in TOLERANCES.items())
            + ")."
        )
        for k in non:
            e = sm["metrics"][k]
            lines.append(
                f"Not monotonic: {lab[k]}: reversal {e['max_reversal']:.3g} > {e['tol']:g}, "
                f"values {', '.join(_fmt(v) for v in e['values'])}."
            )
        worst = max(
            (k for k, e in sm["metrics"].items() if e["max_step"] is not None),
            key=lambda k: sm["metrics"][k]["max_step"] / sm["metrics"][k]["tol"],
            default=None,
        )
        if worst is not None:
            e = sm["metrics"][worst]
            lines.append(
                f"Largest change between neighbouring radii relative to its tolerance: "
                f"{lab[worst]} by {e['max_step']:.3g}."
            )
        kinks = [(k, e) for k, e in sm["metrics"].items() if e["max_kink"] is not None]
        if kinks:
            bad = [k for k, e in kinks if e["max_kink"] > e["tol"]]
            lines.append(
                "Deviation of interior values from the linear interpolation in κ of their "
                f"neighbours: within the tolerance for {len(kinks) - len(bad)} of "
                f"{len(kinks)} metrics"
                + (
                    "; larger for "
                    + ", ".join(f"{lab[k]} ({sm['metrics'][k]['max_kink']:.3g})" for k in bad)
                    if bad
                    else ""
                )
                + "."
            )
    if sm["excluded"]:
        lines.append(f"Not accepted (excluded): {', '.join(sm['excluded'])}.")
    if agree is None:
        lines.append(
            "r = ∞ against the straight solution: not checked (needs --straight-result and an "
            "accepted r = ∞)."
        )
    else:
        ms = agree["metrics"]
        ok = [k for k, e in ms.items() if e["agrees"]]
        bad = [k for k, e in ms.items() if e["agrees"] is False]
        lines.append(
            f"r = ∞ against the straight solution: {len(ok)} of {len(ok) + len(bad)} metrics "
            "agree within the tolerance"
            + (
                "; differ: " + ", ".join(f"{lab[k]} by {ms[k]['difference']:+.3g}" for k in bad)
                if bad
                else ""
            )
            + "."
        )
        va, vb = agree["speed_m_s"]
        if abs(va - vb) > 0.01 * max(va, vb):
            lines.append(
                f"Caution: the reference runs at {vb:.3f} m/s, the chain at {va:.3f} m/s "
                f"(--speed {speed:g}); the comparison is only meaningful at one speed."
            )
        na, nb = agree["n_intervals"]
        if na != nb:
            lines.append(f"Note: N = {na} (chain) against N = {nb} (reference).")
    return " ".join(lines)


def render_markdown(rows: list[dict[str, Any]], args: argparse.Namespace) -> str:
    """``any_circle.md``: the table and the checks paragraph."""
    sm = smoothness(rows)
    agree = straight_agreement(rows)
    head = (
        "| r [m] | status, verdict | iter | wall [s] | objective | T [s] | v [m/s] "
        "| stance in / out [s] | step width [cm] | pelvis lean [°] | trunk lean [°] "
        "| whole-body lean [°] "
        "| hip add. max in / out [N·m/kg] | hip add. min in / out [N·m/kg] |"
    )
    sep = "|" + "---|" * (head.count("|") - 1)
    out = [
        "# Prediction on any circle",
        "",
        f"Predicted curved running (straight data tracked on the circle), speed "
        f"{args.speed:g} m/s, N = {args.nodes}, {args.turn} turn (inside leg = "
        f"{'left' if args.turn == 'left' else 'right'}), warm start chain from "
        f"`{args.init}`. Leans are positive toward the {args.turn} side (into the turn); "
        "step width = radial distance outside minus inside foot (straight: right minus "
        "left); hip adduction moments are the net joint moments during that leg's stance "
        "(negative = abduction). Definitions: `runmad_drake.analysis.gait.gait_metrics`.",
        "",
        head,
        sep,
    ]
    for r in rows:
        v = r["values"]
        wall = _fmt(r["wall_time_s"], 0)
        sw = None if v["step_width_m"] is None else 100 * v["step_width_m"]
        out.append(
            f"| {r['label']} | {r['status']}, {'accepted' if r['accepted'] else 'rejected'} "
            f"| {r['iterations']} | {wall} "
            f"| {_fmt(r['objective'], 4)} | {_fmt(r['duration_s'])} | {_fmt(r['speed_m_s'])} "
            f"| {_fmt(v['stance_inside_s'])} / {_fmt(v['stance_outside_s'])} "
            f"| {_fmt(sw, 1)} | {_fmt(v['lean_pelvis_deg'], 1)} | {_fmt(v['lean_trunk_deg'], 1)} "
            f"| {_fmt(v['lean_whole_body_deg'], 1)} "
            f"| {_fmt(v['hip_add_max_inside_Nm_kg'], 2)} / "
            f"{_fmt(v['hip_add_max_outside_Nm_kg'], 2)} "
            f"| {_fmt(v['hip_add_min_inside_Nm_kg'], 2)} / "
            f"{_fmt(v['hip_add_min_outside_Nm_kg'], 2)} |"
        )
    out += ["", _verdict_text(sm, agree, args.speed), ""]
    return "\n".join(out)


def write_report(rows: list[dict[str, Any]], args: argparse.Namespace) -> None:
    """Rewrite ``any_circle.md`` and ``any_circle.json`` in ``args.out`` atomically."""
    args.out.mkdir(parents=True, exist_ok=True)
    data = {
        "settings": {
            "radii_m": [None if math.isinf(r) else r for r in args.radii],
            "speed_m_s": args.speed,
            "n_intervals": args.nodes,
            "turn": args.turn,
            "max_iter": args.max_iter,
            "init": str(args.init),
            "straight_result": None if args.straight_result is None else str(args.straight_result),
        },
        "tolerances": TOLERANCES,
        "rows": rows,
        "smoothness": smoothness(rows),
        "straight_agreement": straight_agreement(rows),
    }
    atomic_write_text(
        args.out / "any_circle.json", json.dumps(data, indent=1, allow_nan=False) + "\n"
    )
    atomic_write_text(args.out / "any_circle.md", render_markdown(rows, args))


# ------------------------------------------------------------------------ main
def curved_settings(args: argparse.Namespace, radius: float):
    """The prediction settings of one radius of the chain (to check the arguments)."""
    from runmad_drake.problems import CurvedSettings

    return CurvedSettings(
        mode="predict",
        radius=radius,
        turn=args.turn,
        speed=(args.speed, 0.0),
        n_intervals=args.nodes,
        clearance=True,
    )


def study_spec(args: argparse.Namespace) -> str:
    """The study file (``runmad sweep``'s TOML) of the chain: one ``runmad curve`` per
    radius in ``--radii`` order, each started from the previous radius' result, the first
    from ``--init``."""
    radii = ", ".join('"inf"' if math.isinf(r) else f"{r:g}" for r in args.radii)
    return f"""[study]
command = "curve"
out = "."

[options]
mode = "predict"
speed = {args.speed!r}
turn = "{args.turn}"
nodes = {args.nodes}
max-iter = {args.max_iter}
solver = "{args.solver}"
no-animation = true

[grid]
radius = [{radii}]

[chain]
along = "radius"
first = "{Path(args.init).resolve()}"
"""


def main(argv: list[str] | None = None) -> int:
    """Run the chain as a study on Dask (``runmad sweep``'s engine: resumable, one folder
    per radius), then the report; returns 0 when every radius is accepted, else 1 (2: bad
    arguments)."""
    args = parse_args(argv)
    from runmad_drake.analysis.acceptance import running_verdict
    from runmad_drake.analysis.gait import gait_metrics
    from runmad_drake.cli.spec import load_study
    from runmad_drake.cli.sweep import run_study
    from runmad_drake.dynamics import RunmadDynamics
    from runmad_drake.io.results import Result
    from runmad_drake.model import load_runmad
    from runmad_drake.study.cluster import open_client

    model = load_runmad()
    dynamics = RunmadDynamics(model)
    rows: list[dict[str, Any]] = []

    def metrics_of(result) -> tuple[dict[str, Any] | None, str | None]:
        try:
            return gait_metrics(result, model, dynamics, args.turn), None
        except (ValueError, FloatingPointError, ZeroDivisionError) as exc:
            return None, f"gait metrics failed: {exc}"

    def failures_of(result, data=None) -> list[str]:
        return running_verdict(result, model, dynamics, data).failures

    if args.straight_result is not None:
        ref = Result.load(args.straight_result)
        m, err = metrics_of(ref)
        row = make_row("straight (ref.)", None, ref, m, failures=failures_of(ref),
                       role="reference", path=str(args.straight_result))  # fmt: skip
        if err:
            row["error"] = err
        rows.append(row)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.spec is None:
        spec = args.out / "any_circle.toml"
        atomic_write_text(spec, study_spec(args))
    else:
        spec = args.spec
    study = load_study(spec, args.out)
    if args.report_only:  # the study folder as it is: each task's row of its task.json
        tasks = {}
        for t in study.tasks:
            record = study.out / t.id / "task.json"
            row = json.loads(record.read_text())["row"] if record.is_file() else {}
            tasks[t.id] = {**row, "state": row.get("state", "missing")}
    else:
        with open_client(workers=args.workers) as client:
            tasks = run_study(study, client, say=lambda line: print(line, flush=True))
    chain = [t for t in study.tasks if "radius" in t.params]
    args.radii = [_radius(str(t.params["radius"])) for t in chain]
    if args.spec is not None:  # the report's settings are the study's
        options = chain[0].options
        args.speed, args.nodes = float(options["speed"]), int(options["nodes"])
        args.turn, args.max_iter = options.get("turn", "left"), options.get("max-iter")
        args.init = chain[0].after or chain[0].options.get("init")
    all_ok = True
    for task, r in zip(chain, args.radii, strict=True):
        folder, state = study.out / task.id, tasks[task.id]
        if state.get("state") not in ("finished", "done earlier"):  # no result of this run
            print(f"r = {_label(r)} m: {state.get('state')}: {state.get('why')}", flush=True)
            all_ok = False
            continue
        result = Result.load(folder / "result.npz")
        m, err = metrics_of(result)
        failures = json.loads((folder / "summary.json").read_text()).get("check_failures") or []
        row = make_row(_label(r), r, result, m, failures=failures, role="chain", path=str(folder))
        if err:
            row["error"] = err
        rows.append(row)
        all_ok = all_ok and bool(state.get("accepted"))
    write_report(rows, args)
    print(f"wrote {args.out / 'any_circle.md'}")
    return 0 if all_ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
