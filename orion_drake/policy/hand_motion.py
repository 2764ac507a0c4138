"""The Hand-motion-imitation baseline of the ORION paper: the robot replays
the person's (warped) hand trajectory instead of the object's keypoints.

``demo_hand_paths`` measures, from the demo video, the hand's centroid in every
frame of each plan step (skin above the table that is not one of the plan's
objects, as plan generation finds the hand; frames where the hand is not seen
are interpolated). The hand's position in a frame is the median of its points within ``REACH``
of the target. The baseline's policy diagram (``systems.policies``,
``hand-motion``) is ORION's with two stages swapped: ``HandPathWarp`` warps
that path with Algorithm 3 from the hand's start (mapped through the target's
registration) to its goal (mapped through the reference's), and
``hand_path_motion`` moves the gripper by the hand's displacement; there is no
hand orientation, so the gripper keeps its grasp orientation.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from pydrake.math import RigidTransform

from orion_drake.errors import OrionError
from orion_drake.geometry import kabsch, project
from orion_drake.oog import ManipulationPlan
from orion_drake.perception.hands import observe_hand
from orion_drake.perception.objects import TablePlane
from orion_drake.policy.failures import FailureKind, StepFailure
from orion_drake.policy.trajectory_optimization import ObjectMotion
from orion_drake.policy.warping import warp_translation
from orion_drake.video import open_demo

HAND_PATHS_FILE = "hand_paths.npz"
REACH = 0.08
"""Hand points within this distance (m) of the target belong to the hand holding it."""


def demo_hand_paths(plan: ManipulationPlan, demo_dir: str | Path | None = None) -> dict[int, np.ndarray]:
    """Step index -> (T, 3) hand centroid in the plan's table frame W, m."""
    demo = open_demo(demo_dir or plan.source)
    if not demo.has_depth:
        raise OrionError(f"{demo.path}: the hand-motion baseline needs an RGB-D demo")
    X_WC = RigidTransform(np.asarray(plan.X_WC))
    X_CW = X_WC.inverse()
    plane = TablePlane(X_CW, 1.0)
    K = np.asarray(plan.K)
    out = {}
    frame_index = {g.frame: k for k, g in enumerate(plan.oogs)}
    for s, step in enumerate(plan.steps):
        oog = plan.oogs[frame_index[step.start_frame]]
        path = []
        for f in range(step.start_frame, step.end_frame + 1):
            rgb, depth = demo.rgb(f), demo.depth(f)
            H, W = depth.shape
            masks = []
            target_now = None
            for node in oog.objects:  # The objects (moved with the target) are not the hand.
                pts = node.points_W
                if node.id == step.target:
                    pn = oog.point_node(step.target)
                    t = min(f - step.start_frame, len(pn.trajectory_W) - 1)
                    pts = kabsch(pn.trajectory_W[0], pn.trajectory_W[t]).multiply(pts.T).T
                    target_now = pts
                uv = project(X_CW.multiply(pts.T).T, K).astype(int)
                m = np.zeros((H, W), np.uint8)
                ok = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
                m[uv[ok, 1], uv[ok, 0]] = 1
                masks.append(cv2.dilate(m, np.ones((9, 9), np.uint8)) > 0)
            hand = observe_hand(rgb, depth, K, plane, masks, stride=2)
            p_W = X_WC.multiply(hand.points_C.T).T if len(hand.points_C) else np.zeros((0, 3))
            if len(p_W) and target_now is not None:
                # The hand that holds the target: skin within reach of it.
                from scipy.spatial import cKDTree

                d, _ = cKDTree(target_now).query(p_W, k=1)
                p_W = p_W[d < REACH]
            path.append(np.median(p_W, axis=0) if len(p_W) >= 20 else None)
        seen = [i for i, p in enumerate(path) if p is not None]
        if not seen:
            raise OrionError(f"{demo.path}: the hand is not seen in step {s} "
                             f"(frames {step.start_frame}-{step.end_frame})")
        P = np.array([path[i] for i in seen])
        t = np.arange(len(path))
        out[s] = np.stack([np.interp(t, seen, P[:, k]) for k in range(3)], axis=1)
    return out


def save_hand_paths(paths: dict[int, np.ndarray], plan_dir: Path) -> Path:
    import io

    from orion_drake.files import write_atomically_bytes

    buffer = io.BytesIO()
    np.savez(buffer, **{f"step{s}": p for s, p in paths.items()})
    return write_atomically_bytes(Path(plan_dir) / HAND_PATHS_FILE, buffer.getvalue())


def load_hand_paths(plan_dir: Path) -> dict[int, np.ndarray]:
    with np.load(Path(plan_dir) / HAND_PATHS_FILE, allow_pickle=False) as npz:
        return {int(k[4:]): npz[k] for k in npz.files}


class HandPathWarp:
    """A ``TrajectoryWarper`` warp function: ORION's ``warp_step``, with the
    demo hand's path of the step (``hand_paths``: step index -> (T, 3) in the
    plan's W, m) warped onto the new start and goal as ``hand_path_W``."""

    def __init__(self, hand_paths: dict[int, np.ndarray]):
        self.hand_paths = {int(k): np.asarray(v, float) for k, v in hand_paths.items()}

    def __call__(self, plan, match, scene, config=None, registrations=None):
        from orion_drake.policy.step_planning import warp_step

        warped = warp_step(plan, match, scene, config, registrations)
        if match.step not in self.hand_paths:
            raise StepFailure(f"the hand-motion baseline has no hand path for step {match.step}",
                              FailureKind.NO_STEP)
        H = self.hand_paths[match.step][:, None, :]
        reg_t, reg_r = warped.target_registration, warped.reference_registration
        H_start = reg_t.apply(H[0])
        H_goal = reg_r.apply(H[-1]) if reg_r is not None else reg_t.apply(H[-1])
        warped.hand_path_W = warp_translation(H, H_start, H_goal)[:, 0, :]
        return warped


def hand_path_motion(warped, config=None) -> ObjectMotion:
    """A ``TrajectoryOptimizer`` motion source: the gripper moves by the warped
    hand path's displacement (no rotation)."""
    p = warped.hand_path_W
    return ObjectMotion([RigidTransform(p[t] - p[0]) for t in range(len(p))], 0.0, "hand_path",
                        0.0, True)
