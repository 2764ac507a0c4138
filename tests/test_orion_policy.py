"""The ORION policy's parts, each on its own, then the closed loop."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from orion_drake.oog import GraspNode, ObjectNode, Oog
from orion_drake.policy.ik import PandaKinematics
from orion_drake.policy.matching import match_keyframe
from orion_drake.policy.registration import RegistrationConfig, RegistrationError, register
from orion_drake.geometry import rests_on
from orion_drake.policy.scene import (
    CONTACT_DISTANCE,
    REST_GAP,
    ObservedObject,
    correspond,
    gripper_fits,
    observed_oog,
    registration_fit,
    split_merged,
)
from orion_drake.policy.config import GraspConfig, OrionPolicyConfig, WarpingConfig
from orion_drake.policy.failures import Failure, FailureKind, StepFailure
from orion_drake.policy.step_planning import StepPlan, StepPlanResult, WarpedStep, WarpResult
from orion_drake.policy.trajectory_optimization import (
    closed_form_motion,
    eq1_residual,
    optimize_motion,
)
from orion_drake.policy.warping import warp, warp_rotation, warp_translation
from orion_drake.station import body_render_labels
from orion_drake.systems.oog_matcher import OogMatcher
from orion_drake.systems.orion_policy import MakeOrionPolicy
from orion_drake.systems.perception import OrionPerception
from orion_drake.systems.trajectory_optimizer import TrajectoryOptimizer
from orion_drake.systems.trajectory_warper import TrajectoryWarper
from orion_drake.tasks.base import MISSED_TRACKING, set_layout


def _perceive(plan, view, objects="default", label_names=None):
    system = OrionPerception(plan, view["K"], PandaKinematics(), objects, label_names)
    context = system.CreateDefaultContext()
    for name in ("rgb", "depth", "X_WC"):
        system.GetInputPort(f"camera0.{name}_image" if name != "X_WC" else "camera0.X_WC") \
            .FixValue(context, view[name])
    system.GetInputPort("panda.state").FixValue(context, np.r_[view["q_home"], np.zeros(7)])
    system.GetInputPort("hand.state").FixValue(context, [0.08, 0.0])
    if objects == "oracle":
        system.GetInputPort("camera0.label_image").FixValue(context, view["label"])
    return system.GetOutputPort("observed_oog").Eval(context)


def _centroid_xy(points):
    return np.asarray(points)[:, :2].mean(axis=0)


# --- perception ----------------------------------------------------------------

@pytest.mark.parametrize("objects", ["default", "oracle"])
def test_perception_finds_and_names_the_plan_objects(kitchen_plan, robot_view, station, objects):
    plan, _ = kitchen_plan
    labels = body_render_labels(station, ["mug", "coaster"]) if objects == "oracle" else None
    scene = _perceive(plan, robot_view, objects, labels)
    assert scene.unmatched == []
    names = {o.id: o.name for o in plan.oogs[0].objects}
    for node in scene.oog.objects:
        truth = robot_view["layout"][names[node.id]].translation()[:2]
        # The visible side's centroid: within 3 cm of the object's axis.
        assert np.linalg.norm(_centroid_xy(node.points_W) - truth) < 0.03, node.id
    assert scene.oog.object_contacts == []  # mug and coaster apart
    # The robot's own base is masked out, not proposed as an object.
    assert all(np.linalg.norm(_centroid_xy(o.points_W)) > 0.2 for o in scene.objects)


def test_a_stack_is_split_by_colour():
    rng = np.random.default_rng(0)
    disc = np.c_[rng.uniform(-0.05, 0.05, (300, 2)), np.full(300, 0.008)]
    mug = np.c_[rng.uniform(-0.03, 0.03, (300, 2)), rng.uniform(0.01, 0.09, 300)]
    merged = ObservedObject(np.vstack([disc, mug]),
                            np.vstack([np.tile([0.6, 0.45, 0.25], (300, 1)),
                                       np.tile([0.1, 0.2, 0.6], (300, 1))]), None)
    parts = split_merged([merged], 2)
    assert len(parts) == 2
    assert sorted(len(p.points_W) for p in parts) == [300, 300]
    # One colour: split by support (what stands on what).
    same = ObservedObject(merged.points_W, np.tile([0.5, 0.5, 0.5], (600, 1)), None)
    upper, support = sorted(split_merged([same], 2), key=lambda o: -o.points_W[:, 2].max())
    assert upper.points_W[:, 2].min() > 0.008 and np.all(support.points_W[:, 2] <= 0.012)
    assert len(upper.points_W) > 250 and len(support.points_W) >= 300
    # One solid block: nothing to split on, nothing invented.
    block = ObservedObject(rng.uniform([-0.03, -0.03, 0.0], [0.03, 0.03, 0.08], (600, 3)),
                           np.tile([0.5, 0.5, 0.5], (600, 1)), None)
    assert len(split_merged([block], 2)) == 1


def test_a_can_s_white_top_and_label_are_not_the_white_plate_s():
    """A yellow can with a white label band and a white top stands on a white
    plate, seen as one cluster: the colour split gives the can's white parts
    (standing over the plate's top, next to the yellow) to the can."""
    rng = np.random.default_rng(2)
    r, a = np.sqrt(rng.uniform(0, 1, 2000)) * 0.11, rng.uniform(0, 2 * np.pi, 2000)
    plate = np.c_[r * np.cos(a), r * np.sin(a), rng.uniform(0.012, 0.014, 2000)]
    side, _ = _can_side(rng, n=600, radius=0.033, height=0.11)
    side[:, 2] += 0.013
    band = (side[:, 2] > 0.05) & (side[:, 2] < 0.08)
    rt, at = np.sqrt(rng.uniform(0, 1, 200)) * 0.033, rng.uniform(0, 2 * np.pi, 200)
    top = np.c_[rt * np.cos(at), rt * np.sin(at), np.full(200, 0.123)]
    centre = np.array([0.04, 0.0, 0.0])
    points = np.vstack([plate, side + centre, top + centre])
    white, yellow = [0.92, 0.92, 0.92], [0.85, 0.7, 0.15]
    colours = np.vstack([np.tile(white, (2000, 1)), np.where(band[:, None], white, yellow),
                         np.tile(white, (200, 1))])
    parts = split_merged([ObservedObject(points, colours, None)], 2)
    assert len(parts) == 2
    can, plate_part = sorted(parts, key=lambda o: -np.percentile(o.points_W[:, 2], 90))
    assert np.percentile(plate_part.points_W[:, 2], 99.5) < 0.02  # Nothing of the can.
    assert len(can.points_W) == 800  # Its side, its band and its top.


def _box_surface(rng, lo, hi, n):
    return rng.uniform(lo, hi, (n, 3))


def _can_side(rng, n=500, radius=0.03, height=0.077):
    """Points (W, m) of the visible half of a can's side, and their angles."""
    a = rng.uniform(-np.pi / 2, np.pi / 2, n)
    return np.c_[radius * np.cos(a), radius * np.sin(a), rng.uniform(0.0, height, n)], a


def test_one_objects_colours_are_not_split_into_objects():
    """Fewer objects in view than the plan has, a single can is still not cut
    in two by colour: not a lid of its own colour (a shell raised off the
    table, under 1.5 cm tall), nor the two colours of its striped label
    (they fill the same space). A stack of two colours still splits
    (``test_a_stack_is_split_by_colour``)."""
    rng = np.random.default_rng(0)
    side, _ = _can_side(rng)
    r, a = np.sqrt(rng.uniform(0, 1, 200)) * 0.03, rng.uniform(0, 2 * np.pi, 200)
    lid = np.c_[r * np.cos(a), r * np.sin(a), np.full(200, 0.077)]
    lidded = ObservedObject(np.vstack([side, lid]),
                            np.vstack([np.tile([0.8, 0.3, 0.1], (500, 1)),
                                       np.tile([0.6, 0.6, 0.6], (200, 1))]), None)
    assert len(split_merged([lidded], 2)) == 1
    side, a = _can_side(rng)
    stripes = np.where((np.sin(8 * a) > 0)[:, None], [0.8, 0.3, 0.1], [0.8, 0.75, 0.2])
    striped = ObservedObject(side, stripes, None)
    assert len(split_merged([striped], 2)) == 1


def test_parts_standing_in_slots_are_split_off_one_by_one():
    """A toy boat (deck 3.5 cm, slot walls to 5 cm) with a cylinder standing
    in one slot and a block in the other, seen as one cluster of one colour:
    the support split at the higher level finds both parts above the walls,
    apart from each other, and the boat is the rest."""
    rng = np.random.default_rng(1)
    hull = _box_surface(rng, [-0.12, -0.06, 0.0], [0.06, 0.06, 0.035], 1500)
    def walls_around(x, n=300):  # A square coaming, 7 cm across, 1.5 cm high.
        t = rng.uniform(-0.035, 0.035, n)
        side = rng.integers(0, 4, n)
        u = np.where(side < 2, t, np.where(side == 2, -0.035, 0.035))
        v = np.where(side < 2, np.where(side == 0, -0.035, 0.035), t)
        return np.c_[x + u, v, rng.uniform(0.035, 0.05, n)]

    walls = np.vstack([walls_around(-0.072), walls_around(0.022)])
    chimney = _box_surface(rng, [0.007, -0.015, 0.035], [0.037, 0.015, 0.1], 250)
    block = _box_surface(rng, [-0.092, -0.02, 0.035], [-0.052, 0.02, 0.1], 250)
    points = np.vstack([hull, walls, chimney, block])
    merged = ObservedObject(points, np.tile([0.5, 0.5, 0.5], (len(points), 1)), None)
    parts = split_merged([merged], 3)
    assert len(parts) == 3
    tops = sorted(parts, key=lambda o: o.points_W[:, 2].min())
    boat, uppers = tops[0], tops[1:]
    assert np.all(boat.points_W[:, 2] <= 0.1)
    centres = sorted(float(u.points_W[:, 0].mean()) for u in uppers)
    assert abs(centres[0] + 0.072) < 0.01 and abs(centres[1] - 0.022) < 0.01
    for u in uppers:  # Only what stands above the slot walls.
        assert u.points_W[:, 2].min() > 0.05 and len(u.points_W) > 100


def test_a_part_resting_in_a_slot_is_in_contact():
    """Seen apart from the boat (its walls hide the part's foot), a part whose
    visible bottom is within the rest gap above the slot floor rests on it:
    the same contact test as plan generation."""
    rng = np.random.default_rng(2)
    deck = np.c_[rng.uniform(-0.05, 0.05, (400, 2)), np.full(400, 0.035)]
    part = _box_surface(rng, [-0.015, -0.015, 0.052], [0.015, 0.015, 0.1], 200)
    assert part[:, 2].min() - 0.035 > CONTACT_DISTANCE  # Not touching as seen.
    assert rests_on(part, deck, REST_GAP)
    assert not rests_on(part + [0, 0, 0.05], deck, REST_GAP)  # Hovering above it.
    assert not rests_on(part + [0.2, 0, 0], deck, REST_GAP)  # Beside it, not on it.
    assert not rests_on(deck, part, REST_GAP)  # The deck is not on the part.


def test_a_stack_is_split_with_distractors_in_view(kitchen_plan):
    """The mug standing on the coaster comes out as one cluster, but a
    distractor and a flat fragment (a piece of the coaster's rim cut off in
    the image) make as many clusters as the plan has objects: the stack is
    still split, the mug found on the coaster, and nothing else is split."""
    plan, _ = kitchen_plan
    mug, coaster = plan.oogs[0].object("o0"), plan.oogs[0].object("o1")
    rng = np.random.default_rng(3)
    at = np.array([0.5, 0.1, 0.0])
    coaster_W = coaster.points_W - [*coaster.points_W[:, :2].mean(0), 0] + at
    mug_W = mug.points_W - [*mug.points_W[:, :2].mean(0), mug.points_W[:, 2].min()] + \
        at + [0, 0, coaster_W[:, 2].max() + 0.001]
    stack = ObservedObject(np.vstack([coaster_W, mug_W]),
                           np.vstack([coaster.colors, mug.colors]), None)
    fragment = ObservedObject(np.c_[rng.uniform(0.6, 0.62, (60, 2)), np.full(60, 0.005)],
                              np.tile(coaster.colors.mean(0), (60, 1)), None)
    bottle = ObservedObject(np.c_[rng.uniform([0.3, -0.3], [0.34, -0.26], (300, 2)),
                                  rng.uniform(0.0, 0.2, 300)],
                            np.tile([0.2, 0.5, 0.3], (300, 1)), None)
    scene = observed_oog(plan, [bottle, stack, fragment])
    assert len(scene.objects) == 4
    assert np.linalg.norm(scene.cloud("o0").mean(0)[:2] - at[:2]) < 0.02
    assert scene.cloud("o0")[:, 2].min() > coaster_W[:, 2].max() - 0.003
    assert scene.oog.object_contacts == [("o0", "o1")]
    # Mug and coaster apart, with the same distractor: nothing is split.
    apart = [bottle, ObservedObject(coaster_W, coaster.colors, None),
             ObservedObject(mug_W - [0.2, 0, coaster_W[:, 2].max()], mug.colors, None)]
    scene = observed_oog(plan, apart)
    assert len(scene.objects) == 3 and scene.oog.object_contacts == []


def test_registration_decides_a_contested_correspondence(kitchen_plan):
    """A thin board as tall and wide as the mug, in the demo mug's colour,
    beats a red mug (a novel instance) on shape and colour descriptors alone;
    registering the demo mug onto each gives it to the red mug."""
    plan, _ = kitchen_plan
    mug, coaster = plan.oogs[0].object("o0"), plan.oogs[0].object("o1")
    rng = np.random.default_rng(4)
    xy = mug.points_W[:, :2] - mug.points_W[:, :2].mean(0)
    axis = np.linalg.eigh(np.cov(xy.T))[1][:, -1]  # The mug's major axis seen from above.
    along = xy @ axis
    u = rng.uniform(np.percentile(along, 2), np.percentile(along, 98), 600)
    board = np.c_[np.outer(u, axis) + np.outer(rng.uniform(-0.004, 0.004, 600), [-axis[1], axis[0]]),
                  rng.uniform(0.0, mug.points_W[:, 2].max(), 600)]
    objects = [ObservedObject(coaster.points_W + [0.4, 0.1, 0], coaster.colors, None),
               ObservedObject(board + [0.5, 0.25, 0], np.tile(mug.colors.mean(0), (600, 1)), None),
               ObservedObject(mug.points_W + [0.5, -0.2, 0],
                              np.tile([0.75, 0.12, 0.10], (len(mug.points_W), 1)), None)]
    assert observed_oog(plan, objects).correspondence["o0"] == 1  # Descriptors: the board.
    scene = observed_oog(plan, objects, fit_score=registration_fit(RegistrationConfig()))
    assert scene.correspondence == {"o0": 2, "o1": 0}


def test_a_look_alike_no_grasp_fits_does_not_take_the_grasped_objects_place(kitchen_plan):
    """A cylinder of the demo mug's height and colour but wider than the
    gripper's opening beats a red mug (a novel instance) on descriptors; as
    the plan grasps the mug, the one a grasp fits is taken."""
    plan, _ = kitchen_plan
    mug, coaster = plan.oogs[0].object("o0"), plan.oogs[0].object("o1")
    rng = np.random.default_rng(6)
    height = float(np.percentile(mug.points_W[:, 2], 98))
    a, z = rng.uniform(0, 2 * np.pi, 1500), rng.uniform(0.0, height, 1500)
    wide = np.c_[0.042 * np.cos(a), 0.042 * np.sin(a), z]
    objects = [ObservedObject(coaster.points_W + [0.4, 0.1, 0], coaster.colors, None),
               ObservedObject(wide + [0.5, 0.25, 0], np.tile(mug.colors.mean(0), (1500, 1)), None),
               ObservedObject(mug.points_W - [*mug.points_W[:, :2].mean(0), 0] + [0.5, -0.2, 0],
                              np.tile([0.75, 0.12, 0.10], (len(mug.points_W), 1)), None)]
    fits = gripper_fits(GraspConfig())
    assert [fits(o) for o in objects[1:]] == [False, True]
    assert observed_oog(plan, objects).correspondence["o0"] == 1  # Descriptors: the cylinder.
    scene = observed_oog(plan, objects, graspable=fits)
    assert scene.correspondence == {"o0": 2, "o1": 0}
    off = OrionPolicyConfig().correspondence
    off.ungraspable_cost = 0.0
    assert observed_oog(plan, objects, graspable=fits,
                        correspondence_config=off).correspondence["o0"] == 1


def test_memory_tells_twins_apart():
    """Two red cubes alike, the one a shade nearer the demo's colour far from
    where the policy put the plan's cube: memory picks the one it put there."""
    rng = np.random.default_rng(5)
    cube = rng.uniform([-0.02, -0.02, 0.0], [0.02, 0.02, 0.04], (300, 3))
    plan_objects = [ObjectNode("o0", cube, np.tile([0.8, 0.15, 0.1], (300, 1)))]
    near_colour = ObservedObject(cube + [0.6, 0.3, 0], np.tile([0.8, 0.15, 0.1], (300, 1)), None)
    put_there = ObservedObject(cube + [0.45, -0.4, 0], np.tile([0.75, 0.18, 0.1], (300, 1)), None)
    objects = [near_colour, put_there]
    assert correspond(plan_objects, objects)[0] == {"o0": 0}
    memory = {"o0": np.array([0.46, -0.41, 0.02])}
    assert correspond(plan_objects, objects, memory=memory)[0] == {"o0": 1}


def test_novel_instance_still_corresponds(kitchen_plan):
    """A red, wider, shorter mug in the scene is still the plan's mug."""
    plan, _ = kitchen_plan
    mug = plan.oogs[0].object("o0")
    coaster = plan.oogs[0].object("o1")
    scale = np.array([1.12, 1.12, 0.9])
    red = np.tile([0.75, 0.12, 0.10], (len(mug.points_W), 1))
    objects = [ObservedObject(coaster.points_W + [0.4, 0.1, 0], coaster.colors, None),
               ObservedObject(mug.points_W * scale + [0.5, -0.2, 0], red, None)]
    scene = observed_oog(plan, objects)
    assert scene.correspondence == {"o0": 1, "o1": 0}


# --- matcher -------------------------------------------------------------------

def _oog(contacts, ids=("o0", "o1")):
    return Oog(-1, [ObjectNode(i, np.zeros((1, 3)), np.zeros((1, 3))) for i in ids],
               GraspNode(None, False), [], contacts, [])


def test_matcher_retrieves_the_step_and_completion(kitchen_plan):
    plan, _ = kitchen_plan
    assert plan.oogs[0].object_contacts == [] and plan.oogs[-1].object_contacts == [("o0", "o1")]
    m = match_keyframe(plan, _oog([]))
    assert (m.step, m.keyframe, m.target, m.reference, m.exact, m.complete) == \
        (0, 0, "o0", "o1", True, False)
    final = plan.oogs[-1]
    done = match_keyframe(plan, dc.replace(final, frame=-1))
    assert done.complete and done.step is None
    # Touching the coaster but standing on the table beside it (pushed
    # against it): not done; the step is done again.
    mug, coaster = final.object("o0"), final.object("o1")
    beside = mug.points_W - [0.0, 0.0, mug.points_W[:, 2].min()]
    gap = coaster.points_W[:, 0].max() - beside[:, 0].min()
    beside = beside + [gap + 0.004, 0.0, 0.0]
    scene = dc.replace(final, frame=-1, objects=[dc.replace(mug, points_W=beside), coaster])
    assert not match_keyframe(plan, scene).complete
    again = match_keyframe(plan, scene)
    assert again.step == 0 and "instead of resting on it" in again.reason
    lost = match_keyframe(plan, _oog([], ids=("o1",)))
    assert lost.step is None and not lost.complete
    # Not complete while an object of the final relations is out of view (a
    # second pair, o2 on o3, that the scene does not show).
    two = dc.replace(plan, oogs=plan.oogs[:-1] + [dc.replace(
        plan.oogs[-1], object_contacts=[("o0", "o1"), ("o2", "o3")])])
    assert not match_keyframe(two, _oog([("o0", "o1")])).complete
    # A place ends with the mug let go of (the video ends without the hand on it).
    assert plan.steps[-1].release

    system = OogMatcher(plan)
    context = system.CreateDefaultContext()
    scene = observed_oog(plan, [])
    scene = dc.replace(scene, oog=dc.replace(final, frame=-1))
    system.GetInputPort("observed_oog").FixValue(context, scene)
    assert system.GetOutputPort("keyframe_match").Eval(context).match.complete


# --- registration and warping -----------------------------------------------------

def _moved(points, yaw, p):
    return RigidTransform(RotationMatrix.MakeZRotation(yaw), p).multiply(points.T).T


def test_registration_recovers_a_known_transform(kitchen_plan):
    plan, _ = kitchen_plan
    mug = plan.oogs[0].object("o0").points_W
    rng = np.random.default_rng(1)
    target = _moved(mug, 1.1, [0.5, -0.2, 0.0]) + rng.normal(0, 0.001, mug.shape)
    r = register(mug, target)
    truth = RigidTransform(RotationMatrix.MakeZRotation(1.1), [0.5, -0.2, 0.0])
    # Evaluate on the points (the mug is nearly symmetric about its axis).
    err = np.linalg.norm(r.apply(mug) - truth.multiply(mug.T).T, axis=1)
    assert np.median(err) < 0.004 and r.fitness > 0.8
    again = register(mug, target)
    np.testing.assert_array_equal(again.X.GetAsMatrix4(), r.X.GetAsMatrix4())


def test_registration_fails_clearly_on_unrelated_clouds():
    rng = np.random.default_rng(2)
    line = np.c_[np.linspace(0, 0.3, 200), np.zeros(200), np.zeros(200)]
    blob = rng.normal([0.5, 0.5, 0.5], 0.03, (200, 3))
    with pytest.raises(RegistrationError, match="registration failed"):
        register(line, blob)


def _arc(T=40, K=12, seed=0):
    """A lift-carry-lower keypoint trajectory of a rigid cluster."""
    rng = np.random.default_rng(seed)
    body = rng.uniform(-0.03, 0.03, (K, 3)) + [0, 0, 0.05]
    s = np.linspace(0, 1, T)
    path = np.c_[0.2 * s, 0.1 * s, 0.1 * np.sin(np.pi * s)]
    return body[None] + path[:, None]


def test_warping_hits_the_new_start_and_goal():
    P = _arc()
    S = _moved(P[0], 0.3, [0.4, -0.1, 0.0])
    G = _moved(P[-1], 0.8, [0.1, 0.3, 0.0])
    for W in (warp_translation(P, S, G), warp(P, S, G)):
        np.testing.assert_allclose(W[0], S, atol=1e-9)
        np.testing.assert_allclose(W[-1], G, atol=1e-9)
    # Same start and goal as the demo: the demo itself.
    np.testing.assert_allclose(warp(P, P[0], P[-1]), P, atol=1e-9)
    # Rotation warping turns the path towards the new goal and keeps the lift.
    R = warp_rotation(P, S, G)
    d_demo = P[-1].mean(0) - P[0].mean(0)
    d_new = G.mean(0) - S.mean(0)
    d_out = R[-1].mean(0) - R[0].mean(0)
    cos = d_out[:2] @ d_new[:2] / np.linalg.norm(d_out[:2]) / np.linalg.norm(d_new[:2])
    assert cos > 0.999
    lift = lambda X: X.mean(1)[:, 2].max() - X.mean(1)[0, 2]
    assert abs(lift(R) - lift(P)) < 0.01 and np.linalg.norm(d_demo) > 0


# --- eq. (1) ---------------------------------------------------------------------

def test_drake_solution_matches_the_per_step_optimum():
    P = _arc()
    rng = np.random.default_rng(3)
    noisy = P + rng.normal(0, 0.003, P.shape)  # not rigid: eq. (1) has a residual
    w = np.where(rng.random(P.shape[:2]) < 0.2, 0.1, 1.0)
    motion = optimize_motion(noisy, w)
    optimum = eq1_residual(noisy, closed_form_motion(noisy, w), w)
    assert motion.success and optimum > 0
    assert motion.residual <= 1.01 * optimum
    for X in motion.transforms:  # proper rotations
        assert abs(np.linalg.det(X.rotation().matrix()) - 1) < 1e-9


def test_torch_reference_optimiser_agrees():
    pytest.importorskip("torch")
    from orion_drake.policy.torch_reference import torch_optimize_motion

    P = _arc(T=10)
    noisy = P + np.random.default_rng(4).normal(0, 0.002, P.shape)
    w = np.ones(P.shape[:2])
    optimum = eq1_residual(noisy, closed_form_motion(noisy, w), w)
    assert torch_optimize_motion(noisy, w).residual < 1.5 * optimum


# --- warper + optimiser systems on the robot's view -----------------------------------

def test_warper_and_optimizer_systems_make_a_safe_joint_plan(kitchen_plan, robot_view):
    plan, _ = kitchen_plan
    scene = _perceive(plan, robot_view)
    matcher = OogMatcher(plan)
    mc = matcher.CreateDefaultContext()
    matcher.GetInputPort("observed_oog").FixValue(mc, scene)
    match = matcher.GetOutputPort("keyframe_match").Eval(mc)

    warper = TrajectoryWarper(plan)
    wc = warper.CreateDefaultContext()
    warper.GetInputPort("observed_oog").FixValue(wc, scene)
    warper.GetInputPort("keyframe_match").FixValue(wc, match)
    result = warper.GetOutputPort("warped_step").Eval(wc)
    assert isinstance(result, WarpResult) and result.failure is None, result.failure
    warped = result.warped
    assert isinstance(warped, WarpedStep)
    layout = robot_view["layout"]
    # The warped keypoints start on the mug and end over the coaster.
    assert np.linalg.norm(_centroid_xy(warped.warped_W[0]) - layout["mug"].translation()[:2]) < 0.04
    assert np.linalg.norm(_centroid_xy(warped.warped_W[-1])
                          - layout["coaster"].translation()[:2]) < 0.04

    optimizer = TrajectoryOptimizer(PandaKinematics(), robot_view["q_home"])
    oc = optimizer.CreateDefaultContext()
    optimizer.GetInputPort("warped_step").FixValue(oc, result)
    optimizer.GetInputPort("panda.state").FixValue(oc, np.r_[robot_view["q_home"], np.zeros(7)])
    planned = optimizer.GetOutputPort("step_plan").Eval(oc)
    assert isinstance(planned, StepPlanResult) and planned.failure is None, planned.failure
    step = planned.plan
    assert isinstance(step, StepPlan)
    jp = step.joint_plan
    assert jp.max_joint_step() <= 0.5
    assert set(jp.labels) >= {"pre_grasp", "grasp", "carry", "release", "retreat"}
    grasp_knots = [k for k, lab in enumerate(jp.labels) if lab == "grasp"]
    assert jp.width[grasp_knots[-1]] == 0.0 and jp.width[-1] == 0.08  # close, then open
    p_grasp = step.grasp.X_WG.translation()
    assert np.linalg.norm(p_grasp[:2] - layout["mug"].translation()[:2]) < 0.01
    np.testing.assert_allclose(jp.q[-1], robot_view["q_home"], atol=1e-9)  # ends at home

    # Missing objects come out as a failure status on the port, not an
    # exception, in the policy's own words; the judge calls it missed tracking.
    from orion_drake.rollout import PAPER_FAILURE_MODES

    warper.GetInputPort("observed_oog").FixValue(wc, scene)
    lost = dc.replace(match, unmatched=["o1"])
    warper.GetInputPort("keyframe_match").FixValue(wc, lost)
    failed = warper.GetOutputPort("warped_step").Eval(wc)
    assert failed.warped is None and failed.failure.kind == FailureKind.OBJECT_NOT_SEEN
    assert PAPER_FAILURE_MODES[failed.failure.kind] == MISSED_TRACKING
    optimizer.GetInputPort("warped_step").FixValue(oc, failed)
    assert optimizer.GetOutputPort("step_plan").Eval(oc).failure == failed.failure


# --- the closed loop, wired by hand -----------------------------------------------------

def test_orion_policy_in_a_hand_built_diagram(kitchen_plan, scenario):
    """The user's view: a station and the policy in one DiagramBuilder."""
    from orion_drake.station import MakeStation, camera_intrinsics, station_plant
    from orion_drake.tasks import get_task
    from orion_drake.tasks.base import body_pose

    plan, _ = kitchen_plan
    task = get_task("mug_on_coaster")
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeStation(scenario))
    policy = builder.AddSystem(MakeOrionPolicy(plan, camera_intrinsics(scenario),
                                               np.asarray(scenario.panda.q_home)))
    for name in ("camera0.rgb_image", "camera0.depth_image", "camera0.X_WC"):
        builder.Connect(station.GetOutputPort(name), policy.GetInputPort(name))
    builder.Connect(station.GetOutputPort("panda.state_estimated"), policy.GetInputPort("panda.state"))
    builder.Connect(station.GetOutputPort("hand.state_measured"), policy.GetInputPort("hand.state"))
    builder.Connect(policy.GetOutputPort("panda.desired_state"),
                    station.GetInputPort("panda.desired_state"))
    builder.Connect(policy.GetOutputPort("hand.position_command"),
                    station.GetInputPort("hand.position_command"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant = station_plant(station)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    set_layout(plant, plant_context, task.sample_layout(1))
    simulator.Initialize()
    policy_context = policy.GetMyContextFromRoot(context)
    t = 0.0
    while t < 40.0:
        t += 1.0
        simulator.AdvanceTo(t)
        if policy.GetOutputPort("mode").Eval(policy_context).mode == "done":
            break
    state = policy.GetOutputPort("mode").Eval(policy_context)
    assert state.status == "complete", state.reason
    assert state.steps_done == 1
    # The step's reference (the coaster, not moved) is remembered as it was
    # registered, the warper's starting point at a later step; its target
    # (the mug, moved) is not.
    step = plan.steps[0]
    sequencer = policy.GetSubsystemByName("sequencer")
    remembered = sequencer.GetOutputPort("registration_memory").Eval(
        sequencer.GetMyContextFromRoot(context))
    assert set(remembered) == {step.reference}
    X_WD = remembered[step.reference]
    coaster = body_pose(plant, plant_context, "coaster").translation()
    start = next(g for g in plan.oogs if g.frame == step.start_frame)  # the coaster bare
    demo_coaster = start.object(step.reference).points_W.mean(axis=0)
    assert np.linalg.norm((X_WD.multiply(demo_coaster) - coaster)[:2]) < 0.01
    simulator.AdvanceTo(t + 1.0)
    station_context = station.GetMyContextFromRoot(context)
    outcome = task.evaluate(plant, plant_context,
                            station.GetOutputPort("query_object").Eval(station_context),
                            station.GetOutputPort("contact_results").Eval(station_context))
    assert outcome.success, outcome.reason
    # The policy never read the simulator's ground truth: no such port is wired.
    assert not policy.HasInputPort("plant_state")


# --- longer runs (pytest -m slow) ---------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("seed", range(3, 11))
def test_orion_succeeds_on_more_layouts(kitchen_plan, seed):
    from orion_drake.rollout import run_episode

    _, plan_dir = kitchen_plan
    r = run_episode(policy="orion", seed=seed, plan=plan_dir, progress=False)
    assert r.success, r.reason
    assert r.max_table_penetration_m <= 0.005 and r.joint_limit_violations == 0
    assert r.max_joint_step_rad <= 0.5


@pytest.mark.slow
@pytest.mark.parametrize("policy, perception", [("orion", "oracle"), ("hand-motion", "default"),
                                                ("dense-correspondence", "default")])
def test_ablation_and_baselines_run(kitchen_plan, demos, policy, perception, tmp_path, monkeypatch):
    from orion_drake.rollout import run_episode

    monkeypatch.setenv("ORION_DRAKE_CACHE", str(tmp_path))
    _, plan_dir = kitchen_plan
    kwargs = {"demo": demos["kitchen"]} if policy == "dense-correspondence" else {"plan": plan_dir}
    r = run_episode(policy=policy, seed=0, perception=perception, progress=False,
                    axes=("layout", "camera"), **kwargs)
    assert r.success or r.failure_mode in ("missed_tracking", "missed_grasping",
                                           "unsatisfied_contacts")
    if policy == "orion":
        assert r.success, r.reason
    assert r.max_table_penetration_m <= 0.005 and r.joint_limit_violations == 0


# --- the sequencer on its own ---------------------------------------------------------------

def _run_sequencer(match, step_plan, q0, until=3.0, positions=None):
    from orion_drake.systems.oog_matcher import MatchResult
    from orion_drake.systems.sequencer import OrionSequencer

    q_home = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])
    seq = OrionSequencer(q_home, max_steps=2)
    context = seq.CreateDefaultContext()
    seq.GetInputPort("panda.state").FixValue(context, np.r_[q0, np.zeros(7)])
    seq.GetInputPort("keyframe_match").FixValue(context, MatchResult(match, [], {}, positions or {}))
    seq.GetInputPort("step_plan").FixValue(context, step_plan or StepPlanResult())
    simulator = Simulator(seq, context)
    simulator.Initialize()
    first = seq.GetOutputPort("panda.desired_state").Eval(context)[:7].copy()
    simulator.AdvanceTo(until)
    return seq, context, q_home, first


