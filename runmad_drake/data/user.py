"""Loaders for the user's own tracking data (OpenSim ``.mot``/``.sto`` files).

Two kinds of file, both OpenSim Storage files (header ending in ``endheader``, then a
``time`` column and one column per variable):

Kinematics (:func:`load_kinematics`)
    Column labels are runMaD coordinate names (:data:`~runmad_drake.data.names.DOF_NAMES`;
    the OpenSim 4 state path ``/jointset/<joint>/<name>/value`` is accepted too).
    Rotations are in degrees if the header says ``inDegrees=yes``, else rad; pelvis
    translations always in m.

GRFs (:func:`load_grf`)
    Per foot ``s`` (``r``/``l``) and component ``c`` (``x``/``y``/``z``, ground frame:
    x forward, y up, z right) one of these label styles:

    * force: ``ground_force_s_vc`` | ``s_ground_force_vc`` | ``GRF_c_s``
    * point (CoP, m, optional): ``ground_force_s_pc`` | ``s_ground_force_pc`` | ``CoP_c_s``
    * torque (optional): ``ground_torque_s_c`` | ``s_ground_torque_c`` | ``GRM_c_s``

    All six force columns are required. Units N (torque N m) or BW (torque BW m): the
    ``units`` argument wins; else a header line ``units=N|BW`` (also ``unit=``), or
    OpenSim's "Units are S.I. units" line (= N); else inferred: a peak vertical force above
    10 means N. N are converted with ``constants.BODY_WEIGHT``.

Single trial or mean/variance table
    A plain column is a single trial: its variance is the documented default SD squared
    (:data:`DEFAULT_SD`: 2° for angles, 1 cm for translations, 0.05 BW for GRFs, 1 cm for
    CoP, 0.005 BW m for GRM). A mean/variance table has for each variable ``<label>_mean``
    and either ``<label>_var`` (variance, unit²) or ``<label>_sd`` (SD, unit), in the
    file's units (degrees/deg² if inDegrees=yes; N/N² or BW/BW² for GRFs). Mixing is
    allowed. Our CSV format is loaded by :func:`~runmad_drake.data.tracking.load_tracking_csv`.

Time normalisation
    The file is one gait cycle from ``time[0]``. With ``cycle_end_included=True``
    (default) the last row is the start of the next cycle (duration = time[-1] - time[0]);
    otherwise the cycle ends one mean time step after the last row. The result is resampled
    to ``n_samples`` equally spaced samples (phase k/n, end not stored), periodically.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from runmad_drake import constants
from runmad_drake.data.names import DOF_NAMES, TRANSLATION_DOFS
from runmad_drake.data.tracking import (
    TrackingData,
    TrackingVariable,
    default_cycle_shifts,
    load_tracking_csv,
)
from runmad_drake.io.opensim_files import OpenSimTable, read_opensim_table

PathLike = str | os.PathLike[str]


def locked_coordinates() -> list[str]:
    """Coordinates of the runMaD ``.osim`` that the model locks (the wrists): an OpenSim
    inverse-kinematics file of the model has their columns, and they are not tracked."""
    from runmad_drake.model.runmad import load_sidecar

    return list(load_sidecar().get("locked_coordinates", []))


#: Default standard deviations for single trials, per type, in canonical units.
DEFAULT_SD: dict[str, float] = {
    "angle": math.radians(2.0),  # rad
    "translation": 0.01,  # m
    "GRF": 0.05,  # BW
    "CoP": 0.01,  # m
    "GRM": 0.005,  # BW m
}

#: Fewest samples of one cycle a file must have (5 % of the cycle per sample at most).
MIN_SAMPLES = 20
#: Plausible running speeds [m/s]: a speed outside says the time column's unit is off.
SPEED_RANGE = (0.5, 10.0)
#: A cycle's mean vertical GRF outside this [BW] gets a note (mass, units, not one cycle).
MEAN_VERTICAL_GRF_RANGE = (0.9, 1.1)

#: Coordinates whose value drifts over a cycle (not periodic) by default.
DEFAULT_DRIFTING: tuple[str, ...] = ("pelvis_tx", "pelvis_tz")

_SUFFIXES = ("_mean", "_var", "_sd")
_STATE_PATH = re.compile(r"^/jointset/[^/]+/([^/]+)/value$")

# (type, name) for our canonical GRF/CoP/GRM names, by accepted label
_GRF_LABELS: dict[str, tuple[str, str]] = {}
for _s in ("r", "l"):
    for _c in "xyz":
        for _lab in (f"ground_force_{_s}_v{_c}", f"{_s}_ground_force_v{_c}", f"GRF_{_c}_{_s}"):
            _GRF_LABELS[_lab] = ("GRF", f"GRF_{_c}_{_s}")
        for _lab in (f"ground_force_{_s}_p{_c}", f"{_s}_ground_force_p{_c}", f"CoP_{_c}_{_s}"):
            _GRF_LABELS[_lab] = ("CoP", f"CoP_{_c}_{_s}")
        for _lab in (f"ground_torque_{_s}_{_c}", f"{_s}_ground_torque_{_c}", f"GRM_{_c}_{_s}"):
            _GRF_LABELS[_lab] = ("GRM", f"GRM_{_c}_{_s}")


def _split_suffix(label: str) -> tuple[str, str]:
    for suf in _SUFFIXES:
        if label.endswith(suf):
            return label[: -len(suf)], suf[1:]
    return label, "value"


def _check_table(table: OpenSimTable) -> np.ndarray:
    """Validate time and values; return the time column."""
    if table.time_label is None:
        raise ValueError(f"{table.path}: no 'time' column (first columns: {table.labels[:5]})")
    bad = ~np.isfinite(table.data)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise ValueError(
            f"{table.path}: NaN or infinite value in column {table.labels[c]!r}, data row "
            f"{r + 1} (of {table.data.shape[0]})"
        )
    t = table.time
    if t.size < MIN_SAMPLES:
        raise ValueError(
            f"{table.path}: {t.size} data rows; one cycle needs at least {MIN_SAMPLES} samples"
        )
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0))
        raise ValueError(
            f"{table.path}: time is not strictly increasing at data row {i + 2} "
            f"(time {t[i + 1]:g} after {t[i]:g})"
        )
    return t


def _read_cycle(
    path: PathLike, cycle: tuple[float, float] | None, cycle_end_included: bool
) -> tuple[OpenSimTable, bool]:
    """The table of ``path``, cut to ``cycle`` (then its last row is the next cycle's
    start) when given."""
    table = read_opensim_table(path)
    if cycle is None:
        return table, cycle_end_included
    _check_table(table)  # the whole trial's time and values, before cutting
    return table.window(float(cycle[0]), float(cycle[1])), True


def _collect(
    table: OpenSimTable,
    classify: Callable[[str], tuple[str, str] | None],
    scale: Callable[[str, str], float],
    unit_of: Callable[[str], str],
    sd: dict[str, float],
    ignore_unknown: bool,
    expected: str,
    ignore: Sequence[str] = (),
    notes: list[str] | None = None,
) -> dict[tuple[str, str], TrackingVariable]:
    """Columns -> raw variables (per row), with unit conversion and default SD. Columns in
    ``ignore`` and the model's locked coordinates (:func:`locked_coordinates`, with a note)
    are dropped; all other unknown columns are named in one error."""
    parts: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    locked = set(locked_coordinates())
    unknown, dropped = [], []
    for lab in table.labels:
        if lab == table.time_label or lab in ignore:
            continue
        base, role = _split_suffix(lab)
        key = classify(base)
        if key is None:
            key = classify(lab)
            role = "value"
        if key is None:
            name = _STATE_PATH.match(base)
            if (name.group(1) if name else base) in locked:
                dropped.append(lab)
            elif not ignore_unknown:
                unknown.append(lab)
            continue
        roles = parts.setdefault(key, {})
        if role in roles:
            raise ValueError(f"{table.path}: more than one column for {key[1]} ({role})")
        roles[role] = table.column(lab)
    if unknown:
        listed = ", ".join(repr(u) for u in unknown)
        raise ValueError(
            f"{table.path}: unknown column{'s' if len(unknown) > 1 else ''} {listed}; expected "
            f"{expected}; to leave them out: --ignore-columns {','.join(unknown)}"
        )
    if dropped and notes is not None:
        notes.append(
            f"{table.path}: ignored the columns of coordinates locked in the model: "
            + ", ".join(dropped)
        )
    out: dict[tuple[str, str], TrackingVariable] = {}
    for (typ, name), roles in parts.items():
        fac = scale(typ, name)
        if "value" in roles:
            if len(roles) > 1:
                raise ValueError(
                    f"{table.path}: {name} has both a single-trial column and _mean/_var/_sd"
                )
            mean = roles["value"] * fac
            var = np.full_like(mean, sd[typ] ** 2)
        else:
            if "mean" not in roles:
                raise ValueError(f"{table.path}: column {name}_mean missing (have _var/_sd)")
            if ("var" in roles) == ("sd" in roles):
                raise ValueError(
                    f"{table.path}: {name}_mean needs exactly one of {name}_var or {name}_sd"
                )
            mean = roles["mean"] * fac
            if "var" in roles:
                if np.any(roles["var"] < 0):
                    raise ValueError(f"{table.path}: negative values in column {name}_var")
                var = roles["var"] * fac**2
            else:
                if np.any(roles["sd"] < 0):
                    raise ValueError(f"{table.path}: negative values in column {name}_sd")
                var = (roles["sd"] * fac) ** 2
        out[(typ, name)] = TrackingVariable(typ, name, unit_of(typ), mean, var)
    return out


def _normalise(
    path: str,
    t: np.ndarray,
    variables: dict[tuple[str, str], TrackingVariable],
    *,
    n_samples: int | None,
    cycle_end_included: bool,
    drifting: Sequence[str],
    speed: Sequence[float] | None,
    kind: str,
) -> TrackingData:
    t0 = t[0]
    if cycle_end_included:
        duration = float(t[-1] - t0)
    else:
        duration = float(t[-1] - t0 + np.mean(np.diff(t)))
    phase = (t - t0) / duration
    if cycle_end_included:
        phase[-1] = 1.0
    n_out = n_samples if n_samples is not None else t.size - (1 if cycle_end_included else 0)
    if not isinstance(n_out, int | np.integer) or n_out < 2:
        raise ValueError(f"n_samples must be an integer >= 2, got {n_out!r}")
    shifts: dict[str, float] = {}
    for (typ, name), v in variables.items():
        if name in drifting and typ in ("angle", "translation"):
            if cycle_end_included:
                shifts[name] = float(v.mean[-1] - v.mean[0])
            else:
                shifts.update(default_cycle_shifts(duration, None, {name: v.mean}))
    spd = None
    if speed is not None:
        spd = np.asarray(speed, dtype=float).reshape(3)
    elif "pelvis_tx" in shifts:
        vy = 0.0
        ty = variables.get(("translation", "pelvis_ty"))
        if ty is not None and cycle_end_included:
            vy = float(ty.mean[-1] - ty.mean[0]) / duration
        vz = shifts.get("pelvis_tz", 0.0) / duration
        spd = np.array([shifts["pelvis_tx"] / duration, vy, vz])
    # linear interpolation in normalised time; the interval after the last row wraps to the
    # first row (plus the drift) when the end row is not in the file
    new_phase = np.arange(n_out) / n_out
    out: dict[tuple[str, str], TrackingVariable] = {}
    for key, v in variables.items():
        if cycle_end_included:
            ph, m, var = phase, v.mean, v.var
        else:
            shift = shifts.get(key[1], 0.0) if key[0] in ("angle", "translation") else 0.0
            ph = np.append(phase, 1.0)
            m = np.append(v.mean, v.mean[0] + shift)
            var = np.append(v.var, v.var[0])
        out[key] = TrackingVariable(
            v.type, v.name, v.unit, np.interp(new_phase, ph, m), np.interp(new_phase, ph, var)
        )
    return TrackingData(
        variables=out,
        duration=duration,
        phase=new_phase,
        includes_end=False,
        speed=spd,
        cycle_shifts=shifts,
        metadata={"source_file": path, "kind": kind, "n_rows": int(t.size)},
    )


def load_kinematics(
    path: PathLike,
    *,
    n_samples: int | None = None,
    cycle_end_included: bool = True,
    in_degrees: bool | None = None,
    angle_sd: float = DEFAULT_SD["angle"],
    translation_sd: float = DEFAULT_SD["translation"],
    drifting: Sequence[str] = DEFAULT_DRIFTING,
    speed: Sequence[float] | None = None,
    ignore_columns: Sequence[str] = (),
    cycle: tuple[float, float] | None = None,
) -> TrackingData:
    """Load joint kinematics (single trial or mean/variance table) from a ``.mot``/``.sto``.

    Args:
        path: the file (format: module docstring).
        n_samples: samples per cycle of the result (default: number of rows, minus the
            end row if ``cycle_end_included``).
        cycle_end_included: the last row is the next cycle's start (heel strike).
        in_degrees: only used if the header has no ``inDegrees`` entry (then required).
        angle_sd: SD for single-trial angles [rad] (default 2°).
        translation_sd: SD for single-trial pelvis translations [m] (default 0.01).
        drifting: coordinates that are not periodic (default pelvis_tx, pelvis_tz; add
            pelvis_rotation for curved running).
        speed: mean velocity (3,) [m/s]; default from the pelvis_tx (and tz, ty) change
            over the cycle if pelvis_tx is present, else None.
        ignore_columns: column labels to leave out (the model's locked coordinates are
            left out anyway, with a note in ``metadata["notes"]``).
        cycle: ``(t0, t1)`` [s]: the cycle to cut from a longer trial (``t1`` is the next
            cycle's start; see :func:`right_contacts`), or None: the file is one cycle.

    Returns:
        TrackingData with types ``angle`` [rad] and ``translation`` [m].

    Raises:
        ValueError: naming the file and the unknown columns, the NaN (row and column), the
            non-monotonic time (row), too few rows, a missing time column or inDegrees
            entry, rotations too large for radians, or a speed outside
            :data:`SPEED_RANGE` (a time column in other units than s).
    """
    table, cycle_end_included = _read_cycle(path, cycle, cycle_end_included)
    t = _check_table(table)
    notes: list[str] = []
    deg = table.in_degrees
    if deg is None:
        if in_degrees is None:
            raise ValueError(
                f"{table.path}: the header has no inDegrees=yes|no line; add one (yes: the "
                "rotations are in degrees)"
            )
        deg = in_degrees
    known = set(DOF_NAMES)

    def classify(label: str) -> tuple[str, str] | None:
        m = _STATE_PATH.match(label)
        name = m.group(1) if m else label
        if name not in known:
            return None
        return ("translation" if name in TRANSLATION_DOFS else "angle", name)

    def scale(typ: str, name: str) -> float:
        return math.pi / 180.0 if (deg and typ == "angle") else 1.0

    variables = _collect(
        table,
        classify,
        scale,
        lambda typ: "rad" if typ == "angle" else "m",
        {"angle": angle_sd, "translation": translation_sd},
        ignore_unknown=False,
        expected="runMaD coordinate names (e.g. hip_flexion_r, pelvis_tx), optionally "
        "with suffix _mean/_var/_sd",
        ignore=ignore_columns,
        notes=notes,
    )
    if not variables:
        raise ValueError(f"{table.path}: no coordinate columns besides time")
    rotations = [v.mean for (typ, _), v in variables.items() if typ == "angle"]
    if rotations:
        largest = float(max(np.max(np.abs(m)) for m in rotations))
        if not deg and largest > 2 * math.pi:
            raise ValueError(
                f"{table.path}: rotations up to {largest:.4g} with inDegrees=no cannot be "
                "radians; if they are degrees, set inDegrees=yes in the header"
            )
        if deg and largest < math.radians(2 * math.pi):
            notes.append(
                f"{table.path}: every rotation is below 2π (degrees, inDegrees=yes), as "
                "radians would be: if they are radians, set inDegrees=no in the header"
            )
    ordered = {
        k: variables[k]
        for n in DOF_NAMES
        for k in (("angle", n), ("translation", n))
        if k in variables
    }
    data = _normalise(
        table.path,
        t,
        ordered,
        n_samples=n_samples,
        cycle_end_included=cycle_end_included,
        drifting=drifting,
        speed=speed,
        kind="kinematics",
    )
    if data.speed is not None and speed is None:
        v = float(np.hypot(data.speed[0], data.speed[2]))
        lo, hi = SPEED_RANGE
        if not lo <= v <= hi:
            raise ValueError(
                f"{table.path}: the pelvis moves {v:.4g} m/s over the cycle of "
                f"{data.duration:.4g} s (time column): not running speed ({lo}–{hi} m/s); is "
                "the time in seconds? (a treadmill trial: give the speed with --speed)"
            )
    data.metadata["notes"] = notes
    return data


def _parse_units(value: str, where: str) -> str:
    v = value.strip().lower()
    if v in ("n", "newton", "newtons"):
        return "N"
    if v in ("bw", "body weight", "body weights", "bodyweight"):
        return "BW"
    raise ValueError(f"{where}: GRF unit {value!r} not supported; use 'N' or 'BW'")


def _header_units(table: OpenSimTable) -> str | None:
    for key in ("units", "unit", "grf_units"):
        v = table.header_value(key)
        if v is not None:
            return _parse_units(v, f"{table.path}: header {key}=")
    for line in table.header_lines:
        if "units are s.i. units" in line.lower():
            return "N"
    return None


def load_grf(
    path: PathLike,
    *,
    units: str | None = None,
    n_samples: int | None = None,
    cycle_end_included: bool = True,
    grf_sd: float = DEFAULT_SD["GRF"],
    cop_sd: float = DEFAULT_SD["CoP"],
    grm_sd: float = DEFAULT_SD["GRM"],
    ignore_unknown: bool = False,
    body_mass: float | None = None,
    ignore_columns: Sequence[str] = (),
    cycle: tuple[float, float] | None = None,
) -> TrackingData:
    """Load ground reaction forces of both feet (single trial or mean/variance table).

    Args:
        path: GRF ``.mot``/``.sto`` (accepted labels and unit rules: module docstring).
        units: ``"N"`` or ``"BW"``; None: from the header, else inferred from the peak.
        n_samples, cycle_end_included: time normalisation, as :func:`load_kinematics`.
        grf_sd: SD for single-trial GRFs [BW] (default 0.05).
        cop_sd: SD for single-trial CoP [m] (default 0.01).
        grm_sd: SD for single-trial torques [BW m] (default 0.005).
        ignore_unknown: skip unrecognised columns instead of raising.
        body_mass: the participant's mass [kg] for forces in N (BW = mass · g); None: a
            ``mass=`` or ``body_mass=`` header line [kg], else the model's
            (``constants.BODY_MASS``, with a note in ``metadata["notes"]``).
        ignore_columns: column labels to leave out.
        cycle: ``(t0, t1)`` [s] to cut from a longer trial, as :func:`load_kinematics`.

    Returns:
        TrackingData with types ``GRF`` [BW], and if present ``CoP`` [m], ``GRM`` [BW m].

    Raises:
        ValueError: naming a missing force column, the unknown columns, a bad unit or
            mass, an implausible magnitude for the unit, a vertical force that pulls on
            average (upside down), a NaN, or a non-monotonic time.
    """
    table, cycle_end_included = _read_cycle(path, cycle, cycle_end_included)
    t = _check_table(table)
    notes: list[str] = []
    unit = _parse_units(units, f"{table.path}: units argument") if units else _header_units(table)
    names_present = {
        _GRF_LABELS[b] for b in (_split_suffix(lab)[0] for lab in table.labels) if b in _GRF_LABELS
    }
    names_present |= {_GRF_LABELS[lab] for lab in table.labels if lab in _GRF_LABELS}
    missing = [
        f"ground_force_{s}_v{c} (or {s}_ground_force_v{c}, GRF_{c}_{s})"
        for s in ("r", "l")
        for c in "xyz"
        if ("GRF", f"GRF_{c}_{s}") not in names_present
    ]
    if missing:
        raise ValueError(f"{table.path}: missing GRF column(s): {'; '.join(missing)}")
    if unit is None:
        # infer from the vertical force magnitude: running peaks are ~2-3 BW ~ 2000 N
        peaks = []
        for lab in table.labels:
            base = _split_suffix(lab)[0]
            key = _GRF_LABELS.get(base) or _GRF_LABELS.get(lab)
            if key and key[0] == "GRF" and key[1].startswith("GRF_y"):
                peaks.append(float(np.max(np.abs(table.column(lab)))))
        unit = "N" if max(peaks) > 10.0 else "BW"
        inferred = True
    else:
        inferred = False
    body_weight = constants.BODY_WEIGHT
    if unit == "N":
        mass, source = body_mass, "--body-mass"
        if mass is None:
            for key in ("body_mass", "mass"):
                if table.header_value(key) is not None:
                    mass, source = table.header_value(key), f"the header's {key}="
                    break
        if mass is None:
            notes.append(
                f"{table.path}: GRFs in N divided by the model's body weight "
                f"({constants.BODY_WEIGHT:.1f} N, {constants.BODY_MASS:.2f} kg); give the "
                "participant's mass with --body-mass KG"
            )
        else:
            try:
                mass = float(mass)
            except ValueError:
                raise ValueError(f"{table.path}: {source}: not a mass in kg: {mass!r}") from None
            if not (math.isfinite(mass) and 20.0 <= mass <= 250.0):
                raise ValueError(f"{table.path}: {source} {mass:g} kg is not within 20–250 kg")
            body_weight = mass * constants.GRAVITY
    fac = 1.0 / body_weight if unit == "N" else 1.0

    def scale(typ: str, name: str) -> float:
        return 1.0 if typ == "CoP" else fac

    variables = _collect(
        table,
        lambda lab: _GRF_LABELS.get(lab),
        scale,
        lambda typ: {"GRF": "BW", "CoP": "m", "GRM": "BW*m"}[typ],
        {"GRF": grf_sd, "CoP": cop_sd, "GRM": grm_sd},
        ignore_unknown=ignore_unknown,
        expected="GRF columns such as ground_force_r_vx, ground_force_r_px, "
        "ground_torque_r_x, r_ground_force_vx or GRF_x_r (optionally _mean/_var/_sd)",
        ignore=ignore_columns,
        notes=notes,
    )
    peak_bw = max(float(np.max(np.abs(variables[("GRF", f"GRF_y_{s}")].mean))) for s in "rl")
    how = "inferred" if inferred else "given"
    if peak_bw > 10.0:
        raise ValueError(
            f"{table.path}: peak vertical GRF is {peak_bw:.3g} BW with units {unit} ({how}); "
            "implausible: if the forces are in N, add the header line units=N"
        )
    if unit == "N" and 0 < peak_bw * body_weight < 10.0:
        raise ValueError(
            f"{table.path}: peak vertical GRF is {peak_bw * body_weight:.3g} N with units N "
            f"({how}); implausible: if the forces are in BW, add the header line units=BW"
        )
    order = ["GRF", "CoP", "GRM"]
    ordered = dict(
        sorted(
            variables.items(), key=lambda kv: (order.index(kv[0][0]), kv[0][1][-1] == "l", kv[0][1])
        )
    )
    data = _normalise(
        table.path,
        t,
        ordered,
        n_samples=n_samples,
        cycle_end_included=cycle_end_included,
        drifting=(),
        speed=None,
        kind="grf",
    )
    data.metadata["grf_units_in_file"] = unit
    data.metadata["body_weight_N"] = body_weight
    fy = data[("GRF", "GRF_y_r")].mean + data[("GRF", "GRF_y_l")].mean
    mean_fy = float(fy.mean())
    if mean_fy <= 0:
        raise ValueError(
            f"{table.path}: the vertical GRF is {mean_fy:.3g} BW on average (pulling): is the "
            "vertical axis pointing down? The files' y axis must point up"
        )
    lo, hi = MEAN_VERTICAL_GRF_RANGE
    if not lo <= mean_fy <= hi:
        notes.append(
            f"{table.path}: the vertical GRF is {mean_fy:.3f} BW on average over the cycle "
            f"(running: 1 BW); check the participant's mass (--body-mass), the force units "
            "and that the file holds exactly one cycle"
        )
    data.metadata["notes"] = notes
    return data


def right_contacts(path: PathLike, body_mass: float | None = None) -> np.ndarray:
    """Times [s] at which the right foot touches down in a GRF trial: where its vertical
    force rises through the stance threshold (:data:`~runmad_drake.constants.
    STANCE_THRESHOLD_BW`, the one stance definition), interpolated between rows, once the
    force has been below half the threshold since the last contact (noise around the
    threshold makes no contacts). Forces in N (header or inferred as :func:`load_grf`
    does) are divided by ``body_mass`` · g, else a ``mass=`` header line's, else the model's
    body weight."""
    table = read_opensim_table(path)
    t = _check_table(table)
    labels = [  # the single-trial or _mean column, never a _var/_sd one
        lab for lab in table.labels
        if _split_suffix(lab)[1] in ("value", "mean")
        and _GRF_LABELS.get(_split_suffix(lab)[0]) == ("GRF", "GRF_y_r")
    ]  # fmt: skip
    if not labels:
        raise ValueError(f"{table.path}: no right vertical force column (ground_force_r_vy)")
    fy = table.column(labels[0])
    unit = _header_units(table) or ("N" if float(np.max(np.abs(fy))) > 10.0 else "BW")
    if unit == "N":
        mass = body_mass or table.header_value("body_mass") or table.header_value("mass")
        fy = fy / (float(mass or constants.BODY_MASS) * constants.GRAVITY)
    threshold = constants.STANCE_THRESHOLD_BW
    contacts, armed = [], bool(fy[0] < 0.5 * threshold)
    for k in range(1, fy.size):
        if fy[k] < 0.5 * threshold:
            armed = True
        elif armed and fy[k - 1] <= threshold < fy[k]:
            a = (threshold - fy[k - 1]) / (fy[k] - fy[k - 1])
            contacts.append(t[k - 1] + a * (t[k] - t[k - 1]))
            armed = False
    return np.array(contacts)


def first_right_cycle(path: PathLike, body_mass: float | None = None) -> tuple[float, float]:
    """``(t0, t1)`` [s]: the first full cycle of a GRF trial from a right-foot contact to the
    next (:func:`right_contacts`).

    Raises:
        ValueError: naming the file and how many right contacts it has (two are needed).
    """
    contacts = right_contacts(path, body_mass)
    if contacts.size < 2:
        raise ValueError(
            f"{path}: --cycle auto needs two right-foot contacts in the trial, found "
            f"{contacts.size}; cut the cycle with --cycle T0,T1"
        )
    return float(contacts[0]), float(contacts[1])


def average_trials(trials: Sequence[TrackingData]) -> TrackingData:
    """Mean ± SD over trials, the form of the bundled data: every trial resampled to the
    first one's samples (by phase), the mean and the variance over trials of each variable
    at each sample (``ddof = 1``), the durations, speeds and cycle shifts averaged (the
    durations' variance in ``duration_var``). One trial is returned as it is.

    Raises:
        ValueError: for no trials, or trials with different variables.
    """
    if not trials:
        raise ValueError("average_trials needs at least one trial")
    if len(trials) == 1:
        return trials[0]
    first = trials[0]
    keys = set(first.variables)
    for k, tr in enumerate(trials[1:], 2):
        if set(tr.variables) != keys:
            names = sorted(n for _, n in set(tr.variables) ^ keys)
            raise ValueError(
                f"trial {k} ({tr.metadata.get('source_file', '?')}) and trial 1 "
                f"({first.metadata.get('source_file', '?')}) differ in {', '.join(names)}"
            )
    n = first.n_samples
    same = [tr.resample(n) for tr in trials]
    variables = {}
    for key in first.variables:
        stack = np.stack([tr[key].mean for tr in same])
        v = first[key]
        variables[key] = TrackingVariable(
            v.type, v.name, v.unit, stack.mean(0), stack.var(0, ddof=1)
        )
    durations = np.array([tr.duration for tr in trials])
    speeds = [tr.speed for tr in trials if tr.speed is not None]
    shifts = {name: float(np.mean([tr.cycle_shifts.get(name, 0.0) for tr in trials]))
              for name in first.cycle_shifts}  # fmt: skip
    return TrackingData(
        variables=variables,
        duration=float(durations.mean()),
        phase=same[0].phase,
        includes_end=False,
        speed=np.mean(speeds, axis=0) if len(speeds) == len(trials) else None,
        speed_var=np.var(speeds, axis=0, ddof=1) if len(speeds) == len(trials) else None,
        duration_var=float(durations.var(ddof=1)),
        cycle_shifts=shifts,
        metadata={
            "kind": "trials",
            "n_trials": len(trials),
            "notes": [n for tr in trials for n in tr.metadata.get("notes", [])],
        },  # fmt: skip
    )


def load_user_tracking(
    kinematics: PathLike | Sequence[PathLike] | None = None,
    grf: PathLike | Sequence[PathLike] | None = None,
    *,
    n_samples: int | None = None,
    grf_units: str | None = None,
    cycle_end_included: bool = True,
    body_mass: float | None = None,
    ignore_columns: Sequence[str] = (),
    cycle: str | tuple[float, float] | None = None,
    speed: Sequence[float] | None = None,
) -> TrackingData:
    """Load the user's kinematics and/or GRF files and merge them into one table.

    ``kinematics`` may also be a CSV in our format (``.csv``/``.csv.gz``). The GRF table is
    resampled onto the kinematics' samples; the durations must agree within 5 %.
    ``body_mass`` [kg], ``ignore_columns`` and ``speed`` (3,) [m/s] (e.g. a treadmill
    trial, whose pelvis does not advance) as :func:`load_grf` / :func:`load_kinematics`;
    the loaders' notes are in ``metadata["notes"]``.

    Several trials (a sequence of files for ``kinematics`` and/or ``grf``, paired by
    order) become mean ± SD over their cycles (:func:`average_trials`). ``cycle``: None
    (each file is one cycle), ``(t0, t1)`` [s] (cut from every trial), or ``"auto"``
    (each trial's first right-to-right cycle, from its GRFs: :func:`first_right_cycle`;
    the times cut are in the notes).

    Raises:
        ValueError: if neither file is given, or on any loader error.
    """
    if kinematics is None and grf is None:
        raise ValueError("give a kinematics file, a GRF file, or both")

    def files(x) -> list:
        return [] if x is None else [x] if isinstance(x, str | os.PathLike) else list(x)

    kin_files, grf_files = files(kinematics), files(grf)
    if kin_files and grf_files and len(kin_files) != len(grf_files):
        raise ValueError(
            f"{len(kin_files)} kinematics trials and {len(grf_files)} GRF trials: give both "
            "for every trial (paired in order), or only one kind"
        )
    if cycle == "auto" and not grf_files:
        raise ValueError("--cycle auto finds the cycle in the GRFs: give --track-grf")
    if len(kin_files) > 1 or len(grf_files) > 1:
        n = max(len(kin_files), len(grf_files))
        trials = [
            load_user_tracking(
                kin_files[k] if kin_files else None,
                grf_files[k] if grf_files else None,
                n_samples=n_samples,
                grf_units=grf_units,
                cycle_end_included=cycle_end_included,
                body_mass=body_mass,
                ignore_columns=ignore_columns,
                cycle=cycle,
                speed=speed,
            )  # fmt: skip
            for k in range(n)
        ]
        return average_trials(trials)
    kinematics = kin_files[0] if kin_files else None
    grf = grf_files[0] if grf_files else None
    cut_notes = []
    if cycle == "auto":
        cycle = first_right_cycle(grf, body_mass)
        cut_notes.append(
            f"{grf}: cut the cycle {cycle[0]:.4f}–{cycle[1]:.4f} s (right contact to right contact)"
        )
    elif cycle is not None:
        cycle = (float(cycle[0]), float(cycle[1]))
    parts: list[TrackingData] = []
    if kinematics is not None:
        p = Path(kinematics)
        if p.name.endswith((".csv", ".csv.gz")):
            parts.append(load_tracking_csv(p))
        else:
            parts.append(
                load_kinematics(
                    p,
                    n_samples=n_samples,
                    cycle_end_included=cycle_end_included,
                    ignore_columns=ignore_columns,
                    cycle=cycle,
                    speed=speed,
                )
            )
    if grf is not None:
        parts.append(
            load_grf(
                grf,
                units=grf_units,
                n_samples=n_samples,
                cycle_end_included=cycle_end_included,
                body_mass=body_mass,
                ignore_columns=ignore_columns,
                cycle=cycle,
            )
        )
    notes = cut_notes + [n for part in parts for n in part.metadata.get("notes", [])]
    data = parts[0]
    for other in parts[1:]:
        data = data.merged(other)
    data.metadata["notes"] = notes
    return data
