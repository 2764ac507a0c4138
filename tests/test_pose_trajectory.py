"""The paper's RGB case of the policy (``policy.pose_warping``): the demo's
6-DoF motion replayed in the task frame, and the policy that runs it."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from orion_drake.policy.pose_warping import (
    centred_on,
    footprint_centre,
    replay_in_task_frame,
    task_frame,
)


def _pour_motion(T: int = 30) -> np.ndarray:
    """(T, 4, 4) a demo motion in its W: lift a box at the origin by 0.15 m,
    carry it 0.3 m along +x (towards the reference) and tilt it 60 degrees
    about its own y axis, its top towards +x."""
    poses = []
    for s in np.linspace(0.0, 1.0, T):
        R = RotationMatrix.MakeYRotation(np.radians(60.0) * s)
        c = np.array([0.0, 0.0, 0.05])  # The box's centre (its frame at the origin).
        p = np.array([0.3 * s, 0.0, 0.15 * s])
        poses.append(RigidTransform(R, c + p - R.multiply(c)).GetAsMatrix4())
    return np.array(poses)


def test_footprint_centre_and_task_frame():
    rng = np.random.default_rng(0)
    box = rng.uniform([0.9, 1.9, 0.0], [1.1, 2.1, 0.08], size=(500, 3))
    np.testing.assert_allclose(footprint_centre(box), [1.0, 2.0, 0.0], atol=0.01)
    X = task_frame(np.array([1.0, 1.0, 0.04]), np.array([1.0, 2.0, 0.0]))
    np.testing.assert_allclose(X.translation(), [1.0, 1.0, 0.0])
    np.testing.assert_allclose(X.rotation().matrix()[:, 0], [0.0, 1.0, 0.0], atol=1e-12)
    # No reference, or one on top of the target: the table frame's heading.
    for ref in (None, np.array([1.005, 1.0, 0.0])):
        np.testing.assert_allclose(task_frame(np.array([1.0, 1.0, 0.0]), ref).rotation().matrix(),
                                   np.eye(3), atol=1e-12)


def test_demo_motion_replays_towards_the_observed_reference():
    """Demo: the reference 0.35 m along +x of the target, which ends 5 cm
    short of it, tilted towards it. Robot: the reference 0.5 m along +y of
    the target. The target ends 5 cm short of the observed reference along
    +y, at the demo's height, tilted towards +y."""
    poses = _pour_motion()
    c_demo = np.array([0.0, 0.0, 0.05])
    rng = np.random.default_rng(1)
    p_t = np.array([1.0, 1.0, 0.0])
    d = rng.uniform(-0.02, 0.02, size=(20, 3))
    Q = p_t + c_demo + np.vstack([d, -d])  # Its mean is the box's centre.
    P, G, M = replay_in_task_frame(poses, np.zeros(3), np.array([0.35, 0.0, 0.0]), Q, p_t,
                                   np.array([1.0, 1.5, 0.0]))
    np.testing.assert_allclose(P[0], Q, atol=1e-12)  # It starts where the target is.
    end_centre = G.mean(axis=0)
    demo_end = RigidTransform(poses[-1]).multiply(c_demo)
    # 5 cm short of the reference (0.3 of 0.35 m) along +y; the demo's height.
    np.testing.assert_allclose(end_centre[:2], [1.0, 1.0 + 0.5 - 0.05], atol=0.01)
    assert end_centre[2] == pytest.approx(demo_end[2], abs=1e-9)
    # The observed target's keypoints move rigidly on the way.
    for t in (0, len(P) // 2):
        np.testing.assert_allclose(np.linalg.norm(P[t] - P[t].mean(axis=0), axis=1),
                                   np.linalg.norm(Q - Q.mean(axis=0), axis=1), atol=1e-9)
    # The turn replayed in the task frame: the box's top tilts towards +y.
    R = M.rotation().multiply(RotationMatrix(poses[-1][:3, :3])).multiply(M.rotation().inverse())
    up = R.matrix()[:, 2]
    assert np.degrees(np.arccos(up[2])) == pytest.approx(60.0, abs=1e-6)
    assert up[1] > 0.8 and abs(up[0]) < 1e-9


def test_a_lifted_targets_registration_keeps_its_heading_and_takes_the_footprints_place():
    """A registration 4 cm off the observed target (a stand-in cloud of the
    wrong size) would carry the goal 4 cm off; centred on the footprint
    centres it starts where the target is and ends where the reference-frame
    goal is, with the registration's heading."""
    poses = _pour_motion()
    p_t, p_r = np.array([1.0, 1.0, 0.0]), np.array([1.0, 1.5, 0.0])
    Q = p_t + np.random.default_rng(2).uniform(-0.02, 0.02, size=(30, 3)) + [0.0, 0.0, 0.05]
    Q -= Q.mean(axis=0) - (p_t + [0.0, 0.0, 0.05])
    turn = RotationMatrix.MakeZRotation(np.radians(100.0))
    exact = RigidTransform(turn, p_t)           # demo origin (its footprint centre) -> p_t
    off = RigidTransform(turn, p_t + [0.04, 0.0, 0.0])
    args = (poses, np.zeros(3), np.array([0.35, 0.0, 0.0]), Q, p_t, p_r)
    _, G_exact, _ = replay_in_task_frame(*args, exact)
    _, G_off, _ = replay_in_task_frame(*args, off)
    assert np.linalg.norm(G_off.mean(axis=0) - G_exact.mean(axis=0)) > 0.03
    M = centred_on(off, np.zeros(3), p_t)
    np.testing.assert_allclose(M.GetAsMatrix4(), exact.GetAsMatrix4(), atol=1e-12)
    P, G, _ = replay_in_task_frame(*args, M)
    np.testing.assert_allclose(P[0], Q, atol=1e-12)
    np.testing.assert_allclose(G, G_exact, atol=1e-12)


@pytest.mark.slow
def test_the_rgb_case_policy_puts_the_mug_on_the_coaster():
    """Closed loop in physics, the pose-trajectory policy from the task's
    cached kitchen demo: the mug ends upright on the coaster."""
    from orion_drake.rollout import run_episode

    result = run_episode("mug_on_coaster", "pose-trajectory", 0, progress=False)
    assert result.success, result.reason