def test_sequencer_resets_home_then_stops_when_complete():
    from orion_drake.policy.matching import KeyframeMatch

    q0 = np.array([0.3, -0.5, 0.2, -2.0, 0.1, 1.4, 0.5])
    done = KeyframeMatch(True, None, 1, None, None, True, "final contacts hold")
    seq, context, q_home, first = _run_sequencer(done, None, q0)
    np.testing.assert_allclose(first, q0, atol=1e-9)      # starts where the arm is
    state = seq.GetOutputPort("mode").Eval(context)
    assert state.mode == "done" and state.status == "complete" and state.steps_done == 0
    np.testing.assert_allclose(seq.GetOutputPort("panda.desired_state").Eval(context)[:7],
                               q_home, atol=1e-9)         # reset to home first
    assert len(state.decisions) == 1 and state.decisions[0]["complete"]


def test_sequencer_reports_a_failed_decision():
    from orion_drake.policy.matching import KeyframeMatch

    step = KeyframeMatch(False, 0, 0, "o0", "o1", True, "step 0")
    failure = StepPlanResult(failure=Failure(FailureKind.NOT_REGISTERED,
                                             "target o0: registration failed"))
    seen = {"o0": np.array([0.5, 0.1, 0.03]), "o1": np.array([0.4, -0.2, 0.01])}
    seq, context, _, _ = _run_sequencer(step, failure, np.zeros(7), until=6.0, positions=seen)
    state = seq.GetOutputPort("mode").Eval(context)
    assert state.mode == "done" and state.status == "not_registered"
    # What it saw is what it remembers (perception's prior at the next look).
    memory = seq.GetOutputPort("object_memory").Eval(context)
    assert set(memory) == {"o0", "o1"} and np.allclose(memory["o0"], seen["o0"])
    assert "registration failed" in state.reason
    assert seq.GetOutputPort("hand.position_command").Eval(context)[0] == 0.08


