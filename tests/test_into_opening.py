"""The placement rule that sets a target into its reference's opening
(policy.placement.IntoOpening), on clouds made in Python."""

import numpy as np

from orion_drake.policy.placement import IntoOpening, PlacementContext, find_opening


def _box_walls(centre, half, height, floor=0.008, spacing=0.004):
    """A hollow square vase (W, m): four walls to ``height`` and an inner
    floor, the opening centred at ``centre`` (xy), inner half width ``half``."""
    g = np.arange(-half - 0.02, half + 0.02 + 1e-9, spacing)
    X, Y = np.meshgrid(g, g)
    X, Y = X.ravel(), Y.ravel()
    inner = (np.abs(X) < half) & (np.abs(Y) < half)
    walls = np.column_stack([X[~inner], Y[~inner], np.full((~inner).sum(), height)])
    floor_pts = np.column_stack([X[inner], Y[inner], np.full(inner.sum(), floor)])
    return np.vstack([walls, floor_pts]) + [centre[0], centre[1], 0.0]


def _pot(radius=0.03, height=0.08):
    t = np.linspace(0, 2 * np.pi, 60)
    z = np.linspace(0, height, 10)
    T, Z = np.meshgrid(t, z)
    return np.column_stack([radius * np.cos(T).ravel(), radius * np.sin(T).ravel(), Z.ravel()])


def test_the_opening_is_found_and_the_goal_set_on_its_floor():
    vase = _box_walls((0.40, 0.10), 0.038, 0.047)
    pot = _pot() + [0.20, -0.10, 0.0]
    S = pot[::7]
    # The demo's goal: 3 cm off the opening and 6 cm too high (another vase).
    G = S + [0.40 + 0.025 - 0.20, 0.10 + 0.01 + 0.10, 0.06]
    context = PlacementContext(pot, vase, None, True, True, ends_inside=True)
    out = IntoOpening().adjust_goal(S, G, context)
    shift = out.mean(axis=0) - S.mean(axis=0)
    assert np.allclose(shift[:2] + [0.20, -0.10], [0.40, 0.10], atol=0.004)
    assert abs(shift[2] - 0.008) < 1e-6  # Bottom on the inner floor.


def test_no_opening_on_a_plate_and_the_rule_waits_for_its_flag():
    plate = np.column_stack([np.random.default_rng(0).uniform(-0.1, 0.1, (800, 2)), np.full(800, 0.01)])
    assert find_opening(np.zeros(2), 0.033, plate, IntoOpening()) is None
    vase = _box_walls((0.0, 0.0), 0.038, 0.047)
    pot = _pot()
    S = pot[::7]
    G = S + [0.01, 0.0, 0.06]
    off = PlacementContext(pot, vase, None, True, True, ends_inside=False)
    assert np.array_equal(IntoOpening().adjust_goal(S, G, off), G)


def test_a_wandering_carry_is_pulled_in_and_a_straight_one_is_kept():
    from pydrake.math import RigidTransform

    from orion_drake.policy.placement import bound_carry

    straight = [RigidTransform([x, 0.0, 0.05]) for x in np.linspace(0.4, 0.6, 11)]
    assert bound_carry(straight, 0.15, 0.30) is straight
    wander = [RigidTransform([0.4 + 0.02 * i, 0.3 * np.sin(np.pi * i / 10), 0.05 + 0.5 * np.sin(np.pi * i / 10)])
              for i in range(11)]
    out = bound_carry(wander, 0.15, 0.30)
    assert max(abs(X.translation()[1]) for X in out) <= 0.15 + 1e-9
    assert max(X.translation()[2] for X in out) <= 0.35 + 1e-9
    assert np.allclose(out[0].translation(), wander[0].translation())
    assert np.allclose(out[-1].translation(), wander[-1].translation())


def test_a_coarse_demo_path_is_lifted_and_set_down_straight():
    """A monocular demo path that stays low (it would slide in over the
    reference's edge) is lifted straight up ``coarse`` above the higher end,
    carried that high and set down straight, where the path is coarse only."""
    from pydrake.math import RigidTransform

    from orion_drake.policy.placement import Carry, StraightDescent

    path = [RigidTransform([0.30 + 0.02 * i, 0.0, 0.05 + 0.01 * np.sin(np.pi * i / 10)]) for i in range(11)]
    pot = _pot(0.04, 0.1)
    rule = StraightDescent()
    coarse = rule.adjust_carry(Carry(path), PlacementContext(pot, None, None, True, coarse_path=True)).waypoints
    start, end = path[0].translation(), path[-1].translation()
    top = max(start[2], end[2]) + rule.coarse
    assert np.allclose(coarse[1].translation(), [*start[:2], top])
    assert np.allclose(coarse[-2].translation(), [*end[:2], top])
    assert all(X.translation()[2] >= top - 1e-9 for X in coarse[1:-1])
    assert np.allclose(coarse[-1].translation(), end)
    exact = rule.adjust_carry(Carry(path), PlacementContext(pot, None, None, True))
    assert exact.waypoints is path


