"""The station diagram: built from YAML, ports, camera, control, bad scenarios."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from orion_drake.errors import ScenarioError
from orion_drake.resources import diagrams_dir
from orion_drake.scenario import ORION_KD, ORION_KP, load_scenario
from orion_drake.station import station_plant
from orion_drake.tasks import get_task
from orion_drake.tasks.base import set_layout

SCENARIO = diagrams_dir() / "mug_on_coaster.scenario.yaml"


def test_station_builds_from_yaml_with_named_ports(scenario, station):
    inputs = {station.get_input_port(i).get_name() for i in range(station.num_input_ports())}
    outputs = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
    assert inputs == {"panda.desired_state", "hand.position_command"}
    assert {"panda.state_estimated", "hand.state_measured", "camera0.rgb_image",
            "camera0.depth_image", "camera0.label_image", "camera0.X_WC"} <= outputs
    plant = station_plant(station)
    assert plant.time_step() > 0  # discrete plant
    assert scenario.panda.kp == ORION_KP and scenario.panda.kd == ORION_KD
    for i in range(7):
        gains = plant.GetJointActuatorByName(f"panda_motor{i + 1}").get_controller_gains()
        assert gains.p == ORION_KP[i] and gains.d == ORION_KD[i]


def test_camera_sees_the_mug(station):
    plant = station_plant(station)
    context = station.CreateDefaultContext()
    set_layout(plant, plant.GetMyMutableContextFromRoot(context), get_task("mug_on_coaster").sample_layout(0))
    rgb = station.GetOutputPort("camera0.rgb_image").Eval(context)
    depth = station.GetOutputPort("camera0.depth_image").Eval(context)
    label = station.GetOutputPort("camera0.label_image").Eval(context)
    for image in (rgb, depth, label):
        assert (image.width(), image.height()) == (640, 480)
    labels = label.data[:, :, 0]
    mug = int(plant.GetBodyByName("mug").index())
    mug_pixels = labels == mug
    assert mug_pixels.sum() > 300, "the mug should cover a patch of the image"
    # The mug's depth is that of its position seen from the camera.
    X_WC = station.GetOutputPort("camera0.X_WC").Eval(context)
    p_CM = X_WC.inverse() @ (plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(context),
                                                       plant.GetBodyByName("mug")).translation()
                             + [0, 0, 0.045])
    z = depth.data[:, :, 0][mug_pixels]
    assert abs(np.median(z) - p_CM[2]) < 0.05
    # The pixels project where the mug is: the centre projects inside its mask.
    fx = 615.0
    u = fx * p_CM[0] / p_CM[2] + 319.5
    v = fx * p_CM[1] / p_CM[2] + 239.5
    vs, us = np.nonzero(mug_pixels)
    assert us.min() <= u <= us.max() and vs.min() <= v <= vs.max()
    # The colour image is not blank.
    assert rgb.data[:, :, :3].std() > 10


def test_impedance_control_holds_and_tracks(scenario, station):
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    q_home = np.array(scenario.panda.q_home)
    q_goal = q_home + np.array([0.3, 0.2, -0.2, 0.3, 0.2, -0.2, 0.3])
    station.GetInputPort("panda.desired_state").FixValue(context, np.r_[q_goal, np.zeros(7)])
    station.GetInputPort("hand.position_command").FixValue(context, [0.02])
    simulator.AdvanceTo(3.0)
    x = station.GetOutputPort("panda.state_estimated").Eval(context)
    # Gravity compensated impedance: reaches the goal, at rest.
    np.testing.assert_allclose(x[:7], q_goal, atol=0.01)
    assert np.abs(x[7:]).max() < 0.02
    hand = station.GetOutputPort("hand.state_measured").Eval(context)
    assert hand[0] == pytest.approx(0.02, abs=1e-3)


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.scenario.yaml"
    path.write_text(text)
    return path


def test_unknown_key_is_named(tmp_path):
    text = SCENARIO.read_text().replace("objects: [mug, coaster]", "objcts: [mug, coaster]")
    with pytest.raises(ScenarioError, match="objcts"):
        load_scenario(_write(tmp_path, text))


def test_missing_model_file_is_named(tmp_path):
    text = SCENARIO.read_text().replace("mug/mug.sdf", "mug/no_such_mug.sdf")
    with pytest.raises(ScenarioError, match="no_such_mug.sdf"):
        load_scenario(_write(tmp_path, text))


def test_drake_models_package_is_refused(tmp_path):
    text = SCENARIO.read_text().replace(
        "package://orion_drake_models/mug/mug.sdf",
        "package://drake_models/ycb/sdf/025_mug.sdf")
    with pytest.raises(ScenarioError, match="drake_models"):
        load_scenario(_write(tmp_path, text))


def test_missing_scenario_file():
    with pytest.raises(ScenarioError, match="nowhere.yaml"):
        load_scenario("/nowhere.yaml")


@pytest.mark.parametrize("edit, needle", [
    (("objects: [mug, coaster]", "objcts: [mug, coaster]"), "objcts"),
    (("mug/mug.sdf", "mug/no_such_mug.sdf"), "no_such_mug.sdf"),
])
def test_cli_bad_scenario_exits_2_without_traceback(tmp_path, edit, needle):
    path = _write(tmp_path, SCENARIO.read_text().replace(*edit))
    out = tmp_path / "result.json"
    proc = subprocess.run(
        [sys.executable, "-m", "orion_drake.run", "--scenario", str(path), "--json", str(out)],
        capture_output=True, text=True, cwd=tmp_path,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert needle in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_cli_help_from_any_directory(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "orion_drake.run", "--help"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0
    assert "--task" in proc.stdout and "--record" in proc.stdout


def test_cli_unknown_task_exits_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "orion_drake.run", "--task", "juggle"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


def test_task_scenario_extends_the_station_base():
    base = load_scenario(diagrams_dir() / "station_base.yaml")
    scenario = load_scenario(SCENARIO)
    assert [d.add_model.name for d in scenario.directives if d.add_model] == \
        ["table", "panda", "mug", "coaster"]
    welds = [(d.add_weld.parent, d.add_weld.child) for d in scenario.directives if d.add_weld]
    assert welds == [(d.add_weld.parent, d.add_weld.child) for d in base.directives if d.add_weld]
    assert list(scenario.cameras) == list(base.cameras) == ["camera0"]
    assert scenario.plant_config.time_step == base.plant_config.time_step
    assert scenario.objects == ["mug", "coaster"] and base.objects == []


def test_scenario_overrides_what_it_gives_of_its_base(tmp_path):
    text = SCENARIO.read_text() + "plant_config: {time_step: 0.002}\n"
    scenario = load_scenario(_write(tmp_path, text))
    assert scenario.plant_config.time_step == 0.002
    assert scenario.plant_config.discrete_contact_approximation == "sap"
    assert scenario.plant_config.contact_model == "hydroelastic_with_fallback"


def test_missing_base_file_is_named(tmp_path):
    text = SCENARIO.read_text().replace("base: station_base.yaml", "base: no_such_base.yaml")
    with pytest.raises(ScenarioError, match="no_such_base.yaml"):
        load_scenario(_write(tmp_path, text))