def test_a_target_set_down_goes_down_its_last_centimetres_straight():
    """A carry that comes down onto its goal sideways (a block coming in over
    a slot's wall) ends in a straight descent of ``place_descent``; a short
    slide that never rises that high is left as it is."""
    from orion_drake.policy.placement import descend_onto_goal

    goal = np.array([0.45, -0.43, 0.08])
    path = [RigidTransform(goal + [-0.1 * (1 - s), 0.0, 0.12 * (1 - s)])
            for s in np.linspace(0.0, 1.0, 11)]
    out = descend_onto_goal(path, 0.03)
    np.testing.assert_allclose(out[-1].translation(), goal)
    np.testing.assert_allclose(out[-2].translation(), goal + [0, 0, 0.03])
    # Nothing between the start and that pose dips below it.
    assert all(X.translation()[2] >= goal[2] + 0.03 - 1e-9 for X in out[1:-1])
    # A path that comes down beside the goal and slides in along the deck
    # (complex boat, kitchen demo) is kept above that height after its top.
    dip = [RigidTransform(goal + d) for d in
           ([-0.1, 0, 0.0], [-0.08, 0, 0.12], [-0.05, 0, 0.0], [-0.03, 0, 0.0], [-0.01, 0, 0.04],
            [0, 0, 0])]
    out = descend_onto_goal(dip, 0.03)
    assert [round(X.translation()[2] - goal[2], 3) for X in out] == \
        [0.0, 0.12, 0.03, 0.03, 0.04, 0.03, 0.0]
    np.testing.assert_allclose(out[-2].translation(), goal + [0, 0, 0.03])
    slide = [RigidTransform(goal + [-0.05 * (1 - s), 0.0, 0.01 * (1 - s)])
             for s in np.linspace(0.0, 1.0, 6)]
    assert descend_onto_goal(slide, 0.03) is slide