def test_an_rgbd_step_that_sets_its_target_into_the_reference_says_so(monkeypatch):
    """The RGB-D warper tells the placement rules that the demo sets the
    target into its reference (``PlacementContext.ends_inside``), so
    ``IntoOpening`` finds the observed vase's opening; a target set on top
    of its reference is not set into it."""
    import dataclasses as dc
    from types import SimpleNamespace

    from pydrake.math import RigidTransform

    from orion_drake.policy import step_planning
    from orion_drake.policy.matching import KeyframeMatch
    from orion_drake.policy.registration import Registration
    from tests.test_plan_inputs import small_plan

    identity = Registration(RigidTransform(), 1.0, 0.0, "test", 0.0, 1.0, 1, [])
    monkeypatch.setattr(step_planning, "_register_step", lambda *a: (identity, identity))
    seen = {}

    def capture(rules, S, G, context):
        seen["context"] = context
        return G

    monkeypatch.setattr(step_planning, "adjust_goal", capture)
    vase = _box_walls((0.30, 0.10), 0.038, 0.10)
    pot_inside = _pot(0.02, 0.06) + [0.30, 0.10, 0.008]
    for into, expected in ((True, True), (False, False)):
        plan = small_plan()
        if into:
            last = plan.oogs[-1]
            objects = [dc.replace(o, points_W=pot_inside if o.id == "o0" else vase)
                       for o in last.objects]
            plan.oogs[-1] = dc.replace(last, objects=objects)
        scene = SimpleNamespace(cloud=lambda pid: _pot() + [0.1, 0.0, 0.0] if pid == "o0" else vase,
                                correspondence={"o0": 0, "o1": 1}, objects=[], depth=None,
                                seen_free=None)
        step_planning.warp_step(plan, KeyframeMatch(False, 0, 0, "o0", "o1", True, "test"), scene)
        assert seen["context"].ends_inside is expected


def test_an_rgb_step_ending_in_contact_may_set_its_target_into_the_reference(monkeypatch):
    """The RGB case: a demo target that ends touching its reference, not
    below its top (one view cannot tell a pot set into a vase from one set
    on it), lets ``IntoOpening`` look for an opening in the robot's view
    (``WarpingConfig.contact_may_be_inside``); switched off, only a target
    that ends below the reference's top does."""
    import dataclasses as dc
    from types import SimpleNamespace

    from orion_drake.policy import pose_warping
    from orion_drake.policy.config import OrionPolicyConfig
    from orion_drake.policy.matching import KeyframeMatch
    from tests.test_plan_inputs import small_plan

    monkeypatch.setattr(pose_warping, "_registered_target", lambda *a: None)
    seen = {}

    def capture(rules, S, G, context):
        seen["context"] = context
        return G

    monkeypatch.setattr(pose_warping, "adjust_goal", capture)
    plan = small_plan()
    first = plan.oogs[0]
    T = len(first.point_node("o0").trajectory_W)
    poses = np.tile(np.eye(4), (T, 1, 1))
    poses[:, :3, 3] = np.linspace([0.0, 0.0, 0.0], [0.2, 0.1, 0.01], T)
    points = [dc.replace(p, poses_W=poses) if p.object_id == "o0" else p for p in first.points]
    plan.oogs[0] = dc.replace(first, points=points)
    assert ("o0", "o1") in plan.oogs[-1].object_contacts
    vase = _box_walls((0.30, 0.10), 0.038, 0.10)
    scene = SimpleNamespace(cloud=lambda pid: _pot() + [0.1, 0.0, 0.0] if pid == "o0" else vase,
                            correspondence={"o0": 0, "o1": 1}, objects=[], depth=None,
                            seen_free=None)
    match = KeyframeMatch(False, 0, 0, "o0", "o1", True, "test")
    for allowed in (True, False):
        config = OrionPolicyConfig()
        config.warping.contact_may_be_inside = allowed
        pose_warping.pose_trajectory_warp(plan, match, scene, config)
        assert seen["context"].ends_in_contact
        assert seen["context"].ends_inside is allowed


def test_a_straight_rib_on_a_plate_is_no_opening():
    """A divided plate's rib (a straight wall 1.5 cm high across the top)
    borders the places beside it on up to three of the four quarter-turns,
    but leaves more than half a turn open: no opening beside it."""
    from orion_drake.policy.placement import widest_gap_deg

    rng = np.random.default_rng(1)
    top = rng.uniform(-0.11, 0.11, (3000, 2))
    top = top[np.linalg.norm(top, axis=1) < 0.11]
    plate = np.column_stack([top, np.full(len(top), 0.013)])
    y = np.arange(-0.09, 0.09, 0.003)
    rib = np.column_stack([np.full(len(y), -0.04), y, np.full(len(y), 0.028)])
    cloud = np.vstack([plate, rib])
    rule = IntoOpening()
    for start in ([-0.075, 0.0], [-0.005, 0.0], [-0.04, 0.08]):
        assert find_opening(np.array(start), 0.033, cloud, rule) is None
    # The angle test itself: a straight wall seen from beside it, and a ring.
    assert widest_gap_deg(np.arctan2(y, 0.04)) > 180.0
    assert widest_gap_deg(np.linspace(0, 2 * np.pi, 40, endpoint=False)) < 10.0
    # Walls on three sides (a slot open at one end) still enclose.
    assert widest_gap_deg(np.radians([0, 40, 80, 120, 160, 200, 240, 280])) <= rule.max_wall_gap_deg
