"""Saved solutions: the :class:`Result` object, atomic ``.npz`` save, checked load.

File format (``format_version`` 1): a NumPy ``.npz`` (zip, compressed) with the arrays

* ``time`` (n,) [s], ``x`` (n, 250), ``u`` (n, 102) (layout: ``runmad_drake.layout``:
  x = q (33) | qdot (33) | s (92) | a (92), u = e (92) | m (10); SI units),
* ``history__<key>`` (n_iter,) per-iteration convergence history (e.g. objective, inf_pr),
* ``extra__<key>`` any further arrays (e.g. contact forces),
* ``metadata``: a 0-d string array holding one JSON object with ``format_version``,
  ``duration``, ``speed``, ``periodic``, ``problem`` (settings), ``model_hash``,
  ``package_version``, ``solver`` (status, success, iterations, wall_time,
  constraint_violation, objective, objective_terms, solver) and ``created``.

The file is read with ``allow_pickle=False``; nothing in it is executable.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from runmad_drake import __version__ as _PACKAGE_VERSION
from runmad_drake import layout
from runmad_drake.constants import N_CONTROLS, N_DOF, N_STATES
from runmad_drake.io.atomic import atomic_open

PathLike = str | os.PathLike[str]

#: Version of the result file layout written by :meth:`Result.save`.
FORMAT_VERSION = 1

#: Indices of pelvis_tx and pelvis_tz in q (they drift by speed·T over a periodic cycle).
_DRIFT_Q = (3, 5)


class ResultFileError(ValueError):
    """A result file cannot be used: wrong format version, other model, or corrupt."""


@dataclass
class SolverInfo:
    """Summary of the solve.

    Attributes:
        status: solver status text (e.g. "Solve_Succeeded", "Solved_To_Acceptable_Level").
        success: True if the solver reported success.
        iterations: number of iterations.
        wall_time: wall-clock time of the solve [s].
        constraint_violation: final max. constraint violation (problem units).
        objective: final objective value [-].
        objective_terms: name -> weighted value of each objective term.
        solver: solver name ("ipopt-mumps", "ipopt", "snopt", ...).
    """

    status: str = ""
    success: bool = False
    iterations: int = 0
    wall_time: float = math.nan
    constraint_violation: float = math.nan
    objective: float = math.nan
    objective_terms: dict[str, float] = field(default_factory=dict)
    solver: str = ""


def _jsonable(value: Any, where: str) -> Any:
    """Convert numpy scalars/arrays to plain Python; raise naming ``where`` otherwise."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist(), where)
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"{where}: value of type {type(value).__name__} cannot be stored as JSON")


