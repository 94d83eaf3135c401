"""The OpenSim round trip of an exported result, checked with OpenSim 4.6 itself (in its
own process): the exported model is the plant, its states load into a StatesTrajectory,
the controls drive its actuators, and OpenSim's inverse dynamics on the exported files
gives our joint moments (mtp included, through the four foot loads) and no pelvis
residual."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from osim_checks import REQUIRES_OPENSIM, ROOT, run_check

from runmad_drake import constants
from runmad_drake.analysis.opensim_id import (
    opensim_generalized_forces,
    opensim_inverse_dynamics,
)
from runmad_drake.constants import BODY_WEIGHT
from runmad_drake.io import read_opensim_table
from runmad_drake.io.results import Result
from runmad_drake.model.convert import MASSLESS_BODIES
from runmad_drake.pipeline.outputs import STATIC_EXPORT_ROWS, export_opensim

pytestmark = REQUIRES_OPENSIM

GOLDEN = ROOT / "tests" / "data" / "straight_N10.npz"


@pytest.fixture(scope="module")
def golden() -> Result:
    return Result.load(GOLDEN)


@pytest.fixture(scope="module")
def exported(golden, model, dyn, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("export")
    export_opensim(golden, model, dyn, out)
    return out


def test_exported_model_is_the_plant(exported, model, dyn) -> None:
    info = run_check("--model-info", str(exported / "model.osim"))["model"]
    assert info["name"] == "runmad" and info["document_version"] == "40600"
    assert info["mass_kg"] == pytest.approx(model.total_mass, rel=1e-12)
    assert info["mass_kg"] == pytest.approx(constants.BODY_MASS, rel=1e-12)
    for body in MASSLESS_BODIES:
        assert info["body_mass_kg"][body] == 0.0
    assert info["n_states"] == 2 * 37 + 2 * 92  # 37 coordinates, 92 muscles
    controls = read_opensim_table(exported / "controls.sto").labels[1:]
    assert set(controls) <= set(info["actuators"])  # every column drives an actuator
    arms = [model.dof_names[j] for j in dyn.arms.dof_indices]
    for dof in arms:
        act = info["actuators"][constants.ARM_ACTUATOR_NAME.format(dof=dof)]
        assert act["class"] == "CoordinateActuator" and act["coordinate"] == dof
        assert act["optimal_force"] == 1.0  # the control is the torque in N·m
        limit = constants.ARM_CONTROL_LIMIT * constants.ARM_TORQUE_SCALE
        assert (act["min_control"], act["max_control"]) == (-limit, limit)
    muscles = [n for n, a in info["actuators"].items() if a["class"] == "Thelen2003Muscle"]
    assert sorted(muscles) == sorted(model.muscle_names)


def test_states_file_is_a_states_trajectory(exported, golden, model) -> None:
    out = run_check(
        "--model", str(exported / "model.osim"), "--states", str(exported / "states.sto")
    )["states_trajectory"]
    assert out["n_states"] == golden.n_nodes
    np.testing.assert_allclose(out["times"], golden.time, atol=1e-12)
    rows = np.array(out["value_rows"])  # every state, every coordinate as OpenSim reads it
    cols = [out["coordinates"].index(n) for n in model.dof_names]
    np.testing.assert_allclose(rows[:, cols], golden.q, rtol=0, atol=1e-11)
    table = read_opensim_table(exported / "states.sto")  # the locked wrists: written as 0
    wrists = [lab for lab in table.labels if "/wrist_" in lab]
    assert len(wrists) == 8 and not np.any([table.column(w) for w in wrists])
    for i, name in enumerate(model.muscle_names):
        assert out["activation"][name] == pytest.approx(golden.a[0, i], abs=1e-11)
    lopt = np.array([m["lopt_m"] for m in model.muscle_records])
    assert all(
        0.2 * lopt[i] < out["fiber_length"][n] < 2.0 * lopt[i]
        for i, n in enumerate(model.muscle_names)
    )


def test_opensim_inverse_dynamics_gives_our_joint_moments(exported, golden, model) -> None:
    """All joints, mtp included (the toe forces act on the toes), to 1e-6 N·m/kg, at every
    node of the golden N = 10 result; the pelvis residuals are the result's own dynamics
    defect: within its constraint violation (the multibody rows are scaled by 1 / BW)."""
    c = opensim_inverse_dynamics(exported, golden, model)
    violation_bw = golden.solver.constraint_violation
    assert c["max_difference_Nm_per_kg"] < 1e-6, c
    assert c["pelvis_force_percent_bw"]["max"] < 100 * violation_bw + 1e-9, c
    assert c["pelvis_moment_Nm"]["max"] < violation_bw * BODY_WEIGHT + 1e-9, c
    table = read_opensim_table(exported / "inverse_dynamics.sto")
    assert table.has("mtp_angle_r_moment") and table.has("pelvis_ty_force")
    # independent of our own moments: OpenSim's mtp moment is not zero in stance
    assert np.abs(table.column("mtp_angle_r_moment")).max() > 1.0


def test_standing_exports_a_motion_the_tool_accepts(standing_like, model, dyn, tmp_path) -> None:
    """A static pose is exported as 6 equal rows: OpenSim's InverseDynamicsTool (which fits
    splines through at least 6 rows) runs on it, and with zero accelerations gives what the
    shipped recipe gives."""
    export_opensim(standing_like, model, dyn, tmp_path)
    assert read_opensim_table(tmp_path / "kinematics.mot").data.shape[0] == STATIC_EXPORT_ROWS
    tau_tool, _ = opensim_generalized_forces(tmp_path, model, tool=True)
    tau, _ = opensim_generalized_forces(tmp_path, model)
    assert tau_tool.shape == (STATIC_EXPORT_ROWS, 33)
    np.testing.assert_allclose(tau_tool, tau, atol=1e-6)


def test_opensim_inverse_dynamics_on_a_circle(model, dyn, tmp_path) -> None:
    """The golden curved cycle (N = 8), exported on its circle: OpenSim's inverse dynamics
    gives our joint moments and no pelvis residual at the nodes where the dynamics hold."""
    curved = Result.load(ROOT / "tests" / "data" / "curved_predict_N8.npz")
    export_opensim(curved, model, dyn, tmp_path)
    c = opensim_inverse_dynamics(tmp_path, curved, model)
    assert c["max_difference_Nm_per_kg"] < 1e-6, c
    assert c["pelvis_force_percent_bw"]["max"] < 1e-5, c


def test_runmad_export_opensim_id(tmp_path, capsys) -> None:
    from runmad_drake.cli import main

    assert main(["export", str(GOLDEN), "--to", str(tmp_path / "o"), "--opensim-id"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("OpenSim inverse dynamics -> ") and "differ from ours by at most" in line
    assert (tmp_path / "o" / "inverse_dynamics.sto").is_file()
