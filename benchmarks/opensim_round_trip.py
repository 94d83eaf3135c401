"""The OpenSim round trip of one result: inverse dynamics by the shipped recipe against
OpenSim's ordinary InverseDynamicsTool, the foot loads, and the muscle fits' range.

For one result (e.g. a fresh ``runmad run``'s ``result.npz``) this exports the OpenSim
files (:func:`runmad_drake.pipeline.outputs.export_opensim`) and runs OpenSim 4.6 (in its
own processes, :mod:`runmad_drake.osim_scripts`):

* the recipe (``runmad export --opensim-id``): pelvis residuals and the largest joint
  moment difference to ours, with the four foot loads (calcn and toes per side) and, for
  contrast, with each foot's whole load on calcn (the toe forces' mtp moment lost);
* OpenSim's ``InverseDynamicsTool`` on ``kinematics.mot`` unfiltered and with a 6 Hz
  low-pass filter (its own spline derivatives);
* OpenSim's moment arms (``Muscle.computeMomentArm`` on the exported model,
  ``osim_scripts/sample_paths.py``) against the polynomials' at every node, for the
  model's polynomials (fitted to OpenSim over the running range) and the toolbox's, inside
  each fit's range and outside it.

Run::

    python benchmarks/opensim_round_trip.py out/run/result.npz --tag opensim_round_trip_n50

Writes ``benchmarks/results/<tag>.md`` and ``.json`` (command, commit, date, machine).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from runmad_drake import constants, layout, osim_scripts
from runmad_drake.analysis.checks import fit_range_excursions
from runmad_drake.analysis.loads import joint_moments
from runmad_drake.analysis.opensim_id import opensim_generalized_forces
from runmad_drake.data.names import DOF_NAMES
from runmad_drake.dynamics.muscles import MusclePaths
from runmad_drake.dynamics.residual import RunmadDynamics
from runmad_drake.io import read_opensim_table, write_external_loads_xml
from runmad_drake.io.atomic import atomic_write_text
from runmad_drake.io.results import Result
from runmad_drake.model import load_runmad
from runmad_drake.pipeline.outputs import export_opensim

sys.path.insert(0, str(Path(__file__).resolve().parent))
import solve_times  # noqa: E402 (its provenance header)

RESULTS = Path(__file__).resolve().parent / "results"
PELVIS = DOF_NAMES[:6]  # three rotations [N·m], then three translations [N]


def inverse_dynamics_rows(result: Result, model, folder: Path) -> dict[str, dict]:
    """Pelvis residuals (RMS per component: % BW, N·m) and joint-moment differences of each
    way of running OpenSim's inverse dynamics on the export ``folder``."""
    ours = joint_moments(model, result.x, result.u).total
    feet = folder.parent / "feet"  # each foot's whole load on calcn (the former export)
    shutil.copytree(folder, feet)
    feet_loads = {"r": "calcn_r", "l": "calcn_l"}
    write_external_loads_xml(feet / "external_loads.xml", "grf.mot", feet_loads)
    ways = {
        "recipe, four foot loads (runmad export --opensim-id)": {"folder": folder},
        "recipe, each foot's load on calcn": {"folder": feet},
        "InverseDynamicsTool, unfiltered": {"folder": folder, "tool": True},
        "InverseDynamicsTool, 6 Hz low-pass": {"folder": folder, "tool": True, "cutoff_hz": 6},
    }
    rows = {}
    mtp = [model.dof_names.index(n) for n in ("mtp_angle_r", "mtp_angle_l")]
    for way, kwargs in ways.items():
        tau, _ = opensim_generalized_forces(model=model, **kwargs)
        rms = np.sqrt(np.mean(tau[:, :6] ** 2, axis=0))
        diff = np.abs(tau[:, 6:] - ours[:, 6:]).max(axis=0) / constants.BODY_MASS
        rows[way] = {
            "pelvis_rms": {
                n: float(rms[j] / (constants.BODY_WEIGHT / 100 if j >= 3 else 1))
                for j, n in enumerate(PELVIS)
            },
            "max_joint_difference_Nm_per_kg": float(diff.max()),
            "worst_joint": model.dof_names[6 + int(diff.argmax())],
            "mtp_max_difference_Nm": float(np.abs(tau[:, mtp] - ours[:, mtp]).max()),
        }
    rows["ours: peak mtp moment"] = {"mtp_peak_Nm": float(np.abs(ours[:, mtp]).max())}
    return rows


