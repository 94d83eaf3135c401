"""A participant's own files, the way OpenSim writes them (every coordinate of the .osim
including the locked wrists, degrees, GRFs in newtons of a participant lighter than the
model), and the plausibility checks that catch unit mistakes with a message that says
what to change in the file or which option to give."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from runmad_drake import constants
from runmad_drake.data.names import DOF_NAMES, GRF_NAMES, TRANSLATION_DOFS
from runmad_drake.data.tracking import load_bundled
from runmad_drake.data.user import load_grf, load_kinematics, load_user_tracking, locked_coordinates

MASS = 60.0  # kg, the participant


def _write(path: Path, header: list[str], labels: list[str], rows: np.ndarray, sep="\t") -> Path:
    lines = [path.stem, "version=1", f"nRows={rows.shape[0]}", f"nColumns={len(labels)}"]
    lines += header + ["endheader", sep.join(labels)]
    lines += [sep.join(f"{v:.8f}" for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def ik_file(tmp_path: Path, *, degrees=True, time_scale=1.0, header=None) -> Path:
    """One cycle of the bundled straight running (end row included) as an IK ``.mot``
    with all 37 coordinates of the .osim (the locked ones at 0)."""
    d = load_bundled("straight").resample(50, include_end=True)
    T = load_bundled("straight").duration
    t = np.linspace(0.0, T, 51)
    cols, labels = [t * time_scale], ["time"]
    for name in DOF_NAMES:
        kind = "translation" if name in TRANSLATION_DOFS else "angle"
        v = d[(kind, name)].mean
        cols.append(np.rad2deg(v) if (degrees and kind == "angle") else v)
        labels.append(name)
    for name in locked_coordinates():
        cols.append(np.zeros_like(t))
        labels.append(name)
    head = [f"inDegrees={'yes' if degrees else 'no'}"] if header is None else header
    return _write(tmp_path / "ik.mot", head, labels, np.column_stack(cols))


def grf_file(tmp_path: Path, *, mass=MASS, sign=1.0, header=("units=N",), name="grf.mot") -> Path:
    """The bundled GRFs as the participant's, in N (OpenSim ExternalLoads labels)."""
    d = load_bundled("straight").resample(50, include_end=True)
    T = load_bundled("straight").duration
    t = np.linspace(0.0, T, 51)
    cols, labels = [t], ["time"]
    for variable in GRF_NAMES:
        c, s = variable.split("_")[1], variable.split("_")[2]
        f = d[("GRF", variable)].mean * mass * constants.GRAVITY
        cols.append(sign * f if c == "y" else f)
        labels.append(f"ground_force_{s}_v{c}")
    return _write(tmp_path / name, list(header), labels, np.column_stack(cols))


def test_an_opensim_ik_file_of_the_model_loads_with_a_note_on_the_locked_wrists(tmp_path):
    data = load_kinematics(ik_file(tmp_path))
    (note,) = data.metadata["notes"]
    assert "locked" in note and all(n in note for n in locked_coordinates())
    bundled = load_bundled("straight").resample(50)
    np.testing.assert_allclose(
        data.resample(50)[("angle", "knee_angle_r")].mean,
        bundled[("angle", "knee_angle_r")].mean,
        atol=1e-7,
    )


def test_unknown_columns_are_named_together_with_how_to_drop_them(tmp_path):
    base = ik_file(tmp_path)
    text = (
        base.read_text()
        .replace("\tknee_angle_l", "\tknee_angel_l")
        .replace("\tlumbar_bending", "\tlumbar_bend")
    )
    base.write_text(text)
    with pytest.raises(ValueError) as err:
        load_kinematics(base)
    message = str(err.value)
    assert "'knee_angel_l', 'lumbar_bend'" in message
    assert "--ignore-columns knee_angel_l,lumbar_bend" in message
    data = load_kinematics(base, ignore_columns=["knee_angel_l", "lumbar_bend"])
    assert ("angle", "knee_angle_l") not in data and ("angle", "knee_angle_r") in data


def test_grfs_in_newtons_are_divided_by_the_participants_weight(tmp_path):
    """A 60 kg participant's forces: with --body-mass 60 (or a mass= header line) the cycle
    carries 1 BW; with the model's 74.96 kg it would carry 0.8, and the loader says so."""
    path = grf_file(tmp_path)
    bundled = load_bundled("straight")
    mean = (bundled[("GRF", "GRF_y_r")].mean + bundled[("GRF", "GRF_y_l")].mean).mean()
    own = load_grf(path, body_mass=MASS)
    fy = own[("GRF", "GRF_y_r")].mean + own[("GRF", "GRF_y_l")].mean
    assert fy.mean() == pytest.approx(mean, rel=0.02)
    assert own.metadata["body_weight_N"] == pytest.approx(MASS * constants.GRAVITY)
    assert own.metadata["notes"] == []
    with_mass = grf_file(tmp_path, header=("units=N", f"mass={MASS}"), name="grf_mass.mot")
    from_header = load_grf(with_mass)
    assert from_header.metadata["body_weight_N"] == pytest.approx(MASS * constants.GRAVITY)
    model = load_grf(path)
    notes = " ".join(model.metadata["notes"])
    # 60 / 74.96 of the data's mean vertical GRF: below the 0.9-1.1 BW a cycle should have
    assert "--body-mass" in notes
    said = float(notes.split("the vertical GRF is ")[1].split(" BW")[0])
    assert said == pytest.approx(MASS / constants.BODY_MASS * mean, abs=2e-3)
    with pytest.raises(ValueError, match="not within 20–250 kg"):
        load_grf(path, body_mass=7.0)