def test_a_carry_beyond_the_wrist_range_is_made_with_the_jaws_turned():
    """A cream cheese box turned 175 deg on its way (rearrange_mug_box seed 3):
    held as first chosen, the carry runs the wrist out of its range; the same
    grasp turned a half turn about the approach axis makes the whole step."""
    from orion_drake.oog import Step
    from orion_drake.policy import step_planning as sp
    from orion_drake.policy.registration import Registration

    rng = np.random.default_rng(0)
    half = np.array([0.0475, 0.0275, 0.02])
    u = rng.uniform(-1, 1, (1500, 3)) * half
    face = rng.integers(0, 3, len(u))
    u[np.arange(len(u)), face] = np.sign(u[np.arange(len(u)), face]) * half[face]
    start, goal = np.array([0.41, 0.21, 0.02]), np.array([0.51, -0.25, 0.02])
    box = u @ RotationMatrix.MakeZRotation(np.pi / 2).matrix().T + start
    keypoints = box[rng.choice(len(box), 20, replace=False)]
    path = np.array([(keypoints - start) @ RotationMatrix.MakeZRotation(np.radians(175) * s).matrix().T
                     + start + s * (goal - start) + [0, 0, 0.12 * np.sin(np.pi * s)]
                     for s in np.linspace(0, 1, 30)])
    fit = Registration(RigidTransform(), 1.0, 0.001, "test", 0.0, 1.0, 1, [])
    warped = WarpedStep(Step("box", "plate", 0, 30, "closed"), path, np.ones(path.shape[:2]),
                        fit, fit, None, box, box)
    kinematics = PandaKinematics()
    q_home = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
    first = sp.plan_grasp(box, None, kinematics.X_WBase.translation(), box)
    motion = optimize_motion(path, np.ones(path.shape[:2]))
    with pytest.raises(StepFailure) as failed:
        sp._joint_plan(first, motion, warped, kinematics, q_home, q_home, OrionPolicyConfig())
    assert failed.value.phase == "carry"

    step = sp.plan_step(warped, kinematics, q_home, q_home)
    x_first = first.X_WG.rotation().matrix()[:, 0]
    np.testing.assert_allclose(step.grasp.X_WG.rotation().matrix()[:, 0], -x_first, atol=1e-9)
    np.testing.assert_allclose(step.grasp.X_WG.translation(), first.X_WG.translation())
    # The box's grasp point ends over the goal, and the arm ends at home.
    p_end = step.tool_poses[-1].translation()
    assert np.linalg.norm(p_end[:2] - goal[:2]) < 0.05
    np.testing.assert_allclose(step.joint_plan.q[-1], q_home, atol=1e-9)