def _rms(values: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(values**2))) if values.size else None


def moment_arm_errors(result: Result, model, folder: Path) -> dict[str, dict]:
    """OpenSim's moment arms against the polynomials' at every node, for the model's
    polynomials (fitted to OpenSim over the running range) and the toolbox's
    (``path_toolbox``), each split by whether the node is inside that fit's range for every
    coordinate the muscle spans."""
    pairs = {
        r["name"]: [c for c in r["path"]["dof_names"] if not c.startswith("pelvis")]
        for r in model.muscle_records
    }
    q = result.x[:, layout.Q]
    groups: dict[tuple[str, ...], list[str]] = {}
    for muscle, coords in pairs.items():
        groups.setdefault(tuple(coords), []).append(muscle)
    request = [
        {"coordinates": list(key), "muscles": names,
         "values": q[:, [model.dof_names.index(c) for c in key]].tolist()}
        for key, names in groups.items()
    ]  # fmt: skip
    pfile, sfile = folder.parent / "poses.json", folder.parent / "samples.json"
    pfile.write_text(json.dumps(request))
    args = ["--model", str(folder / "model.osim"), "--poses", str(pfile), "--out", str(sfile)]
    osim_scripts.run("sample_paths", args)
    osim = {}  # muscle -> coordinate -> moment arm per node [m]
    for g, sample in zip(request, json.loads(sfile.read_text()), strict=True):
        arms = np.asarray(sample["moment_arms"])  # nodes × muscles × coordinates
        for i, muscle in enumerate(g["muscles"]):
            osim[muscle] = {c: arms[:, i, k] for k, c in enumerate(g["coordinates"])}
    fits = {
        "fitted to OpenSim (the model's)": ("path", model.sidecar["fit_range_rad"]),
        "the toolbox's": ("path_toolbox", model.sidecar["fit_range_toolbox_rad"]),
    }
    out = {}
    for label, (key, ranges) in fits.items():
        records = [{**r, "path": r[key]} for r in model.muscle_records]
        paths = MusclePaths(model.dof_names, records, ranges)
        _, J, _ = paths.lengths_and_jacobian(q, dense=True)
        lo, hi = paths.fit_lower, paths.fit_upper
        inside_all, outside_all, per_pair = [], [], []
        for i, (muscle, coords) in enumerate(pairs.items()):
            cols = [model.dof_names.index(c) for c in coords]
            inside = np.all((q[:, cols] >= lo[cols]) & (q[:, cols] <= hi[cols]), axis=1)
            for c, j in zip(coords, cols, strict=True):
                err = (np.asarray(osim[muscle][c]) - (-J[:, i, j])) * 1000.0  # mm
                inside_all.append(err[inside])
                outside_all.append(err[~inside])
                per_pair.append(
                    {
                        "muscle": muscle,
                        "coordinate": c,
                        "rms_mm": _rms(err),
                        "max_mm": float(np.abs(err).max()),
                        "nodes_outside": int((~inside).sum()),
                    }
                )
        a, b = np.concatenate(inside_all), np.concatenate(outside_all)
        per_pair.sort(key=lambda r: -r["max_mm"])
        out[label] = {
            "rms_mm": _rms(np.concatenate([a, b])),
            "max_mm": float(np.abs(np.concatenate([a, b])).max()),
            "rms_inside_mm": _rms(a),
            "rms_outside_mm": _rms(b),
            "samples_inside": int(a.size),
            "samples_outside": int(b.size),
            "fit_range_excursions_deg": fit_range_excursions(model, q, np.column_stack([lo, hi])),
            "worst_pairs": per_pair[:8],
            "pairs": per_pair,  # every muscle and coordinate it spans
        }
    return out