@pytest.mark.parametrize(
    ("make", "fragment"),
    [
        (lambda p: ik_file(p, degrees=True, header=["inDegrees=no"]), "cannot be radians"),
        (lambda p: ik_file(p, time_scale=1000.0), "is the time in seconds"),
        (lambda p: grf_file(p, sign=-1.0), "vertical axis pointing down"),
    ],
)
def test_unit_mistakes_are_errors_that_say_what_to_change(tmp_path, make, fragment):
    path = make(tmp_path)
    with pytest.raises(ValueError, match=fragment):
        (load_grf if path.name.startswith("grf") else load_kinematics)(path)


def test_radians_labelled_degrees_get_a_note(tmp_path):
    """Every rotation below 2 "degrees": most likely radians with inDegrees=yes."""
    path = ik_file(tmp_path, degrees=False, header=["inDegrees=yes"])
    notes = " ".join(load_kinematics(path).metadata["notes"])
    assert "set inDegrees=no" in notes


def test_too_few_samples_and_commas_are_refused(tmp_path):
    rows = np.column_stack([np.linspace(0, 0.8, 5), np.zeros(5)])
    short = _write(tmp_path / "short.mot", ["inDegrees=yes"], ["time", "knee_angle_r"], rows)
    with pytest.raises(ValueError, match="5 data rows; one cycle needs at least 20"):
        load_kinematics(short)
    rows = np.column_stack([np.linspace(0, 0.8, 30), np.zeros(30)])
    commas = _write(tmp_path / "c.mot", ["inDegrees=yes"], ["time", "knee_angle_r"], rows, sep=",")
    with pytest.raises(ValueError, match=r"separated by commas \(','\)"):
        load_kinematics(commas)


def test_kinematics_and_grfs_together_carry_the_notes(tmp_path):
    data = load_user_tracking(ik_file(tmp_path), grf_file(tmp_path), body_mass=MASS)
    assert len(data.metadata["notes"]) == 1  # the locked wrists
    assert data.speed is not None and data.speed[0] == pytest.approx(4.0, rel=0.01)
    assert math.isclose(data.duration, load_bundled("straight").duration, rel_tol=1e-9)


def test_the_cli_uses_the_participants_files_and_options(tmp_path, monkeypatch, capsys):
    """``runmad run --track-data --track-grf --body-mass`` builds the problem from the
    participant's files (the solve is replaced: only the wiring is tested); kinematics alone
    are tracked without GRFs, with a note; without pelvis_tx the CLI asks for --speed."""
    import runmad_drake.pipeline as pipeline
    from runmad_drake.cli import main

    seen = []

    def fake_solve(problem, job, initial_result=None, knee="spline"):
        seen.append(problem)
        raise SystemExit(0)

    monkeypatch.setattr(pipeline, "solve_problem", fake_solve)
    ik, grf = ik_file(tmp_path), grf_file(tmp_path)
    argv = ["run", "--nodes", "4", "--init", "data", "--quiet", "--out", str(tmp_path / "o")]
    with pytest.raises(SystemExit):
        main([*argv, "--track-data", str(ik), "--track-grf", str(grf), "--body-mass", "60"])
    data = seen[-1].data
    assert data.metadata["body_weight_N"] == pytest.approx(MASS * constants.GRAVITY)
    assert "track_grf" in seen[-1].costs
    assert "note:" in capsys.readouterr().out  # the locked wrists
    with pytest.raises(SystemExit):
        main([*argv, "--track-data", str(ik)])
    assert "track_grf" not in seen[-1].costs
    assert "the ground reaction forces are not tracked" in capsys.readouterr().out
    no_tx = tmp_path / "no_tx.mot"
    lines = ik.read_text().splitlines()
    head = lines.index("endheader") + 1
    drop = lines[head].split("\t").index("pelvis_tx")
    no_tx.write_text(
        "\n".join(lines[:head] + ["\t".join(np.delete(line.split("\t"), drop))
                                  for line in lines[head:]]) + "\n"
    )  # fmt: skip
    assert main([*argv, "--track-data", str(no_tx)]) == 2
    assert "give --speed" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*argv, "--track-data", str(no_tx), "--speed", "3.5"])
    assert seen[-1].speed == (3.5, 0.0)


