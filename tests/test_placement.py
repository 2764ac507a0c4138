"""Each placement rule on its own, and the rules as an ordered list."""

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform

from orion_drake.policy import placement as pl


def _line(points):
    return [RigidTransform(np.asarray(p, float)) for p in points]


def _z(carry):
    return np.array([X.translation()[2] for X in carry.waypoints])


def _box(centre, half=(0.02, 0.02, 0.02), n=600, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.uniform(-1, 1, (n, 3)) * half
    return u + np.asarray(centre) + [0.0, 0.0, half[2]]


def test_rest_on_reference_sets_the_target_on_the_reference_top():
    target = _box([0.0, 0.0, 0.0])                    # bottom at z = 0, 4 cm tall
    S = target[:20]
    coaster = _box([0.3, 0.0, 0.0], (0.05, 0.05, 0.0)) + [0, 0, 0.01]  # its top at 1 cm
    G = S + [0.3, 0.0, 0.02]                           # registered 1 cm too high
    ctx = pl.PlacementContext(target, coaster, release=True, ends_in_contact=True)
    out = pl.RestOnReference().adjust_goal(S, G, ctx)
    np.testing.assert_allclose((out - S).mean(axis=0), [0.3, 0.0, 0.01], atol=1e-9)
    # No contact at the plan's end, or still held (pouring): the goal stays.
    for other in (dc.replace(ctx, ends_in_contact=False), dc.replace(ctx, release=False)):
        assert pl.RestOnReference().adjust_goal(S, G, other) is G


def _slot(rng):
    """A boat's slot: its floor (the deck) at 3.5 cm, 6.4 cm square, and its
    coaming, walls 6 mm thick rising to 5 cm round it (seen points)."""
    deck = np.c_[rng.uniform(-0.032, 0.032, (800, 2)), np.full(800, 0.035)]
    side = rng.uniform(-0.038, 0.038, 1200)
    across = rng.choice([-1, 1], 1200) * rng.uniform(0.032, 0.038, 1200)
    z = rng.uniform(0.035, 0.05, 1200)
    walls = np.r_[np.c_[side[:600], across[:600], z[:600]], np.c_[across[600:], side[600:], z[600:]]]
    return np.r_[deck, walls]


def test_rest_on_reference_stands_on_the_floor_of_a_slot_not_on_its_walls():
    """A block set into a slot 9 mm off its middle (the demo's own placement):
    its footprint's edge lies over the coaming; the support is the deck."""
    rng = np.random.default_rng(3)
    block = _box([0.0, 0.0, 0.0], (0.02, 0.02, 0.03))
    S = block[:30]
    G = S + [0.0, 0.009, 0.045]                          # registered 1 cm above the deck
    ctx = pl.PlacementContext(block, _slot(rng), release=True, ends_in_contact=True)
    out = pl.RestOnReference().adjust_goal(S, G, ctx)
    assert abs((out - S).mean(axis=0)[2] - 0.035) < 0.002
    # The 90th percentile of the heights under the whole footprint: on the walls.
    reference = ctx.reference_points_W
    under = np.min(np.linalg.norm(reference[:, None, :2] - (block[None, :, :2] + [0, 0.009]),
                                  axis=2), axis=1) < 0.01
    assert np.percentile(reference[under, 2], 90) > 0.035 + 0.005


def test_support_height_is_the_highest_surface_not_a_wall():
    rng = np.random.default_rng(4)
    floor = np.full(300, 0.02) + rng.normal(0, 0.0003, 300)
    wall = rng.uniform(0.02, 0.06, 200)
    assert abs(pl.support_height(np.r_[floor, wall]) - 0.02) < 0.001
    coaster_on_table = np.r_[np.full(100, 0.0), np.full(300, 0.01)]
    assert abs(pl.support_height(coaster_on_table) - 0.01) < 1e-9
    spread = np.linspace(0.0, 0.05, 300)   # no slice holds a quarter of them
    assert pl.support_height(spread) == np.percentile(spread, 90)


def test_support_floor_keeps_the_carry_above_grasp_and_release():
    carry = pl.Carry(_line([[0, 0, 0.05], [0.1, 0, 0.02], [0.2, 0, 0.15], [0.3, 0, 0.06]]))
    out = pl.SupportFloor().adjust_carry(carry, pl.PlacementContext(np.zeros((0, 3))))
    np.testing.assert_allclose(_z(out), [0.05, 0.05, 0.15, 0.06])


def test_clear_obstacles_lifts_the_carry_over_what_stands_in_its_way():
    target = _box([0.0, 0.0, 0.0], (0.01, 0.01, 0.02))
    wall = _box([0.15, 0.0, 0.0], (0.01, 0.05, 0.05))   # 10 cm tall
    carry = pl.Carry(_line([[0.0, 0, 0.03], *[[x, 0, 0.05] for x in np.linspace(0.05, 0.25, 9)],
                            [0.3, 0, 0.03]]))
    ctx = pl.PlacementContext(target, obstacles_W=wall)
    out = pl.ClearObstacles(clearance=0.02).adjust_carry(carry, ctx)
    lifted = [X.translation() for X in out.waypoints if abs(X.translation()[0] - 0.15) < 0.02]
    # The target (its bottom at z = 0 at the grasp, tool at 3 cm) passes 2 cm over the wall.
    bottom = target[:, 2].min()
    assert min(p[2] for p in lifted) - 0.03 + bottom >= wall[:, 2].max() + 0.02 - 0.002
    for k in (0, -1):   # the grasp and the release do not move
        np.testing.assert_allclose(out.waypoints[k].translation(), carry.waypoints[k].translation())
    assert pl.ClearObstacles(clearance=0.0).adjust_carry(carry, ctx) is carry
    assert pl.ClearObstacles().adjust_carry(carry, dc.replace(ctx, obstacles_W=None)) is carry


def test_a_target_let_go_passes_over_its_references_parts_beside_the_goal():
    """A pot carried into a vase's opening passes over the vase's head, which
    stands beside the opening on its way; what stands round the goal is
    left to the descent onto it."""
    target = _box([0.0, 0.0, 0.0], (0.02, 0.02, 0.04))              # 8 cm tall, bottom at z = 0
    floor = _box([0.30, 0.0, 0.0], (0.03, 0.03, 0.0)) + [0, 0, 0.008]
    head = _box([0.20, 0.0, 0.0], (0.02, 0.03, 0.05))                # 10 cm tall, on the way
    vase = np.vstack([floor, head])
    carry = pl.Carry(_line([[0.0, 0, 0.10], *[[x, 0, 0.13] for x in np.linspace(0.05, 0.25, 9)],
                            [0.30, 0, 0.108]]))
    ctx = pl.PlacementContext(target, vase, release=True)
    out = pl.ClearObstacles(clearance=0.02).adjust_carry(carry, ctx)
    bottom_at_tool = 0.10   # the tool 10 cm above the target's bottom
    over_head = [X.translation()[2] - bottom_at_tool for X in out.waypoints
                 if abs(X.translation()[0] - 0.20) < 0.03]
    assert min(over_head) >= head[:, 2].max() + 0.02 - 0.002
    np.testing.assert_allclose(out.waypoints[-1].translation(), carry.waypoints[-1].translation())
    # The floor under the goal is no obstacle; a target held to the end
    # (pouring) or a negative margin keeps the path.
    away = pl.reference_parts_away(carry.waypoints, target, vase, 0.02)
    assert not np.any(np.linalg.norm(away[:, :2] - [0.30, 0.0], axis=1) < 0.02)
    assert pl.ClearObstacles().adjust_carry(carry, dc.replace(ctx, release=False)) is carry
    assert pl.ClearObstacles(reference_margin=-1).adjust_carry(carry, ctx) is carry
    # A plate round the goal, its surface at the goal's height, is no obstacle.
    plate = _box([0.25, 0.0, 0.0], (0.10, 0.10, 0.0)) + [0, 0, 0.012]
    on_plate = pl.Carry(_line([[0.0, 0, 0.10], *[[x, 0, 0.13] for x in np.linspace(0.05, 0.25, 9)],
                               [0.30, 0, 0.112]]))
    assert len(pl.reference_parts_away(on_plate.waypoints, target, plate, 0.02, 0.01)) == 0
    assert pl.ClearObstacles().adjust_carry(on_plate, pl.PlacementContext(target, plate,
                                                                         release=True)) is on_plate


def test_fit_among_walls_moves_a_goal_off_a_wall_and_only_when_let_go():
    block = _box([0.0, 0.0, 0.0], (0.015, 0.015, 0.02))
    # A slot 4 cm wide centred at x = 0.31: walls at x = 0.29 and 0.33.
    rng = np.random.default_rng(1)
    y = rng.uniform(-0.05, 0.05, 400)
    z = rng.uniform(0.0, 0.015, 400)
    walls = np.r_[np.c_[np.full(200, 0.29), y[:200], z[:200]],
                  np.c_[np.full(200, 0.33), y[200:], z[200:]]]
    carry = pl.Carry(_line([[0.0, 0, 0.03], [0.15, 0, 0.1], [0.3, 0, 0.03]]))  # 1 cm off
    ctx = pl.PlacementContext(block, walls, release=True)
    out = pl.FitAmongWalls().adjust_carry(carry, ctx)
    assert abs(out.waypoints[-1].translation()[0] - 0.31) < 0.004
    assert out.waypoints[0].translation()[0] == 0.0   # the grasp does not move
    assert pl.FitAmongWalls().adjust_carry(carry, dc.replace(ctx, release=False)) is carry


def test_straight_descent_into_an_opening_waits_then_goes_down_slowly():
    pot = _box([0.0, 0.0, 0.0], (0.02, 0.02, 0.03))
    rng = np.random.default_rng(2)
    a = rng.uniform(0, 2 * np.pi, 500)
    rim = np.c_[0.3 + 0.03 * np.cos(a), 0.03 * np.sin(a), rng.uniform(0.0, 0.04, 500)]
    carry = pl.Carry(_line([[0.0, 0, 0.04], [0.1, 0, 0.15], [0.25, 0, 0.06], [0.3, 0, 0.045]]))
    rule = pl.StraightDescent()
    ctx = pl.PlacementContext(pot, rim, release=True)
    out = rule.adjust_carry(carry, pl.PlacementContext(pot, rim, release=True))
    above, last = out.waypoints[-2].translation(), out.waypoints[-1].translation()
    np.testing.assert_allclose(above[:2], last[:2])
    assert above[2] - last[2] > 0.04                   # from above the rim
    assert out.settle_s == rule.settle_s and out.final_speed == rule.speed
    flat = rim * [1, 1, 0]                             # a flat plate: no descent
    assert rule.adjust_carry(carry, dc.replace(ctx, reference_points_W=flat)) is carry
    assert rule.adjust_carry(carry, dc.replace(ctx, release=False)) is carry


def test_final_lift_raises_only_the_release_pose():
    carry = pl.Carry(_line([[0, 0, 0.03], [0.1, 0, 0.1], [0.2, 0, 0.03]]))
    out = pl.FinalLift(height=0.004).adjust_carry(carry, pl.PlacementContext(np.zeros((0, 3))))
    np.testing.assert_allclose(_z(out), [0.03, 0.1, 0.034])
    assert pl.FinalLift(height=0.0).adjust_carry(carry, None) is carry


@dc.dataclass
class _Shift(pl._Rule):
    """A rule of the test's own: moves the release pose by dx (m)."""

    dx: float = 0.01

    def adjust_carry(self, carry, context):
        X = carry.waypoints[-1]
        return dc.replace(carry, waypoints=[*carry.waypoints[:-1],
                                            RigidTransform(X.translation() + [self.dx, 0, 0])])


def test_rules_apply_in_their_order_and_a_new_rule_needs_no_other_change():
    carry = pl.Carry(_line([[0, 0, 0.03], [0.1, 0, 0.1], [0.2, 0, 0.03]]))
    ctx = pl.PlacementContext(np.zeros((0, 3)))
    rules = [_Shift(0.01), pl.FinalLift(0.002), _Shift(0.02)]
    out = pl.adjust_carry(rules, carry, ctx)
    np.testing.assert_allclose(out.waypoints[-1].translation(), [0.23, 0.0, 0.032])
    S = np.zeros((4, 3))
    assert pl.adjust_goal(rules, S, S + 1, ctx) is not None   # the goal hooks' identity
    np.testing.assert_allclose(pl.adjust_goal(rules, S, S + 1, ctx), S + 1)