@dataclass
class Result:
    """A solution trajectory with everything needed to reproduce and judge it.

    Attributes:
        time: (n,) node times [s], strictly increasing, starting at 0.
        x: (n, 250) states per node (q [rad|m], qdot [rad/s|m/s], s [-], a [-]).
        u: (n, 102) controls per node (e [-], m [-]).
        duration: cycle duration T [s] (>= time[-1]); 0 for a static problem.
        speed: prescribed running speed [m/s] (0 for standing).
        problem: problem settings (JSON-serialisable dict).
        model_hash: identifier of the model the solution belongs to.
        solver: :class:`SolverInfo`.
        history: per-iteration convergence history, key -> (n_iter,) array.
        periodic: True if the trajectory is one cycle of a periodic motion (x(T) = x(0)
            except pelvis_tx/tz shifted by the distance run).
        package_version: runmad_drake version that produced it.
        extras: further named arrays saved with the result.
    """

    time: np.ndarray
    x: np.ndarray
    u: np.ndarray
    duration: float
    speed: float = 0.0
    problem: dict[str, Any] = field(default_factory=dict)
    model_hash: str = ""
    solver: SolverInfo = field(default_factory=SolverInfo)
    history: dict[str, np.ndarray] = field(default_factory=dict)
    periodic: bool = True
    package_version: str = _PACKAGE_VERSION
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.time = np.asarray(self.time, dtype=float)
        self.x = np.asarray(self.x, dtype=float)
        self.u = np.asarray(self.u, dtype=float)
        n = self.time.shape[0] if self.time.ndim == 1 else -1
        if n < 1:
            raise ValueError(f"time must have shape (n,) with n >= 1, got {self.time.shape}")
        if n > 1 and np.any(np.diff(self.time) <= 0):
            raise ValueError("time must be strictly increasing")
        if self.x.shape != (n, N_STATES):
            raise ValueError(f"x must have shape ({n}, {N_STATES}), got {self.x.shape}")
        if self.u.shape != (n, N_CONTROLS):
            raise ValueError(f"u must have shape ({n}, {N_CONTROLS}), got {self.u.shape}")
        self.duration = float(self.duration)
        if not (self.duration >= 0 and math.isfinite(self.duration)):
            raise ValueError(f"duration must be a finite number >= 0 s, got {self.duration}")
        if self.time[-1] > self.duration * (1 + 1e-9) + 1e-12:
            raise ValueError(
                f"time[-1] = {self.time[-1]:g} s exceeds duration = {self.duration:g} s"
            )
        self.speed = float(self.speed)
        if isinstance(self.solver, dict):
            self.solver = SolverInfo(**self.solver)
        self.history = {str(k): np.asarray(v, dtype=float) for k, v in self.history.items()}
        for k, v in self.history.items():
            if v.ndim != 1:
                raise ValueError(f"history[{k!r}] must be 1-D (one value per iteration)")
        self.extras = {str(k): np.asarray(v) for k, v in self.extras.items()}
        for k in [*self.history, *self.extras]:
            if not k or "__" in k:
                raise ValueError(f"history/extras key {k!r} must be non-empty without '__'")

    # ------------------------------------------------------------- views (copies not made)
    @property
    def n_nodes(self) -> int:
        """Number of nodes n."""
        return int(self.time.shape[0])

    @property
    def q(self) -> np.ndarray:
        """(n, 33) generalized coordinates [rad | m]."""
        return self.x[:, layout.Q]

    @property
    def qdot(self) -> np.ndarray:
        """(n, 33) generalized velocities [rad/s | m/s]."""
        return self.x[:, layout.QDOT]

    @property
    def s(self) -> np.ndarray:
        """(n, 92) muscle contraction states [-]."""
        return self.x[:, layout.S]

    @property
    def a(self) -> np.ndarray:
        """(n, 92) muscle activations [-]."""
        return self.x[:, layout.A]

    @property
    def e(self) -> np.ndarray:
        """(n, 92) neural excitations [-]."""
        return self.u[:, layout.E]

    @property
    def m(self) -> np.ndarray:
        """(n, 10) arm torque controls [-] (torque = ARM_TORQUE_SCALE · m [N m])."""
        return self.u[:, layout.M]

    @property
    def includes_end(self) -> bool:
        """True if the last node is at t = duration (the +1 node of a periodic problem)."""
        return self.n_nodes > 1 and abs(self.time[-1] - self.duration) <= 1e-9 * max(
            1.0, self.duration
        )

    # ------------------------------------------------------------- save / load
    def metadata(self) -> dict[str, Any]:
        """The JSON metadata stored with the arrays."""
        return {
            "format_version": FORMAT_VERSION,
            "duration": self.duration,
            "speed": self.speed,
            "periodic": bool(self.periodic),
            "n_nodes": self.n_nodes,
            "problem": _jsonable(self.problem, "problem"),
            "model_hash": self.model_hash,
            "package_version": self.package_version,
            "solver": _jsonable(asdict(self.solver), "solver"),
            "history_keys": list(self.history),
            "extras_keys": list(self.extras),
            "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        }

    def save(self, path: PathLike, *, protect_success: bool = True) -> Path:
        """Save as ``.npz`` atomically (temporary file in the same directory + rename).

        If writing fails, an existing file at ``path`` is left unchanged. With
        ``protect_success``, an unsuccessful result (``solver.success`` False) is not
        written over an existing successful result; it goes to ``<stem>.failed.npz`` next
        to it instead.

        Args:
            path: target file; ``.npz`` is appended if missing.
            protect_success: keep a good existing result (see above).

        Returns:
            The path written.
        """
        p = Path(path)
        if p.suffix != ".npz":
            p = p.with_name(p.name + ".npz")
        if protect_success and not self.solver.success and p.is_file():
            try:
                old = _read_metadata(p)
                old_ok = bool(old.get("solver", {}).get("success", False))
            except Exception:
                old_ok = False
            if old_ok:
                p = p.with_name(p.stem + ".failed.npz")
        meta = json.dumps(self.metadata(), allow_nan=True)
        arrays: dict[str, np.ndarray] = {
            "time": self.time,
            "x": self.x,
            "u": self.u,
            "metadata": np.array(meta),
        }
        arrays.update({f"history__{k}": v for k, v in self.history.items()})
        arrays.update({f"extra__{k}": v for k, v in self.extras.items()})
        for k, v in self.extras.items():
            if v.dtype == object:
                raise TypeError(f"extras[{k!r}] has dtype object; only numeric/str arrays")
        with atomic_open(p, "wb") as f:
            np.savez_compressed(f, **arrays)
        return p

    @classmethod
    def load(cls, path: PathLike, expected_model_hash: str | None = None) -> Result:
        """Load a result saved by :meth:`save`.

        Args:
            path: the ``.npz`` file.
            expected_model_hash: if given, the file's model hash must equal it.

        Raises:
            FileNotFoundError: if the file does not exist.
            ResultFileError: not a result file, a different ``format_version`` (naming the
                file's and the supported version), or a different model hash (naming both).
        """
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"result file not found: {str(p)!r}")
        with open(p, "rb") as fh:
            magic = fh.read(4)
        if magic != b"PK\x03\x04":  # every .npz is a zip archive
            raise ResultFileError(f"{p}: not a runmad_drake result file (not an .npz archive)")
        try:
            npz = np.load(p, allow_pickle=False)
        except Exception as exc:
            raise ResultFileError(
                f"{p}: not a runmad_drake result file (unreadable .npz: {exc})"
            ) from None
        with npz:
            if "metadata" not in npz.files:
                raise ResultFileError(f"{p}: not a runmad_drake result file (no metadata entry)")
            try:
                meta = json.loads(str(npz["metadata"][()]))
            except (ValueError, TypeError) as exc:
                raise ResultFileError(f"{p}: metadata is not valid JSON ({exc})") from None
            ver = meta.get("format_version")
            if ver != FORMAT_VERSION:
                age = "newer" if isinstance(ver, int) and ver > FORMAT_VERSION else "older"
                raise ResultFileError(
                    f"{p}: result file format_version {ver!r} ({age}) is not supported; this "
                    f"runmad_drake {_PACKAGE_VERSION} reads format_version {FORMAT_VERSION}"
                )
            mh = meta.get("model_hash", "")
            if expected_model_hash is not None and mh != expected_model_hash:
                raise ResultFileError(
                    f"{p}: result was computed with model hash {mh!r}, but the current model "
                    f"has hash {expected_model_hash!r}; solve it again (it can be the start: "
                    f"--init {p})"
                )
            for key in ("time", "x", "u"):
                if key not in npz.files:
                    raise ResultFileError(f"{p}: missing array {key!r}")
            history = {
                k[len("history__") :]: npz[k] for k in npz.files if k.startswith("history__")
            }
            extras = {k[len("extra__") :]: npz[k] for k in npz.files if k.startswith("extra__")}
            try:
                return cls(
                    time=npz["time"],
                    x=npz["x"],
                    u=npz["u"],
                    duration=meta["duration"],
                    speed=meta.get("speed", 0.0),
                    problem=meta.get("problem", {}),
                    model_hash=mh,
                    solver=SolverInfo(**meta.get("solver", {})),
                    history=history,
                    periodic=meta.get("periodic", True),
                    package_version=meta.get("package_version", ""),
                    extras=extras,
                )
            except (ValueError, TypeError, KeyError) as exc:
                raise ResultFileError(f"{p}: inconsistent result file: {exc}") from None

    # ------------------------------------------------------------- resampling
    def resample(self, n_nodes: int, include_end: bool | None = None) -> Result:
        """Linear interpolation onto an equally spaced grid (e.g. an initial guess for a
        problem with another N); same convention as ``TrackingData.resample``.

        New node k lies at t = k · duration / n_nodes, k = 0..n_nodes-1, plus the end node
        t = duration if ``include_end`` (default: if this result has its end node), so an
        N-interval periodic problem with N + 1 nodes uses ``resample(N)``. For a periodic
        result without the end node, the interval after the last node wraps to the first
        node (pelvis_tx/tz continued with their last velocity). Solver info and history are
        kept; ``problem["resampled_from"]`` records the original number of nodes.
        """
        if not isinstance(n_nodes, int | np.integer) or n_nodes < 2:
            raise ValueError(f"n_nodes must be an integer >= 2, got {n_nodes!r}")
        if self.n_nodes < 2 or self.duration <= 0:
            raise ValueError("resample needs a result with >= 2 nodes and duration > 0")
        if include_end is None:
            include_end = self.includes_end
        t, x, u = self.time, self.x, self.u
        new_t = np.arange(n_nodes + (1 if include_end else 0)) * (self.duration / n_nodes)
        if not self.includes_end:
            if not self.periodic:
                raise ValueError(
                    "resample of a non-periodic result needs its end node (time[-1] = duration)"
                )
            x_end = x[0].copy()
            drift = list(_DRIFT_Q)
            rate = (x[-1, drift] - x[-2, drift]) / (t[-1] - t[-2])
            x_end[drift] = x[-1, drift] + rate * (self.duration - t[-1])
            t = np.append(t, self.duration)
            x = np.vstack([x, x_end])
            u = np.vstack([u, u[0]])
        if t[0] > 0:
            raise ValueError("resample needs time[0] = 0")
        xi = _interp_rows(new_t, t, x)
        ui = _interp_rows(new_t, t, u)
        return replace(
            self,
            time=new_t,
            x=xi,
            u=ui,
            problem={**self.problem, "resampled_from": self.n_nodes},
            history=dict(self.history),
            extras={},
        )


def _interp_rows(new_t: np.ndarray, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Row-wise linear interpolation of y (n, k) from t (n,) to new_t (m,) (clamped)."""
    idx = np.clip(np.searchsorted(t, new_t, side="right") - 1, 0, t.size - 2)
    w = np.clip((new_t - t[idx]) / (t[idx + 1] - t[idx]), 0.0, 1.0)[:, None]
    return (1 - w) * y[idx] + w * y[idx + 1]


def _read_metadata(path: Path) -> dict[str, Any]:
    with np.load(path, allow_pickle=False) as npz:
        return json.loads(str(npz["metadata"][()]))


def load_result(path: PathLike, expected_model_hash: str | None = None) -> Result:
    """Same as :meth:`Result.load`."""
    return Result.load(path, expected_model_hash)


assert N_DOF == layout.Q.stop - layout.Q.start