def trial_files(tmp_path: Path, start_phase=0.3, cycles=2.5, rows_per_cycle=60, knee_offset=0.0,
                tag="trial"):  # fmt: skip
    """A longer trial built from the bundled cycle, as OpenSim writes it: ``cycles``
    cycles starting at ``start_phase`` (not at a contact), kinematics in degrees, GRFs in
    N of the model's weight; returns (kinematics, grf) paths."""
    data = load_bundled("straight")
    T = data.duration
    n = int(cycles * rows_per_cycle) + 1
    t = np.linspace(0.0, cycles * T, n)
    phase = start_phase + t / T
    base = data.phase

    def periodic(values):
        return np.interp(phase % 1.0, np.append(base, 1.0), np.append(values, values[0]))

    kin_cols, kin_labels = [t], ["time"]
    for name in DOF_NAMES:
        kind = "translation" if name in TRANSLATION_DOFS else "angle"
        v = periodic(data[(kind, name)].mean)
        if name in ("pelvis_tx", "pelvis_tz"):
            v = v + data.cycle_shifts.get(name, 0.0) * np.floor(phase)  # drift over cycles
        if name == "knee_angle_r":
            v = v + knee_offset
        kin_cols.append(np.rad2deg(v) if kind == "angle" else v)
        kin_labels.append(name)
    kin = _write(
        tmp_path / f"{tag}_ik.mot", ["inDegrees=yes"], kin_labels, np.column_stack(kin_cols)
    )
    grf_cols, grf_labels = [t], ["time"]
    for variable in GRF_NAMES:
        c, s = variable.split("_")[1], variable.split("_")[2]
        grf_cols.append(periodic(data[("GRF", variable)].mean) * constants.BODY_WEIGHT)
        grf_labels.append(f"ground_force_{s}_v{c}")
    grf = _write(tmp_path / f"{tag}_grf.mot", ["units=N"], grf_labels, np.column_stack(grf_cols))
    return kin, grf


def test_cycle_auto_cuts_the_first_right_to_right_cycle(tmp_path):
    """Two and a half cycles that start mid-cycle: the cut is at the right foot's contact
    (the bundled data's touchdown phase, from its stance phases) within one sample, and
    lasts one cycle."""
    from runmad_drake.analysis.gait import stance_phases

    kin, grf = trial_files(tmp_path)
    data = load_bundled("straight")
    T = data.duration
    (phase_td,) = [
        p["touchdown_s"] / T for p in stance_phases(data[("GRF", "GRF_y_r")].mean, T)["phases"]
    ]
    expected = ((phase_td - 0.3) % 1.0) * T
    cut = load_user_tracking(kin, grf, cycle="auto")
    t0, t1 = (
        float(v)
        for v in cut.metadata["notes"][0].split("cut the cycle ")[1].split(" s")[0].split("–")
    )
    sample = T / 60
    assert abs(t0 - expected) < sample and abs(t1 - t0 - T) < sample
    assert cut.duration == pytest.approx(T, abs=sample)
    # the cut cycle is the bundled one started at the contact, to within one sample's shift
    bundled = data[("angle", "knee_angle_r")].mean
    ring_phase, ring = np.append(data.phase, 1.0), np.append(bundled, bundled[0])
    grid = np.arange(50) / 50
    expected_knee = np.interp((phase_td + grid) % 1.0, ring_phase, ring)
    one_sample = np.max(np.abs(np.diff(np.interp(np.arange(61) / 60, ring_phase, ring))))
    knee = cut.resample(50)[("angle", "knee_angle_r")].mean
    assert np.max(np.abs(knee - expected_knee)) < one_sample


def test_three_trials_make_the_mean_and_sd(tmp_path):
    """Trials with the right knee 2° above, at and below the bundled mean: the mean is the
    bundled one, the SD 2° (over three trials, ddof = 1)."""
    delta = np.deg2rad(2.0)
    files = [trial_files(tmp_path, knee_offset=o, tag=f"t{k}", cycles=1.0, start_phase=0.0)
             for k, o in enumerate((delta, 0.0, -delta))]  # fmt: skip
    mean = load_user_tracking([f[0] for f in files], [f[1] for f in files])
    one = load_user_tracking(files[1][0], files[1][1])
    knee = mean[("angle", "knee_angle_r")]
    np.testing.assert_allclose(knee.mean, one[("angle", "knee_angle_r")].mean, atol=1e-9)
    np.testing.assert_allclose(np.sqrt(knee.var), delta, rtol=1e-6)
    np.testing.assert_allclose(mean[("angle", "hip_flexion_r")].var, 0.0, atol=1e-12)
    assert mean.metadata["n_trials"] == 3
    with pytest.raises(ValueError, match="3 kinematics trials and 1 GRF"):
        load_user_tracking([f[0] for f in files], files[0][1])
    with pytest.raises(ValueError, match="give --track-grf"):
        load_user_tracking(files[0][0], cycle="auto")
