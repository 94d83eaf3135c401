"""Tracking data: mean and variance over trials of one gait cycle.

Units (as in the bundled files): angles rad, translations m (pelvis, global frame),
GRF body weights (BW = ``constants.BODY_WEIGHT`` N), CoP m, GRM BW m, moments N m
(``pelvis_t*_force``: N), speed m/s, duration s. Variances are in unit².

Sample convention: one cycle from right heel strike to the next; sample k of n lies at
normalised time ``phase[k] = k / n`` and time ``phase[k] * duration``; the cycle end
(phase 1) is not stored. After ``resample(N, include_end=True)`` the table has N + 1
samples with ``phase = j / N`` (j = 0..N) and ``includes_end`` is True.

CSV format (``load_tracking_csv``/``TrackingData.to_csv``, optionally gzip-compressed):
header ``type,name,unit,sample_index,mean,var``; one row per variable and sample
(``sample_index`` 0-based, ``var`` the variance over trials); scalars (``speed`` x/y/z,
``traveledSpeed`` x/y/z, ``duration`` with empty name, ``circularSegment`` theta/radius)
are one row with ``sample_index`` 0.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from runmad_drake import constants
from runmad_drake.data.names import GRF_NAMES, TRACKED_ANGLE_NAMES
from runmad_drake.io.atomic import atomic_open

PathLike = str | os.PathLike[str]

#: Bundled data sets: key -> file stem in runmad_drake/data/tracking/.
BUNDLED: dict[str, str] = {"straight": "running_3D", "curved": "curvedRunning_3D"}

#: Variable types whose per-sample rows form a time series.
SERIES_TYPES = ("angle", "translation", "moment", "GRF", "CoP", "GRM")
#: Scalar types (one row, sample_index 0).
SCALAR_TYPES = ("speed", "traveledSpeed", "duration", "circularSegment")

#: Canonical units per type, and accepted alternatives with their factor to canonical.
_UNIT_FACTORS: dict[str, dict[str, float]] = {
    "angle": {"rad": 1.0, "deg": math.pi / 180.0},
    "translation": {"m": 1.0, "mm": 1e-3},
    "GRF": {"BW": 1.0, "N": 1.0 / constants.BODY_WEIGHT},
    "CoP": {"m": 1.0, "mm": 1e-3},
    "GRM": {"BW*m": 1.0, "Nm": 1.0 / constants.BODY_WEIGHT, "N*m": 1.0 / constants.BODY_WEIGHT},
}


@dataclass(frozen=True)
class TrackingVariable:
    """One tracked variable over the cycle.

    Attributes:
        type: ``angle``, ``translation``, ``moment``, ``GRF``, ``CoP``, ``GRM``, ...
        name: DOF name (angles, translations, moments) or ``GRF_x_r`` etc.
        unit: unit string (see module docstring).
        mean: (n_samples,) mean over trials [unit].
        var: (n_samples,) variance over trials [unit²], >= 0.
    """

    type: str
    name: str
    unit: str
    mean: np.ndarray
    var: np.ndarray

    @property
    def sd(self) -> np.ndarray:
        """(n_samples,) standard deviation [unit]."""
        return np.sqrt(self.var)

    @property
    def key(self) -> tuple[str, str]:
        """``(type, name)``."""
        return (self.type, self.name)


@dataclass(frozen=True)
class ScalarValue:
    """A scalar with mean and variance over trials (``unit`` and ``unit²``)."""

    mean: float
    var: float
    unit: str


@dataclass(frozen=True)
class CircularSegment:
    """Curved running: the circle of the pelvis path.

    Attributes:
        radius: curve radius [m].
        theta: angle of the circular segment covered in one cycle [rad].
        radius_var, theta_var: variances over trials [m²], [rad²].
    """

    radius: float
    theta: float
    radius_var: float = 0.0
    theta_var: float = 0.0


@dataclass(frozen=True)
class TrackingSelection:
    """Several variables side by side (columns in the order requested).

    Attributes:
        types, names, units: per column (k each).
        mean: (n_samples, k) [units]; var: (n_samples, k) [units²].
    """

    types: tuple[str, ...]
    names: tuple[str, ...]
    units: tuple[str, ...]
    mean: np.ndarray
    var: np.ndarray

    @property
    def sd(self) -> np.ndarray:
        """(n_samples, k) standard deviations."""
        return np.sqrt(self.var)


@dataclass
class TrackingData:
    """Mean and variance of tracked variables over one gait cycle, plus cycle scalars.

    Attributes:
        variables: ``(type, name) -> TrackingVariable``; all series have n_samples values.
        duration: cycle duration [s] (> 0).
        phase: (n_samples,) normalised time in [0, 1] of each sample.
        includes_end: True if the last sample is the cycle end (phase 1).
        speed: (3,) mean velocity over the cycle [m/s] (x forward, y up, z right), or None.
        speed_var: (3,) its variance [m²/s²], or None.
        traveled_speed: (3,) the file's ``traveledSpeed`` [m/s], or None.
        duration_var: variance of the duration [s²].
        circular_segment: curve radius/theta for curved running, else None.
        cycle_shifts: ``name -> value(phase 1) - value(phase 0)`` for variables that drift
            over a cycle (pelvis_tx/tz: speed·duration; pelvis_rotation on a curve);
            all other variables are periodic (shift 0). Used by :meth:`resample`.
        metadata: free-form dict (source file, toolbox metadata, ...).
    """

    variables: dict[tuple[str, str], TrackingVariable]
    duration: float
    phase: np.ndarray
    includes_end: bool = False
    speed: np.ndarray | None = None
    speed_var: np.ndarray | None = None
    traveled_speed: np.ndarray | None = None
    duration_var: float = 0.0
    circular_segment: CircularSegment | None = None
    cycle_shifts: dict[str, float] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.phase = np.asarray(self.phase, dtype=float)
        n = self.phase.size
        if self.phase.ndim != 1 or n < 2:
            raise ValueError(
                f"phase must have shape (n_samples,) with n >= 2, got {self.phase.shape}"
            )
        if np.any(np.diff(self.phase) <= 0) or self.phase[0] < 0 or self.phase[-1] > 1 + 1e-12:
            raise ValueError("phase must be strictly increasing within [0, 1]")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be a positive number of seconds, got {self.duration}")
        for key, v in self.variables.items():
            if key != v.key:
                raise ValueError(f"variables key {key} does not match variable {v.key}")
            if v.mean.shape != (n,) or v.var.shape != (n,):
                raise ValueError(
                    f"variable {v.type}:{v.name}: mean/var must have shape ({n},), got "
                    f"{v.mean.shape}/{v.var.shape}"
                )
            if not (np.all(np.isfinite(v.mean)) and np.all(np.isfinite(v.var))):
                raise ValueError(f"variable {v.type}:{v.name}: NaN or infinite values")
            if np.any(v.var < 0):
                raise ValueError(f"variable {v.type}:{v.name}: negative variance")
        if self.speed is not None:
            self.speed = np.asarray(self.speed, dtype=float).reshape(3)
        if self.speed_var is not None:
            self.speed_var = np.asarray(self.speed_var, dtype=float).reshape(3)
        if self.traveled_speed is not None:
            self.traveled_speed = np.asarray(self.traveled_speed, dtype=float).reshape(3)

    # ----------------------------------------------------------------- access
    @property
    def n_samples(self) -> int:
        """Number of samples per variable."""
        return int(self.phase.size)

    @property
    def time(self) -> np.ndarray:
        """(n_samples,) sample times [s] = phase · duration."""
        return self.phase * self.duration

    @property
    def types(self) -> list[str]:
        """Variable types present, in first-seen order."""
        return list(dict.fromkeys(t for t, _ in self.variables))

    def names(self, type: str) -> list[str]:
        """Names of the variables of one type, in stored order."""
        return [n for t, n in self.variables if t == type]

    def __contains__(self, key: object) -> bool:
        return key in self.variables

    def __getitem__(self, key: tuple[str, str]) -> TrackingVariable:
        return self.variable(*key)

    def variable(self, type: str, name: str) -> TrackingVariable:
        """The variable ``(type, name)``.

        Raises:
            KeyError: naming the missing variable and the available names of that type.
        """
        try:
            return self.variables[(type, name)]
        except KeyError:
            avail = self.names(type)
            raise KeyError(
                f"tracking data has no {type} variable {name!r}"
                + (f"; available: {', '.join(avail)}" if avail else f"; types: {self.types}")
            ) from None

    def select(self, type: str, names: Sequence[str]) -> TrackingSelection:
        """Stack variables of one type: mean and var of shape (n_samples, len(names))."""
        vs = [self.variable(type, n) for n in names]
        n = self.n_samples
        return TrackingSelection(
            tuple(v.type for v in vs),
            tuple(v.name for v in vs),
            tuple(v.unit for v in vs),
            np.column_stack([v.mean for v in vs]) if vs else np.empty((n, 0)),
            np.column_stack([v.var for v in vs]) if vs else np.empty((n, 0)),
        )

    def angles(self, dof_names: Sequence[str] | None = None) -> TrackingSelection:
        """Joint angles [rad] of the given DOFs (default: the 30 tracked angles,
        i.e. all DOFs except pelvis_tx/ty/tz, in DOF order)."""
        return self.select("angle", TRACKED_ANGLE_NAMES if dof_names is None else dof_names)

    def grf(self, feet: Sequence[str] = ("r", "l")) -> TrackingSelection:
        """Ground reaction forces [BW]: x, y, z of each foot in ``feet`` (default right,
        then left: GRF_x_r, GRF_y_r, GRF_z_r, GRF_x_l, GRF_y_l, GRF_z_l)."""
        for f in feet:
            if f not in ("r", "l"):
                raise ValueError(f"feet must be 'r' and/or 'l', got {f!r}")
        names = [n for f in feet for n in GRF_NAMES if n.endswith("_" + f)]
        return self.select("GRF", names)

    # ----------------------------------------------------------------- resampling
    def cycle_shift(self, type: str, name: str) -> float:
        """value(phase 1) - value(phase 0) of a variable (0 for periodic variables)."""
        if type in ("angle", "translation"):
            return float(self.cycle_shifts.get(name, 0.0))
        return 0.0

    def resample(
        self,
        n_nodes: int,
        include_end: bool = False,
        method: str = "linear",
    ) -> TrackingData:
        """Periodic resampling of the cycle to ``n_nodes`` equally spaced nodes.

        Node j lies at phase j / n_nodes, j = 0..n_nodes-1, plus the end node j = n_nodes
        (phase 1) if ``include_end``. Interpolation is periodic: the cycle wraps from the
        last sample to the first, so node n_nodes equals node 0 (plus the variable's
        :meth:`cycle_shift`, i.e. speed·duration for pelvis_tx/tz). Variances are always
        interpolated linearly (stays >= 0).

        Args:
            n_nodes: number of intervals of the cycle (>= 2).
            include_end: also return the end node (n_nodes + 1 samples).
            method: ``"linear"`` (as the toolbox's resampleData within the data range) or
                ``"spline"`` (periodic cubic spline).

        Returns:
            A new TrackingData with the same scalars.
        """
        if not isinstance(n_nodes, int | np.integer) or n_nodes < 2:
            raise ValueError(f"n_nodes must be an integer >= 2, got {n_nodes!r}")
        if method not in ("linear", "spline"):
            raise ValueError(f"method must be 'linear' or 'spline', got {method!r}")
        base = slice(0, self.n_samples - 1) if self.includes_end else slice(None)
        ph = self.phase[base]
        if ph[0] != 0.0:
            raise ValueError("resample needs a sample at phase 0")
        ph_ext = np.append(ph, 1.0)
        new_phase = np.arange(n_nodes + (1 if include_end else 0)) / n_nodes
        out: dict[tuple[str, str], TrackingVariable] = {}
        for key, v in self.variables.items():
            shift = self.cycle_shift(*key)
            m = v.mean[base] - shift * ph
            m_ext = np.append(m, m[0])
            if method == "linear":
                mean = np.interp(new_phase, ph_ext, m_ext)
            else:
                mean = CubicSpline(ph_ext, m_ext, bc_type="periodic")(new_phase)
            mean = mean + shift * new_phase
            var = np.interp(new_phase, ph_ext, np.append(v.var[base], v.var[0]))
            out[key] = replace(v, mean=mean, var=var)
        return replace(
            self,
            variables=out,
            phase=new_phase,
            includes_end=include_end,
            cycle_shifts=dict(self.cycle_shifts),
            metadata={**self.metadata, "resampled": {"n_nodes": n_nodes, "method": method}},
        )

    # ----------------------------------------------------------------- modification
    def with_min_variance(self, type: str, min_var: float) -> TrackingData:
        """Copy with every variance of ``type`` raised to at least ``min_var`` [unit²].

        Measured variances can be 0 (e.g. GRF of a foot in swing); a floor keeps the
        tracking term (sim - mean)² / var finite.
        """
        if not (min_var >= 0):
            raise ValueError(f"min_var must be >= 0, got {min_var}")
        out = {
            k: (replace(v, var=np.maximum(v.var, min_var)) if v.type == type else v)
            for k, v in self.variables.items()
        }
        return replace(self, variables=out)

    def merged(self, other: TrackingData, *, rtol_duration: float = 0.05) -> TrackingData:
        """Combine with another table (e.g. user kinematics + user GRFs).

        ``other`` is resampled onto this table's phase grid; this table's variables and
        scalars win where both have them; missing scalars are taken from ``other``.

        Raises:
            ValueError: if the durations differ by more than ``rtol_duration`` (relative).
        """
        if abs(other.duration - self.duration) > rtol_duration * self.duration:
            raise ValueError(
                f"cannot merge tracking data: durations differ ({self.duration:.4f} s vs "
                f"{other.duration:.4f} s, tolerance {100 * rtol_duration:g} %)"
            )
        if other.n_samples == self.n_samples and np.allclose(other.phase, self.phase):
            o = other
        else:
            n = self.n_samples - 1 if self.includes_end else self.n_samples
            if not np.allclose(self.phase, np.arange(self.n_samples) / n):
                raise ValueError("merged() needs this table on an equally spaced phase grid")
            o = other.resample(n, include_end=self.includes_end)
        variables = dict(o.variables)
        variables.update(self.variables)
        return replace(
            self,
            variables=variables,
            speed=self.speed if self.speed is not None else o.speed,
            speed_var=self.speed_var if self.speed_var is not None else o.speed_var,
            traveled_speed=(
                self.traveled_speed if self.traveled_speed is not None else o.traveled_speed
            ),
            circular_segment=self.circular_segment or o.circular_segment,
            cycle_shifts={**o.cycle_shifts, **self.cycle_shifts},
            metadata={**o.metadata, **self.metadata},
        )

    # ----------------------------------------------------------------- output
    def to_csv(self, path: PathLike) -> None:
        """Write the table in the CSV format of the bundled files (gzip if ``.gz``).

        Only tables without the end sample can be written (the format stores k/n phases).
        """
        if self.includes_end or not np.allclose(
            self.phase, np.arange(self.n_samples) / self.n_samples
        ):
            raise ValueError("to_csv needs samples at phase k/n (resample with include_end=False)")
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["type", "name", "unit", "sample_index", "mean", "var"])
        for v in self.variables.values():
            for k in range(self.n_samples):
                w.writerow(
                    [v.type, v.name, v.unit, k, repr(float(v.mean[k])), repr(float(v.var[k]))]
                )
        for typ, vec, var in (
            ("speed", self.speed, self.speed_var),
            ("traveledSpeed", self.traveled_speed, None),
        ):
            if vec is not None:
                for i, c in enumerate("xyz"):
                    vv = 0.0 if var is None else float(var[i])
                    w.writerow([typ, c, "m/s", 0, repr(float(vec[i])), repr(vv)])
        w.writerow(
            ["duration", "", "s", 0, repr(float(self.duration)), repr(float(self.duration_var))]
        )
        cs = self.circular_segment
        if cs is not None:
            w.writerow(["circularSegment", "theta", "rad", 0, repr(cs.theta), repr(cs.theta_var)])
            w.writerow(["circularSegment", "radius", "m", 0, repr(cs.radius), repr(cs.radius_var)])
        data = buf.getvalue().encode("utf-8")
        if str(path).endswith(".gz"):
            data = gzip.compress(data, mtime=0)
        with atomic_open(path, "wb") as f:
            f.write(data)


# --------------------------------------------------------------------------- loading
def _open_text(path: Path) -> io.TextIOBase:
    if path.suffix == ".gz":
        return io.TextIOWrapper(gzip.open(path, "rb"), encoding="utf-8", newline="")
    return open(path, encoding="utf-8", newline="")  # noqa: SIM115


def default_cycle_shifts(
    duration: float,
    speed: np.ndarray | None,
    drifting: Mapping[str, np.ndarray] | None = None,
) -> dict[str, float]:
    """Per-cycle drift value(phase 1) - value(phase 0) of the drifting coordinates.

    Straight running (``drifting`` None): pelvis_tx/tz drift by speed·duration [m].
    Curved running: pass ``drifting`` = ``{name: mean samples}`` for pelvis_tx, pelvis_tz
    and pelvis_rotation; each drift is the linear extrapolation of the last two samples
    to phase 1 minus the first sample (the mean velocity of a curve is not the drift).
    """
    shifts: dict[str, float] = {}
    if drifting:
        for name, m in drifting.items():
            if m.size >= 2:
                shifts[name] = float(2 * m[-1] - m[-2] - m[0])
    elif speed is not None:
        shifts["pelvis_tx"] = float(speed[0]) * duration
        shifts["pelvis_tz"] = float(speed[2]) * duration
    return shifts


def load_tracking_csv(
    path: PathLike, *, duration: float | None = None, metadata: Mapping[str, Any] | None = None
) -> TrackingData:
    """Load a mean/variance table in the bundled CSV format (``.csv`` or ``.csv.gz``).

    Units are converted to the canonical ones: angle ``deg`` -> rad, ``mm`` -> m, GRF ``N``
    -> BW (``constants.BODY_WEIGHT``), GRM ``Nm`` -> BW m. A JSON file with the same stem
    next to the CSV is read as metadata if present.

    Args:
        path: the CSV file.
        duration: cycle duration [s], required if the file has no ``duration`` row.
        metadata: extra metadata.

    Raises:
        ValueError: naming the file, line and column of a missing column, bad number, NaN,
            unknown unit, or inconsistent sample indices.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"tracking data file not found: {str(p)!r}")
    series: dict[tuple[str, str], dict[str, Any]] = {}
    scalars: dict[tuple[str, str], ScalarValue] = {}
    with _open_text(p) as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise ValueError(f"{p}: empty file") from None
        header = [h.strip() for h in header]
        need = ["type", "name", "unit", "sample_index", "mean", "var"]
        missing = [c for c in need if c not in header]
        if missing:
            raise ValueError(f"{p}: missing column(s) {missing}; expected header {','.join(need)}")
        col = {c: header.index(c) for c in need}
        for line_no, row in enumerate(reader, start=2):
            if not row or not "".join(row).strip():
                continue
            try:
                typ, name, unit = (row[col[c]].strip() for c in ("type", "name", "unit"))
                k = int(row[col["sample_index"]])
                mean = float(row[col["mean"]])
                var = float(row[col["var"]])
            except (IndexError, ValueError) as exc:
                raise ValueError(f"{p}: line {line_no}: cannot parse row {row!r} ({exc})") from None
            if not (math.isfinite(mean) and math.isfinite(var)):
                raise ValueError(f"{p}: line {line_no}: NaN/inf in {typ}:{name} sample {k}")
            if var < 0:
                raise ValueError(f"{p}: line {line_no}: negative variance in {typ}:{name}")
            if typ in SCALAR_TYPES:
                scalars[(typ, name)] = ScalarValue(mean, var, unit)
                continue
            entry = series.setdefault((typ, name), {"unit": unit, "k": [], "mean": [], "var": []})
            if entry["unit"] != unit:
                raise ValueError(f"{p}: line {line_no}: unit of {typ}:{name} changes to {unit!r}")
            entry["k"].append(k)
            entry["mean"].append(mean)
            entry["var"].append(var)
    if not series:
        raise ValueError(f"{p}: no time-series variables")
    n = None
    variables: dict[tuple[str, str], TrackingVariable] = {}
    for (typ, name), e in series.items():
        ks = np.asarray(e["k"])
        order = np.argsort(ks)
        if not np.array_equal(ks[order], np.arange(ks.size)):
            raise ValueError(f"{p}: {typ}:{name}: sample_index must be 0..n-1 without gaps")
        if n is None:
            n = ks.size
        elif ks.size != n:
            raise ValueError(f"{p}: {typ}:{name} has {ks.size} samples, other variables {n}")
        mean = np.asarray(e["mean"])[order]
        var = np.asarray(e["var"])[order]
        unit = e["unit"]
        factors = _UNIT_FACTORS.get(typ)
        if factors is not None:
            if unit not in factors:
                raise ValueError(
                    f"{p}: {typ}:{name}: unit {unit!r} not supported; use one of {list(factors)}"
                )
            fac = factors[unit]
            mean, var, unit = mean * fac, var * fac**2, next(iter(factors))
        variables[(typ, name)] = TrackingVariable(typ, name, unit, mean, var)
    assert n is not None
    if ("duration", "") in scalars:
        dur = scalars[("duration", "")]
    elif duration is not None:
        dur = ScalarValue(float(duration), 0.0, "s")
    else:
        raise ValueError(f"{p}: no 'duration' row; pass duration= [s]")

    def vec(typ: str) -> tuple[np.ndarray | None, np.ndarray | None]:
        if all((typ, c) in scalars for c in "xyz"):
            return (
                np.array([scalars[(typ, c)].mean for c in "xyz"]),
                np.array([scalars[(typ, c)].var for c in "xyz"]),
            )
        return None, None

    speed, speed_var = vec("speed")
    traveled, _ = vec("traveledSpeed")
    circ = None
    if ("circularSegment", "radius") in scalars and ("circularSegment", "theta") in scalars:
        r, th = scalars[("circularSegment", "radius")], scalars[("circularSegment", "theta")]
        circ = CircularSegment(r.mean, th.mean, r.var, th.var)
    meta: dict[str, Any] = {"source_file": str(p)}
    stem = p.name.removesuffix(".gz").removesuffix(".csv")
    json_path = p.with_name(stem + ".json")
    if json_path.is_file():
        meta["json"] = json.loads(json_path.read_text(encoding="utf-8"))
        n_json = meta["json"].get("n_samples")
        if n_json is not None and int(n_json) != n:
            raise ValueError(f"{json_path}: n_samples={n_json} but the CSV has {n} samples")
    meta.update(metadata or {})
    drifting = None
    if circ is not None:
        drifting = {
            name: variables[(typ, name)].mean
            for typ, name in (
                ("translation", "pelvis_tx"),
                ("translation", "pelvis_tz"),
                ("angle", "pelvis_rotation"),
            )
            if (typ, name) in variables
        }
    return TrackingData(
        variables=variables,
        duration=dur.mean,
        phase=np.arange(n) / n,
        includes_end=False,
        speed=speed,
        speed_var=speed_var,
        traveled_speed=traveled,
        duration_var=dur.var,
        circular_segment=circ,
        cycle_shifts=default_cycle_shifts(dur.mean, speed, drifting),
        metadata=meta,
    )


