"""A participant's trial as OpenSim 4.6 itself writes it (in a subprocess: opensim and
casadi cannot share a process) goes through ``runmad run``: every coordinate of the model
in degrees, the locked wrists included, GRFs in newtons of a 60 kg participant."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from osim_checks import REQUIRES_OPENSIM

from runmad_drake import constants
from runmad_drake.data.names import DOF_NAMES, GRF_NAMES, TRANSLATION_DOFS
from runmad_drake.data.tracking import load_bundled
from runmad_drake.io.results import Result

pytestmark = REQUIRES_OPENSIM

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "tests" / "validation" / "opensim_scripts" / "write_trial.py"
MODEL = ROOT / "models" / "gait3d_pelvis213.osim"
MASS = 60.0


def test_an_opensim_written_trial_of_a_60_kg_participant_is_tracked(tmp_path):
    data = load_bundled("straight").resample(60, include_end=True)
    T = load_bundled("straight").duration
    time = np.linspace(0.0, T, 61)
    coordinates = {}
    for name in DOF_NAMES:
        kind = "translation" if name in TRANSLATION_DOFS else "angle"
        coordinates[name] = data[(kind, name)].mean.tolist()
    grf = {}
    for variable in GRF_NAMES:
        c, s = variable.split("_")[1], variable.split("_")[2]
        grf[f"ground_force_{s}_v{c}"] = (
            data[("GRF", variable)].mean * MASS * constants.GRAVITY
        ).tolist()
    spec = tmp_path / "trial.json"
    spec.write_text(json.dumps({"time": time.tolist(), "coordinates": coordinates, "grf": grf}))
    proc = subprocess.run([sys.executable, str(SCRIPT), str(MODEL), str(spec), str(tmp_path)],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    names = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(names) == 37 and set(DOF_NAMES) < set(names)  # the locked wrists too
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "runmad_drake.cli", "run", "--nodes", "4", "--init", "data",
         "--max-iter", "2", "--track-data", str(tmp_path / "ik.mot"),
         "--track-grf", str(tmp_path / "grf.mot"),
         "--body-mass", str(MASS), "--no-figures", "--no-animation", "--out", str(out)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert run.returncode in (0, 1), run.stderr[-3000:]  # 2 iterations: not converged
    assert "locked" in run.stdout  # the note on the wrist columns
    folder = out if (out / "result.npz").is_file() else tmp_path / "out.failed"
    result = Result.load(folder / "result.npz")
    assert result.n_nodes == 5
    # the participant's mass was used: the tracked GRF is the data's in BW, not 0.8 of it
    from runmad_drake.data.user import load_user_tracking

    tracked = load_user_tracking(tmp_path / "ik.mot", tmp_path / "grf.mot", body_mass=MASS)
    np.testing.assert_allclose(
        tracked[("GRF", "GRF_y_r")].mean,
        load_bundled("straight").resample(60)[("GRF", "GRF_y_r")].mean,
        atol=1e-6,
    )
