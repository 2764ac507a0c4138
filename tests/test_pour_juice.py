"""pour_juice: the predicate, the pouring demonstrator, and the scripted
upper bound tilting the box over the bowl in physics (and keeping it held)."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from orion_drake.rollout import run_episode
from orion_drake.synth.demonstrator import DemoSpec, plan_demo
from orion_drake.tasks.pour_juice import (
    BOWL_HEIGHT,
    POUR_TILT,
    pour_juice_outcome,
    spout_point,
)

X_WB = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.5, -0.1, 0.0])


def _pouring(tilt, over=(0.0, 0.0), height=0.08):
    """The box tilted by ``tilt`` about its y axis, its opening ``height``
    above the bowl's rim at ``over`` (bowl frame)."""
    R = RotationMatrix.MakeZRotation(1.0) @ RotationMatrix.MakeYRotation(tilt)
    p_WS = X_WB.multiply(np.array([over[0], over[1], BOWL_HEIGHT + height]))
    return RigidTransform(R, p_WS - R.multiply(spout_point()))


def test_predicate():
    assert pour_juice_outcome(_pouring(np.radians(45)), X_WB, on_table=False).success
    assert "on the table" in pour_juice_outcome(_pouring(np.radians(45)), X_WB, True).reason
    assert "tilted by" in pour_juice_outcome(_pouring(np.radians(10)), X_WB, False).reason
    assert "away from its opening" in pour_juice_outcome(_pouring(np.radians(-45)), X_WB,
                                                         False).reason
    assert "from the bowl's axis" in pour_juice_outcome(_pouring(np.radians(45), (0.09, 0.0)),
                                                        X_WB, False).reason
    assert "below the bowl's rim" in pour_juice_outcome(_pouring(np.radians(45), height=-0.01),
                                                        X_WB, False).reason


def test_demonstrator_pours_and_keeps_holding():
    plan = plan_demo(DemoSpec(task="pour_juice", setting="outdoor", seed=2))
    (step,) = plan.steps
    assert step["release_frame"] == plan.num_frames  # never opens in the video
    assert all(plan.grip_closed[step["grasp_frame"]:])
    X_end = plan.object_poses["juice_box"][-1]
    tilt = np.arccos(X_end.rotation().col(2)[2])
    assert abs(tilt - POUR_TILT) < np.radians(1)
    X_bowl = plan.object_poses["bowl"][-1]
    p = X_bowl.inverse().multiply(X_end.multiply(spout_point()))
    assert np.hypot(p[0], p[1]) < 0.02 and p[2] > BOWL_HEIGHT
    assert "juice box on the red bowl" in plan.meta_json()["description"]


def test_scripted_policy_pours_over_the_bowl():
    r = run_episode("pour_juice", "scripted", 0, progress=False)
    assert r.success, r.reason
    assert r.details["max_lift_m"] > 0.1
    assert 45 < r.details["tilt_deg"] < 70


@pytest.mark.parametrize("setting, seed", [("office", 1),
                                           pytest.param("outdoor", 0, marks=pytest.mark.slow)])
def test_plan_of_a_pour_ends_holding(tmp_path, setting, seed):
    """The plan from the pouring video: the box's reference is the bowl it ends
    over, and the step ends with the box still held. (Outdoor seed 0 tilts
    the box's low corner to within the rests-on gap of the bowl's rim: a box
    turned that far rests on nothing.)"""
    from orion_drake.planning.build_plan import build_plan
    from orion_drake.synth.demonstrator import synthesize

    synthesize(DemoSpec(task="pour_juice", setting=setting, seed=seed), tmp_path / "demo",
               progress=False)
    plan, _ = build_plan(tmp_path / "demo")
    (step,) = plan.steps
    assert step.grip == "closed" and step.release is False
    names = {o.id: o.name for o in plan.oogs[0].objects}
    assert names[step.target] == "box" and names[step.reference] == "bowl"
