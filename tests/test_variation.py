"""A trial's variation as an edit of the scenario (``variation.apply_variation``)
and the scenario's bodies of primitives."""

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed
from pydrake.systems.analysis import Simulator

from orion_drake.errors import ScenarioError
from orion_drake.rollout import _task_scenario, _trial_layout
from orion_drake.scenario import (
    BodyConfig,
    Pose,
    ShapeConfig,
    check_scenario,
    load_scenario,
)
from orion_drake.station import MakeStation, station_plant
from orion_drake.tasks import get_task
from orion_drake.variation import AXES, apply_variation


def _trial_scenario(task_name="mug_on_coaster", seed=16):
    task = get_task(task_name)
    layout, variation = _trial_layout(task, seed, AXES)
    return task, layout, variation, _task_scenario(task, None)


def test_variation_is_a_scenario_edit_that_round_trips_through_yaml(tmp_path):
    _, _, variation, nominal = _trial_scenario()
    before = yaml_dump_typed(nominal)
    edited = apply_variation(nominal, variation)
    assert yaml_dump_typed(nominal) == before, "the task's scenario must not change"
    names = {b.name for b in edited.bodies}
    assert {d.name for d in variation.distractors} <= names and "table_cover" in names
    # The other instance replaces the target's directive, under the same name.
    assert variation.instance.name in names
    assert variation.instance.name not in {d.add_model.name for d in edited.directives
                                           if d.add_model is not None}
    path = tmp_path / "trial.scenario.yaml"
    path.write_text(yaml_dump_typed(edited))
    again = load_scenario(path)
    assert again.bodies == edited.bodies and again.camera_poses == edited.camera_poses
    station = MakeStation(again)
    context = station.CreateDefaultContext()
    X_WC = station.GetOutputPort("camera0.X_WC").Eval(context)
    assert np.array_equal(X_WC.GetAsMatrix4(), variation.X_WC.GetAsMatrix4())
    plant = station_plant(station)
    assert plant.HasModelInstanceNamed(variation.instance.name)
    for d in variation.distractors:
        assert plant.HasBodyNamed(d.name)


def test_a_body_from_yaml_falls_and_rests_on_the_table(tmp_path):
    scenario = load_scenario("mug_on_coaster")
    scenario.bodies.append(BodyConfig("brick", [ShapeConfig(
        "box", [0.06, 0.04, 0.03], Pose([0.0, 0.0, 0.015]), friction=0.6,
        hydroelastic_modulus=2.0e6)], mass=0.3))
    check_scenario(scenario)
    station = MakeStation(scenario)
    plant = station_plant(station)
    simulator = Simulator(station)
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    brick = plant.GetBodyByName("brick")
    plant.SetFreeBodyPose(context, brick, Pose([0.5, -0.3, 0.05]).rigid_transform())
    station.GetInputPort("panda.desired_state").FixValue(
        simulator.get_mutable_context(), np.r_[scenario.panda.q_home, np.zeros(7)])
    station.GetInputPort("hand.position_command").FixValue(simulator.get_mutable_context(), [0.08])
    simulator.AdvanceTo(0.6)
    p = plant.EvalBodyPoseInWorld(context, brick).translation()
    assert abs(p[2]) < 0.003, f"the brick's bottom should rest on the table (z = 0), is at {p[2]}"
    assert np.allclose(p[:2], [0.5, -0.3], atol=0.005)


@pytest.mark.parametrize("edit, needle", [
    (lambda s: s.bodies.append(BodyConfig("b", [ShapeConfig("sphere", [0.1])], 0.1)),
     r"bodies\[0\].shapes\[0\].kind"),
    (lambda s: s.bodies.append(BodyConfig("b", [ShapeConfig("box", [0.1, 0.1])], 0.1)),
     r"bodies\[0\].shapes\[0\].size"),
    (lambda s: s.bodies.append(BodyConfig("b", [ShapeConfig(
        "box", [0.1, 0.1, 0.1], Pose(rotation=[[2, 0, 0], [0, 1, 0], [0, 0, 1]]))], 0.1)),
     r"bodies\[0\].shapes\[0\].X_BS"),
    (lambda s: s.camera_poses.update(nowhere=Pose()), "camera_poses.nowhere"),
    (lambda s: s.bodies.extend([BodyConfig("b", [ShapeConfig("box", [0.1] * 3)], 0.1)] * 2),
     r"bodies\[1\].name"),
])
def test_bad_bodies_and_camera_poses_are_named(edit, needle):
    scenario = load_scenario("mug_on_coaster")
    edit(scenario)
    with pytest.raises(ScenarioError, match=needle):
        check_scenario(scenario)
