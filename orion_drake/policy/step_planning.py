"""One ORION decision as plain functions: warp the matched demo step to the
scene (``warp_step``), then optimise and turn it into a joint plan
(``plan_step``). The Drake systems in ``orion_drake.systems`` call these.

Data flow: plan + observed OOG + keyframe match -> registrations of the demo
target and reference clouds -> new start S and goal G of the target's
keypoints (the placement rules' goal hooks) -> warped keypoint trajectory ->
eq. (1) SE(3) sequence -> tool poses (the grasp carried by that sequence; the
placement rules' carry hooks) -> IK -> a joint plan with the gripper schedule
(phases ``pre_grasp``, ``grasp``, ``carry``, ``release``, ``retreat``).
Settings: ``policy.config.OrionPolicyConfig``.
"""

from __future__ import annotations

import dataclasses as dc
import time
from collections.abc import Callable

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from orion_drake.errors import OrionError
from orion_drake.geometry import kabsch, section_circle
from orion_drake.oog import ManipulationPlan, Step
from orion_drake.policy.config import OrionPolicyConfig, WarpingConfig
from orion_drake.policy.failures import Failure, FailureKind, StepFailure
from orion_drake.policy.grasping import Grasp, GraspError, plan_grasp
from orion_drake.policy.ik import IkError, PandaKinematics
from orion_drake.policy.joint_plan import (
    CLOSED_WIDTH,
    OPEN_WIDTH,
    JointPlan,
    JointPlanBuilder,
)
from orion_drake.policy.matching import KeyframeMatch
from orion_drake.policy.placement import (
    Carry,
    PlacementContext,
    above,
    adjust_carry,
    adjust_goal,
    ends_inside,
    ends_touching,
    tilt_deg,
    yaw_part,
)
from orion_drake.policy.registration import (
    PRIOR,
    Registration,
    RegistrationError,
    register,
    yaw_of,
)
from orion_drake.policy.scene import SceneObservation
from orion_drake.policy.trajectory_optimization import (
    ObjectMotion,
    keypoint_weights,
    optimize_motion,
)
from orion_drake.policy.warping import warp

__all__ = ["StepFailure", "WarpedStep", "StepPlan", "WarpResult", "StepPlanResult", "warp_step",
           "plan_step"]


@dc.dataclass
class WarpedStep:
    """The trajectory warper's output."""

    step: Step
    warped_W: np.ndarray
    """(T, K, 3) the target keypoints' warped trajectory in W, m."""
    weights: np.ndarray
    """(T, K) per-keypoint weights for eq. (1)."""
    target_registration: Registration
    reference_registration: Registration | None
    contact_W: np.ndarray | None
    """The demo hand's contact point mapped into W (None: not seen)."""
    target_points_W: np.ndarray
    """The observed target cloud."""
    demo_target_W: np.ndarray
    """The demo target cloud registered into W."""
    timings_s: dict[str, float] = dc.field(default_factory=dict)
    hand_path_W: np.ndarray | None = None
    """(T, 3) the warped demo hand path, m (set by the hand-motion baseline only)."""
    seen_free: object = None
    """``SceneObservation.seen_free``: the camera's free-space test, for the grasp."""
    release: bool = True
    """Whether the hand lets go at the step's end (False: the demo ends with the
    target still held, e.g. pouring; the robot keeps holding it)."""
    obstacles_W: np.ndarray | None = None
    """(N, 3) points of the other objects the robot sees (neither target nor
    reference), W, m: kept clear of on the carry."""
    reference_points_W: np.ndarray | None = None
    """(N, 3) the observed reference cloud, W, m (None: no reference)."""
    demo_reference_W: np.ndarray | None = None
    """The demo reference cloud registered into W, m (None: no reference)."""
    observed_W: dict[str, np.ndarray] = dc.field(default_factory=dict)
    """Plan object id -> its observed cloud (W, m), for every plan object seen."""
    ends_in_contact: bool = False
    """Whether the plan's final keyframe of the step has the target touching the reference."""
    coarse_path: bool = False
    """Whether the demo's path is known coarsely (``PlacementContext.coarse_path``)."""

    def placement_context(self) -> PlacementContext:
        """What the placement rules know of this step (as the goal hooks saw it)."""
        return PlacementContext(self.target_points_W, self.reference_points_W,
                                self.obstacles_W, self.release, self.ends_in_contact,
                                coarse_path=self.coarse_path)


