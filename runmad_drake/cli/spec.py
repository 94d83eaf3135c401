"""A study file (TOML): one command of ``runmad``, its options, a grid and warm-start
chains; each grid point is one task, i.e. one ``runmad <command>`` with its own output
folder.

Format (``examples/any_circle.toml``)::

    [study]
    command = "curve"           # run | curve | standing
    out = "any_circle"          # the study folder, relative to this file (default: its stem)

    [options]                   # every task: options of `runmad <command>`, without "--"
    nodes = 25
    speed = 2.733
    max-iter = 1500

    [grid]                      # one task per combination of these lists
    radius = ["inf", 20, 10, 5, 3]

    [chain]                     # optional: warm starts along one axis of the grid
    along = "radius"            # each radius starts from the previous radius' result ...
    first = "straight"          # ... the first from the task [tasks.straight] (or a .npz)

    [tasks.straight]            # optional extra tasks (here: the chain's first start)
    command = "run"
    options = { nodes = 25, speed = 2.733, max-iter = 1500 }

    [cluster]                   # optional: `runmad sweep --cluster slurm` (dask-jobqueue)
    queue = "normal"
    cores = 4
    memory = "16GB"
    walltime = "04:00:00"
    jobs = 2

A list in ``[grid]`` may name any option (``speed``, ``radius``, ``seed``, ``nodes``,
``track-data`` for participants, ...); ``true``/``false`` set a flag or leave it out. A
task's id (its folder name) is made of its grid values, e.g. ``radius=10``; its digest
hashes its command line and the digest of the task it starts from, so a changed spec
re-runs what changed and everything that starts from it. Every command line is checked by
``runmad``'s own parser when the spec is read: a bad value is reported before any solve.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from runmad_drake.study.cluster import JobQueueSettings

#: The commands a study runs.
COMMANDS = ("run", "curve", "standing")
#: Options the study sets itself (a task's folder, its start in a chain, one start at a
#: time inside a task: the study's workers are the parallelism).
RESERVED = ("out", "starts", "scheduler")
#: Options naming files: relative paths are relative to the study file.
PATH_OPTIONS = ("init", "track-data", "track-grf")
#: ``--init`` values that are not files.
NAMED_STARTS = ("data", "random", "standing")
#: Tables of a spec file.
TABLES = ("study", "options", "grid", "chain", "tasks", "cluster")


class SpecError(ValueError):
    """A study file that cannot run: the message names the file, the table and the key."""


@dataclass
class Task:
    """One solve of a study.

    Attributes:
        id: its folder name in the study folder.
        command: ``run``, ``curve`` or ``standing``.
        options: option name (without ``--``) → value.
        params: the grid values of this task (the study table's columns).
        after: id of the task whose result starts this one (a chain), or None.
        digest: hash of the command line and of ``after``'s digest.
    """

    id: str
    command: str
    options: dict[str, Any]
    params: dict[str, Any] = field(default_factory=dict)
    after: str | None = None
    digest: str = ""

    def argv(self, folder: Path, start: Path | None = None) -> list[str]:
        """The ``runmad`` command line of this task writing ``folder`` (``start``: the
        chain's start result, as ``--init``)."""
        out = [self.command]
        for name, value in self.options.items():
            out.extend(_option(name, value))
        if start is not None:
            out += ["--init", str(start)]
        return out + ["--out", str(folder), "--starts", "1"]


@dataclass
class Study:
    """A parsed study file: its folder, tasks in an order that puts every chain's start
    before the tasks it starts, and the batch-job settings."""

    path: Path
    out: Path
    tasks: list[Task]
    cluster: JobQueueSettings | None
    grid: dict[str, list[Any]]

    def task(self, task_id: str) -> Task:
        """The task called ``task_id``."""
        return next(t for t in self.tasks if t.id == task_id)


def _option(name: str, value: Any) -> list[str]:
    flag = "--" + name
    if value is True:
        return [flag]
    if value is False or value is None:
        return []
    if isinstance(value, list):  # a repeatable option (e.g. track-data of several trials)
        return [a for v in value for a in (flag, _text(v))]
    return [flag, _text(value)]


def _text(value: Any) -> str:
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    return str(value)


def _label(value: Any) -> str:
    text = Path(value).stem if isinstance(value, str) and ("/" in value or "." in value) else value
    return _text(text).replace("/", "_").replace(" ", "_")


def _resolve_paths(options: dict[str, Any], base: Path) -> dict[str, Any]:
    """``options`` with the file options (:data:`PATH_OPTIONS`) relative to ``base``."""

    def one(v):
        if not isinstance(v, str) or v in NAMED_STARTS or Path(v).is_absolute():
            return v
        return str((base / v).resolve())

    out = dict(options)
    for key in PATH_OPTIONS:
        if key in out:
            out[key] = [one(v) for v in out[key]] if isinstance(out[key], list) else one(out[key])
    return out


def _check_argv(parser, where: str, argv: list[str]) -> None:
    """Parse ``argv`` with ``runmad``'s ``parser``; :class:`SpecError` with its message."""
    from runmad_drake.cli.commands import UserError, check_node_counts

    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            args = parser.parse_args(argv)
        if args.command in ("run", "curve"):
            check_node_counts(args)  # the checks of the command line before any work
    except UserError as exc:
        raise SpecError(f"{where}: {exc}") from None
    except SystemExit:
        message = err.getvalue().strip().splitlines()[-1] if err.getvalue().strip() else ""
        message = re.sub(r"^runmad( \w+)?: error: (argument [^:]+: )?", "", message)
        raise SpecError(f"{where}: {message}") from None


def _digest(parser, command_line: list[str], after: str | None) -> str:
    """The task's identity: every option as ``runmad``'s ``parser`` resolves it, so that a
    task run with another default (``runmad run``'s start, say) runs again; and its start's."""
    resolved = sorted(vars(parser.parse_args(command_line)).items())
    return hashlib.sha256(json.dumps([resolved, after], default=str).encode()).hexdigest()[:16]


def load_study(path: str | Path, out: str | Path | None = None) -> Study:
    """Read and check a study file.

    Args:
        path: the ``.toml`` file.
        out: the study folder instead of the file's ``[study] out``.

    Raises:
        SpecError: naming the file, the table and the key, for anything that cannot run.
    """
    path = Path(path).resolve()  # the same study whatever the current folder
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise SpecError(f"{path}: cannot read the study file: {exc}") from None
    where = str(path)
    unknown = sorted(set(doc) - set(TABLES))
    if unknown:
        raise SpecError(f"{where}: unknown table(s) {unknown}; expected {list(TABLES)}")
    for table in TABLES:
        if table in doc and not isinstance(doc[table], dict):
            raise SpecError(f"{where}: {table} must be a table ([{table}]), got {doc[table]!r}")
    for table, allowed in (("study", ("command", "out")), ("chain", ("along", "first"))):
        extra_keys = sorted(set(doc.get(table, {})) - set(allowed))
        if extra_keys:
            raise SpecError(f"{where}: [{table}] has unknown keys {extra_keys}; "
                            f"expected {list(allowed)}")  # fmt: skip
    head = doc.get("study", {})
    command = head.get("command")
    if command not in COMMANDS:
        raise SpecError(f"{where}: [study] command must be one of {COMMANDS}, got {command!r}")
    folder = Path(out) if out is not None else path.parent / str(head.get("out", path.stem))
    folder = folder.resolve()
    options = _resolve_paths(dict(doc.get("options", {})), path.parent)
    grid = {k: v if isinstance(v, list) else [v] for k, v in doc.get("grid", {}).items()}
    grid = {k: [_resolve_paths({k: v}, path.parent)[k] for v in vs] for k, vs in grid.items()}
    for table, keys in (("options", options), ("grid", grid)):
        bad = sorted(set(keys) & set(RESERVED))
        if bad:
            raise SpecError(f"{where}: [{table}] must not set {bad}: the study sets them")
    empty = [k for k, v in grid.items() if not v]
    if empty:
        raise SpecError(f"{where}: [grid] {empty[0]} is an empty list")
    chain = doc.get("chain")
    along = None if chain is None else chain.get("along")
    if chain is not None and along not in grid:
        raise SpecError(f"{where}: [chain] along must name a [grid] key, got {along!r}")
    extra: list[Task] = []
    for name, t in doc.get("tasks", {}).items():
        if not isinstance(t, dict) or sorted(set(t) - {"command", "options"}):
            raise SpecError(f"{where}: [tasks.{name}] must be a table of command and options")
        if t.get("command") not in COMMANDS:
            raise SpecError(f"{where}: [tasks.{name}] command must be one of {COMMANDS}")
        task_options = _resolve_paths(dict(t.get("options", {})), path.parent)
        extra.append(Task(name, t["command"], task_options, {"task": name}))
    first = None if chain is None else chain.get("first")
    if (
        first is not None
        and first not in {t.id for t in extra}
        and not Path(path.parent / str(first)).is_file()
    ):
        raise SpecError(
            f"{where}: [chain] first must name a [tasks.*] table or an existing result file, "
            f"got {first!r}"
        )
    tasks = list(extra)
    keys = list(grid)
    others = [k for k in keys if k != along]
    for combo in itertools.product(*(grid[k] for k in others)):
        fixed = dict(zip(others, combo, strict=True))
        previous = first if first in {t.id for t in extra} else None
        start_file = None if first is None or previous else str((path.parent / first).resolve())
        for value in grid[along] if along else [None]:
            params = dict(fixed) if along is None else {**fixed, along: value}
            params = {k: params[k] for k in keys}
            label = ",".join(f"{k}={_label(v)}" for k, v in params.items()) or "task"
            task_options = {**options, **params}
            if start_file is not None and previous is None:
                task_options["init"] = start_file
            tasks.append(Task(label, command, task_options, params, after=previous))
            if along is not None:
                previous = label
    ids = [t.id for t in tasks]
    if len(set(ids)) != len(ids):
        raise SpecError(f"{where}: two tasks have the same id; give the grid distinct values")
    by_id = {t.id: t for t in tasks}
    from runmad_drake.cli.commands import build_parser

    parser = build_parser()  # one for every task: building it takes about 10 ms
    for t in tasks:  # in order: a chain's start comes before the tasks it starts
        line = t.argv(folder / t.id, None if t.after is None else folder / t.after / "result.npz")
        _check_argv(parser, f"{where}: task {t.id}", line)
        # the digest leaves out where the study is: a moved study is the same study
        same = t.argv(Path("<folder>"), None if t.after is None else Path("<start>"))
        t.digest = _digest(parser, same, None if t.after is None else by_id[t.after].digest)
    cluster = None
    if "cluster" in doc:
        known = set(JobQueueSettings.__dataclass_fields__)
        unknown_keys = sorted(set(doc["cluster"]) - known)
        if unknown_keys:
            raise SpecError(f"{where}: [cluster] has unknown keys {unknown_keys}; expected "
                            f"{sorted(known)}")  # fmt: skip
        try:
            cluster = JobQueueSettings(**doc["cluster"])
            cluster.validate()
        except ValueError as exc:
            raise SpecError(f"{where}: [cluster] {exc}") from None
    return Study(path, folder, tasks, cluster, grid)
