"""The ``runmad`` command line: its parser and the commands that solve, show, export and plot
(``runmad sweep``: :mod:`runmad_drake.cli.sweep`; the entry point: :func:`runmad_drake.cli.main`).

Subcommands::

    runmad standing [--seed S] [--out DIR]            static standing from a random guess
    runmad run      [--nodes N] [--init random|data|standing|FILE]
                    [--track-data F] [--track-grf F]
    runmad curve    --radius R --speed V [--turn left|right] [--mode predict|track]
    runmad show     RESULT                            play in meshcat (browser)
    runmad export   RESULT --to DIR                   OpenSim files
    runmad plot     RESULT [--to DIR]                 figures (PNG + PDF)
    runmad sweep    SPEC [--workers K | --scheduler ADDRESS | --cluster slurm]
                                                      a study of many solves (Dask)

Every solve writes one output folder (layout in :mod:`runmad_drake.pipeline.outputs`) and
ends with a one-line summary and, for a running cycle, the verdict: "accepted running gait"
(exit status 0) or "converged, but not an accepted running gait: …" (exit status 1, as a
solve that did not converge); a solve stopped by Ctrl-C writes its last iterate and exits
130. User mistakes (bad arguments, missing or malformed files) end with a one-line
``runmad: error: …`` and exit status 2, never a traceback (set ``RUNMAD_DEBUG=1`` to see
one).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import threading
from pathlib import Path

from runmad_drake.constants import JOBQUEUE_KINDS, START_POLICIES, SYMMETRIES

#: ``--starts``' default per subcommand where it is not this machine's cores (at most
#: :data:`runmad_drake.study.cluster.MAX_DEFAULT_STARTS`): standing's first seed converges
#: in seconds, less than a local cluster takes to start (benchmarks/results/solve_times_n50.md).
DEFAULT_STARTS = {"standing": 1}
#: ``runmad run --symmetry``'s default: the half cycle, accepted from a standing pose and
#: from 16 of 16 random seeds (the whole cycle: none), at half its cost per iteration
#: (benchmarks/results/symmetry_n50_bounded.md, symmetry_n50.md).
CLI_SYMMETRY = "half"

EXIT_USAGE = 2
#: Exit status of a solve that did not converge, or converged to a result that is not an
#: accepted running gait (:func:`runmad_drake.analysis.acceptance.running_verdict`).
EXIT_NOT_ACCEPTED = 1
#: Exit status of a solve stopped by Ctrl-C (after its last iterate is written).
EXIT_INTERRUPTED = 130
#: Whether ``runmad curve`` adds the impulse bands by default (``run`` does). Off: from
#: random guesses curved running with them converged to poor optima (docs/performance.md).
CURVE_BANDS_BY_DEFAULT = False


class UserError(Exception):
    """A mistake in the user's input (reported in one line, exit status 2)."""


class StartFailed(Exception):
    """A solve that starts another did not converge (one line, exit status 1)."""


class _DefaultsFormatter(argparse.HelpFormatter):
    """Every option's help ends with its default, unless it already names one."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "default" in text
            or default in (None, False, "", argparse.SUPPRESS)
            or not action.option_strings
        ):
            return text
        shown = ",".join(str(v) for v in default) if isinstance(default, tuple) else default
        return f"{text} (default {shown})".strip()


class _Parser(argparse.ArgumentParser):
    """argparse with the package's error format: one line ``runmad: error: …`` and exit
    status 2 (no usage block; ``runmad CMD --help`` shows it)."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", _DefaultsFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # noqa: D102 (argparse's hook)
        self.exit(EXIT_USAGE, f"runmad: error: {message} (see: {self.prog} --help)\n")


def band_argument(flag: str):
    """argparse type: ``"LO,HI"`` -> ``(LO, HI)`` [BW] checked by the one band parser
    (:func:`~runmad_drake.transcription.constraints.check_band`: ``0 <= LO <= HI``);
    ``"none"`` -> ``None``."""

    def parse(text: str) -> tuple[float, float] | None:
        from runmad_drake.transcription.constraints import check_band

        if text.strip().lower() == "none":
            return None
        try:
            return check_band(flag, text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{flag} must be two numbers LO,HI [BW] with 0 <= LO <= HI, or 'none'; got {text!r}"
            ) from None

    return parse


def _positive_int(name: str, lo: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"{name} must be >= {lo}, got {v}")
        return v

    return parse


def _float(name: str, lo: float | None = None, allow_inf: bool = False):
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if math.isnan(v) or (math.isinf(v) and not allow_inf):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        if lo is not None and not v > lo:
            raise argparse.ArgumentTypeError(f"{name} must be > {lo}, got {v}")
        return v

    return parse


def _port_argument(text: str) -> int:
    port = _positive_int("--port", 1)(text)
    if port > 65535:
        raise argparse.ArgumentTypeError(f"--port must be at most 65535, got {port}")
    return port