@dc.dataclass
class StepPlan:
    """The trajectory optimiser's output: what the robot does for one step."""

    joint_plan: JointPlan
    tool_poses: list[RigidTransform]
    """X_WG of the carry waypoints."""
    grasp: Grasp
    motion: ObjectMotion
    warped: WarpedStep
    timings_s: dict[str, float] = dc.field(default_factory=dict)


@dc.dataclass
class DecisionView:
    """What one decision saw and planned, light enough to keep in the
    sequencer's state and draw (``systems.policy_visualizer``). Clouds are
    (N, 3) in W, m, at most ``DecisionView.MAX_POINTS`` points each."""

    MAX_POINTS = 1500

    step_index: int
    """The decision's index in the sequencer's decision log."""
    target: str
    reference: str | None
    observed_W: dict[str, np.ndarray]
    """Plan object id -> its observed cloud."""
    others_W: np.ndarray
    """The observed points of no plan object of the step (obstacles, distractors)."""
    demo_target_W: np.ndarray
    """The demo's target cloud, registered onto the scene."""
    demo_reference_W: np.ndarray | None
    keypoints_W: np.ndarray
    """(T, K, 3) the warped keypoint paths."""
    goal_target_W: np.ndarray
    """The observed target cloud moved to its goal by the planned motion."""
    X_WG_path: list[np.ndarray]
    """(4, 4) the planned tool poses of the carry, grasp first."""

    @staticmethod
    def of(index: int, step_plan: StepPlan) -> DecisionView:
        w = step_plan.warped
        X = step_plan.motion.transforms[-1] @ step_plan.motion.transforms[0].inverse()
        return DecisionView(
            index, w.step.target, w.step.reference,
            {k: _thin(v) for k, v in w.observed_W.items()},
            _thin(w.obstacles_W if w.obstacles_W is not None else np.zeros((0, 3))),
            _thin(w.demo_target_W), None if w.demo_reference_W is None else _thin(w.demo_reference_W),
            np.asarray(w.warped_W, float), _thin(X.multiply(w.target_points_W.T).T),
            [np.asarray(P.GetAsMatrix4()) for P in step_plan.tool_poses])


def _thin(points: np.ndarray) -> np.ndarray:
    points = np.asarray(points, float)
    return points[:: max(1, int(np.ceil(len(points) / DecisionView.MAX_POINTS)))]


@dc.dataclass
class WarpResult:
    """The value of the ``warped_step`` port: the warped step, or why there is none."""

    warped: WarpedStep | None = None
    failure: Failure | None = None


@dc.dataclass
class StepPlanResult:
    """The value of the ``step_plan`` port: the step's plan, or why there is none."""

    plan: StepPlan | None = None
    failure: Failure | None = None


def _index_of_frame(plan: ManipulationPlan, frame: int) -> int:
    for k, g in enumerate(plan.oogs):
        if g.frame == frame:
            return k
    raise OrionError(f"plan has no keyframe at frame {frame}")


def registration_setting(plan: ManipulationPlan, scene: SceneObservation,
                         config: OrionPolicyConfig):
    """(registration config, seen_free, cameras): what ``register`` is given
    for a demo object of ``plan`` and one seen in ``scene``, as ``config`` asks
    (the robot camera's free space; the demo camera's position in the plan's
    W and the robot camera's in the world)."""
    reg = config.registration
    seen_free = None
    if reg.free_space and scene.depth is not None:
        def seen_free(points_W):
            return scene.seen_free(points_W, reg.free_margin, reg.free_erode_px)
    cameras = None
    if reg.visibility and scene.X_WC is not None:
        cameras = (np.asarray(plan.X_WC, float).reshape(4, 4)[:3, 3],
                   np.asarray(scene.X_WC.translation(), float))
    return reg, seen_free, cameras


