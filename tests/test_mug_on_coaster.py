"""The mug_on_coaster task: layout sampler and success predicate, in physics."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator

from orion_drake.station import station_plant
from orion_drake.tasks import get_task
from orion_drake.tasks.base import set_layout
from orion_drake.tasks.mug_on_coaster import COASTER_THICKNESS


@pytest.fixture(scope="module")
def task():
    return get_task("mug_on_coaster")


def test_layout_is_seeded_reachable_and_separated(task):
    for seed in range(50):
        a = task.sample_layout(seed)
        b = task.sample_layout(seed)
        for name in task.objects:
            np.testing.assert_array_equal(a[name].GetAsMatrix4(), b[name].GetAsMatrix4())
            r = np.hypot(*a[name].translation()[:2])
            assert 0.4 <= r <= 0.65
            assert a[name].translation()[2] == 0.0
        gap = np.linalg.norm(a["mug"].translation()[:2] - a["coaster"].translation()[:2])
        assert gap >= task.min_separation
    assert not np.allclose(task.sample_layout(0)["mug"].translation(),
                           task.sample_layout(1)["mug"].translation())


def _settle(station, layout, duration=0.6):
    """Simulates the objects from ``layout`` with the arm at home, open hand."""
    plant = station_plant(station)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    set_layout(plant, plant.GetMyMutableContextFromRoot(context), layout)
    q_home = plant.GetPositions(plant.GetMyContextFromRoot(context),
                                plant.GetModelInstanceByName("panda"))[:7]
    station.GetInputPort("panda.desired_state").FixValue(context, np.r_[q_home, np.zeros(7)])
    station.GetInputPort("hand.position_command").FixValue(context, [0.08])
    simulator.AdvanceTo(duration)
    plant_context = plant.GetMyContextFromRoot(context)
    station_context = station.GetMyContextFromRoot(context)
    return plant, plant_context, station_context


def _evaluate(task, station, layout):
    plant, plant_context, station_context = _settle(station, layout)
    return task.evaluate(plant, plant_context,
                         station.GetOutputPort("query_object").Eval(station_context),
                         station.GetOutputPort("contact_results").Eval(station_context))


def test_predicate_false_when_mug_left_on_table(task, station):
    outcome = _evaluate(task, station, task.sample_layout(0))
    assert not outcome.success
    assert "off the coaster" in outcome.reason


def test_predicate_true_when_mug_set_upright_on_coaster(task, station):
    layout = task.sample_layout(0)
    p_K = layout["coaster"].translation()
    layout["mug"] = RigidTransform(RollPitchYaw(0, 0, 1.0), p_K + [0.01, 0.0, COASTER_THICKNESS + 0.002])
    outcome = _evaluate(task, station, layout)
    assert outcome.success, outcome.reason


def test_predicate_false_when_mug_tipped_over_on_coaster(task, station):
    layout = task.sample_layout(0)
    p_K = layout["coaster"].translation()
    # Lying on its side across the coaster.
    layout["mug"] = RigidTransform(RollPitchYaw(np.pi / 2, 0, 0.3),
                                   p_K + [0.0, 0.045, COASTER_THICKNESS + 0.033])
    outcome = _evaluate(task, station, layout)
    assert not outcome.success
    assert "tilted" in outcome.reason