def _table(doc: dict) -> str:
    lines = [
        "## Inverse dynamics in OpenSim 4.6",
        "",
        "| way | pelvis residual RMS: tx, ty, tz [% BW] | rotation, obliquity, tilt [N·m] "
        "| largest joint moment difference to ours [N·m/kg] (where) | mtp: largest "
        "difference [N·m] |",
        "|---|---|---|---|---|",
    ]
    for way, r in doc["inverse_dynamics"].items():
        if "pelvis_rms" not in r:
            continue
        p = r["pelvis_rms"]
        lines.append(
            f"| {way} | {p['pelvis_tx']:.3g}, {p['pelvis_ty']:.3g}, {p['pelvis_tz']:.3g} | "
            f"{p['pelvis_rotation']:.3g}, {p['pelvis_obliquity']:.3g}, {p['pelvis_tilt']:.3g} | "
            f"{r['max_joint_difference_Nm_per_kg']:.3g} ({r['worst_joint']}) | "
            f"{r['mtp_max_difference_Nm']:.3g} |"
        )
    peak = doc["inverse_dynamics"]["ours: peak mtp moment"]["mtp_peak_Nm"]
    lines += [
        "",
        f"Our peak mtp moment: {peak:.3g} N·m.",
        "",
        "## OpenSim's moment arms against the polynomials' (every node, every muscle and "
        "coordinate it spans)",
        "",
        "| polynomials | RMS [mm] | max [mm] | RMS inside / outside the fit range [mm] "
        "| samples outside | where the motion leaves the fit range |",
        "|---|---|---|---|---|---|",
    ]
    for label, m in doc["moment_arms"].items():
        ex = sorted(m["fit_range_excursions_deg"].items(), key=lambda kv: -kv[1])
        where = ", ".join(f"{k} by {v:.1f}°" for k, v in ex) or "nowhere"
        outside = "–" if m["rms_outside_mm"] is None else f"{m['rms_outside_mm']:.2f}"
        total = m["samples_inside"] + m["samples_outside"]
        lines.append(
            f"| {label} | {m['rms_mm']:.2f} | {m['max_mm']:.1f} | {m['rms_inside_mm']:.2f} / "
            f"{outside} | {m['samples_outside']} of {total} | {where} |"
        )
    for label, m in doc["moment_arms"].items():
        lines += [
            "",
            f"Largest errors, {label}:",
            "",
            "| muscle | coordinate | RMS [mm] | max [mm] | nodes outside the fit range |",
            "|---|---|---|---|---|",
        ]
        for r in m["worst_pairs"]:
            lines.append(
                f"| {r['muscle']} | {r['coordinate']} | {r['rms_mm']:.2f} | {r['max_mm']:.1f} "
                f"| {r['nodes_outside']} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("result", type=Path, help="a result.npz")
    ap.add_argument("--tag", default="opensim_round_trip", help="results file name")
    args = ap.parse_args(argv)
    model = load_runmad()
    dyn = RunmadDynamics(model)
    result = Result.load(args.result)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "export"
        export_opensim(result, model, dyn, folder)
        doc = {
            "meta": {
                **solve_times._meta(),  # command, commit, date, machine, load, threads
                "result": str(args.result),
                "nodes": result.n_nodes,
                "objective": result.solver.objective,
            },
            "inverse_dynamics": inverse_dynamics_rows(result, model, folder),
            "moment_arms": moment_arm_errors(result, model, folder),
            "rows_in_kinematics": int(read_opensim_table(folder / "kinematics.mot").data.shape[0]),
        }
    RESULTS.mkdir(exist_ok=True)
    table = _table(doc)
    atomic_write_text(RESULTS / f"{args.tag}.json", json.dumps(doc, indent=1))
    atomic_write_text(
        RESULTS / f"{args.tag}.md", f"# OpenSim round trip\n\n{json.dumps(doc['meta'])}\n\n{table}"
    )
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