def _register_object(which: str, object_id: str, demo_points: np.ndarray,
                     scene: SceneObservation, setting, priors=None) -> Registration:
    """The registration of a demo cloud onto the observed cloud of ``object_id``;
    a ``StepFailure`` when there is none."""
    config, seen_free, cameras = setting
    try:
        return register(demo_points, scene.cloud(object_id), config, seen_free, cameras, priors)
    except (RegistrationError, KeyError) as e:
        raise StepFailure(f"{which} {object_id}: {e}", FailureKind.NOT_REGISTERED) from None


def _near_best(r: Registration, demo_points: np.ndarray, observed: np.ndarray,
               config: WarpingConfig, remembered: bool = False) -> list:
    """The hypotheses of ``r`` as good as its best: a symmetric object fits as
    well turned about its own centre; one that fits as well shifted (one of
    two like slots onto the other) is not a symmetry and is not taken. With
    ``remembered``, the hypothesis from the earlier registration alone when
    it scores near the best."""
    if remembered:
        h = remembered_hypothesis(r, config.memory_tolerance)
        if h is not None:
            return [h]
    c = np.asarray(demo_points, float).mean(axis=0)
    c_best = r.X.multiply(c)
    near = [h for h in r.hypotheses if h.score >= r.score - config.symmetric_tolerance
            and np.linalg.norm(h.X.multiply(c) - c_best) < config.symmetric_shift]
    if config.relief_symmetry and len(near) > 1:
        near = _same_relief(near, demo_points, observed, config)
    return near


def _least_turn(reg_t: Registration, reg_r: Registration, pairs_t: list, pairs_r: list,
                yaw_D: float) -> tuple[Registration, Registration]:
    """Of the near-best hypotheses of the target and of the reference, the
    pair that turns the target least (the demo's own turn, ``yaw_D`` rad, kept)."""
    def turn(pair):
        h_t, h_r = pair
        return abs(np.angle(np.exp(1j * (yaw_of(h_r.X) + yaw_D - yaw_of(h_t.X)))))

    h_t, h_r = min(((a, b) for a in pairs_t for b in pairs_r), key=turn)
    fields = ("X", "fitness", "rmse", "method", "free", "score")
    return (dc.replace(reg_t, **{f: getattr(h_t, f) for f in fields}),
            dc.replace(reg_r, **{f: getattr(h_r, f) for f in fields}))


def _register_step(plan: ManipulationPlan, step: Step, scene: SceneObservation,
                   config: OrionPolicyConfig, registrations: dict | None, P: np.ndarray,
                   k0: int, k1: int) -> tuple[Registration, Registration | None]:
    """The registrations of the step's demo target (at its start keyframe
    ``k0``) and reference (at its end keyframe ``k1``), symmetric ones resolved."""
    setting = registration_setting(plan, scene, config)
    demo_target = plan.oogs[k0].object(step.target).points_W
    reg_t = _register_object("target", step.target, demo_target, scene, setting)
    if step.reference is None:
        return reg_t, None
    demo_ref = plan.oogs[k1].object(step.reference).points_W
    prior = None
    warping = config.warping
    if warping.registration_memory and registrations and step.reference in registrations \
            and not any(s.target == step.reference for s in plan.steps):
        prior = registrations[step.reference]
    reg_r = _register_object("reference", step.reference, demo_ref, scene, setting,
                             None if prior is None else [prior])
    near_t = _near_best(reg_t, demo_target, scene.cloud(step.target), warping)
    near_r = _near_best(reg_r, demo_ref, scene.cloud(step.reference), warping, prior is not None)
    return _least_turn(reg_t, reg_r, near_t, near_r, yaw_of(kabsch(P[0], P[-1])))