def test_a_square_block_is_grasped_at_the_centre_of_its_flat_top():
    """The red block as the robot saw it and its demo cloud registered onto it
    (complex boat seed 4, all axes; block centre (0.532, 0.028) m): its two
    seen sides also lie on a circle of 3.9 cm, whose centre is 1.7 cm off,
    and the block pivoted out of the off-centre grasp. Its flat square top,
    all of it seen, gives the centre. A can stays a cylinder."""
    from pathlib import Path

    from orion_drake.policy.grasping import plan_grasp

    views = np.load(Path(__file__).parent / "data" / "block_seen_and_registered.npz",
                    allow_pickle=False)
    grasp = plan_grasp(views["observed_W"].astype(float), None, np.zeros(3),
                       views["demo_W"].astype(float))
    assert grasp.centre_method == "rectangle"
    assert np.linalg.norm(grasp.X_WG.translation()[:2] - [0.532, 0.028]) < 0.003

    rng = np.random.default_rng(1)
    angle = rng.uniform(-0.6 * np.pi, 0.6 * np.pi, 800)   # the side the camera sees
    side = np.c_[0.03 * np.cos(angle), 0.03 * np.sin(angle), rng.uniform(0, 0.075, 800)]
    r, a = 0.03 * np.sqrt(rng.uniform(0, 1, 300)), rng.uniform(0, 2 * np.pi, 300)
    lid = np.c_[r * np.cos(a), r * np.sin(a), np.full(300, 0.075)]
    can = np.vstack([side, lid]) + [0.4, -0.1, 0.0]
    grasp = plan_grasp(can, None, np.zeros(3))
    assert grasp.centre_method == "circle"
    assert np.linalg.norm(grasp.X_WG.translation()[:2] - [0.4, -0.1]) < 0.002


