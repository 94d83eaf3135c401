"""OpenSim Storage files (``.mot``/``.sto``): readers and writers, and ExternalLoads XML.

Plain numpy in and out; this module never imports ``opensim``.

File layout written here (OpenSim Storage "version 1", tab separated)::

    <name>
    version=1
    nRows=<rows>
    nColumns=<columns including time>
    inDegrees=yes|no
    endheader
    time<TAB>label1<TAB>...
    0.000000<TAB>...

Kinematics ``.mot``: rotational coordinates in degrees, translations in m, ``inDegrees=yes``.
States/controls ``.sto``: SI units (rad, m, -), ``inDegrees=no``.
GRF ``.mot`` (ExternalLoads layout, one set per load ``L``, e.g. ``calcn_r`` or ``r``):
``ground_force_L_vx/vy/vz`` [N], ``ground_force_L_px/py/pz`` [m],
``ground_torque_L_x/y/z`` [N m], all in the ground frame (x forward, y up, z right).
"""

from __future__ import annotations

import os
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from runmad_drake.io.atomic import atomic_open, atomic_write_text

PathLike = str | os.PathLike[str]

#: Default translational coordinates (all other coordinates are treated as rotations).
DEFAULT_TRANSLATIONS: tuple[str, ...] = ("pelvis_tx", "pelvis_ty", "pelvis_tz")

#: Column-name prefixes of the GRF ``.mot`` per load (OpenSim/Moco convention).
GRF_FORCE_PREFIX = "ground_force_{side}_v"
GRF_POINT_PREFIX = "ground_force_{side}_p"
GRF_TORQUE_PREFIX = "ground_torque_{side}_"


def grf_column_names(side: str) -> list[str]:
    """The 9 GRF ``.mot`` column labels of one load (``side``: its label, an identifier
    such as ``"r"``, ``"l"`` or ``"calcn_r"``).

    Order: force vx, vy, vz [N]; point px, py, pz [m]; torque x, y, z [N m].
    """
    if not side.isidentifier():
        raise ValueError(f"a load label must be an identifier, got {side!r}")
    return (
        [GRF_FORCE_PREFIX.format(side=side) + c for c in "xyz"]
        + [GRF_POINT_PREFIX.format(side=side) + c for c in "xyz"]
        + [GRF_TORQUE_PREFIX.format(side=side) + c for c in "xyz"]
    )


@dataclass
class OpenSimTable:
    """Contents of an OpenSim Storage file.

    Attributes:
        name: first header line (table name), "" if absent.
        header: ``key=value`` header entries (keys as written, values stripped).
        header_lines: all header lines before ``endheader`` (without newline).
        labels: column labels, including the time column (usually first).
        data: (n_rows, n_columns) float array, in the file's units (degrees if inDegrees).
        path: the file read (for error messages), "" if not from a file.
    """

    name: str
    header: dict[str, str]
    header_lines: list[str]
    labels: list[str]
    data: np.ndarray
    path: str = ""
    _index: dict[str, int] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._index = {lab: i for i, lab in enumerate(self.labels)}

    def header_value(self, key: str) -> str | None:
        """Header value for ``key`` (case-insensitive), or None."""
        for k, v in self.header.items():
            if k.lower() == key.lower():
                return v
        return None

    @property
    def in_degrees(self) -> bool | None:
        """``inDegrees`` header as bool, None if the header has no inDegrees entry.

        Raises:
            ValueError: if the value is neither yes nor no.
        """
        v = self.header_value("inDegrees")
        if v is None:
            return None
        if v.lower() in ("yes", "true", "1"):
            return True
        if v.lower() in ("no", "false", "0"):
            return False
        raise ValueError(f"{self.path}: header inDegrees={v!r}, expected 'yes' or 'no'")

    @property
    def time_label(self) -> str | None:
        """Label of the time column (``time``, case-insensitive), or None."""
        for lab in self.labels:
            if lab.lower() == "time":
                return lab
        return None

    @property
    def time(self) -> np.ndarray:
        """Time column [s], shape (n_rows,).

        Raises:
            ValueError: if the table has no ``time`` column.
        """
        lab = self.time_label
        if lab is None:
            raise ValueError(
                f"{self.path}: no 'time' column (columns: {', '.join(self.labels[:8])}"
                f"{', ...' if len(self.labels) > 8 else ''})"
            )
        return self.data[:, self._index[lab]]

    def has(self, label: str) -> bool:
        """True if a column with this exact label exists."""
        return label in self._index

    def window(self, t0: float, t1: float) -> OpenSimTable:
        """The rows between times ``t0`` and ``t1`` [s], with rows at ``t0`` and ``t1``
        themselves (every column interpolated linearly between its neighbours).

        Raises:
            ValueError: unless ``time[0] <= t0 < t1 <= time[-1]``.
        """
        t = self.time
        if not (t[0] <= t0 < t1 <= t[-1]):
            raise ValueError(
                f"{self.path}: cannot cut {t0:g}–{t1:g} s from a file of {t[0]:g}–{t[-1]:g} s"
            )
        inside = (t > t0) & (t < t1)
        ends = np.array(
            [
                [np.interp(te, t, self.data[:, c]) for c in range(self.data.shape[1])]
                for te in (t0, t1)
            ]
        )
        data = np.vstack([ends[:1], self.data[inside], ends[1:]])
        return OpenSimTable(self.name, dict(self.header), list(self.header_lines),
                            list(self.labels), data, self.path)  # fmt: skip

    def column(self, label: str) -> np.ndarray:
        """Column by exact label, shape (n_rows,).

        Raises:
            KeyError: naming the missing label and the file.
        """
        if label not in self._index:
            raise KeyError(f"{self.path}: missing column {label!r}")
        return self.data[:, self._index[label]]