def bundled_path(which: str) -> Path:
    """Path of a bundled CSV (``which`` = ``"straight"`` or ``"curved"``)."""
    if which not in BUNDLED:
        raise ValueError(f"unknown bundled data set {which!r}; choose one of {list(BUNDLED)}")
    root = Path(str(resources.files("runmad_drake.data") / "tracking"))
    stem = BUNDLED[which]
    for name in (stem + ".csv.gz", stem + ".csv"):
        if (root / name).is_file():
            return root / name
    raise FileNotFoundError(f"bundled tracking data {stem}.csv(.gz) missing in {root}")


def load_bundled(which: str = "straight") -> TrackingData:
    """The bundled measured data (BioMAC-Sim-Toolbox, Apache-2.0, 12 trials each).

    Args:
        which: ``"straight"`` (running_3D: 150 samples, 4.001 m/s, T = 0.77125 s) or
            ``"curved"`` (curvedRunning_3D: 139 samples, left turn, radius 3.73 m).

    Returns:
        TrackingData in canonical units (see module docstring).
    """
    return load_tracking_csv(bundled_path(which), metadata={"bundled": which})


def variables_from_arrays(
    entries: Iterable[tuple[str, str, str, np.ndarray, np.ndarray]],
) -> dict[tuple[str, str], TrackingVariable]:
    """Build the ``variables`` dict from ``(type, name, unit, mean, var)`` tuples."""
    out: dict[tuple[str, str], TrackingVariable] = {}
    for typ, name, unit, mean, var in entries:
        out[(typ, name)] = TrackingVariable(
            typ, name, unit, np.asarray(mean, dtype=float), np.asarray(var, dtype=float)
        )
    return out