def _obstacles(scene: SceneObservation, ids: set) -> np.ndarray:
    """(N, 3) the points of the observed objects that are none of ``ids``, W, m."""
    used = {scene.correspondence[i] for i in ids if i in scene.correspondence}
    others = [o.points_W for j, o in enumerate(scene.objects) if j not in used]
    return np.vstack(others) if others else np.zeros((0, 3))


def warp_step(plan: ManipulationPlan, match: KeyframeMatch, scene: SceneObservation,
              config: OrionPolicyConfig | None = None,
              registrations: dict[str, RigidTransform] | None = None) -> WarpedStep:
    """Registers the matched step's demo objects to the scene and warps the
    target's keypoint trajectory to the new start and goal. ``registrations``:
    plan object id -> the policy's earlier registration of it (X_WD: plan's W
    to the world), used as ``WarpingConfig.registration_memory`` says."""
    config = config or OrionPolicyConfig()
    if match.step is None:
        raise StepFailure(f"no step to warp: {match.reason}", FailureKind.NO_STEP)
    step = plan.steps[match.step]
    k0, k1 = _index_of_frame(plan, step.start_frame), _index_of_frame(plan, step.end_frame)
    point_node = plan.oogs[k0].point_node(step.target)
    P = np.asarray(point_node.trajectory_W, float)
    t0 = time.perf_counter()
    if np.isnan(P).any():
        raise StepFailure("the plan has no 3D keypoints (an RGB-only plan); the policy needs "
                          "a plan from an RGB-D demonstration", FailureKind.PLAN_WITHOUT_3D)
    reg_t, reg_r = _register_step(plan, step, scene, config, registrations, P, k0, k1)
    t1 = time.perf_counter()
    ids = {step.target, step.reference}
    context = PlacementContext(
        scene.cloud(step.target), scene.cloud(step.reference) if reg_r is not None else None,
        _obstacles(scene, ids), step.release,
        reg_r is not None and ends_touching(plan, step, k1),
        reg_r is not None and ends_inside(plan, step, k1, config.warping.inside_depth))
    S = reg_t.apply(P[0])
    G = reg_r.apply(P[-1]) if reg_r is not None else reg_t.apply(P[-1])
    G = adjust_goal(config.placement.rules, S, G, context)
    warped = warp(P, S, G, rotation=config.warping.rotation, min_travel=config.warping.min_travel)
    weights = keypoint_weights(point_node.visible, P.shape[:2],
                               config.warping.hidden_keypoint_weight)
    grasp_node = plan.oogs[k0].grasp
    contact = None
    if grasp_node.contact_W is not None and grasp_node.object_id == step.target:
        contact = reg_t.apply(np.asarray(grasp_node.contact_W)[None])[0]
    timings = {"registration": t1 - t0, "warping": time.perf_counter() - t1}
    demo_target = plan.oogs[k0].object(step.target).points_W
    demo_reference = None if reg_r is None else \
        reg_r.apply(plan.oogs[k1].object(step.reference).points_W)
    return WarpedStep(step, warped, weights, reg_t, reg_r, contact, context.target_points_W,
                      reg_t.apply(demo_target), timings, None,
                      scene.seen_free if scene.depth is not None else None, step.release,
                      context.obstacles_W, context.reference_points_W, demo_reference,
                      {pid: scene.cloud(pid) for pid in scene.correspondence},
                      context.ends_in_contact)


def remembered_hypothesis(r: Registration, tolerance: float):
    """The best of ``r``'s hypotheses refined from a prior (an earlier
    registration of the object) if it scores within ``tolerance`` of the best
    of all, else None (the object was moved, or the prior was poor)."""
    kept = [h for h in r.hypotheses if h.method == PRIOR and h.score >= r.score - tolerance]
    return max(kept, key=lambda h: h.score) if kept else None