def test_a_box_is_grasped_across_two_faces_never_across_a_corner():
    """A juice box with a 4.5 cm square section standing at 45 deg to the
    direction from the robot base (pour_juice seed 600006, all axes): with
    the palm along that direction the jaws closed across its corners
    (6.3 cm), the box turned between them and slipped out. Aligned with its
    faces they close on two opposite faces, 4.5 cm apart, whatever the box's
    turn; ``narrowest: false`` gives the corner grasp back. A cube's other
    pair of faces is the alternative grasp."""
    from orion_drake.policy.grasping import plan_grasp

    rng = np.random.default_rng(3)
    half = np.array([0.0225, 0.0225, 0.0615])
    u = rng.uniform(-1, 1, (3000, 3)) * half
    face = rng.integers(0, 3, len(u))
    u[np.arange(len(u)), face] = np.sign(u[np.arange(len(u)), face]) * half[face]
    u = u[(u[:, 0] < half[0] - 1e-9) | (u[:, 1] < half[1] - 1e-9)]   # the camera's side

    def box_at(yaw):   # the box at (0.5, 0) m, the base at the origin
        return u @ RotationMatrix.MakeZRotation(yaw).matrix().T + [0.5, 0.0, half[2]]

    for yaw in np.radians([45.0, 30.0, -10.0]):
        grasp = plan_grasp(box_at(yaw), None, np.zeros(3))
        assert grasp.centre_method == "rectangle"
        # Within narrowest_tolerance of the narrowest width: about a face.
        assert abs(grasp.width - 0.045) < 0.0055, (np.degrees(yaw), grasp.width)
        x_G = grasp.X_WG.rotation().matrix()[:2, 0]
        off = np.degrees(np.arctan2(x_G[1], x_G[0]) - yaw) % 90.0
        assert min(off, 90.0 - off) < 11.0, np.degrees(yaw)
    grasp = plan_grasp(box_at(np.radians(45.0)), None, np.zeros(3))
    assert len(grasp.alternatives) == 1
    x_G = grasp.X_WG.rotation().matrix()[:2, 0]
    x_A = grasp.alternatives[0].X_WG.rotation().matrix()[:2, 0]
    assert abs(x_A @ x_G) < 0.27                                   # the other pair of faces
    corner = plan_grasp(box_at(np.radians(45.0)), None, np.zeros(3),
                        config=GraspConfig(narrowest=False))
    assert corner.width > 0.055


def test_tilt_on_the_way_is_noise_a_tilt_at_the_end_is_kept():
    """A part hidden in the hand may seem to tip on the way and come back
    upright: set down, it is carried upright. A pour ends tilted: kept."""
    from orion_drake.policy.placement import tilt_deg as _tilt_deg
    from orion_drake.policy.step_planning import _upright_if_noise

    def tilted(deg):
        return RigidTransform(RotationMatrix.MakeZRotation(0.5) @ RotationMatrix.MakeYRotation(
            np.radians(deg)), [0.1, 0.0, 0.05])

    noisy = [tilted(0), tilted(30), tilted(10)]
    p_WC = np.array([0.45, -0.2, 0.04])   # the keypoints' centroid, half a metre out
    out = _upright_if_noise(noisy, 28.0, p_WC)
    assert all(_tilt_deg(X.rotation().matrix()) < 1e-9 for X in out)
    # The centroid goes where the demo took it (cheese_on_plate seed 6, all
    # axes: with the transforms' translations kept instead, the box was
    # dragged along the table into the plate).
    for X, Y in zip(out, noisy):
        np.testing.assert_allclose(X.multiply(p_WC), Y.multiply(p_WC), atol=1e-12)
    pour = [tilted(0), tilted(20), tilted(34)]
    assert _upright_if_noise(pour, 28.0, p_WC) is pour


def test_the_carry_clears_an_object_in_its_way():
    """A part in the boat's front slot stands under the straight carry to the
    back slot: the waypoints over it are raised so that the carried block
    passes 2 cm above it; the grasp and the release stay where they were."""
    from orion_drake.policy.placement import clear_obstacles

    rng = np.random.default_rng(3)
    block = rng.uniform([-0.02, -0.02, 0.0], [0.02, 0.02, 0.065], (300, 3))
    chimney = rng.uniform([0.185, -0.015, 0.035], [0.215, 0.015, 0.1], (200, 3))
    R = RotationMatrix.MakeXRotation(np.pi)
    grip = np.array([0.0, 0.0, 0.05])  # The tool 5 cm up the block.
    path = [RigidTransform(R, grip + [x, 0.0, 0.04]) for x in np.linspace(0.0, 0.3, 31)]
    path[0] = RigidTransform(R, grip)
    path[-1] = RigidTransform(R, grip + [0.3, 0.0, 0.035])
    out = clear_obstacles(path, block, chimney, 0.02, 0.15)
    assert out[0].IsExactlyEqualTo(path[0]) and out[-1].IsExactlyEqualTo(path[-1])
    from scipy.spatial import cKDTree

    X0inv = out[0].inverse()
    raised = 0
    for X in out[1:-1]:
        P = (X @ X0inv).multiply(block.T).T
        d, _ = cKDTree(P[:, :2]).query(chimney[:, :2], k=1)
        if (d < 0.015).any():  # Over the chimney: 2 cm above its top.
            raised += 1
            assert P[:, 2].min() >= chimney[d < 0.015, 2].max() + 0.02 - 1e-9
    assert raised >= 5
    # Nothing in the way: the path as it was.
    assert all(a.IsExactlyEqualTo(b) for a, b in
               zip(clear_obstacles(path, block, chimney + [0, 0.5, 0], 0.02, 0.15), path))


def test_an_object_cut_by_the_image_border_is_still_proposed_to_the_robot():
    """Looking straight down from 0.8 m at a table with a 5 cm box half out of
    view: a demo's first frame drops the cut cluster (it is an arm, or an
    object not fully in view); the robot's view keeps it (the arm is masked
    out), so a plate at the view's edge is still found."""
    from orion_drake.perception.objects import FirstFrame, GeometricProposer, TablePlane

    H, W, f = 240, 320, 300.0
    K = np.array([[f, 0, W / 2], [0, f, H / 2], [0, 0, 1]])
    X_WC = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0, 0, 0.8])
    depth = np.full((H, W), 0.8, np.float32)
    v, u = np.mgrid[0:H, 0:W]
    x, y = (u - W / 2) / f * 0.75, (v - H / 2) / f * 0.75  # On the box top, in C.
    box = (x > 0.36) & (np.abs(y) < 0.025)  # Cut by the right border (x < 0.4).
    inside = (np.abs(x + 0.1) < 0.025) & (np.abs(y) < 0.025)
    depth[box | inside] = 0.75
    frame = FirstFrame(np.full((H, W, 3), 128, np.uint8), depth, K, TablePlane(X_WC.inverse(), 1.0))
    assert len(GeometricProposer(min_points=20).propose(frame)) == 1
    kept = GeometricProposer(min_points=20, keep_border_cut=True).propose(frame)
    assert len(kept) == 2 and any(m.mask[:, -1].any() for m in kept)


def _pot_and_vase(rng):
    """A pot (radius 3.2 cm, 8.8 cm high) as a camera sees it on the table
    (one side and its top), and a vase whose opening (throat 3.8 cm, rim
    4.7 cm high, floor 8 mm) the camera sees from above, centred at the origin."""
    angle = rng.uniform(-0.6 * np.pi, 0.6 * np.pi, 800)
    side = np.c_[0.032 * np.cos(angle), 0.032 * np.sin(angle), rng.uniform(0.004, 0.088, 800)]
    r, a = 0.03 * np.sqrt(rng.uniform(0, 1, 300)), rng.uniform(0, 2 * np.pi, 300)
    pot = np.vstack([side, np.c_[r * np.cos(a), r * np.sin(a), np.full(300, 0.088)]])
    r, a = rng.uniform(0.038, 0.05, 1500), rng.uniform(0, 2 * np.pi, 1500)
    chamfer = np.c_[r * np.cos(a), r * np.sin(a), 0.035 + (r - 0.038)]
    r, a = 0.038 * np.sqrt(rng.uniform(0, 1, 600)), rng.uniform(0, 2 * np.pi, 600)
    floor = np.c_[r * np.cos(a), r * np.sin(a), np.full(600, 0.008)]
    return pot, np.vstack([chamfer, floor])


