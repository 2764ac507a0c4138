"""A flat reference's heading from the pattern on its top
(policy.pattern_heading), on plate clouds made in Python, and the RGB
case's goal carried about the reference by that heading
(policy.pose_warping.replay_in_task_frame)."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from orion_drake.policy.config import PatternHeadingConfig
from orion_drake.policy.pattern_heading import pattern_yaw
from orion_drake.policy.pose_warping import replay_in_task_frame

WHITE, DARK = (0.92, 0.92, 0.9), (0.22, 0.22, 0.22)


def _plate(radius, yaw, centre, rib_x=-0.36, seed=0, spacing=0.004, shade_side=None):
    """(points (N, 3), colours (N, 3)) of a divided plate's top (W, m): a
    white disc of ``radius`` with a dark rib along the plate's y at
    ``rib_x`` (a fraction of the radius), turned by ``yaw`` (rad) about its
    centre; ``shade_side``: a rim arc (direction, rad) in shade, as the
    camera's view leaves a plate's side."""
    rng = np.random.default_rng(seed)
    g = np.arange(-radius, radius + 1e-9, spacing)
    X, Y = (a.ravel() for a in np.meshgrid(g, g))
    keep = np.hypot(X, Y) <= radius
    X, Y = X[keep] + rng.normal(0, 0.0005, keep.sum()), Y[keep] + rng.normal(0, 0.0005, keep.sum())
    colours = np.tile(WHITE, (len(X), 1)) * rng.uniform(0.95, 1.0, (len(X), 1))
    rib = np.abs(X - rib_x * radius) < 0.003
    colours[rib] = DARK
    if shade_side is not None:
        rim = (np.hypot(X, Y) > 0.9 * radius) & \
            (np.cos(np.arctan2(Y, X) - shade_side) > 0.5)
        colours[rim] = (0.45, 0.45, 0.44)
    c, s = np.cos(yaw), np.sin(yaw)
    xy = np.column_stack([X, Y]) @ np.array([[c, s], [-s, c]]) + centre
    return np.column_stack([xy, np.full(len(xy), 0.015)]), colours


@pytest.mark.parametrize("turn_deg", [0.0, 37.0, 160.0, -100.0])
def test_the_rib_gives_the_plate_s_turn_at_another_scale_and_shade(turn_deg):
    """The plan's plate (at the plan's scale, 11 % large) turned onto the
    robot's view of it (another place, another shaded side of the rim)."""
    plan = _plate(0.122, 0.3, np.array([0.1, 0.05]), seed=1, shade_side=-1.0)
    seen = _plate(0.11, 0.3 + np.radians(turn_deg), np.array([0.55, -0.1]), seed=2, shade_side=2.0)
    yaw = pattern_yaw(*plan, *seen)
    assert yaw is not None
    error = (np.degrees(yaw) - turn_deg + 180.0) % 360.0 - 180.0
    assert abs(error) < 4.0


def test_no_heading_without_a_deciding_pattern():
    plain = _plate(0.11, 0.0, np.zeros(2), rib_x=5.0)  # The rib off the plate: a plain disc.
    ribbed = _plate(0.11, 0.0, np.zeros(2))
    assert pattern_yaw(*plain, *ribbed) is None
    # A rib through the middle looks the same turned by half a turn.
    middle = _plate(0.11, 0.0, np.zeros(2), rib_x=0.0)
    assert pattern_yaw(*middle, *_plate(0.11, 1.0, np.zeros(2), rib_x=0.0, seed=3)) is None
    # A tall object is not flat: its top's pattern is not looked for.
    tall = (ribbed[0] + np.column_stack([np.zeros((len(ribbed[0]), 2)),
                                         np.linspace(0, 0.1, len(ribbed[0]))]), ribbed[1])
    assert pattern_yaw(*tall, *ribbed) is None
    other = _plate(0.11, 0.5, np.zeros(2), seed=4)
    assert pattern_yaw(*ribbed, *other) is not None
    assert pattern_yaw(*ribbed, *other, PatternHeadingConfig(max_distance=1e-6)) is None


def test_the_goal_is_carried_about_the_reference_by_its_turn():
    """The demo target ends 5 cm from the plate's centre on the side away
    from the rib; with the plate seen turned by 90 deg and 10 % smaller, the
    goal is 4.5 cm from the observed centre, turned by 90 deg."""
    p_r_demo, p_r = np.array([0.2, 0.0, 0.0]), np.array([0.6, 0.3, 0.0])
    p_t_demo, p_t = np.array([0.0, -0.2, 0.0]), np.array([0.5, 0.0, 0.0])
    end = RigidTransform(RotationMatrix.MakeZRotation(0.2), [0.25, 0.0, 0.02])
    poses = np.stack([np.eye(4), (end @ RigidTransform(p_t_demo).inverse()).GetAsMatrix4()])
    Q = p_t + np.array([[0.01, 0.0, 0.05], [-0.01, 0.0, 0.05], [0.0, 0.01, 0.02]])
    P, G, M = replay_in_task_frame(poses, p_t_demo, p_r_demo, Q, p_t, p_r,
                                   reference_turn=(np.pi / 2, 0.9))
    # The target's reference point (its footprint centre at the start, p_t)
    # goes where the turned, scaled demo end is.
    goal_of_start = (RigidTransform(G.mean(axis=0) - Q.mean(axis=0))).translation() + p_t
    expected = p_r + [0.0, 0.9 * 0.05, 0.02]
    assert np.allclose(goal_of_start[:2], expected[:2], atol=0.012)
    assert np.allclose(P[0], Q)


def test_without_a_pattern_the_reference_s_frame_turns_and_its_size_scales_the_offset():
    """No pattern (yaw None): the goal is carried in the reference's frame
    (x towards the target's start) as without the turn; the size ratio
    scales the end's horizontal offset from the reference's centre."""
    p_r_demo, p_r = np.array([0.2, 0.0, 0.0]), np.array([0.6, 0.3, 0.0])
    p_t_demo, p_t = np.array([0.0, 0.0, 0.0]), np.array([0.6, 0.0, 0.0])
    end = RigidTransform([0.2, 0.04, 0.02])  # 4 cm beside the demo reference's centre.
    poses = np.stack([np.eye(4), end.GetAsMatrix4()])
    Q = p_t + np.array([[0.01, 0.0, 0.05], [-0.01, 0.0, 0.05], [0.0, 0.01, 0.02]])
    _, G_plain, _ = replay_in_task_frame(poses, p_t_demo, p_r_demo, Q, p_t, p_r)
    _, G_same, _ = replay_in_task_frame(poses, p_t_demo, p_r_demo, Q, p_t, p_r,
                                        reference_turn=(None, 1.0))
    _, G_half, _ = replay_in_task_frame(poses, p_t_demo, p_r_demo, Q, p_t, p_r,
                                        reference_turn=(None, 0.5))
    assert np.allclose(G_plain, G_same)
    # The demo's frame B has x along -x (towards the target), so +y of the
    # demo is -y in B; the robot's B has x along -y: the offset goes to -x.
    offset = G_plain.mean(axis=0)[:2] - Q.mean(axis=0)[:2] + p_t[:2] - p_r[:2]
    assert np.allclose(offset, [-0.04, 0.0], atol=1e-9)
    half = G_half.mean(axis=0)[:2] - Q.mean(axis=0)[:2] + p_t[:2] - p_r[:2]
    assert np.allclose(half, 0.5 * offset, atol=1e-9)
