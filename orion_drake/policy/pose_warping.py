"""The paper's RGB case of the policy (ORION appendix): the target's demo
6-DoF pose trajectory (``PointNode.poses_W``) replayed from where the robot
sees the target, to the target's end pose relative to the reference, which
is carried to the reference the robot sees. The reference is not
registered (an RGB-only plan has no cloud of it): only its footprint centre
is used. The target's keypoints are points of its observed cloud, and the
grasp comes from the robot's own view of it.

The demo and the robot's table frames share their z axis (the table's
normal) but not their heading, so the relative geometry is carried in
frames built from what both scenes show:
- the reference's frame B: origin at the reference's footprint centre at
  the step's end, z up, x horizontal towards the target's footprint centre
  at the start. The demo target's end pose in B is its end pose in the
  robot's B: the side it was poured from or set down on is the side the
  target comes from. A flat reference whose top bears a pattern (a
  divided plate's rib) is turned instead by the yaw that lays the plan's
  pattern on the observed one (``pattern_heading``): the target ends in
  the same area of it as in the video. Either way the target's end offset
  from the reference's centre is scaled by the ratio of the reference's
  observed size to the plan's (``WarpingConfig.scale_by_reference``).
- the target's start: the demo target's cloud registered onto the observed
  one, where the plan has that cloud and it registers (its heading then
  known: which end is the spout; for a lifted RGB-only plan only the
  heading is kept, the demo footprint centre put on the observed one,
  ``centred_on``); else the task frame A (origin at the
  target, x towards the reference), the target's heading relative to the
  reference taken from the demo.
The demo motion is replayed from the start; its end is moved to the goal,
ramped in over the motion (Algorithm 3). Task frames without a heading
(target and reference within ``WarpingConfig.task_frame_min_separation``,
or no reference) take the table frame's x axis.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from orion_drake.oog import ManipulationPlan
from orion_drake.policy.config import OrionPolicyConfig
from orion_drake.policy.failures import FailureKind, StepFailure
from orion_drake.policy.matching import KeyframeMatch
from orion_drake.policy.placement import (
    PlacementContext,
    adjust_goal,
    ends_inside,
    ends_touching,
    footprint,
    footprint_centre,
)
from orion_drake.policy.pattern_heading import pattern_yaw
from orion_drake.policy.registration import Registration, RegistrationError, register, yaw_of
from orion_drake.policy.scene import SceneObservation
from orion_drake.policy.step_planning import (
    WarpedStep,
    _index_of_frame,
    _obstacles,
    registration_setting,
)
from orion_drake.policy.warping import warp_translation


def task_frame(p_target: np.ndarray, p_reference: np.ndarray | None,
               min_separation: float = 0.02) -> RigidTransform:
    """X_WA: origin at ``p_target``, z up, x towards ``p_reference`` in the
    table plane (W's x axis when there is none or it is nearer than
    ``min_separation``, m)."""
    heading = 0.0
    if p_reference is not None:
        d = np.asarray(p_reference, float)[:2] - np.asarray(p_target, float)[:2]
        if np.linalg.norm(d) >= min_separation:
            heading = float(np.arctan2(d[1], d[0]))
    p = np.asarray(p_target, float).copy()
    p[2] = 0.0
    return RigidTransform(RotationMatrix.MakeZRotation(heading), p)


def _demo_centres(plan: ManipulationPlan, step, k0: int, k1: int):
    """(the demo target's footprint centre at the start, the demo
    reference's at the end or None), in the plan's W."""
    p_t = footprint_centre(plan.oogs[k0].object(step.target).points_W)
    p_r = None if step.reference is None else \
        footprint_centre(plan.oogs[k1].object(step.reference).points_W)
    return p_t, p_r


def _keypoints(points_W: np.ndarray, count: int, seed: int) -> np.ndarray:
    """(K, 3) ``count`` points of the observed target cloud (a seeded subset)."""
    P = np.asarray(points_W, float)
    rng = np.random.default_rng(seed)
    return P[rng.choice(len(P), size=min(count, len(P)), replace=False)]


def replay_in_task_frame(poses: np.ndarray, p_t_demo: np.ndarray, p_r_demo: np.ndarray | None,
                         Q: np.ndarray, p_t: np.ndarray, p_r: np.ndarray | None,
                         M_target: RigidTransform | None = None, min_separation: float = 0.02,
                         reference_turn: tuple[float | None, float] | None = None):
    """(P (T, K, 3): the keypoints ``Q`` (K, 3, robot W) moved by the demo
    motion ``poses`` (T, 4, 4, demo W) replayed from the target's start; G
    (K, 3): their goal; M: the demo-to-robot transform of the target's start).

    ``p_t_demo``, ``p_r_demo``: the demo target's footprint centre at the
    start and the demo reference's at the end (demo W); ``p_t``, ``p_r``:
    the observed ones (robot W); the references None when the step has none.
    ``M_target``: the demo target registered onto the observed one (None:
    the task frames' alignment, the target's heading relative to the
    reference taken from the demo). The goal is the demo's end pose of the
    target relative to the reference, carried in the reference's frame
    (origin at its footprint centre, x towards the target's start); without
    a reference, the demo's end moved with the target's start.
    ``min_separation``: as ``task_frame``'s. ``reference_turn``: (yaw, rad,
    or None; size ratio) of the observed reference to the demo's: the yaw
    where its pattern gives it (``pattern_heading``), which then turns the
    demo reference onto the observed footprint centre in place of the
    reference's frame; the target's end offset from the reference's centre
    scaled by the ratio."""
    M = M_target if M_target is not None else \
        task_frame(p_t, p_r, min_separation) @ task_frame(p_t_demo, p_r_demo, min_separation).inverse()
    start_demo = RigidTransform(np.asarray(p_t_demo, float))
    end_demo = RigidTransform(poses[-1]) @ start_demo
    start = M @ start_demo
    if p_r is not None and p_r_demo is not None:
        yaw, ratio = reference_turn if reference_turn is not None else (None, 1.0)
        if yaw is None:  # The reference's frame: x towards the target's start.
            yaw = yaw_of(task_frame(p_r, p_t, min_separation)) - \
                yaw_of(task_frame(p_r_demo, p_t_demo, min_separation))
        end = _turned_about_reference(end_demo, p_r_demo, p_r, yaw, ratio)
    else:
        end = M @ end_demo
    P = np.stack([(M @ RigidTransform(X) @ M.inverse()).multiply(Q.T).T for X in poses])
    G = (end @ start.inverse()).multiply(np.asarray(Q, float).T).T
    return P, G, M


def _turned_about_reference(X_demo: RigidTransform, p_r_demo: np.ndarray, p_r: np.ndarray,
                            yaw: float, ratio: float) -> RigidTransform:
    """A demo pose (demo W) carried to the robot's W: turned by ``yaw`` about
    the demo reference's footprint centre ``p_r_demo``, which goes to the
    observed ``p_r``, its horizontal offset from it scaled by ``ratio``."""
    R = RotationMatrix.MakeZRotation(yaw)
    offset = np.asarray(X_demo.translation(), float) - np.asarray(p_r_demo, float)
    offset[:2] *= ratio
    return RigidTransform(R @ X_demo.rotation(), np.asarray(p_r, float) + R.multiply(offset))


def _reference_turn(plan: ManipulationPlan, step, k1: int, scene: SceneObservation,
                    config: OrionPolicyConfig) -> tuple[float | None, float] | None:
    """(yaw or None, size ratio) of the observed reference relative to the
    plan's: the yaw from the pattern on a flat reference's top
    (``pattern_heading``; None where there is none or it does not decide);
    the ratio of their footprints' radii where
    ``WarpingConfig.scale_by_reference`` (the robot's view is metric, the
    plan's scale an estimate), else 1. None without a seen reference."""
    if step.reference is None or step.reference not in scene.correspondence:
        return None
    node = plan.oogs[k1].object(step.reference)
    seen = scene.objects[scene.correspondence[step.reference]]
    yaw = pattern_yaw(node.points_W, node.colors, seen.points_W, seen.colors,
                      config.warping.pattern_heading)
    ratio = footprint(seen.points_W)[1] / footprint(node.points_W)[1] \
        if config.warping.scale_by_reference else 1.0
    return yaw, float(ratio)


def _seen(scene: SceneObservation, object_id: str, which: str) -> np.ndarray:
    """The observed cloud of a plan object; a ``StepFailure`` when unseen."""
    if object_id not in scene.correspondence:
        raise StepFailure(f"{which} {object_id} is not seen", FailureKind.OBJECT_NOT_SEEN)
    return scene.cloud(object_id)


def _registered_target(plan: ManipulationPlan, step, k0: int, scene: SceneObservation,
                       config: OrionPolicyConfig) -> RigidTransform | None:
    """The demo target's cloud registered onto the observed one (demo W to
    robot W), where the plan has the cloud and it registers; else None."""
    demo_points = plan.oogs[k0].object(step.target).points_W
    if len(demo_points) < 30:
        return None
    reg, seen_free, cameras = registration_setting(plan, scene, config)
    try:
        return register(demo_points, scene.cloud(step.target), reg, seen_free, cameras).X
    except RegistrationError:
        return None


def centred_on(M: RigidTransform, p_demo: np.ndarray, p_seen: np.ndarray) -> RigidTransform:
    """``M`` (demo W to robot W) moved so that it takes the demo footprint
    centre ``p_demo`` to the observed one ``p_seen`` (both W, m), its rotation
    kept. A lifted RGB-only cloud is a stand-in of the prior's size (a
    cylinder on the mask): its registration gives the target's heading (which
    end is the spout), not its place, which the footprint centres give."""
    R = M.rotation()
    return RigidTransform(R, np.asarray(p_seen, float) - R.multiply(np.asarray(p_demo, float)))


def _fixed_registration(X: RigidTransform, method: str) -> Registration:
    """A ``Registration`` record of the target's demo-to-robot transform as
    the step used it (its fitness and error not kept: NaN)."""
    return Registration(X, float("nan"), float("nan"), method, 0.0, 0.0, 0, [])


def pose_trajectory_warp(plan: ManipulationPlan, match: KeyframeMatch, scene: SceneObservation,
                         config: OrionPolicyConfig | None = None,
                         registrations: dict | None = None) -> WarpedStep:
    """The matched step warped as the paper's RGB case does (module
    docstring); ``registrations`` (the policy's earlier registrations) is
    not used: the reference is not registered (a flat one is turned by its
    pattern)."""
    config = config or OrionPolicyConfig()
    if match.step is None:
        raise StepFailure(f"no step to warp: {match.reason}", FailureKind.NO_STEP)
    step = plan.steps[match.step]
    k0, k1 = _index_of_frame(plan, step.start_frame), _index_of_frame(plan, step.end_frame)
    poses = plan.oogs[k0].point_node(step.target).poses_W
    if poses is None:
        raise StepFailure("the plan has no 6-DoF motion of the target (no point-node poses)",
                          FailureKind.PLAN_WITHOUT_3D)
    p_t_demo, p_r_demo = _demo_centres(plan, step, k0, k1)
    target = _seen(scene, step.target, "target")
    reference = _seen(scene, step.reference, "reference") if step.reference is not None else None
    p_t = footprint_centre(target)
    p_r = footprint_centre(reference) if reference is not None else None
    Q = _keypoints(target, config.warping.observed_keypoints, config.seed)
    M_target = _registered_target(plan, step, k0, scene, config)
    if M_target is not None and plan.lift is not None:
        M_target = centred_on(M_target, p_t_demo, p_t)
    turn = _reference_turn(plan, step, k1, scene, config) if plan.lift is not None else None
    P, G, M = replay_in_task_frame(poses, p_t_demo, p_r_demo, Q, p_t, p_r, M_target,
                                   config.warping.task_frame_min_separation, turn)
    ids = {step.target, step.reference}
    ends_in_contact = ends_touching(plan, step, k1)
    inside = ends_inside(plan, step, k1, config.warping.inside_depth) or \
        (ends_in_contact and config.warping.contact_may_be_inside)
    context = PlacementContext(target, reference, _obstacles(scene, ids), step.release,
                               ends_in_contact, inside, coarse_path=plan.lift is not None)
    G = adjust_goal(config.placement.rules, P[0], G, context)
    warped = warp_translation(P, P[0], G)
    weights = np.ones(warped.shape[:2])
    method = ("task-frame" if M_target is None else "registered") + " start, " + \
        ("goal by the reference's pattern" if turn is not None and turn[0] is not None
         else "reference-frame goal")
    reg_t = _fixed_registration(M, method)
    return WarpedStep(step, warped, weights, reg_t, None, None, target, target, {},
                      None, scene.seen_free if scene.depth is not None else None, step.release,
                      context.obstacles_W, reference, None,
                      {pid: scene.cloud(pid) for pid in scene.correspondence}, ends_in_contact,
                      coarse_path=context.coarse_path)