def test_a_pot_goes_into_the_vase_straight_down_from_above_its_rim():
    """The demo's pot comes down into the vase while still moving sideways,
    and caught the rim (succulents seeds 3 and 4, all axes): a target set
    into an opening goes in straight down from above the rim. Set on a flat
    dish (its lip under ``insertion_depth`` above the goal), it keeps the
    demo's own approach."""
    from orion_drake.oog import Step
    from orion_drake.policy import placement
    from orion_drake.policy import step_planning as sp
    from orion_drake.policy.registration import Registration

    rng = np.random.default_rng(5)
    pot, vase = _pot_and_vase(rng)
    start, opening = np.array([0.42, 0.18, 0.0]), np.array([0.50, -0.22, 0.0])
    pot_W, vase_W = pot + start, vase + opening
    goal_shift = opening - start + [0.0, 0.0, 0.008]     # bottom onto the inner floor
    X_goal = RigidTransform(goal_shift)
    rim = placement.rim_height(pot_W, X_goal, vase_W, 0.02)
    assert abs(rim - 0.039) < 0.004
    r, a = 0.1 * np.sqrt(rng.uniform(0, 1, 2000)), rng.uniform(0, 2 * np.pi, 2000)
    plate_W = np.c_[r * np.cos(a), r * np.sin(a), np.full(2000, 0.012)] + opening
    plate_W[:200, 0], plate_W[:200, 2] = opening[0] + 0.05, 0.013   # a low lip
    descent = placement.StraightDescent()
    assert placement.rim_height(pot_W, X_goal, plate_W, 0.02) < descent.insertion_depth

    keypoints = pot_W[rng.choice(len(pot_W), 20, replace=False)]
    # Up 15 cm, and down into the opening while still moving sideways.
    s = np.linspace(0, 1, 30)[:, None, None]
    path = keypoints + s * goal_shift + np.array([0, 0, 0.15])[None, None] * np.sin(np.pi * s)
    fit = Registration(RigidTransform(), 1.0, 0.001, "test", 0.0, 1.0, 1, [])
    kinematics = PandaKinematics()
    q_home = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
    config = OrionPolicyConfig()
    config.placement.rules = [r for r in config.placement.rules
                              if not isinstance(r, placement.FinalLift)]
    into_vase = WarpedStep(Step("pot", "vase", 0, 30, "closed"), path, np.ones(path.shape[:2]),
                           fit, fit, None, pot_W, pot_W, reference_points_W=vase_W)
    poses = sp.plan_step(into_vase, kinematics, q_home, q_home, config).tool_poses
    end = poses[-1].translation()
    above = poses[-2].translation()
    np.testing.assert_allclose(above[:2], end[:2], atol=1e-9)
    height = rim + descent.insertion_clearance
    np.testing.assert_allclose(above[2] - end[2], height, atol=1e-9)
    apex = int(np.argmax([X.translation()[2] for X in poses]))
    assert all(X.translation()[2] >= end[2] + height - 1e-9 for X in poses[apex:-1])
    # The demo's own sideways approach had poses below that.
    onto_plate = dc.replace(into_vase, reference_points_W=plate_W)
    own = sp.plan_step(onto_plate, kinematics, q_home, q_home, config).tool_poses
    assert min(X.translation()[2] for X in own[apex:-1]) < end[2] + height - 0.01
    assert np.linalg.norm(own[-2].translation()[:2] - end[:2]) > 1e-3


def test_a_goal_off_a_slot_is_moved_into_it():
    """A boat's slot leaves a block 1.2 cm on each side; the warped goal can
    be 1.4 cm off (complex boat seed 21, all axes: the block landed on the
    slot's wall). The goal is moved the least that keeps the block's
    footprint 4 mm clear of the walls; a goal already clear, or one over a
    flat plate, stays."""
    from orion_drake.policy.placement import fit_goal_shift, shift_goal

    rng = np.random.default_rng(2)
    # The block (4 x 4 x 6.5 cm) as the camera sees it: its top and two sides.
    top = np.c_[rng.uniform(-0.02, 0.02, (400, 2)), np.full(400, 0.065)]
    side_x = np.c_[np.full(200, 0.02), rng.uniform(-0.02, 0.02, 200), rng.uniform(0.003, 0.065, 200)]
    side_y = np.c_[rng.uniform(-0.02, 0.02, 200), np.full(200, -0.02), rng.uniform(0.003, 0.065, 200)]
    start = np.array([0.5, 0.3, 0.0])
    block_W = np.vstack([top, side_x, side_y]) + start
    # The slot: a deck at 3.5 cm, walls 6 mm thick round a 6.4 cm opening, 1.5 cm high.
    slot = np.array([0.46, -0.16])
    u = rng.uniform(-0.038, 0.038, (6000, 2))
    ring = u[np.abs(u).max(axis=1) > 0.032]
    walls = np.c_[ring + slot, rng.uniform(0.035, 0.05, len(ring))]
    deck = np.c_[rng.uniform(-0.1, 0.1, (3000, 2)) + slot, np.full(3000, 0.035)]
    deck = deck[np.abs(deck[:, :2] - slot).max(axis=1) > 0.038]
    boat_W = np.vstack([walls, deck, np.c_[rng.uniform(-0.032, 0.032, (500, 2)) + slot,
                                          np.full(500, 0.035)]])

    def shift_for(goal_xy, reference):
        X = RigidTransform(np.r_[goal_xy, 0.035] - start)
        return fit_goal_shift(block_W, X, reference, 0.007, 0.02, 0.004)

    off = slot + [0.014, 0.004]
    s = shift_for(off, boat_W)
    moved = off + s
    # Clear of the walls by 4 mm (to the 2 mm grid): within 8 mm of the centre.
    assert np.all(np.abs(moved - slot) <= 0.008 + 1e-9), moved - slot
    assert np.linalg.norm(s) < 0.014
    assert not shift_for(slot + [0.003, -0.002], boat_W).any()
    plate = np.c_[rng.uniform(-0.1, 0.1, (3000, 2)) + slot, np.full(3000, 0.012)]
    X = RigidTransform(np.r_[off, 0.012] - start)
    assert not fit_goal_shift(block_W, X, plate, 0.007, 0.02, 0.004).any()

    # The carry's poses move by the share of the path they have come.
    path = [RigidTransform([0.1 * i, 0.0, 0.1]) for i in range(5)]
    out = shift_goal(path, np.array([0.0, 0.01]))
    assert [round(X.translation()[1], 4) for X in out] == [0.0, 0.0025, 0.005, 0.0075, 0.01]
    assert out[0].IsExactlyEqualTo(path[0])


def _divided_plate(rng, n_top: int, n_rib: int):
    """A divided plate's cloud in its own frame (m): its top (a 13 cm disc at
    1.2 cm) and its rib (an 8 mm high line 2.5 cm off the centre)."""
    r, a = 0.13 * np.sqrt(rng.uniform(0, 1, n_top)), rng.uniform(0, 2 * np.pi, n_top)
    top = np.c_[r * np.cos(a), r * np.sin(a), np.full(n_top, 0.012)]
    rib = np.c_[np.full(n_rib, -0.025) + rng.uniform(-0.003, 0.003, n_rib),
                rng.uniform(-0.11, 0.11, n_rib), np.full(n_rib, 0.02)]
    return top, rib


def test_a_divided_plate_is_registered_by_its_rib():
    """A round plate fits at any yaw, its 8 mm rib at one: of the equally
    good registrations, those that lay the demo's rib on the observed one
    are kept (prepare_breakfast seed 15, all axes: the plate was taken
    115 deg off and the box set in its small area)."""
    from orion_drake.policy.registration import Hypothesis
    from orion_drake.policy.step_planning import _same_relief

    rng = np.random.default_rng(4)
    top, rib = _divided_plate(rng, 4000, 300)
    demo = np.vstack([top, rib])
    X_true = RigidTransform(RotationMatrix.MakeZRotation(0.7), [0.45, -0.25, 0.0])
    observed = X_true.multiply(demo.T).T + rng.normal(0, 0.0005, demo.shape)
    about_centre = [X_true @ RigidTransform(RotationMatrix.MakeZRotation(t)) for t in
                    np.radians([0.0, 115.0, 180.0, -90.0])]
    hyps = [Hypothesis(X, 0.9, 0.001, "test", 0.0, 0.9) for X in about_centre]
    kept = _same_relief(hyps, demo, observed, WarpingConfig(relief_symmetry=True))
    assert [h.X.IsExactlyEqualTo(X_true) for h in kept] == [True]
    # A coaster (no relief): every yaw stays.
    flat = top[:, :] * [0.4, 0.4, 0.5]
    assert len(_same_relief(hyps, flat, X_true.multiply(flat.T).T, WarpingConfig())) == 4


def test_a_plate_half_hidden_is_registered_as_it_was_seen_before():
    """With the box standing on the divided plate, the plate's cloud fits
    about as well at many yaws; the registration started from the policy's
    earlier one (of the plate bare) is taken when it scores near the best,
    and not when the plate has since been moved away from it."""
    from orion_drake.policy.registration import PRIOR, yaw_of
    from orion_drake.policy.step_planning import remembered_hypothesis

    rng = np.random.default_rng(5)
    demo = np.vstack(_divided_plate(rng, 1500, 100))
    # The box hides the rib and the middle of the large area from the camera.
    hidden = (demo[:, 0] > -0.05) & (demo[:, 0] < 0.1) & (np.abs(demo[:, 1]) < 0.07)
    X_true = RigidTransform(RotationMatrix.MakeZRotation(2.0), [0.45, 0.05, 0.0])
    observed = X_true.multiply(demo[~hidden].T).T + rng.normal(0, 0.0005, (int((~hidden).sum()), 3))
    reg = register(demo[~hidden], observed, priors=[X_true])
    h = remembered_hypothesis(reg, 0.05)
    assert h is not None and h.method == PRIOR
    assert np.linalg.norm(h.X.translation() - X_true.translation()) < 0.005
    assert abs(np.angle(np.exp(1j * (yaw_of(h.X) - 2.0)))) < np.radians(3.0)
    # Moved 15 cm since: the prior refines to a poor fit and is not taken.
    moved = observed + [0.15, 0.0, 0.0]
    assert remembered_hypothesis(register(demo[~hidden], moved, priors=[X_true]), 0.05) is None