def _same_relief(hypotheses: list, demo_points: np.ndarray, observed_W: np.ndarray,
                 config: WarpingConfig) -> list:
    """Of equally good registration hypotheses, those that lay the demo
    cloud's relief (its points ``config.relief_height`` m above its median
    height) on ``observed_W`` nearly as well as the best of them (the share
    within ``config.relief_distance`` m, less ``config.relief_tolerance``).
    All of them when the cloud has no relief to speak of (under 20 points)."""
    from scipy.spatial import cKDTree

    demo_points = np.asarray(demo_points, float)
    relief = demo_points[demo_points[:, 2] > np.median(demo_points[:, 2]) + config.relief_height]
    if len(relief) < 20 or len(observed_W) == 0:
        return hypotheses
    tree = cKDTree(np.asarray(observed_W, float))
    share = np.array([np.mean(tree.query(h.X.multiply(relief.T).T, k=1)[0] < config.relief_distance)
                      for h in hypotheses])
    return [h for h, f in zip(hypotheses, share) if f >= share.max() - config.relief_tolerance]


def _upright_if_noise(transforms: list[RigidTransform], max_tilt_deg: float,
                      p_WC: np.ndarray) -> list[RigidTransform]:
    """The transforms with their tilt removed (rotation about z kept, the path
    of the point ``p_WC``, the start keypoints' centroid, kept) when the motion
    does not end tilted by more than ``max_tilt_deg`` (a tilt on the way that
    is gone at the end is tracking noise); unchanged otherwise."""
    if tilt_deg(transforms[-1].rotation().matrix()) > max_tilt_deg:
        return transforms
    p_WC = np.asarray(p_WC, float)
    out = []
    for X in transforms:
        R = RotationMatrix.MakeZRotation(yaw_part(X.rotation().matrix()))
        # The transforms turn about W's origin, half a metre away: keeping
        # their translation with the tilt gone would move the target by
        # tilt x 0.5 m (a 15 deg tilt on the way: 13 cm down into the table).
        out.append(RigidTransform(R, X.multiply(p_WC) - R.multiply(p_WC)))
    return out


def carry_waypoints(transforms: list[RigidTransform], X_WG: RigidTransform,
                    spacing: float, angle: float = 0.1) -> list[RigidTransform]:
    """Tool poses T_t X_WG, thinned to ``spacing`` (m) / ``angle`` (rad) apart;
    the last one always kept."""
    poses = [X @ X_WG for X in transforms]
    out = [poses[0]]
    for X in poses[1:-1]:
        d = np.linalg.norm(X.translation() - out[-1].translation())
        a = out[-1].rotation().InvertAndCompose(X.rotation()).ToAngleAxis().angle()
        if d >= spacing or a >= angle:
            out.append(X)
    out.append(poses[-1])
    return out


MotionSource = Callable[[WarpedStep, OrionPolicyConfig], ObjectMotion]
"""How a step's object motion is obtained from the warped step."""


def keypoint_motion(warped: WarpedStep, config: OrionPolicyConfig) -> ObjectMotion:
    """ORION's motion: eq. (1) on the warped keypoints; a target set down
    stands as it stood (a small tilt is tracking noise), one still held at
    the end (pouring) keeps its tilt."""
    motion = optimize_motion(warped.warped_W, warped.weights)
    if warped.release:
        motion = dc.replace(motion, transforms=_upright_if_noise(
            motion.transforms, config.warping.max_noise_tilt_deg, warped.warped_W[0].mean(axis=0)))
    return motion


def plan_step(warped: WarpedStep, kinematics: PandaKinematics, q_now: np.ndarray,
              q_home: np.ndarray, config: OrionPolicyConfig | None = None,
              motion_source: MotionSource = keypoint_motion) -> StepPlan:
    """Optimises the object motion (``motion_source``: eq. 1 by default),
    places the grasp, and builds the joint plan of the whole step, from
    ``q_now`` back to ``q_home``."""
    config = config or OrionPolicyConfig()
    t0 = time.perf_counter()
    motion = motion_source(warped, config)
    timings = {"optimization": time.perf_counter() - t0}
    if not motion.success:
        raise StepFailure(f"eq. (1) did not solve ({motion.solver})", FailureKind.MOTION_UNSOLVED)
    t1 = time.perf_counter()
    p_WBase = kinematics.X_WBase.translation()
    try:
        grasp = plan_grasp(warped.target_points_W, warped.contact_W, p_WBase,
                           warped.demo_target_W, config.motion.grasp, config.seed,
                           warped.seen_free)
    except GraspError as e:
        raise StepFailure(str(e), FailureKind.NO_GRASP) from None
    first = None
    for held, moved in _ways_to_carry(grasp, motion, warped, config):
        try:
            built, waypoints = _joint_plan(held, moved, warped, kinematics, q_now, q_home, config)
        except StepFailure as failure:
            if failure.phase in ("pre_grasp", "grasp") and first is None:
                raise
            first = first or failure
            continue
        timings["ik"] = time.perf_counter() - t1
        return StepPlan(built, waypoints, held, moved, warped, timings)
    raise first