def _existing_file(text: str) -> Path:
    p = Path(text)
    if not p.is_file():
        raise argparse.ArgumentTypeError(f"file not found: {text}")
    return p


def _add_solve_options(p: argparse.ArgumentParser, default_out: str) -> None:
    from runmad_drake.solvers.options import MUMPS_BLAS

    p.add_argument(
        "--seed", type=int, default=None, help="random initial-guess seed (default: per problem)"
    )
    p.add_argument(
        "--solver",
        choices=["ipopt-mumps", "ipopt", "snopt"],
        default="ipopt-mumps",
        help="NLP solver backend (default ipopt-mumps)",
    )
    p.add_argument(
        "--max-iter",
        type=_positive_int("--max-iter", 1),
        default=None,
        help="IPOPT's iteration limit (default: per problem)",
    )
    p.add_argument(
        "--random-attempts",
        type=_positive_int("--random-attempts", 1),
        default=None,
        help="random starts to try, seed after seed, until one converges and is accepted "
        "(default: per problem; standing 8, running 4: the next seed when the first is not "
        "a running gait)",
    )
    p.add_argument(
        "--starts",
        type=_positive_int("--starts", 1),
        default=None,
        help="random starts solved at a time, each on its own core of a Dask cluster "
        "(default: run, curve: this machine's cores, at most 4; standing: 1, its first seed "
        "converges in seconds)",
    )
    p.add_argument(
        "--policy",
        choices=START_POLICIES,
        default="first",
        help="parallel starts: first (keep the first accepted start, stop the others; "
        "default) or best (wait for all, keep the accepted one with the lowest objective)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="solve the parallel starts on this Dask scheduler (e.g. tcp://host:8786; "
        "default: a local cluster)",
    )
    p.add_argument("--out", default=default_out, help=f"output folder (default {default_out})")
    p.add_argument(
        "--quiet", action="store_true", help="print only the end (no stage headers, no progress)"
    )
    p.add_argument("--verbose", action="store_true", help="also print IPOPT's own output")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--no-animation", action="store_true", help="skip animation.html")
    p.add_argument(
        "--mumps-blas",
        choices=list(MUMPS_BLAS),
        default=None,
        help="ipopt-mumps: the BLAS of casadi's MUMPS (default scipy-openblas: OpenBLAS "
        "with this CPU's kernels, 24-46%% less linear-solver time than casadi's own Core 2 "
        "build; casadi: that build, other iterates)",
    )


def _auto_or_pair(text: str, expected: str) -> str | tuple[float, float]:
    """``"auto"`` or two comma-separated numbers; else ``ArgumentTypeError`` saying
    ``f"{expected}, got {text!r}"``."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{expected}, got {text!r}") from None
    return a, b


def _duration_bounds(text: str):
    """argparse type of ``--duration-bounds``: ``"auto"`` or ``"LO,HI"`` [s], 0 < LO <= HI."""
    bounds = _auto_or_pair(text, "--duration-bounds must be auto or LO,HI in s")
    if bounds == "auto":
        return bounds
    lo, hi = bounds
    if not 0 < lo <= hi:
        raise argparse.ArgumentTypeError(f"--duration-bounds must satisfy 0 < LO <= HI, got {text}")
    return (lo, hi)


def _add_node_options(p: argparse.ArgumentParser) -> None:
    """``--nodes`` and ``--coarse-nodes`` of the running commands."""
    p.add_argument(
        "--nodes", type=_positive_int("--nodes", 2), default=50, help="N intervals (default 50)"
    )
    p.add_argument(
        "--coarse-nodes",
        type=_positive_int("--coarse-nodes", 2),
        default=None,
        help="solve at this N first, then warm-start --nodes from it",
    )


def _cycle_argument(text: str) -> str | tuple[float, float]:
    """argparse type of ``--cycle``: ``"auto"`` or ``"T0,T1"`` [s] with ``T0 < T1``."""
    cycle = _auto_or_pair(text, "--cycle must be auto or T0,T1 [s]")
    if cycle == "auto":
        return cycle
    t0, t1 = cycle
    if not (math.isfinite(t0) and math.isfinite(t1) and t0 < t1):
        raise argparse.ArgumentTypeError(f"--cycle needs finite T0 < T1, got {text!r}")
    return t0, t1


def _add_user_data(p: argparse.ArgumentParser) -> None:
    """The options of a user's own tracking data (``runmad_drake.data.user``)."""
    from runmad_drake.constants import BODY_MASS

    p.add_argument(
        "--body-mass",
        type=_float("--body-mass", 0.0),
        default=None,
        metavar="KG",
        help="the participant's mass [kg], for GRFs in N (default: a mass= header line, "
        f"else the model's {BODY_MASS:.2f} kg)",
    )
    p.add_argument(
        "--cycle",
        type=_cycle_argument,
        default=None,
        metavar="auto|T0,T1",
        help="the cycle to cut from longer trials: auto (from a right-foot contact to the "
        "next, found in --track-grf) or T0,T1 [s] (default: each file is one cycle)",
    )
    p.add_argument(
        "--ignore-columns",
        default="",
        metavar="A,B,...",
        help="columns of --track-data / --track-grf to leave out (the model's locked wrist "
        "coordinates are left out anyway)",
    )


def _add_impulse_band(p: argparse.ArgumentParser, on_by_default: bool) -> None:
    from runmad_drake.transcription.constraints import (
        RECOMMENDED_FOOT_IMPULSE_BAND,
        RECOMMENDED_IMPULSE_BAND,
    )

    for flag, band, what in (
        ("--impulse-band", RECOMMENDED_IMPULSE_BAND, "the cycle's mean vertical GRF"),
        (
            "--foot-impulse-band",
            RECOMMENDED_FOOT_IMPULSE_BAND,
            "each foot's mean vertical GRF over the cycle (no hopping on one leg)",
        ),
    ):
        p.add_argument(
            flag,
            type=band_argument(flag),
            # argparse passes a non-string default through unconverted
            default=tuple(band) if on_by_default else None,
            metavar="LO,HI",
            help=f"keep {what} within [LO, HI] body weights; 'none' for the paper's problem "
            f"(default: {','.join(map(str, band)) if on_by_default else 'none'})",
        )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``runmad``."""
    parser = _Parser(
        prog="runmad",
        description="Predict and track human running with the runMaD 3D musculoskeletal "
        "model on Drake.",
        epilog="exit status: 0 converged (running: an accepted gait), 1 not converged or "
        "not an accepted running gait, 2 bad arguments or files, 130 interrupted (Ctrl-C, "
        "SIGTERM, SIGHUP; the last iterate is written)",
    )
    from runmad_drake import __version__

    parser.add_argument("--version", action="version", version=f"runmad {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("standing", help="static standing with minimal effort")
    _add_solve_options(p, "out/standing")

    p = sub.add_parser("run", help="straight running tracking measured data")
    _add_solve_options(p, "out/running")
    _add_node_options(p)
    p.add_argument(
        "--init",
        default="random",
        help="initial guess: random (uniform within the bounds, the paper's robustness "
        "case; seeds tried until one is an accepted gait; default: accepted on every seed "
        "range measured, where the data and standing starts are not, docs/performance.md), "
        "data (the tracked data), standing (solve standing first) or a result .npz",
    )
    p.add_argument(
        "--duration",
        type=_float("--duration", 0.0),
        default=None,
        help="fixed cycle duration [s] (default: free within --duration-bounds)",
    )
    p.add_argument(
        "--duration-bounds",
        type=_duration_bounds,
        default="auto",
        metavar="auto|LO,HI",
        help="bounds of a free cycle duration [s]: auto (the tracked cycle's 75-125 %%: no "
        "two strides in one cycle; default) or LO,HI (the paper's: 0.2,2)",
    )
    _add_impulse_band(p, on_by_default=True)
    p.add_argument(
        "--symmetry",
        choices=SYMMETRIES,
        default=CLI_SYMMETRY,
        help="half: a left-right symmetric cycle, solved as its first half (half the "
        "problem, no one-legged optima); full: the whole cycle, as the paper "
        f"(default {CLI_SYMMETRY}; results are always the whole cycle)",
    )
    p.add_argument(
        "--track-data",
        type=_existing_file,
        action="append",
        default=None,
        help="kinematics .mot/.sto (or our tracking .csv) to track; repeat for several "
        "trials (mean ± SD over their cycles)",
    )
    p.add_argument(
        "--track-grf",
        type=_existing_file,
        action="append",
        default=None,
        help="ground reaction forces .mot (N or BW) to track; repeat for several trials",
    )
    _add_user_data(p)
    p.add_argument(
        "--speed",
        type=_float("--speed", 0.0),
        default=None,
        help="running speed [m/s] (default: the tracked data's, from pelvis_tx)",
    )

    p = sub.add_parser("curve", help="curved running on a circle")
    _add_solve_options(p, "out/curve")
    p.add_argument(
        "--radius",
        type=_float("--radius", 0.0, allow_inf=True),
        required=True,
        help="circle radius [m] (inf = straight)",
    )
    p.add_argument("--speed", type=_float("--speed", 0.0), required=True, help="speed [m/s]")
    p.add_argument("--turn", choices=["left", "right"], default="left", help="(default left)")
    p.add_argument(
        "--mode",
        choices=["predict", "track"],
        default="predict",
        help="predict: track the straight data, heading-relative (the paper's); track: the "
        "measured curved data (default predict)",
    )
    _add_node_options(p)
    p.add_argument(
        "--init",
        default="data",
        help="initial guess: data (the tracked data placed on the circle, default), random, "
        "standing (solve standing first) or a straight or curved result .npz (re-placed on "
        "this circle)",
    )
    p.add_argument(
        "--track-data",
        type=_existing_file,
        action="append",
        default=None,
        help="kinematics .mot/.sto to track (default: the bundled data of --mode)",
    )
    p.add_argument(
        "--track-grf",
        type=_existing_file,
        action="append",
        default=None,
        help="ground reaction forces .mot",
    )
    _add_user_data(p)
    p.add_argument("--no-clearance", action="store_true", help="allow interpenetrating legs")
    _add_impulse_band(p, on_by_default=CURVE_BANDS_BY_DEFAULT)

    p = sub.add_parser("show", help="play a result in meshcat")
    p.add_argument("result", type=_existing_file)
    p.add_argument("--rate", type=_float("--rate", 0.0), default=1.0, help="playback speed")
    p.add_argument(
        "--host",
        default="localhost",
        help="address the viewer listens on (default localhost: this machine only; "
        "0.0.0.0 or a name to share it on purpose)",
    )
    p.add_argument(
        "--port",
        type=_port_argument,
        default=None,
        help="port of the viewer, 1-65535 (default: the first free from 7000)",
    )
    p.add_argument(
        "--loops",
        type=_positive_int("--loops", 1),
        default=None,
        help="stop after this many passes (default: until Ctrl-C)",
    )

    p = sub.add_parser("sweep", help="a study of many solves from a spec file, on Dask")
    p.add_argument("spec", type=_existing_file, help="the study file (.toml)")
    p.add_argument("--out", default=None, help="the study folder (default: the spec's)")
    p.add_argument(
        "--workers",
        type=_positive_int("--workers", 1),
        default=None,
        help="local worker processes, one solve each (default: this machine's cores)",
    )
    p.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="an existing Dask scheduler"
    )
    p.add_argument(
        "--cluster",
        choices=JOBQUEUE_KINDS,
        default=None,
        help="start the workers as batch jobs (dask-jobqueue; settings from the spec's "
        "[cluster] table or Dask's jobqueue config)",
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="list the tasks (and the batch job script) without solving",
    )

    p = sub.add_parser("export", help="write OpenSim files of a result")
    p.add_argument("result", type=_existing_file)
    p.add_argument("--to", required=True, help="output folder")
    p.add_argument(
        "--opensim-id",
        action="store_true",
        help="then run OpenSim's inverse dynamics on the files (needs the [validate] extra) "
        "and compare its pelvis residuals and joint moments with ours (default: off)",
    )

    p = sub.add_parser("plot", help="write the figures of a result")
    p.add_argument("result", type=_existing_file)
    p.add_argument("--to", default=None, help="folder (default: <result folder>/figures)")
    return parser


def output_folder(text: str, flag: str, run: bool = False) -> Path:
    """The folder a command writes to, checked before any work: not empty, not an
    existing file, not below a file, and creatable or writable; with ``run`` (a solve's
    folder, :mod:`runmad_drake.io.folders`) also empty, new or an earlier run's folder.

    Raises:
        UserError: naming ``flag`` and what is wrong with ``text``.
    """
    if not str(text).strip():
        raise UserError(f"{flag} must name a folder, got an empty string")
    path = Path(os.path.abspath(text))  # '.', '..' and 'a/..' become the folders they name
    if run and (path == Path.cwd() or path in Path.cwd().parents or path.parent == path):
        raise UserError(
            f"{flag} is the current folder or above it: {text} (give a folder to create or "
            "an earlier run's, e.g. out/run1)"
        )
    if path.exists() and not path.is_dir():
        raise UserError(f"{flag} names a file, not a folder: {text}")
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise UserError(f"{flag} is below a file, not a folder: {existing} (in {text})")
    import tempfile

    try:  # root passes every permission check: try a file where the folder will go
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as exc:
        raise UserError(
            f"{flag}: cannot write in {existing} (for {text}): {exc.strerror}"
        ) from None
    from runmad_drake.io.folders import unusable_target

    why = unusable_target(path) if run else None
    if why is not None:
        raise UserError(f"{flag}: {why} (choose a new or empty folder, or an earlier run's)")
    return path


# ------------------------------------------------------------------------- commands
def _model_and_dynamics():
    from runmad_drake.dynamics.residual import RunmadDynamics
    from runmad_drake.model import load_runmad

    model = load_runmad()
    return model, RunmadDynamics(model)


def _job(args):
    from runmad_drake.pipeline import NAMED_INITS, JobSettings

    init = getattr(args, "init", "random")
    return JobSettings(
        solver=args.solver,
        init=init if init in NAMED_INITS else "random",
        seed=0 if args.seed is None else args.seed,
        max_iter=args.max_iter,
        progress=_progress(args),
        coarse_nodes=getattr(args, "coarse_nodes", None),
        random_attempts="auto" if args.random_attempts is None else args.random_attempts,
        options=_solver_options(args),
    )


def _solver_options(args) -> dict:
    """SolverOptions fields set on the command line (``--mumps-blas``, ``--verbose``)."""
    options: dict = {} if args.mumps_blas is None else {"mumps_blas": args.mumps_blas}
    if args.verbose:
        options["print_level"] = 5  # IPOPT's own iteration table, on the console
    return options


def _load_result(path: Path, start: bool = False):
    """A result file of this model; with ``start`` (an initial guess) also one of an
    earlier model, with a note."""
    import numpy as np

    from runmad_drake.io.results import Result
    from runmad_drake.model.paths import model_hash

    result = Result.load(path, expected_model_hash=None if start else model_hash())
    if start and result.model_hash != model_hash():
        print(
            f"note: {path} was computed with another version of the model (hash "
            f"{result.model_hash!r}, now {model_hash()!r}): it is only the initial guess"
        )
    bad = ~(np.isfinite(result.x).all(axis=1) & np.isfinite(result.u).all(axis=1))
    if bad.any():
        raise UserError(
            f"{path}: states or controls are not finite (NaN or inf) at {int(bad.sum())} of "
            f"{bad.size} nodes (first: node {int(np.argmax(bad))}); nothing to show or write"
        )
    return result


def _progress(args):
    """The solve's per-iteration callback: the command's reporter (``--quiet``: none)."""
    reporter = getattr(args, "reporter", None)
    return False if args.quiet or reporter is None else reporter


def _finish(result, out: Path, args, model, dyn, tracking=None, compare_with=None) -> int:
    from runmad_drake.pipeline import write_outputs

    target = out
    out = write_outputs(
        result,
        model,
        dyn,
        target,
        figures=not args.no_figures,
        animation=not args.no_animation,
        tracking=tracking,
        compare_with=compare_with,
    )
    s = result.solver
    if getattr(args, "reporter", None) is not None:
        args.reporter.end_stage()
    if not args.quiet:
        from rich.console import Console

        from runmad_drake.viz.progress import summary_table

        console = Console(highlight=False, soft_wrap=True)
        console.print(summary_table(json.loads((out / "summary.json").read_text()), str(out)))
        console.print(f"next: runmad show {out}/result.npz  ·  runmad plot {out}/result.npz")
    start = result.problem.get("random_start")
    if start and len(start["attempts"]) > 1:
        tried = ", ".join(f"{a['seed']}: {a['status']}" for a in start["attempts"])
        kept = [a["seed"] for a in start["attempts"]].index(start["seed"]) + 1
        print(
            f"random start: kept seed {start['seed']}, start {kept} of "
            f"{len(start['attempts'])} ({tried})"
        )
    summary = json.loads((out / "summary.json").read_text())
    beyond = summary["checks"].get("fit_range_excursions_deg", {})
    if beyond and not args.quiet:
        worst = sorted(beyond.items(), key=lambda kv: -kv[1])
        print(
            "note: the muscle moments are extrapolated where the motion leaves the muscle "
            "polynomials' fit range: "
            + ", ".join(f"{k} by {v:.1f}°" for k, v in worst)
            + " (summary.json checks.fit_range_excursions_deg)"
        )
    print(
        f"{result.problem.get('name')}: {s.status} in {s.wall_time:.1f} s, {s.iterations} "
        f"iterations, objective {s.objective:.6g}, max violation {s.constraint_violation:.1e} "
        f"-> {out}/"
    )
    if out != target:
        print(f"not converged: written to {out}/, beside the converged run kept in {target}/")
    elif (out / "previous").is_dir():
        print(f"the run that was in {out}/ is kept in {out}/previous/")
    if s.status == "interrupted":
        print(f"interrupted: the last iterate is written to {out}/ (not a solution)")
        return EXIT_INTERRUPTED
    verdict = summary.get("acceptance")
    if verdict is None or not s.success:  # a static pose, or no converged solution
        return 0 if s.success else EXIT_NOT_ACCEPTED
    if verdict["accepted"]:
        print(f"accepted running gait: every one of {len(verdict['checks'])} checks passed")
        return 0
    print(
        "converged, but not an accepted running gait: "
        + "; ".join(verdict["failures"])
        + " (summary.json 'acceptance')"
    )
    return EXIT_NOT_ACCEPTED


def _solve(args, problem, spec, init):
    """Solve ``problem`` as the command line says: a random start with ``--starts K > 1``
    as K parallel starts on a Dask cluster (:mod:`runmad_drake.study.starts`; ``spec``
    builds the problem on the workers), everything else in this process."""
    from runmad_drake import pipeline
    from runmad_drake.pipeline.settings import random_attempts

    job = _job(args)
    starts = args.starts
    if starts is None:
        from runmad_drake.study.cluster import MAX_DEFAULT_STARTS, default_workers

        starts = DEFAULT_STARTS.get(args.command, default_workers(MAX_DEFAULT_STARTS))
    attempts = random_attempts(problem, job)
    if init is not None or job.init not in pipeline.RANDOM_INITS or min(starts, attempts) < 2:
        return pipeline.solve_problem(problem, job, initial_result=init)[0]
    from runmad_drake.study import cluster
    from runmad_drake.study import starts as parallel

    k = min(starts, attempts)
    quiet = args.quiet

    def report(o: dict) -> None:
        if not quiet:
            verdict = "accepted" if o["accepted"] else o["rejected_because"]
            print(f"start from seed {o['seed']}: {o['status']}, {o['iterations']} it, "
                  f"{o['wall_time_s']:.1f} s: {verdict}", flush=True)  # fmt: skip

    if not quiet:
        where = args.scheduler or f"a local cluster of {k} worker processes"
        print(f"{problem.name}: {attempts} random start(s) from seed {job.seed}, {k} at a time "
              f"({args.policy}) on {where}", flush=True)  # fmt: skip
    with cluster.open_client(workers=k, scheduler=args.scheduler) as client:
        link = cluster.dashboard_address(client)
        if link and not quiet:
            print(f"Dask dashboard: {link}", flush=True)
        result, _ = parallel.solve_parallel_starts(
            client, spec, job, k, attempts, args.policy, on_start_done=report
        )
    return result


def cmd_standing(args) -> int:
    out = output_folder(args.out, "--out", run=True)
    from runmad_drake.problems.standing import DEFAULT_SEED, build_standing
    from runmad_drake.study.starts import ProblemSpec

    if args.seed is None:
        args.seed = DEFAULT_SEED
    model, dyn = _model_and_dynamics()
    problem = build_standing(model, dyn)
    result = _solve(args, problem, ProblemSpec("standing"), None)
    return _finish(result, out, args, model, dyn)


def _tracking_data(args):
    from runmad_drake.data.tracking import load_bundled

    if args.track_data is None and args.track_grf is None:
        return load_bundled("straight")
    from runmad_drake.data.user import load_user_tracking

    ignore = [c.strip() for c in args.ignore_columns.split(",") if c.strip()]
    speed = getattr(args, "speed", None)
    data = load_user_tracking(
        kinematics=args.track_data,
        grf=args.track_grf,
        body_mass=args.body_mass,
        ignore_columns=ignore,
        cycle=args.cycle,
        speed=None if speed is None or not isinstance(speed, float) else (speed, 0.0, 0.0),
    )
    for note in data.metadata.get("notes", []):
        print(f"note: {note}", flush=True)
    if args.track_data is not None and args.track_grf is None:
        print("note: no --track-grf: the ground reaction forces are not tracked", flush=True)
    return data


def _initial_result(args, model, dyn):
    from runmad_drake.pipeline import NAMED_INITS, solve_problem

    if args.init in NAMED_INITS:
        return None
    if args.init == "standing":
        from runmad_drake.pipeline import JobSettings
        from runmad_drake.problems.standing import DEFAULT_SEED, build_standing

        job = JobSettings(  # its own iteration limit; --random-attempts for its multi-start
            solver=args.solver,
            seed=DEFAULT_SEED if args.seed is None else args.seed,
            progress=_progress(args),
            random_attempts="auto" if args.random_attempts is None else args.random_attempts,
            options=_solver_options(args),
        )
        standing, _ = solve_problem(build_standing(model, dyn), job)
        if standing.solver.status == "interrupted":
            raise KeyboardInterrupt  # stopped in the standing solve: nothing to run from
        if not standing.solver.success:
            raise StartFailed(
                f"the standing pose to start from (--init standing) did not converge: "
                f"{standing.solver.status}; give another --seed or --init"
            )
        return standing
    path = Path(args.init)
    if not path.is_file():
        raise UserError(
            f"--init must be one of {', '.join(NAMED_INITS)}, standing or an existing result "
            f"file: {path}"
        )
    return _load_result(path, start=True)


def check_node_counts(args) -> None:
    """``--nodes`` / ``--coarse-nodes`` of ``run`` and ``curve`` as the problems need them
    (``UserError`` naming the option); a study checks its tasks' with it too."""
    if args.coarse_nodes is not None and args.coarse_nodes >= args.nodes:
        raise UserError(
            f"--coarse-nodes must be less than --nodes ({args.nodes}), got {args.coarse_nodes}"
        )
    if getattr(args, "symmetry", "full") == "half":
        for option, n in (("--nodes", args.nodes), ("--coarse-nodes", args.coarse_nodes)):
            if n is not None and n % 2:
                raise UserError(
                    f"{option} must be even with --symmetry half (the half cycle solves "
                    f"N / 2 intervals), got {n}"
                )


def _with_standing_stage(result, init, solved_here: bool):
    """``result`` with the standing solve that started it (``--init standing``,
    ``solved_here``) counted in its iterations and wall time and recorded in
    ``problem["standing_start"]``."""
    import dataclasses

    if not solved_here or init is None:
        return result
    stage = init.solver
    result.solver = dataclasses.replace(
        result.solver,
        iterations=result.solver.iterations + stage.iterations,
        wall_time=result.solver.wall_time + stage.wall_time,
    )
    result.problem["standing_start"] = {
        "status": stage.status, "iterations": stage.iterations, "wall_time_s": stage.wall_time,
    }  # fmt: skip
    return result


def cmd_run(args) -> int:
    out = output_folder(args.out, "--out", run=True)
    check_node_counts(args)
    from runmad_drake.problems.running import (
        RunningSettings,
        build_running,
        recommended_duration_bounds,
    )
    from runmad_drake.study.starts import ProblemSpec

    model, dyn = _model_and_dynamics()
    data = _tracking_data(args)
    if args.speed is None and data.speed is None:
        raise UserError("the tracked data have no pelvis_tx to take the speed from: give --speed")
    settings = RunningSettings(
        n_intervals=args.nodes,
        duration=args.duration,
        duration_bounds=(
            recommended_duration_bounds(data)
            if args.duration_bounds == "auto"
            else args.duration_bounds
        ),
        speed=None if args.speed is None else (args.speed, 0.0),
        vertical_impulse_band=args.impulse_band,
        foot_impulse_band=args.foot_impulse_band,
        track_grf=any(k[0] == "GRF" for k in data.variables),
        symmetry=args.symmetry,
    )
    problem = build_running(model, dyn, data, settings)
    init = _initial_result(args, model, dyn)
    result = _solve(args, problem, ProblemSpec("running", settings, data), init)
    result = _with_standing_stage(result, init, args.init == "standing")
    return _finish(result, out, args, model, dyn, tracking=data)


def cmd_curve(args) -> int:
    out = output_folder(args.out, "--out", run=True)
    check_node_counts(args)
    from runmad_drake.problems.curved import CurvedSettings, build_curved
    from runmad_drake.study.starts import ProblemSpec

    model, dyn = _model_and_dynamics()
    data = None
    if args.track_data is not None or args.track_grf is not None:
        data = _tracking_data(args)
    settings = CurvedSettings(
        mode=args.mode,
        radius=args.radius,
        turn=args.turn,
        speed=(args.speed, 0.0),
        n_intervals=args.nodes,
        clearance=not args.no_clearance,
        vertical_impulse_band=args.impulse_band,
        foot_impulse_band=args.foot_impulse_band,
        track_grf=data is None or any(k[0] == "GRF" for k in data.variables),
    )
    problem = build_curved(model, dyn, data, settings)
    init = _initial_result(args, model, dyn)
    result = _solve(args, problem, ProblemSpec("curved", settings, data), init)
    result = _with_standing_stage(result, init, args.init == "standing")
    from runmad_drake.data.tracking import load_bundled

    # the paper's Fig. S2: the prediction against the measured curved running
    measured = load_bundled("curved")
    return _finish(result, out, args, model, dyn, tracking=problem.data, compare_with=measured)


def cmd_show(args) -> int:
    import numpy as np

    from runmad_drake import layout
    from runmad_drake.analysis.loads import ground_reactions
    from runmad_drake.viz.meshcat_playback import play, start_meshcat

    model, _ = _model_and_dynamics()
    result = _load_result(args.result)
    t, q = result.time, result.x[:, layout.Q]
    grf = ground_reactions(model, result.x).grf_bw
    if result.n_nodes == 1:  # a static pose: shown as a one-second motion, looped
        t, q, grf = np.array([0.0, 1.0]), np.repeat(q, 2, 0), np.repeat(grf, 2, 0)
    try:
        meshcat = start_meshcat(args.host, args.port)
    except RuntimeError as exc:  # Drake's: no free websocket port, or a bad host
        raise UserError(
            f"cannot start the viewer on {args.host}:{args.port or 7000}: {exc}"
        ) from None
    play(model, t, q, meshcat=meshcat, grf=grf, rate=args.rate, max_loops=args.loops)
    return 0


def cmd_export(args) -> int:
    from runmad_drake.pipeline.outputs import export_opensim

    out = output_folder(args.to, "--to")
    model, dyn = _model_and_dynamics()
    result = _load_result(args.result)
    if args.opensim_id:
        from runmad_drake import osim_scripts

        if not osim_scripts.opensim_installed():
            raise UserError(
                "--opensim-id needs OpenSim: pip install 'runmad_drake[validate]' (opensim 4.6)"
            )
    paths = export_opensim(result, model, dyn, out)
    print(f"wrote {len(paths)} files to {args.to}/")
    if args.opensim_id:
        from runmad_drake.analysis.opensim_id import opensim_inverse_dynamics

        try:
            c = opensim_inverse_dynamics(out, result, model)
        except (RuntimeError, subprocess.TimeoutExpired) as exc:
            print(f"runmad: OpenSim's inverse dynamics failed: {exc}", file=sys.stderr)
            return 1
        f, m = c["pelvis_force_percent_bw"], c["pelvis_moment_Nm"]
        print(
            f"OpenSim inverse dynamics -> {c['file']}: pelvis residuals at most "
            f"{f['max']:.2g} % BW and {m['max']:.2g} N·m; joint moments differ from ours by "
            f"at most {c['max_difference_Nm_per_kg']:.2g} N·m/kg (at {c['worst_coordinate']})"
        )
    return 0


def cmd_plot(args) -> int:
    from runmad_drake.analysis.loads import ground_reactions
    from runmad_drake.viz.plots import figures_for_result, save_figure

    out = output_folder(args.to, "--to") if args.to is not None else args.result.parent / "figures"
    model, _ = _model_and_dynamics()
    result = _load_result(args.result)
    out.mkdir(parents=True, exist_ok=True)
    grf = ground_reactions(model, result.x).grf_bw
    figs = figures_for_result(result, muscle_names=model.muscle_names, grf=grf)
    n = 0
    for name, fig in figs.items():
        n += len(save_figure(fig, out / name))
    print(f"wrote {n} files to {out}/")
    return 0


COMMANDS = {
    "standing": cmd_standing,
    "run": cmd_run,
    "curve": cmd_curve,
    "show": cmd_show,
    "export": cmd_export,
    "plot": cmd_plot,
}


def _stop_signals_interrupt() -> dict:
    """SIGTERM and SIGHUP act as Ctrl-C for the whole command (a solve stops at its next
    iteration and its last iterate is written; elsewhere the command ends with 130); a
    signal the caller ignores (``nohup``) stays ignored. Returns the handlers replaced."""
    import signal

    old: dict = {}
    if threading.current_thread() is threading.main_thread():
        for name in ("SIGTERM", "SIGHUP"):
            number = getattr(signal, name, None)
            if number is not None and signal.getsignal(number) is not signal.SIG_IGN:
                old[number] = signal.signal(number, signal.default_int_handler)
    return old


#: Settings fields as the command line names them (errors of the settings' checks are
#: reported in the user's terms).
_FIELD_OPTIONS = {
    "JobSettings.seed": "--seed",
    "JobSettings.max_iter": "--max-iter",
    "JobSettings.coarse_nodes": "--coarse-nodes",
    "n_intervals": "--nodes",
    "speed norm": "--speed",
    "vertical_impulse_band": "--impulse-band",
    "foot_impulse_band": "--foot-impulse-band",
    "duration": "--duration",
    "duration_bounds": "--duration-bounds",
    "symmetry": "--symmetry",
}


def _in_cli_terms(message: str) -> str:
    """``message`` with the settings' field names replaced by their CLI options."""
    import re

    for field_name, option in _FIELD_OPTIONS.items():
        message = re.sub(rf"(?<![\w.-]){re.escape(field_name)}(?![\w-])", option, message)
    return message


def main(argv: list[str] | None = None, more_commands: dict | None = None) -> int:
    """Run one ``runmad`` command line (:data:`COMMANDS` and ``more_commands``: name →
    function of the parsed arguments); returns the exit status."""
    commands = {**COMMANDS, **(more_commands or {})}
    parser = build_parser()
    args = parser.parse_args(argv)
    replaced = _stop_signals_interrupt()
    from runmad_drake.io.results import ResultFileError

    try:
        if args.command in ("standing", "run", "curve"):
            from runmad_drake.viz.progress import RunReporter

            with RunReporter(quiet=args.quiet) as args.reporter:
                return commands[args.command](args)
        return commands[args.command](args)
    except (UserError, ResultFileError, OSError, ValueError, KeyError) as exc:
        if os.environ.get("RUNMAD_DEBUG"):
            raise
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"runmad: error: {_in_cli_terms(str(msg))}", file=sys.stderr)
        for note in getattr(exc, "__notes__", []):
            print(f"runmad: {note}", file=sys.stderr)
        return EXIT_USAGE
    except StartFailed as exc:
        print(f"runmad: {exc}", file=sys.stderr)
        return EXIT_NOT_ACCEPTED
    except KeyboardInterrupt as exc:
        notes = "; ".join(getattr(exc, "__notes__", []))
        print(f"runmad: interrupted{': ' + notes if notes else ''}", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        import signal

        for number, handler in replaced.items():
            signal.signal(number, handler)
