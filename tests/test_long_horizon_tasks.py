"""The long-horizon tasks (rearrange_mug_box, prepare_breakfast): predicates,
layouts, the multi-step synthetic demonstrator, and the scripted upper bound
doing the steps one after another in physics."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from orion_drake.rollout import run_episode
from orion_drake.synth.demonstrator import DemoSpec, plan_demo
from orion_drake.tasks import get_task
from orion_drake.tasks.base import TaskOutcome
from orion_drake.tasks.plates import BREAKFAST_PLATE, plate_area_outcome
from orion_drake.tasks.rearrange_mug_box import combined_outcome

X_WP = RigidTransform(RotationMatrix.MakeZRotation(-0.4), [0.5, 0.1, 0.0])


def _on_plate(x, y, rpy=(0.0, 0.0, 0.0), dz=0.0):
    return X_WP @ RigidTransform(RollPitchYaw(*rpy), [x, y, BREAKFAST_PLATE.thickness + dz])


def test_plate_areas():
    assert plate_area_outcome("can", _on_plate(*BREAKFAST_PLATE.small_area_centre), X_WP, False,
                              "small").success
    assert plate_area_outcome("box", _on_plate(0.05, 0.0), X_WP, False, "large").success
    wrong = plate_area_outcome("can", _on_plate(0.05, 0.0), X_WP, False, "small")
    assert not wrong.success and "not in the small area" in wrong.reason
    wrong = plate_area_outcome("box", _on_plate(-0.08, 0.0), X_WP, False, "large")
    assert not wrong.success and "not in the large area" in wrong.reason
    assert "tilted" in plate_area_outcome("can", _on_plate(-0.08, 0, (0.5, 0, 0)), X_WP, False,
                                          "small").reason
    assert "held" in plate_area_outcome("can", _on_plate(-0.08, 0), X_WP, True, "small").reason
    assert "from the plate top" in plate_area_outcome("can", _on_plate(-0.08, 0, dz=0.04), X_WP,
                                                      False, "small").reason


def test_combined_outcome_names_the_part_that_fails():
    ok, bad = TaskOutcome(True, "a done"), TaskOutcome(False, "b fell")
    assert combined_outcome([("a", ok), ("b", ok)]).success
    out = combined_outcome([("a", ok), ("b", bad)])
    assert not out.success and out.reason == "b: b fell"
    assert out.details["parts_done"] == ["a"]


@pytest.mark.parametrize("name", ["rearrange_mug_box", "prepare_breakfast"])
def test_layouts_are_seeded_and_spread(name):
    task = get_task(name)
    for seed in range(40):
        a, b = task.sample_layout(seed), task.sample_layout(seed)
        assert list(a) == list(task.objects)
        for n in task.objects:
            np.testing.assert_array_equal(a[n].GetAsMatrix4(), b[n].GetAsMatrix4())
        names = list(a)
        for i, m in enumerate(names):
            for n in names[i + 1:]:
                gap = np.linalg.norm(a[m].translation()[:2] - a[n].translation()[:2])
                assert gap >= task.footprint_radius(m) + task.footprint_radius(n) + task.margin


def test_demonstrator_does_the_steps_one_after_another():
    plan = plan_demo(DemoSpec(task="prepare_breakfast", setting="office", seed=1))
    task = get_task("prepare_breakfast")
    assert [(s["target"], s["reference"]) for s in plan.steps] == \
        [(s.target, s.reference) for s in task.steps()]
    events = [(s["grasp_frame"], s["motion_start_frame"], s["motion_end_frame"],
               s["release_frame"]) for s in plan.steps]
    flat = [f for e in events for f in e]
    assert flat == sorted(flat), events  # Each step ends before the next begins.
    assert plan.meta_json()["description"].count(", then ") == 2
    X_WP = plan.object_poses["breakfast_plate"][-1]
    p_box = X_WP.inverse() @ plan.object_poses["cheese_box"][-1].translation()
    p_can = X_WP.inverse() @ plan.object_poses["food_can"][-1].translation()
    assert p_box[0] > 0.0 and p_can[0] < -0.05  # The large area, then the small one.
    # The hand holds one object at a time, and only between its grasp and release.
    for (grasp, _, _, release), step in zip(events, plan.steps):
        z = np.array([X.translation()[2] for X in plan.object_poses[step["target"]]])
        assert np.ptp(z[:grasp]) < 1e-9 and np.ptp(z[release:]) < 1e-9
        assert z[grasp:release].max() > z[0] + 0.05
    assert all(plan.grip_closed[g] for g, _, _, _ in events)
    assert not any(plan.grip_closed[r] for _, _, _, r in events)


@pytest.mark.slow
def test_scripted_policy_does_both_steps_of_rearrange_mug_box():
    r = run_episode("rearrange_mug_box", "scripted", 0, progress=False)
    assert r.success, r.reason
    assert r.details["max_lift_m"] > 0.05  # Both targets were lifted.
    assert r.details["parts_done"] == ["mug", "cheese box"]


@pytest.mark.slow
def test_scripted_policy_prepares_breakfast():
    r = run_episode("prepare_breakfast", "scripted", 2, progress=False)
    assert r.success, r.reason
    assert r.details["food can"]["p_plate_m"][0] < -0.03