def read_opensim_table(path: PathLike) -> OpenSimTable:
    """Read an OpenSim Storage file (``.mot``/``.sto``, version 1 with ``endheader``).

    Columns are separated by tabs (or, if a line has no tab, by whitespace). Values such as
    ``nan`` are read as NaN (callers validate).

    Args:
        path: file path.

    Returns:
        The parsed :class:`OpenSimTable` (values in the file's units).

    Raises:
        FileNotFoundError: if the file does not exist.
        ValueError: if ``endheader`` or the column labels are missing, or a row has the
            wrong number of values or a non-numeric value (naming line and column).
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"file not found: {str(p)!r}")
    text = p.read_text(encoding="utf-8", errors="replace")
    lines = text.splitlines()
    end = None
    for i, line in enumerate(lines):
        if line.strip().lower() == "endheader":
            end = i
            break
    if end is None:
        raise ValueError(f"{p}: no 'endheader' line; not an OpenSim .mot/.sto file")
    header_lines = lines[:end]
    header: dict[str, str] = {}
    name = ""
    for j, line in enumerate(header_lines):
        if "=" in line:
            k, v = line.split("=", 1)
            header[k.strip()] = v.strip()
        elif j == 0:
            name = line.strip()
    body = [(i, ln) for i, ln in enumerate(lines[end + 1 :], start=end + 2) if ln.strip()]
    if not body:
        raise ValueError(f"{p}: no column labels after 'endheader'")

    def split(line: str) -> list[str]:
        return [t.strip() for t in line.split("\t")] if "\t" in line else line.split()

    label_line_no, label_line = body[0]
    labels = split(label_line)
    if len(labels) == 1:
        for delimiter, name in ((",", "commas"), (";", "semicolons"), ("|", "bars")):
            if delimiter in label_line:
                raise ValueError(
                    f"{p}: the columns are separated by {name} ({delimiter!r}); OpenSim "
                    ".mot/.sto files separate them by tabs (or spaces)"
                )
    if labels and labels[-1] == "":
        labels = labels[:-1]
    if len(set(labels)) != len(labels):
        dup = sorted({lab for lab in labels if labels.count(lab) > 1})
        raise ValueError(f"{p}: duplicate column labels {dup} (line {label_line_no})")
    rows = np.empty((len(body) - 1, len(labels)))
    for r, (line_no, line) in enumerate(body[1:]):
        tokens = split(line)
        if tokens and tokens[-1] == "":
            tokens = tokens[:-1]
        if len(tokens) != len(labels):
            raise ValueError(
                f"{p}: line {line_no} has {len(tokens)} values, expected {len(labels)} "
                f"(one per column label)"
            )
        for c, tok in enumerate(tokens):
            try:
                rows[r, c] = float(tok)
            except ValueError:
                raise ValueError(
                    f"{p}: line {line_no}, column {labels[c]!r}: not a number: {tok!r}"
                ) from None
    return OpenSimTable(name, header, header_lines, labels, rows, str(p))


def _format_rows(data: np.ndarray, precision: int) -> str:
    fmt = f"%.{precision}g"
    return "".join("\t".join(fmt % v for v in row) + "\n" for row in data)


def write_opensim_table(
    path: PathLike,
    labels: Sequence[str],
    data: np.ndarray,
    *,
    name: str,
    in_degrees: bool,
    extra_header: Mapping[str, str] | None = None,
    precision: int = 12,
) -> None:
    """Write an OpenSim Storage file atomically (temporary file + ``os.replace``).

    Args:
        path: output path (``.mot`` or ``.sto``).
        labels: column labels including the time column (first), length n_columns.
        data: (n_rows, n_columns) values, already in the file's units.
        name: table name (first header line).
        in_degrees: value of the ``inDegrees`` header entry.
        extra_header: further ``key=value`` header entries (written before endheader).
        precision: significant digits of the values.

    Raises:
        ValueError: on shape mismatch, empty or tab/newline-containing labels, or
            non-finite values (naming the column).
    """
    data = np.asarray(data, dtype=float)
    labels = list(labels)
    if data.ndim != 2 or data.shape[1] != len(labels):
        raise ValueError(
            f"data must have shape (n_rows, {len(labels)}) to match the labels, got {data.shape}"
        )
    for lab in labels:
        if not lab or any(ch in lab for ch in "\t\n\r "):
            raise ValueError(f"column label {lab!r} is empty or contains whitespace")
    if len(set(labels)) != len(labels):
        raise ValueError("column labels must be unique")
    bad = ~np.isfinite(data)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise ValueError(f"non-finite value in column {labels[c]!r}, row {r}")
    if "\n" in name or "=" in name:
        raise ValueError(f"table name {name!r} must not contain a newline or '='")
    head = [
        name,
        "version=1",
        f"nRows={data.shape[0]}",
        f"nColumns={data.shape[1]}",
        f"inDegrees={'yes' if in_degrees else 'no'}",
    ]
    for k, v in (extra_header or {}).items():
        head.append(f"{k}={v}")
    head.append("endheader")
    with atomic_open(path, "w") as f:
        f.write("\n".join(head) + "\n")
        f.write("\t".join(labels) + "\n")
        f.write(_format_rows(data, precision))


def _check_time(time: np.ndarray) -> np.ndarray:
    t = np.asarray(time, dtype=float)
    if t.ndim != 1 or t.size < 1:
        raise ValueError(f"time must have shape (n,) with n >= 1, got {t.shape}")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        raise ValueError(f"time must be strictly increasing; time[{i + 1}] <= time[{i}]")
    return t


def write_kinematics_mot(
    path: PathLike,
    time: np.ndarray,
    q: np.ndarray,
    dof_names: Sequence[str],
    rotational_mask: Sequence[bool] | np.ndarray,
    *,
    name: str = "Coordinates",
) -> None:
    """Write joint kinematics as an OpenSim ``.mot`` (``inDegrees=yes``).

    Args:
        path: output file.
        time: (n,) time [s], strictly increasing.
        q: (n, k) coordinates in SI: rad for rotational, m for translational coordinates.
        dof_names: k OpenSim coordinate names (column labels).
        rotational_mask: k booleans; True columns are converted rad -> degrees.
        name: table name (first header line).
    """
    t = _check_time(time)
    q = np.asarray(q, dtype=float)
    mask = np.asarray(rotational_mask, dtype=bool)
    if q.ndim != 2 or q.shape[0] != t.size:
        raise ValueError(f"q must have shape ({t.size}, k) to match time, got {q.shape}")
    if len(dof_names) != q.shape[1] or mask.shape != (q.shape[1],):
        raise ValueError(
            f"dof_names ({len(dof_names)}) and rotational_mask {mask.shape} must match "
            f"the {q.shape[1]} columns of q"
        )
    values = q.copy()
    values[:, mask] = np.rad2deg(values[:, mask])
    write_opensim_table(
        path,
        ["time", *dof_names],
        np.column_stack([t, values]),
        name=name,
        in_degrees=True,
    )


def write_sto(
    path: PathLike,
    time: np.ndarray,
    columns: Mapping[str, np.ndarray],
    *,
    name: str = "states",
    in_degrees: bool = False,
) -> None:
    """Write a states/controls table as an OpenSim ``.sto`` (default ``inDegrees=no``).

    Args:
        path: output file.
        time: (n,) time [s], strictly increasing.
        columns: label -> (n,) values in SI units (e.g. ``/forceset/soleus_r/activation``,
            ``soleus_r_excitation``); insertion order is the column order.
        name: table name (first header line).
        in_degrees: header flag; keep False for SI data.
    """
    t = _check_time(time)
    labels = ["time"]
    cols = [t]
    for lab, v in columns.items():
        arr = np.asarray(v, dtype=float)
        if arr.shape != t.shape:
            raise ValueError(f"column {lab!r} has shape {arr.shape}, expected {t.shape}")
        labels.append(lab)
        cols.append(arr)
    write_opensim_table(path, labels, np.column_stack(cols), name=name, in_degrees=in_degrees)


def _vec3(arr: np.ndarray, n: int, what: str) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    if a.shape != (n, 3):
        raise ValueError(f"{what} must have shape ({n}, 3), got {a.shape}")
    return a


def write_grf_mot(
    path: PathLike,
    time: np.ndarray,
    loads: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
    *,
    name: str = "GRF",
) -> None:
    """Write ground reaction loads as a ``.mot`` in OpenSim's ExternalLoads layout.

    Columns per load ``L`` (ground frame, x forward, y up, z right), in the order of
    ``loads``: ``ground_force_L_vx/vy/vz`` [N], ``ground_force_L_px/py/pz`` [m],
    ``ground_torque_L_x/y/z`` [N m].

    Args:
        path: output file.
        time: (n,) time [s].
        loads: label -> ``(force (n, 3) [N], point of application (n, 3) [m], torque
            about that point (n, 3) [N m])``; labels are identifiers (``r``, ``calcn_r``).
        name: table name.
    """
    t = _check_time(time)
    n = t.size
    blocks = [t[:, None]]
    labels = ["time"]
    for label, (f, p, m) in loads.items():
        blocks += [
            _vec3(f, n, f"force of {label!r}"),
            _vec3(p, n, f"point of {label!r}"),
            _vec3(m, n, f"torque of {label!r}"),
        ]
        labels += grf_column_names(label)
    write_opensim_table(path, labels, np.hstack(blocks), name=name, in_degrees=False)


def write_external_loads_xml(
    path: PathLike,
    grf_file: str,
    bodies: Mapping[str, str],
    *,
    name: str = "externalloads",
) -> None:
    """Write an OpenSim 4 ExternalLoads ``.xml`` for a GRF ``.mot`` from :func:`write_grf_mot`.

    Args:
        path: output ``.xml``.
        grf_file: the GRF ``.mot`` file name as referenced from the XML (relative to the
            XML's directory, usually just the file name).
        bodies: load label (its ``.mot`` columns) -> the model body it is applied to, one
            ``ExternalForce`` each, e.g. ``{"calcn_r": "calcn_r", "toes_r": "toes_r"}``.
        name: ExternalLoads object name.
    """
    forces = []
    for label, body in bodies.items():
        forces.append(
            f"""\t\t\t<ExternalForce name="{name}_{label}">
\t\t\t\t<applied_to_body>{body}</applied_to_body>
\t\t\t\t<force_expressed_in_body>ground</force_expressed_in_body>
\t\t\t\t<point_expressed_in_body>ground</point_expressed_in_body>
\t\t\t\t<force_identifier>{GRF_FORCE_PREFIX.format(side=label)}</force_identifier>
\t\t\t\t<point_identifier>{GRF_POINT_PREFIX.format(side=label)}</point_identifier>
\t\t\t\t<torque_identifier>{GRF_TORQUE_PREFIX.format(side=label)}</torque_identifier>
\t\t\t\t<data_source_name>Unassigned</data_source_name>
\t\t\t</ExternalForce>"""
        )
    text = (
        '<?xml version="1.0" encoding="UTF-8" ?>\n'
        '<OpenSimDocument Version="40600">\n'
        f'\t<ExternalLoads name="{name}">\n'
        "\t\t<objects>\n" + "\n".join(forces) + "\n\t\t</objects>\n"
        "\t\t<groups />\n"
        f"\t\t<datafile>{grf_file}</datafile>\n"
        "\t</ExternalLoads>\n"
        "</OpenSimDocument>\n"
    )
    atomic_write_text(path, text)


def read_kinematics_mot(
    path: PathLike, translations: Collection[str] = DEFAULT_TRANSLATIONS
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Read a kinematics ``.mot``/``.sto`` back into SI units.

    Args:
        path: file written by :func:`write_kinematics_mot` (or any Storage file).
        translations: coordinate names that are translations [m]; all other columns are
            rotations and are converted degrees -> rad when the header says inDegrees=yes.

    Returns:
        ``(time (n,) [s], q (n, k) [rad | m], names (k))``.
    """
    table = read_opensim_table(path)
    t = table.time
    names = [lab for lab in table.labels if lab != table.time_label]
    q = np.column_stack([table.column(n) for n in names]) if names else np.empty((t.size, 0))
    if table.in_degrees:
        rot = np.array([n not in translations for n in names], dtype=bool)
        q[:, rot] = np.deg2rad(q[:, rot])
    return t.copy(), q, names


def read_grf_mot(path: PathLike) -> dict[str, np.ndarray]:
    """Read a GRF ``.mot`` written by :func:`write_grf_mot`.

    Returns:
        dict with ``time`` (n,) and, for every load label ``L`` in the file,
        ``force_L``, ``point_L``, ``torque_L`` (n, 3) in N, m, N m.

    Raises:
        KeyError: naming a missing column of a load.
    """
    table = read_opensim_table(path)
    out = {"time": table.time.copy()}
    head, tail = GRF_FORCE_PREFIX.split("{side}")
    found = [lab[len(head) : -len(tail) - 1] for lab in table.labels
             if lab.startswith(head) and lab.endswith(tail + "x")]  # fmt: skip
    for label in found:
        cols = grf_column_names(label)
        for key, labs in (("force", cols[0:3]), ("point", cols[3:6]), ("torque", cols[6:9])):
            out[f"{key}_{label}"] = np.column_stack([table.column(c) for c in labs])
    return out
