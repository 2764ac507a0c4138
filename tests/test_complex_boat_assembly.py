"""complex_boat_assembly: both parts in their slots, the two-step demo, and
the scripted upper bound doing both steps in physics."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from orion_drake.rollout import run_episode
from orion_drake.synth.demonstrator import DemoSpec, plan_demo
from orion_drake.tasks import get_task
from orion_drake.tasks.boat import (
    BACK_SLOT_CENTRE,
    DECK_TOP,
    FRONT_SLOT_CENTRE,
    part_in_slot_outcome,
)

X_WB = RigidTransform(RotationMatrix.MakeZRotation(0.8), [0.5, 0.05, 0.0])


def _in(slot_centre):
    return X_WB @ RigidTransform([slot_centre[0], slot_centre[1], DECK_TOP])


def test_parts_in_their_slots():
    assert part_in_slot_outcome("chimney", _in(FRONT_SLOT_CENTRE), X_WB, "front", False).success
    wrong = part_in_slot_outcome("chimney", _in(BACK_SLOT_CENTRE), X_WB, "front", False)
    assert not wrong.success and "back slot" in wrong.reason


def test_layout_and_demo_steps():
    task = get_task("complex_boat_assembly")
    for seed in range(20):
        a = task.sample_layout(seed)
        np.testing.assert_array_equal(a["boat"].GetAsMatrix4(),
                                      task.sample_layout(seed)["boat"].GetAsMatrix4())
    plan = plan_demo(DemoSpec(task="complex_boat_assembly", setting="office", seed=0))
    assert [s["target"] for s in plan.steps] == ["chimney", "toy_block"]
    X_B = plan.object_poses["boat"][-1]
    for name, centre in (("chimney", FRONT_SLOT_CENTRE), ("toy_block", BACK_SLOT_CENTRE)):
        p = X_B.inverse().multiply(plan.object_poses[name][-1].translation())
        assert np.linalg.norm(p[:2] - centre) < 0.015 and abs(p[2] - DECK_TOP) < 1e-6


@pytest.mark.slow
def test_scripted_policy_assembles_the_boat():
    r = run_episode("complex_boat_assembly", "scripted", 0, progress=False)
    assert r.success, r.reason
    assert r.details["parts_done"] == ["chimney", "block"]


@pytest.mark.slow
def test_plan_keeps_the_bottle_the_arm_passes_out_of_it(tmp_path):
    """Kitchen seed 0: the arm carrying the chimney passes over a bottle (a
    distractor) and hides it. One hand carries one object at a time: the
    bottle is not carried off with the chimney, and the plan has the two
    steps of the video, both onto the boat."""
    from orion_drake.planning.build_plan import build_plan
    from orion_drake.planning.scoring import rest_errors
    from orion_drake.synth.demonstrator import synthesize

    synthesize(DemoSpec(task="complex_boat_assembly", setting="kitchen", seed=0),
               tmp_path / "demo", progress=False)
    plan, art = build_plan(tmp_path / "demo")
    names = {o.id: o.name for o in plan.oogs[0].objects}
    assert len(plan.steps) == 2, [(s.target, s.reference) for s in plan.steps]
    first, second = plan.steps
    assert first.reference == second.reference
    assert len({first.target, second.target, first.reference}) == 3, names
    # Where each part came to rest, against the simulator's truth. The
    # chimney (orange: in shade it passes the skin test) is re-localised once
    # the hand has left it: 2.3 cm off before its own colour stopped counting
    # as the hand.
    rests = rest_errors(plan, art)
    assert [name for name, _, _, _ in rests] == ["chimney", "toy_block"]
    for name, released, error, _ in rests:
        assert released and error < 0.01, (name, error)