def _ways_to_carry(grasp: Grasp, motion: ObjectMotion, warped: WarpedStep,
                   config: OrionPolicyConfig):
    """(grasp, motion) pairs to plan the step with, in turn, while the carry
    has no joint plan: as found; the jaws turned a half turn about the
    approach axis (they hold the object as well: the wrist then ends its
    carry elsewhere in its range); the grasp's alternatives (a box's other
    pair of faces), either way; for a round object (its grasp centred
    on a circle: a can, a pot), the motion without its turn about the
    object's vertical axis, which leaves a round object where it was put;
    and, for a target still held at the end over a round reference (a pour
    into a bowl), the motion with its end turned about the reference's axis
    (``config.motion.pour_turns_deg``): it pours from another side."""
    turned = _jaws_turned(grasp)
    yield grasp, motion
    yield turned, motion
    for other in grasp.alternatives:
        yield other, motion
        yield _jaws_turned(other), motion
    if grasp.centre_method == "circle":
        unturned = without_turn(motion, grasp.X_WG.translation())
        yield grasp, unturned
        yield turned, unturned
    axis = None if warped.release or warped.reference_points_W is None else \
        round_axis(warped.reference_points_W, config.motion.round_fraction)
    if axis is not None:
        for angle in config.motion.pour_turns_deg:
            about = turned_about(motion, axis, np.radians(angle), grasp.X_WG.translation())
            yield grasp, about
            yield turned, about


def _jaws_turned(grasp: Grasp) -> Grasp:
    """The grasp with the jaws turned a half turn about the approach axis."""
    return dc.replace(grasp, X_WG=grasp.X_WG @ RigidTransform(RotationMatrix.MakeZRotation(np.pi)))


def round_axis(points_W: np.ndarray, round_fraction: float) -> np.ndarray | None:
    """The vertical axis (its xy, W m) of a round object (``round_fraction``
    of its points between 0.3 and 0.8 of its height within 6 mm of one
    circle of 1-20 cm radius: ``geometry.section_circle``; a bowl, a can);
    None for any other shape."""
    fit = section_circle(points_W, radius_range=(0.01, 0.2))
    return fit[1] if fit is not None and fit[3] >= round_fraction else None


def turned_about(motion: ObjectMotion, p_WA: np.ndarray, angle: float,
                 p_WO: np.ndarray) -> ObjectMotion:
    """The motion turned about the vertical axis through ``p_WA`` (W, m) by
    ``angle`` (rad) in proportion to the path the object's point ``p_WO``
    (W, m, at the start: where it is held) has gone, none of it at the
    start and all at the end: the object starts where it did and ends as far
    from the axis, tilted towards it as before."""
    path = np.array([X.multiply(np.asarray(p_WO, float)) for X in motion.transforms])
    run = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    share = run / run[-1] if run[-1] > 1e-9 else np.linspace(0.0, 1.0, len(run))
    c = np.array([p_WA[0], p_WA[1], 0.0])
    out = []
    for X, s in zip(motion.transforms, share):
        Z = RotationMatrix.MakeZRotation(angle * s)
        out.append(RigidTransform(Z, c - Z.multiply(c)) @ X)
    return dc.replace(motion, transforms=out)


