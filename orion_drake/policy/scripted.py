"""The scripted pick-and-place policy: the upper-bound baseline.

It reads the simulator's true object poses (never available to ORION), grasps the
target top-down across its body with the closing direction perpendicular to a
handle (+x of the object), carries it over the reference and sets it down upright
where the task says (``Task.scripted_grasp_height``, ``Task.scripted_place``).
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from orion_drake.policy.ik import IkError, PandaKinematics
from orion_drake.policy.joint_plan import (
    CLOSED_WIDTH,
    OPEN_WIDTH,
    JointPlan,
    JointPlanBuilder,
)
APPROACH_HEIGHT = 0.12
"""Height of the pre-grasp / pre-place poses above the grasp / place poses, m."""
CARRY_HEIGHT = 0.10
"""Height the mug is lifted before it is carried, m."""
PLACE_DROP = 0.004
"""Gap left between the target and its support when the fingers open, m."""


def top_down_grasp(X_WM: RigidTransform, height: float, yaw_reference: float) -> RigidTransform:
    """Tool pose X_WG that grasps an upright mug across its body at ``height``
    above its bottom: z_G down, fingers closing (y_G) perpendicular to the handle
    (+x of the mug), of the two such poses the one whose x_G is closest to the
    direction ``yaw_reference`` (rad, about world z)."""
    handle = X_WM.rotation().col(0).copy()
    handle[2] = 0.0
    handle /= np.linalg.norm(handle)
    reference = np.array([np.cos(yaw_reference), np.sin(yaw_reference), 0.0])
    x_G = handle if np.dot(handle, reference) >= 0 else -handle
    z_G = np.array([0.0, 0.0, -1.0])
    y_G = np.cross(z_G, x_G)
    R_WG = RotationMatrix(np.column_stack([x_G, y_G, z_G]))
    return RigidTransform(R_WG, X_WM.translation() + [0.0, 0.0, height])


def plan_pick_and_place(
    kinematics: PandaKinematics,
    q_start: np.ndarray,
    X_WM: RigidTransform,
    X_WK: RigidTransform,
    grasp_height: float,
    place_offset: np.ndarray | None = None,
    place_height: float = 0.0,
) -> JointPlan:
    """Joint plan that puts the target at ``X_WM`` upright on the reference at
    ``X_WK``: grasped with the tool ``grasp_height`` above its bottom, set with
    its bottom ``place_height`` above the reference's bottom at ``place_offset``
    (x, y in the reference's frame), m."""
    return plan_pick_and_place_steps(
        kinematics, q_start, [(X_WM, X_WK, grasp_height, place_offset, place_height)])


def plan_pick_and_place_steps(kinematics: PandaKinematics, q_start: np.ndarray,
                              steps: list[tuple]) -> JointPlan:
    """One joint plan doing the pick-and-places ``steps`` one after another,
    back at ``q_start`` between them; each step is (X_WM, X_WK, grasp_height,
    place_offset, place_height) as in ``plan_pick_and_place``."""
    b = JointPlanBuilder(kinematics, q_start, width=OPEN_WIDTH)
    b.wait(0.3, "settle")
    for step in steps:
        X_WM, X_WK, grasp_height, place_offset, place_height, *pour = step
        mark = b.checkpoint()
        try:
            _add_pick_and_place(b, q_start, X_WM, X_WK, grasp_height, place_offset, place_height,
                                *pour)
        except IkError:
            if pour and pour[0] != 0.0:
                raise
            # Out of reach with the wrist turned this way: set the target down
            # turned by half a turn (the tasks' predicates do not mind).
            b.rewind(mark)
            _add_pick_and_place(b, q_start, X_WM, X_WK, grasp_height, place_offset,
                                place_height, flip=True)
    return b.build()


def _add_pick_and_place(b: JointPlanBuilder, q_start, X_WM, X_WK, grasp_height,
                        place_offset, place_height, tilt: float = 0.0, release: bool = True,
                        target_point=(0.0, 0.0, 0.0), flip: bool = False) -> None:
    """Adds one pick-and-place (or, with ``tilt``, a pick-and-pour: the point
    ``target_point`` of the target brought over the place point and the
    target turned by ``tilt`` about its y axis; ``release`` False keeps it)."""
    p_M = X_WM.translation()
    grasp = top_down_grasp(X_WM, grasp_height, np.arctan2(p_M[1], p_M[0]))
    up = np.array([0.0, 0.0, 1.0])

    # Place: the same grasp relative to the radial direction of the base, so the
    # wrist turns with the shoulder and stays well inside its joint range.
    p_K = X_WK.multiply(np.r_[np.zeros(2) if place_offset is None else place_offset, 0.0])
    turn = np.arctan2(p_K[1], p_K[0]) - np.arctan2(p_M[1], p_M[0]) + (np.pi if flip else 0.0)
    R_place = RotationMatrix.MakeZRotation(turn) @ grasp.rotation()
    place = RigidTransform(
        R_place,
        [p_K[0], p_K[1], X_WK.translation()[2] + place_height + grasp_height + PLACE_DROP],
    )
    if tilt != 0.0:
        # The target's pose when pouring, then the tool's that holds it so.
        R_upright = RotationMatrix.MakeZRotation(turn) @ X_WM.rotation()
        R_pour = R_upright @ RotationMatrix.MakeYRotation(tilt)
        p_point = np.r_[p_K[:2], X_WK.translation()[2] + place_height]
        X_WO_pour = RigidTransform(R_pour, p_point - R_pour.multiply(np.asarray(target_point)))
        X_OG = X_WM.InvertAndCompose(grasp)
        pour_pose = X_WO_pour @ X_OG
        X_WO_over = RigidTransform(R_upright, X_WO_pour.translation() + [0, 0, 0.03])
        place = X_WO_over @ X_OG

    def above(X: RigidTransform, dz: float) -> RigidTransform:
        return RigidTransform(X.rotation(), X.translation() + dz * up)

    b.move_linear(above(grasp, APPROACH_HEIGHT), speed=0.25, label="approach")
    b.move_linear(grasp, speed=0.06, label="pre_grasp")
    b.grip(CLOSED_WIDTH, 0.8, "grasp")
    b.wait(0.4, "grasp")
    b.move_linear(above(grasp, CARRY_HEIGHT), speed=0.08, label="lift")
    b.move_linear(above(place, APPROACH_HEIGHT), speed=0.2, label="carry")
    b.move_linear(place, speed=0.05, label="carry")
    if tilt != 0.0:
        b.move_linear(pour_pose, speed=0.05, label="carry", angular_speed=0.5)
    b.wait(0.3, "carry")
    if not release:
        b.wait(1.0, "hold")
        return
    b.grip(OPEN_WIDTH, 0.6, "release")
    b.wait(0.2, "release")
    b.move_linear(above(place, APPROACH_HEIGHT), speed=0.1, label="retreat")
    b.move_joints(q_start, label="retreat")
    b.wait(0.5, "retreat")