def test_a_bare_plate_seen_at_a_slant_is_registered_by_its_rib():
    """Recorded from prepare_breakfast seed 7 (all axes), the box's step: the
    bare divided plate's cloud fits within 0.02 at yaws 30 deg apart, and only
    one of them lays the demo plate's rib on the observed rib as well as it
    can be laid; the ones that lay an eighth of it fewer (a rib crossed at the
    plate's centre) are not symmetries of the plate (taken, the box went into
    the small area)."""
    from pathlib import Path
    from types import SimpleNamespace

    from orion_drake.policy.registration import yaw_of
    from orion_drake.policy.step_planning import _same_relief

    rec = np.load(Path(__file__).parent / "data" / "plate_seen_bare_prepare_breakfast7.npz",
                  allow_pickle=False)
    hyps = [SimpleNamespace(X=RigidTransform(X), score=s)
            for X, s in zip(rec["X_hypotheses"], rec["scores"])]
    near = [h for h in hyps if h.score >= hyps[0].score - WarpingConfig().symmetric_tolerance]
    assert len({round(np.degrees(yaw_of(h.X))) for h in near}) > 3  # many yaws fit
    kept = _same_relief(near, rec["demo_plate_W"], rec["observed_plate_W"], WarpingConfig())
    yaws = np.degrees([yaw_of(h.X) for h in kept])
    assert len(kept) >= 1 and np.all(np.abs(yaws - -89.9) < 5.0), yaws


def test_a_round_target_is_carried_again_without_its_turn_when_the_carry_fails():
    """A can carried with a 170 deg turn about its axis (peas_on_plate seeds
    600000 and 600003, all axes: no IK solution for the carry with the jaws
    either way): a round object arrives as well unturned; the motion without
    its turn about the can's axis puts the can's axis where it went, its
    tilt kept, and the wrist does not turn. A box keeps its turn."""
    from orion_drake.policy.grasping import Grasp
    from orion_drake.policy.step_planning import _ways_to_carry, without_turn
    from orion_drake.policy.trajectory_optimization import ObjectMotion

    p_WA = np.array([0.45, 0.1, 0.04])
    axis = np.array([[p_WA[0], p_WA[1], 0.0], [p_WA[0], p_WA[1], 0.08]])

    def step(s):  # turn about the can's axis, lift and move; tilt at the end
        R = RotationMatrix.MakeZRotation(np.radians(170) * s) @ RotationMatrix.MakeXRotation(0.2 * s)
        c = np.array([p_WA[0], p_WA[1], 0.0])
        return RigidTransform([0.1 * s, 0.2 * s, 0.05 * s]) @ RigidTransform(R, c - R.multiply(c))

    motion = ObjectMotion([step(s) for s in np.linspace(0, 1, 6)], 0.0, "test", 0.0, True)
    out = without_turn(motion, p_WA)
    for X, Y in zip(motion.transforms, out.transforms):
        np.testing.assert_allclose(X.multiply(axis.T), Y.multiply(axis.T), atol=1e-9)
        R = Y.rotation().matrix()
        assert abs(np.degrees(np.arctan2(R[1, 0], R[0, 0]))) < 1.0  # no turn about z
        tilt = np.degrees(np.arccos(np.clip(R[2, 2], -1, 1)))
        np.testing.assert_allclose(tilt, np.degrees(np.arccos(X.rotation().matrix()[2, 2])),
                                   atol=1e-6)
    can = Grasp(RigidTransform(p_WA), 0.066, "circle")
    box = Grasp(RigidTransform(p_WA), 0.045, "rectangle")
    placed = _placed_step(release=True)
    assert len(list(_ways_to_carry(can, motion, placed, OrionPolicyConfig()))) == 4
    ways = list(_ways_to_carry(box, motion, placed, OrionPolicyConfig()))
    assert len(ways) == 2 and all(m is motion for _, m in ways)


def _bowl(centre=(0.5, 0.1), radius=0.06, height=0.06, n=1500, seed=0) -> np.ndarray:
    """Points (W, m) on the camera's half of a bowl's wall."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-0.6 * np.pi, 0.6 * np.pi, n)
    z = rng.uniform(0.0, height, n)
    r = radius * (0.7 + 0.3 * z / height)
    return np.c_[centre[0] + r * np.cos(a), centre[1] + r * np.sin(a), z]


def _placed_step(release: bool, reference: np.ndarray | None = None) -> WarpedStep:
    from orion_drake.oog import Step
    from orion_drake.policy.registration import Registration

    fit = Registration(RigidTransform(), 1.0, 0.001, "test", 0.0, 1.0, 1, [])
    target = np.zeros((20, 3))
    return WarpedStep(Step("box", "bowl", 0, 6, "closed"), np.zeros((6, 20, 3)),
                      np.ones((6, 20)), fit, fit, None, target, target, release=release,
                      reference_points_W=reference)


def test_a_pour_with_no_joint_plan_is_tried_from_other_sides_of_a_round_reference():
    """A juice box poured steeply into a bowl (pour_juice seed 600006, all
    axes: no IK solution for the carry with the jaws either way): the bowl
    is round, so the pour does as well from another side of it. The turned
    motion starts where it did, ends as far from the bowl's axis and as
    tilted, its tilt still towards the axis; a box-shaped reference, or a
    target let go at the end, keeps the motion as it is."""
    from orion_drake.policy.grasping import Grasp
    from orion_drake.policy.step_planning import _ways_to_carry, round_axis, turned_about
    from orion_drake.policy.trajectory_optimization import ObjectMotion

    bowl = _bowl()
    np.testing.assert_allclose(round_axis(bowl, 0.8), [0.5, 0.1], atol=0.003)
    rng = np.random.default_rng(2)
    side = np.c_[rng.uniform(0.4, 0.5, 800), np.full(800, 0.05), rng.uniform(0, 0.06, 800)]
    front = np.c_[np.full(800, 0.4), rng.uniform(0.05, 0.12, 800), rng.uniform(0, 0.06, 800)]
    assert round_axis(np.vstack([side, front]), 0.8) is None     # a box's two seen faces

    p_WO = np.array([0.35, -0.15, 0.09])    # the box's grasp point, 28 cm from the bowl
    c = np.array([0.5, 0.1, 0.0])

    def step(s):   # carried to beside the bowl and tilted 66 deg towards its axis
        towards = np.arctan2(*(c - p_WO)[1::-1])
        R = RotationMatrix.MakeZRotation(towards) @ RotationMatrix.MakeYRotation(
            np.radians(66) * s) @ RotationMatrix.MakeZRotation(-towards)
        end = c + 0.09 * (p_WO - c) / np.linalg.norm((p_WO - c)[:2]) * [1, 1, 0] + [0, 0, 0.18]
        return RigidTransform(p_WO + s * (end - p_WO)) @ RigidTransform(R) @ RigidTransform(-p_WO)

    motion = ObjectMotion([step(s) for s in np.linspace(0, 1, 8)], 0.0, "test", 0.0, True)
    out = turned_about(motion, c, np.radians(60), p_WO)
    np.testing.assert_allclose(out.transforms[0].GetAsMatrix4(), motion.transforms[0].GetAsMatrix4(),
                               atol=1e-9)
    before, after = motion.transforms[-1], out.transforms[-1]
    q0, q1 = before.multiply(p_WO), after.multiply(p_WO)
    np.testing.assert_allclose(np.linalg.norm((q1 - c)[:2]), np.linalg.norm((q0 - c)[:2]), atol=1e-9)
    turn = np.angle(complex(*(q1 - c)[:2]) / complex(*(q0 - c)[:2]))
    np.testing.assert_allclose(np.degrees(turn), 60.0, atol=1e-6)
    np.testing.assert_allclose(after.rotation().matrix()[2, 2], before.rotation().matrix()[2, 2],
                               atol=1e-9)                      # as tilted

    box = Grasp(RigidTransform(p_WO), 0.045, "rectangle")
    config = OrionPolicyConfig()
    ways = list(_ways_to_carry(box, motion, _placed_step(False, bowl), config))
    assert len(ways) == 2 + 2 * len(config.motion.pour_turns_deg)
    for released, reference in ((True, bowl), (False, np.vstack([side, front])), (False, None)):
        assert len(list(_ways_to_carry(box, motion, _placed_step(released, reference), config))) == 2
