"""The plate tasks (peas_on_plate, cheese_on_plate): predicates, layouts, and the
scripted upper bound in physics."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from orion_drake.rollout import run_episode
from orion_drake.tasks import get_task
from orion_drake.tasks.peas_on_plate import peas_on_plate_outcome
from orion_drake.tasks.plates import PLATE


@pytest.fixture(scope="module")
def task():
    return get_task("peas_on_plate")


def _on_plate(x, y, rpy=(0.0, 0.0, 0.0), yaw_plate=0.7, dz=0.0):
    X_WP = RigidTransform(RotationMatrix.MakeZRotation(yaw_plate), [0.5, -0.1, 0.0])
    X_PC = RigidTransform(RollPitchYaw(*rpy), [x, y, PLATE.thickness + dz])
    return X_WP @ X_PC, X_WP


def test_predicate(task):
    assert peas_on_plate_outcome(*_on_plate(0.03, 0.01), held=False).success
    small = peas_on_plate_outcome(*_on_plate(PLATE.large_area_x - 0.02, 0.0), held=False)
    assert not small.success and "small area" in small.reason
    assert "tilted" in peas_on_plate_outcome(*_on_plate(0.03, 0.0, (0.4, 0, 0)), held=False).reason
    assert "held" in peas_on_plate_outcome(*_on_plate(0.03, 0.0), held=True).reason
    assert "from the plate top" in peas_on_plate_outcome(*_on_plate(0.03, 0.0, dz=0.03), held=False).reason
    assert "from the plate centre" in peas_on_plate_outcome(*_on_plate(0.105, 0.0), held=False).reason


def test_layout_is_seeded_and_separated(task):
    for seed in range(30):
        a, b = task.sample_layout(seed), task.sample_layout(seed)
        for name in task.objects:
            np.testing.assert_array_equal(a[name].GetAsMatrix4(), b[name].GetAsMatrix4())
        gap = np.linalg.norm(a["peas_can"].translation()[:2] - a["plate"].translation()[:2])
        assert gap >= task.min_separation


def test_scripted_policy_puts_the_can_in_the_large_area():
    r = run_episode("peas_on_plate", "scripted", 0, progress=False)
    assert r.success, r.reason
    assert r.details["max_lift_m"] > 0.05
    assert r.details["p_plate_m"][0] > PLATE.large_area_x


def test_cheese_predicate():
    from orion_drake.tasks.cheese_on_plate import cheese_on_plate_outcome

    assert cheese_on_plate_outcome(*_on_plate(0.03, 0.0), held=False).success
    assert "small area" in cheese_on_plate_outcome(*_on_plate(-0.07, 0.0), held=False).reason
    assert "tilted" in cheese_on_plate_outcome(*_on_plate(0.03, 0.0, (0, 0.5, 0)), held=False).reason
    assert "held" in cheese_on_plate_outcome(*_on_plate(0.03, 0.0), held=True).reason


def test_scripted_policy_puts_the_cheese_box_in_the_large_area():
    r = run_episode("cheese_on_plate", "scripted", 1, progress=False)
    assert r.success, r.reason
    assert r.details["max_lift_m"] > 0.05


def test_tasks_have_distinct_layouts():
    a = get_task("peas_on_plate").sample_layout(0)["plate"].translation()
    b = get_task("cheese_on_plate").sample_layout(0)["plate"].translation()
    assert not np.allclose(a, b)