def without_turn(motion: ObjectMotion, p_WA: np.ndarray) -> ObjectMotion:
    """The motion with each step's turn about the vertical axis through
    ``p_WA`` (W, m: the object's axis where it stands now) taken out first:
    the object arrives where it did, its tilt kept, not turned about z."""
    X_start = motion.transforms[0]
    c = np.array([p_WA[0], p_WA[1], 0.0])
    out = []
    for X in motion.transforms:
        rel = X_start.inverse() @ X
        Z = RotationMatrix.MakeZRotation(-yaw_part(rel.rotation().matrix()))
        out.append(X_start @ rel @ RigidTransform(Z, c - Z.multiply(c)))
    return dc.replace(motion, transforms=out)


def placed_carry(grasp: Grasp, motion: ObjectMotion, warped: WarpedStep,
                 config: OrionPolicyConfig) -> Carry:
    """The carry's tool poses for ``grasp``, after the placement rules. The
    grasp is made on the object where it stands now: the motion's first
    transform maps the start keypoints to themselves (to within the fit)."""
    X_start = motion.transforms[0]
    rel = [X_start.inverse() @ X for X in motion.transforms]
    waypoints = carry_waypoints(rel, grasp.X_WG, config.motion.waypoint_spacing,
                                config.motion.waypoint_angle)
    return adjust_carry(config.placement.rules, Carry(waypoints), warped.placement_context())


def _joint_plan(grasp: Grasp, motion: ObjectMotion, warped: WarpedStep,
                kinematics: PandaKinematics, q_now: np.ndarray, q_home: np.ndarray,
                config: OrionPolicyConfig) -> tuple[JointPlan, list[RigidTransform]]:
    """The step's joint plan for ``grasp`` and its carry's tool poses X_WG.
    Raises ``StepFailure`` (with the failing phase) when IK finds no solution."""
    carry = placed_carry(grasp, motion, warped, config)
    m = config.motion
    b = JointPlanBuilder(kinematics, q_now, width=OPEN_WIDTH, max_joint_step=m.max_joint_step)
    phase = "pre_grasp"
    try:
        b.wait(0.2, "pre_grasp")
        b.move_linear(above(grasp.X_WG, m.approach_height), speed=m.approach_speed,
                      label="pre_grasp", step=m.free_space_step)
        phase = "grasp"
        b.move_linear(grasp.X_WG, speed=m.grasp_speed, label="grasp")
        closed = warped.step.grip == "closed"
        if closed:
            b.grip(CLOSED_WIDTH, 0.8, "grasp")
            b.wait(0.4, "grasp")
        phase = "carry"
        _follow_carry(b, carry, m.carry_speed)
        if closed and not warped.release:
            b.wait(1.0, "hold")  # The demonstration ends holding: so does the robot.
            return b.build(), carry.waypoints
        phase = "release"
        if closed:
            b.grip(OPEN_WIDTH, 0.6, "release")
            b.wait(0.2, "release")
        phase = "retreat"
        b.move_linear(above(b.X_WG, m.approach_height), speed=m.retreat_speed, label="retreat",
                      step=m.free_space_step)
        b.move_joints(q_home, label="retreat")
        b.wait(0.3, "retreat")
    except IkError as e:
        kind = FailureKind.GRASP_UNREACHABLE if phase in ("pre_grasp", "grasp") \
            else FailureKind.CARRY_UNREACHABLE
        raise StepFailure(f"{phase}: {e}", kind, phase) from None
    return b.build(), carry.waypoints


def _follow_carry(b: JointPlanBuilder, carry: Carry, speed: float) -> None:
    """The carry's moves: through its poses at ``speed`` (m/s), the final one
    after the carry's settling wait and at its final speed."""
    for X in carry.waypoints[1:-1]:
        b.move_linear(X, speed=speed, label="carry")
    if carry.settle_s > 0:
        b.wait(carry.settle_s, "carry")
    if len(carry.waypoints) > 1:
        b.move_linear(carry.waypoints[-1], label="carry",
                      speed=carry.final_speed if carry.final_speed is not None else speed)
    b.wait(0.3, "carry")
