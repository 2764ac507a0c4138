"""One ORION decision as plain functions: warp the matched demo step to the
scene (``warp_step``), then optimise and turn it into a joint plan
(``plan_step``). The Drake systems in ``orion_drake.systems`` call these.

Data flow: plan + observed OOG + keyframe match -> registrations of the demo
target and reference clouds -> new start S and goal G of the target's
keypoints -> warped keypoint trajectory -> eq. (1) SE(3) sequence -> tool
poses (the grasp carried by that sequence) -> IK -> a joint plan with the
gripper schedule (phases ``pre_grasp``, ``grasp``, ``carry``, ``release``,
``retreat``).
"""

from __future__ import annotations

import dataclasses as dc
import time

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from orion_drake.errors import OrionError
from orion_drake.geometry import kabsch
from orion_drake.oog import ManipulationPlan, Step
from orion_drake.policy.grasping import Grasp, GraspConfig, GraspError, plan_grasp
from orion_drake.policy.ik import IkError, PandaKinematics
from orion_drake.policy.joint_plan import (
    CLOSED_WIDTH,
    OPEN_WIDTH,
    JointPlan,
    JointPlanBuilder,
)
from orion_drake.policy.matching import KeyframeMatch
from orion_drake.policy.registration import (
    PRIOR,
    Registration,
    RegistrationConfig,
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
from orion_drake.policy.warping import warp, warp_translation
from orion_drake.tasks.base import (
    MISSED_GRASPING,
    MISSED_TRACKING,
    UNSATISFIED_CONTACTS,
)


@dc.dataclass
class PolicyConfig:
    """Settings of the ORION policy (defaults are the ones measured)."""

    registration: RegistrationConfig = dc.field(default_factory=RegistrationConfig)
    grasp: GraspConfig = dc.field(default_factory=GraspConfig)
    rotation_warping: bool = True
    """Algorithm 4 before Algorithm 3 (False: translation warping only)."""
    free_space_registration: bool = True
    """Charge registrations for demo points put where the robot camera sees
    free space (False: overlap alone, as ORION's paper does)."""
    visibility_registration: bool = True
    """Judge a half-turned registration on what both cameras could have seen
    (``policy.registration``; False: not)."""
    registration_correspondence: bool = True
    """Where several observed objects contest a plan object, let the
    registration of its demo cloud onto each decide (``policy.scene``; False:
    shape and colour descriptors alone). Over the first robot views of 10
    tasks x seeds 0-19 on all four axes, the views with a plan object taken
    for a distractor (or two for one object) went from 15 to 10: it mends
    boxes and blocks and breaks some mugs, whose partial views register
    poorly; 1-5 s a look."""
    symmetric_tolerance: float = 0.01
    """Registrations within this score of the best count as equally good (a
    symmetric object); of those the pair (target, reference) that turns the
    target least wins."""
    relief_symmetry: bool = True
    """Of those equally good registrations, only the ones that lay the demo
    cloud's relief (its points more than ``relief_height`` above its median
    height: a divided plate's 8 mm rib) on the observed cloud about as well
    as the best of them (within ``relief_tolerance`` of the share within
    ``relief_distance`` m) count: a round plate fits at any yaw, its rib
    only at one (prepare_breakfast seed 15, all axes: the plate taken 115 deg
    off, the box set in its small area; also seeds 16 and 21, and
    cheese_on_plate seed 16). False: the least turn of all equally good
    ones."""
    relief_height: float = 0.005
    relief_distance: float = 0.004
    relief_tolerance: float = 0.05
    """Of a bare plate seen at a slant, a yaw 30 deg off lays about a seventh
    of the rib where it crosses the plate's centre, the right one a quarter
    (0.15 kept both: prepare_breakfast seeds 7, 35, 37 and 38, all axes, the
    box set in the small area)."""
    registration_memory: bool = True
    """A reference that no plan step moves (a plate the box, then the can, is
    set on) is registered with the policy's earlier registration of it as one
    more starting point, and that hypothesis is taken when it scores within
    ``memory_tolerance`` of the best: once the box stands on the plate, the
    demo's and the robot's views of the plate are both half hidden and fit
    equally well at many yaws (prepare_breakfast seed 6, all axes: the can
    set in the large area), while the first view, of the plate bare, fit at
    one (prepare_breakfast seeds 5, 6 and 17, all axes: failures ->
    successes; seed 14 fails otherwise, the box set outside the large area;
    complex_boat_assembly seeds 0-14 unchanged)."""
    memory_tolerance: float = 0.05
    symmetric_shift: float = 0.015
    """A near-best registration counts as a symmetry only if it puts the demo
    object's centroid within this of where the best one puts it (a symmetry
    turns an object about its own centre; two like slots are not one), m."""
    approach_height: float = 0.12
    """Pre-grasp and retreat height above the grasp / release pose, m."""
    approach_speed: float = 0.25
    grasp_speed: float = 0.06
    carry_speed: float = 0.10
    """Tool speeds, m/s."""
    waypoint_spacing: float = 0.01
    """Carry waypoints at least this far apart (m) (or 0.1 rad)."""
    free_space_step: float = 0.03
    """IK every this many m on the approach and retreat (away from contact), m."""
    max_joint_step: float = 0.2
    """Largest joint change between consecutive knots, rad (the issue's limit is 0.5)."""
    max_noise_tilt_deg: float = 28.0
    """When the demo's object does not end its motion tilted by more than this
    (deg), its tilt is tracking noise (a small part hidden in the hand: up to
    30 deg on the way and 13 deg at the end on the synthetic demos): the
    carried object is kept upright (yaw and translation only). A real tilt is
    kept: a pour's, which tracking of a box hidden in the hand puts at 34-61
    deg for a 60 deg pour."""
    rest_on_reference: bool = True
    """When the plan's final keyframe has the target touching the reference,
    set it down resting on the reference (see ``_rest_on``)."""
    place_lift: float = 0.002
    """The final carry pose raised by this much (m), so the target is set down
    rather than pressed into its support."""
    carry_clearance: float = 0.02
    """The carried target passes at least this far (m) above the other objects
    the robot sees under its way (the demo's path had nothing there: a part
    already in one slot of the boat, on the way to the other); 0: the warped
    path as it is."""
    max_clearance_lift: float = 0.15
    """The most a carry waypoint is raised for that clearance, m."""
    place_descent: float = 0.0
    """When > 0, a target that is set down goes down its last this-many
    metres straight onto its goal (a block into a slot whose walls stand
    1.5 cm above its floor: coming in sideways, its edge can catch on the
    wall's top); 0 (default): the warped path's own approach. Off because,
    at 0.03 over 5 trials a task on all axes, it mended complex boat
    (2/5 -> 4/5, with the half-turn rule) but broke simple boat (4/5 -> 2/5)
    and one prepare_breakfast trial: 86 % -> 84 % in all."""
    insertion_depth: float = 0.006
    """A target set into an opening (the reference stands more than this
    many metres above the target's goal bottom around its goal footprint:
    a pot into a vase, 3.9 cm, seen as 2.8-3.4 cm; a block into a boat's
    slot, 1.5 cm walls, seen as 0.7-1.5 cm) goes in straight down from
    ``insertion_clearance`` above that rim: the demo's path, coming down
    while still moving sideways, catches the rim (succulents seeds 3 and 4,
    all axes) or lands the block on the slot's wall. A divided plate's 8 mm
    rib beside the goal counts too: the box goes straight down onto its
    area. 0: never."""
    insertion_clearance: float = 0.015
    """How far (m) above the opening's rim the straight insertion starts."""
    insertion_band: float = 0.02
    """The rim is the reference's points within this (m, in xy) of the
    target's footprint at its goal."""
    fit_goal: bool = True
    """Where the reference has walls about the target's goal (a boat's slot,
    the vase's opening: its seen points more than ``wall_height`` above the
    target's goal bottom), the goal is moved, by at most ``fit_search`` m in
    xy, the least that keeps the target's footprint ``fit_clearance`` m clear
    of them (or as clear as can be): the warped goal can be a centimetre or
    two off (registration, the demo's tracking), more than a slot leaves. A
    goal already that clear is not moved. With ``insertion_depth`` 0.006 (a
    block goes into a boat's slot straight down too) it mended 4 of 5 boat
    trials whose block tipped over in its slot (complex boat seeds 10, 19,
    simple boat seeds 4, 9, all axes), where the block came in low and
    sideways and landed on the slot's wall."""
    wall_height: float = 0.007
    """A wall for ``fit_goal`` stands this much (m) above the target's goal
    bottom (a plate's 8 mm rib counts: a box is kept off it)."""
    fit_search: float = 0.02
    """The most (m, in xy) ``fit_goal`` moves a goal."""
    fit_clearance: float = 0.004
    """The clearance (m) ``fit_goal`` keeps between the footprint and the walls."""
    place_settle: float = 0.5
    """Wait (s) straight above the goal before that descent, so the arm has
    caught up with its command; the descent is made at ``grasp_speed``."""
    action_source: str = "keypoints"
    """``keypoints`` (ORION) or ``hand`` (the Hand-motion-imitation baseline:
    the gripper follows the demo hand's warped path; needs ``hand_paths``)."""
    hand_paths: dict | None = None
    """Step index -> (T, 3) demo hand path in the plan's W (``policy.hand_motion``)."""
    seed: int = 0


class StepFailure(OrionError):
    """A decision that cannot be carried out; ``mode`` is the paper's failure mode."""

    def __init__(self, message: str, mode: str, phase: str | None = None):
        super().__init__(message)
        self.mode = mode
        self.phase = phase
        """The joint plan's phase that failed (``pre_grasp`` ... ``retreat``), if any."""

    def __reduce__(self):  # Copyable (Drake copies values on abstract ports).
        return (StepFailure, (str(self), self.mode, self.phase))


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
    """(T, 3) the warped demo hand path (hand-motion baseline only), m."""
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


def _index_of_frame(plan: ManipulationPlan, frame: int) -> int:
    for k, g in enumerate(plan.oogs):
        if g.frame == frame:
            return k
    raise OrionError(f"plan has no keyframe at frame {frame}")


def registration_setting(plan: ManipulationPlan, scene: SceneObservation,
                         config: PolicyConfig):
    """(registration config, seen_free, cameras): what ``register`` is given
    for a demo object of ``plan`` and one seen in ``scene``, as ``config`` asks
    (the robot camera's free space; the demo camera's position in the plan's
    W and the robot camera's in the world)."""
    seen_free = None
    if config.free_space_registration and scene.depth is not None:
        def seen_free(points_W):
            return scene.seen_free(points_W, config.registration.free_margin,
                                   config.registration.free_erode_px)
    cameras = None
    if config.visibility_registration and scene.X_WC is not None:
        cameras = (np.asarray(plan.X_WC, float).reshape(4, 4)[:3, 3],
                   np.asarray(scene.X_WC.translation(), float))
    return config.registration, seen_free, cameras


def warp_step(plan: ManipulationPlan, match: KeyframeMatch, scene: SceneObservation,
              config: PolicyConfig | None = None,
              registrations: dict[str, RigidTransform] | None = None) -> WarpedStep:
    """Registers the matched step's demo objects to the scene and warps the
    target's keypoint trajectory to the new start and goal. ``registrations``:
    plan object id -> the policy's earlier registration of it (X_WD: plan's W
    to the world), used as ``PolicyConfig.registration_memory`` says."""
    config = config or PolicyConfig()
    if match.step is None:
        raise StepFailure(f"no step to warp: {match.reason}", MISSED_TRACKING)
    step = plan.steps[match.step]
    timings = {}
    k0 = _index_of_frame(plan, step.start_frame)
    k1 = _index_of_frame(plan, step.end_frame)
    t0 = time.perf_counter()
    demo_target = plan.oogs[k0].object(step.target).points_W
    _, seen_free, cameras = registration_setting(plan, scene, config)
    try:
        reg_t = register(demo_target, scene.cloud(step.target), config.registration, seen_free,
                         cameras)
    except (RegistrationError, KeyError) as e:
        raise StepFailure(f"target {step.target}: {e}", MISSED_TRACKING) from None
    point_node = plan.oogs[k0].point_node(step.target)
    P = np.asarray(point_node.trajectory_W, float)
    if np.isnan(P).any():
        raise StepFailure("the plan has no 3D keypoints (an RGB-only plan); the policy needs "
                          "a plan from an RGB-D demonstration", MISSED_TRACKING)
    reg_r = None
    if step.reference is not None:
        demo_ref = plan.oogs[k1].object(step.reference).points_W
        prior = None
        if config.registration_memory and registrations and step.reference in registrations \
                and not any(s.target == step.reference for s in plan.steps):
            prior = registrations[step.reference]
        try:
            reg_r = register(demo_ref, scene.cloud(step.reference), config.registration,
                             seen_free, cameras, None if prior is None else [prior])
        except (RegistrationError, KeyError) as e:
            raise StepFailure(f"reference {step.reference}: {e}", MISSED_TRACKING) from None
        # Symmetric objects (a coaster, a plate, a box turned by half a turn)
        # fit equally well at several yaws: of the near-best hypotheses of the
        # target and of the reference, take the pair that turns the target
        # least (the demo's own turn, yaw_D, kept).
        yaw_D = yaw_of(kabsch(P[0], P[-1]))

        def near_best(r, demo_points, observed, remembered=False):
            if remembered:
                h = remembered_hypothesis(r, config.memory_tolerance)
                if h is not None:
                    return [h]
            # A symmetric object fits as well turned about its own centre; a
            # hypothesis that fits as well shifted (one of two like slots onto
            # the other) is not a symmetry and is not taken.
            c = np.asarray(demo_points, float).mean(axis=0)
            c_best = r.X.multiply(c)
            near = [h for h in r.hypotheses if h.score >= r.score - config.symmetric_tolerance
                    and np.linalg.norm(h.X.multiply(c) - c_best) < config.symmetric_shift]
            if config.relief_symmetry and len(near) > 1:
                near = _same_relief(near, demo_points, observed, config)
            return near

        def turn(pair):
            h_t, h_r = pair
            return abs(np.angle(np.exp(1j * (yaw_of(h_r.X) + yaw_D - yaw_of(h_t.X)))))

        h_t, h_r = min(((a, b) for a in near_best(reg_t, demo_target, scene.cloud(step.target))
                        for b in near_best(reg_r, demo_ref, scene.cloud(step.reference),
                                           prior is not None)),
                       key=turn)
        reg_t = dc.replace(reg_t, X=h_t.X, fitness=h_t.fitness, rmse=h_t.rmse, method=h_t.method,
                           free=h_t.free, score=h_t.score)
        reg_r = dc.replace(reg_r, X=h_r.X, fitness=h_r.fitness, rmse=h_r.rmse, method=h_r.method,
                           free=h_r.free, score=h_r.score)
    timings["registration"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    S = reg_t.apply(P[0])
    G = reg_r.apply(P[-1]) if reg_r is not None else reg_t.apply(P[-1])
    ids = {step.target, step.reference}
    # A target still held at the end (pouring) rests on nothing, whatever
    # contact its low corner made with the reference's rim.
    rests = reg_r is not None and step.release and \
        any(set(c) == ids for c in plan.oogs[k1].object_contacts)
    if rests and config.rest_on_reference:
        G = _rest_on(S, G, scene.cloud(step.target), scene.cloud(step.reference),
                     config.max_noise_tilt_deg)
    warped = warp(P, S, G, rotation=config.rotation_warping)
    weights = keypoint_weights(point_node.visible, P.shape[:2])
    grasp_node = plan.oogs[k0].grasp
    contact = None
    if grasp_node.contact_W is not None and grasp_node.object_id == step.target:
        contact = reg_t.apply(np.asarray(grasp_node.contact_W)[None])[0]
    hand_path = None
    if config.action_source == "hand":
        if not config.hand_paths or match.step not in config.hand_paths:
            raise OrionError(f"the hand-motion baseline has no hand path for step {match.step}")
        H = np.asarray(config.hand_paths[match.step], float)[:, None, :]
        H_start = reg_t.apply(H[0])
        H_goal = reg_r.apply(H[-1]) if reg_r is not None else reg_t.apply(H[-1])
        hand_path = warp_translation(H, H_start, H_goal)[:, 0, :]
    timings["warping"] = time.perf_counter() - t1
    used = {scene.correspondence[i] for i in ids if i in scene.correspondence}
    others = [o.points_W for j, o in enumerate(scene.objects) if j not in used]
    obstacles = np.vstack(others) if others else np.zeros((0, 3))
    return WarpedStep(step, warped, weights, reg_t, reg_r, contact,
                      scene.cloud(step.target), reg_t.apply(demo_target), timings, hand_path,
                      scene.seen_free if scene.depth is not None else None, step.release,
                      obstacles, scene.cloud(step.reference) if reg_r is not None else None)


def remembered_hypothesis(r: Registration, tolerance: float):
    """The best of ``r``'s hypotheses refined from a prior (an earlier
    registration of the object) if it scores within ``tolerance`` of the best
    of all, else None (the object was moved, or the prior was poor)."""
    kept = [h for h in r.hypotheses if h.method == PRIOR and h.score >= r.score - tolerance]
    return max(kept, key=lambda h: h.score) if kept else None


def _same_relief(hypotheses: list, demo_points: np.ndarray, observed_W: np.ndarray,
                 config: PolicyConfig) -> list:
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


def _rest_on(S: np.ndarray, G: np.ndarray, target_W: np.ndarray, reference_W: np.ndarray,
             max_tilt_deg: float, support_tolerance: float = 0.01) -> np.ndarray:
    """The goal keypoints corrected so that the target, which rests on the
    table now, rests on the reference at the goal (the plan's final contact):
    a tilt below ``max_tilt_deg`` is tracking noise and removed (the turn about
    z kept), and the goal is raised or lowered so that the target's bottom
    meets the reference's highest surface under it that is not above the
    registered goal bottom by more than ``support_tolerance`` (m; registration
    errors are a few mm): a vase's rim around a pot set on its inner floor is
    no support."""
    c_S, c_G = S.mean(axis=0), G.mean(axis=0)
    R = kabsch(S, G).rotation().matrix()
    if _tilt_deg(R) < max_tilt_deg:
        G = (S - c_S) @ RotationMatrix.MakeZRotation(_yaw_part(R)).matrix().T + c_G
    # The target's footprint at the goal, and the reference's top under it.
    moved = target_W[:, :2] - c_S[:2] + c_G[:2]
    from scipy.spatial import cKDTree

    d, _ = cKDTree(moved).query(reference_W[:, :2], k=1)
    bottom_now = 0.0  # The target stands on the table (z = 0) now.
    bottom_goal = bottom_now + (c_G[2] - c_S[2])
    under = reference_W[(d < 0.01) & (reference_W[:, 2] < bottom_goal + support_tolerance)]
    if len(under) < 10:
        return G
    top = float(np.percentile(under[:, 2], 90))
    return G + [0.0, 0.0, top - bottom_goal]


def _yaw_part(R: np.ndarray) -> float:
    """The rotation about z nearest to R (its tilt removed), rad."""
    return float(np.arctan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1]))


def _tilt_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(R[2, 2], -1.0, 1.0))))


def _upright_if_noise(transforms: list[RigidTransform], max_tilt_deg: float,
                      p_WC: np.ndarray) -> list[RigidTransform]:
    """The transforms with their tilt removed (rotation about z kept, the path
    of the point ``p_WC``, the start keypoints' centroid, kept) when the motion
    does not end tilted by more than ``max_tilt_deg`` (a tilt on the way that
    is gone at the end is tracking noise); unchanged otherwise."""
    if _tilt_deg(transforms[-1].rotation().matrix()) > max_tilt_deg:
        return transforms
    p_WC = np.asarray(p_WC, float)
    out = []
    for X in transforms:
        R = RotationMatrix.MakeZRotation(_yaw_part(X.rotation().matrix()))
        # The transforms turn about W's origin, half a metre away: keeping
        # their translation with the tilt gone would move the target by
        # tilt x 0.5 m (a 15 deg tilt on the way: 13 cm down into the table).
        out.append(RigidTransform(R, X.multiply(p_WC) - R.multiply(p_WC)))
    return out


def _above(X: RigidTransform, dz: float) -> RigidTransform:
    return RigidTransform(X.rotation(), X.translation() + [0.0, 0.0, dz])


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


def clear_obstacles(waypoints: list[RigidTransform], target_W: np.ndarray,
                    obstacles_W: np.ndarray, clearance: float, max_lift: float,
                    footprint: float = 0.015) -> list[RigidTransform]:
    """The carry's tool poses X_WG with the ones between the first (the grasp)
    and the last (the release) raised so that the target (``target_W``: its
    cloud at the grasp, carried rigidly) passes ``clearance`` m above the
    obstacle points under it (within ``footprint`` m), by at most ``max_lift``
    m. Each lift also covers its neighbours (the straight moves between
    them); the target goes down onto its goal from straight above the last
    raised pose."""
    from scipy.spatial import cKDTree

    if len(waypoints) < 3 or len(target_W) == 0:
        return waypoints
    tree = cKDTree(obstacles_W[:, :2])
    target = target_W[:: max(1, len(target_W) // 200)]
    X_0inv = waypoints[0].inverse()
    lifts = np.zeros(len(waypoints))
    for i in range(1, len(waypoints) - 1):
        P = (waypoints[i] @ X_0inv).multiply(target.T).T
        near = tree.query_ball_point(P[:, :2], footprint)
        idx = np.unique(np.concatenate([np.asarray(n, int) for n in near]))
        if len(idx):
            top = float(obstacles_W[idx, 2].max())
            lifts[i] = np.clip(top + clearance - P[:, 2].min(), 0.0, max_lift)
    if not lifts.any():
        return waypoints
    lifts[1:-1] = np.maximum.reduce([lifts[:-2], lifts[1:-1], lifts[2:]])
    lifts[0] = lifts[-1] = 0.0
    out = [_above(X, dz) for X, dz in zip(waypoints[:-1], lifts[:-1])]
    last = waypoints[-1]
    if out[-1].translation()[2] > last.translation()[2] + 1e-3:
        out.append(RigidTransform(last.rotation(), [*last.translation()[:2], out[-1].translation()[2]]))
    return out + [last]


def rim_height(target_W: np.ndarray, X_WGoal: RigidTransform, reference_W: np.ndarray,
               band: float) -> float:
    """How far (m) the reference's rim stands above the target's bottom at
    its goal: ``target_W`` (the target's cloud where it stands on the table,
    z = 0, now) moved by ``X_WGoal`` (its motion to the goal, W), and the
    reference's points within ``band`` m of that footprint in xy (their 95th
    height percentile). 0 when no reference point is that near."""
    from scipy.spatial import cKDTree

    if len(target_W) == 0 or reference_W is None or len(reference_W) == 0:
        return 0.0
    at_goal, bottom = _at_goal(target_W, X_WGoal)
    d, _ = cKDTree(at_goal[:, :2]).query(np.asarray(reference_W, float)[:, :2], k=1)
    near = reference_W[d < band]
    if len(near) < 10:
        return 0.0
    return max(0.0, float(np.percentile(near[:, 2], 95)) - bottom)


def _at_goal(target_W: np.ndarray, X_WGoal: RigidTransform) -> tuple[np.ndarray, float]:
    """The target's cloud (standing on the table, z = 0, now) moved by
    ``X_WGoal``, and the height (m, W) of its bottom there: the bottom is
    seldom seen, so its lowest seen point's rise."""
    target_W = np.asarray(target_W, float)
    at_goal = X_WGoal.multiply(target_W.T).T
    return at_goal, float(np.percentile(at_goal[:, 2], 1) - np.percentile(target_W[:, 2], 1))


def fit_goal_shift(target_W: np.ndarray, X_WGoal: RigidTransform, reference_W: np.ndarray,
                   wall_height: float, search: float, clearance: float,
                   step: float = 0.002) -> np.ndarray:
    """The xy shift (m, W) of the goal that keeps the target's footprint at
    its goal (``target_W``, its cloud standing on the table now, moved by
    ``X_WGoal``; the convex hull of its points in xy) at least ``clearance``
    m from the reference's walls there (its points more than ``wall_height``
    m above the target's goal bottom, within ``search`` + ``clearance`` m of
    the footprint), the smallest such shift on a ``step`` grid within
    ``search`` m; where none is that clear, the clearest. Zero when the goal
    is already that clear or there are no walls."""
    from scipy.spatial import ConvexHull, QhullError

    zero = np.zeros(2)
    if reference_W is None or len(reference_W) < 10 or len(target_W) < 10:
        return zero
    at_goal, bottom = _at_goal(target_W, X_WGoal)
    try:
        hull = ConvexHull(at_goal[:, :2])
    except QhullError:
        return zero
    # The hull's edges (n, c), n outward and unit: n . p + c <= 0 inside. A
    # point's largest n . p + c is its signed distance to the polygon (exact
    # inside, and outside where the nearest feature is an edge).
    N, c = hull.equations[:, :2], hull.equations[:, 2]
    walls = np.asarray(reference_W, float)
    walls = walls[walls[:, 2] > bottom + wall_height][:, :2]
    if len(walls) == 0:
        return zero
    D = walls @ N.T + c
    D = D[D.max(axis=1) < search + clearance]
    if len(D) < 10:
        return zero
    if D.max(axis=1).min() >= clearance:
        return zero
    g = np.arange(-search, search + step / 2, step)
    shifts = np.array([(x, y) for x in g for y in g if np.hypot(x, y) <= search + 1e-12])
    # A shift s of the footprint moves each wall by -s relative to it.
    free = (D[None, :, :] - (shifts @ N.T)[:, None, :]).max(axis=2).min(axis=1)
    score = np.minimum(free, clearance) - 1e-3 * np.linalg.norm(shifts, axis=1)
    return shifts[int(np.argmax(score))]


def shift_goal(waypoints: list[RigidTransform], shift_xy: np.ndarray) -> list[RigidTransform]:
    """The carry's tool poses with the goal moved by ``shift_xy`` (m, W): each
    pose moves by the share of the path's length it has come (the grasp not
    at all, the release by all of it)."""
    p = np.array([X.translation() for X in waypoints])
    run = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
    share = run / run[-1] if run[-1] > 0 else np.linspace(0.0, 1.0, len(p))
    return [RigidTransform(X.rotation(), X.translation() + np.r_[w * np.asarray(shift_xy), 0.0])
            for X, w in zip(waypoints, share)]


def descend_onto_goal(waypoints: list[RigidTransform], height: float) -> list[RigidTransform]:
    """The carry's tool poses X_WG ending in a straight descent of ``height`` m
    onto the last (the release): after the carry's highest pose, none is
    lower than that above the release (a demo path that comes down beside the
    goal and slides in is kept that high), and one straight above it is
    added. The very list given when no pose of the carry is that high (a
    short slide): no descent."""
    if len(waypoints) < 3:
        return waypoints
    last = waypoints[-1]
    z_top = last.translation()[2] + height
    z = np.array([X.translation()[2] for X in waypoints[1:-1]])
    if z.max() < z_top:
        return waypoints
    apex = 1 + int(np.argmax(z))
    out = list(waypoints[:apex + 1])
    for X in waypoints[apex + 1:-1]:
        p = X.translation()
        out.append(X if p[2] >= z_top else RigidTransform(X.rotation(), [p[0], p[1], z_top]))
    out.append(RigidTransform(last.rotation(), [*last.translation()[:2], z_top]))
    return out + [last]


def plan_step(warped: WarpedStep, kinematics: PandaKinematics, q_now: np.ndarray,
              q_home: np.ndarray, config: PolicyConfig | None = None) -> StepPlan:
    """Optimises the object motion (eq. 1), places the grasp, and builds the
    joint plan of the whole step, from ``q_now`` back to ``q_home``."""
    config = config or PolicyConfig()
    timings = {}
    t0 = time.perf_counter()
    if warped.hand_path_W is not None:
        # Hand-motion imitation: the gripper moves by the hand's displacement.
        p = warped.hand_path_W
        transforms = [RigidTransform(p[t] - p[0]) for t in range(len(p))]
        motion = ObjectMotion(transforms, 0.0, "hand_path", 0.0, True)
    else:
        motion = optimize_motion(warped.warped_W, warped.weights)
        if warped.release:
            # A target set down stands as it stood: a small tilt is tracking
            # noise. One still held at the end (pouring) keeps its tilt.
            motion = dc.replace(motion, transforms=_upright_if_noise(
                motion.transforms, config.max_noise_tilt_deg, warped.warped_W[0].mean(axis=0)))
    timings["optimization"] = time.perf_counter() - t0
    if not motion.success:
        raise StepFailure(f"eq. (1) did not solve ({motion.solver})", UNSATISFIED_CONTACTS)

    t1 = time.perf_counter()
    p_WBase = kinematics.X_WBase.translation()
    try:
        grasp = plan_grasp(warped.target_points_W, warped.contact_W, p_WBase,
                           warped.demo_target_W, config.grasp, config.seed, warped.seen_free)
    except GraspError as e:
        raise StepFailure(str(e), MISSED_GRASPING) from None
    try:
        built, waypoints = _joint_plan(grasp, motion, warped, kinematics, q_now, q_home, config)
    except StepFailure as first:
        if first.phase in ("pre_grasp", "grasp"):
            raise
        # The parallel jaws hold the object as well turned a half turn about
        # the approach axis: the wrist then ends its carry elsewhere in its range.
        half_turn = RigidTransform(RotationMatrix.MakeZRotation(np.pi))
        turned = dc.replace(grasp, X_WG=grasp.X_WG @ half_turn)
        try:
            built, waypoints = _joint_plan(turned, motion, warped, kinematics, q_now, q_home,
                                           config)
        except StepFailure:
            raise first from None
        grasp = turned
    timings["ik"] = time.perf_counter() - t1
    return StepPlan(built, waypoints, grasp, motion, warped, timings)


def _joint_plan(grasp: Grasp, motion: ObjectMotion, warped: WarpedStep,
                kinematics: PandaKinematics, q_now: np.ndarray, q_home: np.ndarray,
                config: PolicyConfig) -> tuple[JointPlan, list[RigidTransform]]:
    """The step's joint plan for ``grasp`` and its carry's tool poses X_WG.
    Raises ``StepFailure`` (with the failing phase) when IK finds no solution."""
    closed = warped.step.grip == "closed"
    # The grasp is made on the object where it stands now: the motion's first
    # transform maps the start keypoints to themselves (to within the fit).
    X_start = motion.transforms[0]
    rel = [X_start.inverse() @ X for X in motion.transforms]
    waypoints = carry_waypoints(rel, grasp.X_WG, config.waypoint_spacing)
    # Nothing is carried through its support: no waypoint below the lower of
    # the grasp and the release heights (tracking noise in the demo can dip).
    floor = min(waypoints[0].translation()[2], waypoints[-1].translation()[2])
    waypoints = [RigidTransform(X.rotation(), [*X.translation()[:2], max(X.translation()[2], floor)])
                 for X in waypoints]
    if config.carry_clearance > 0 and warped.obstacles_W is not None and len(warped.obstacles_W):
        waypoints = clear_obstacles(waypoints, warped.target_points_W, warped.obstacles_W,
                                    config.carry_clearance, config.max_clearance_lift)
    if warped.release and config.fit_goal and warped.reference_points_W is not None:
        shift = fit_goal_shift(warped.target_points_W, waypoints[-1] @ waypoints[0].inverse(),
                               warped.reference_points_W, config.wall_height, config.fit_search,
                               config.fit_clearance)
        if shift.any():
            waypoints = shift_goal(waypoints, shift)
    descending = False
    descent = config.place_descent
    if warped.release and config.insertion_depth > 0 and warped.reference_points_W is not None:
        rim = rim_height(warped.target_points_W, waypoints[-1] @ waypoints[0].inverse(),
                         warped.reference_points_W, config.insertion_band)
        if rim > config.insertion_depth:
            descent = max(descent, rim + config.insertion_clearance)
    if warped.release and descent > 0:
        descended = descend_onto_goal(waypoints, descent)
        descending = descended is not waypoints
        waypoints = descended
    if config.place_lift:
        waypoints[-1] = _above(waypoints[-1], config.place_lift)

    b = JointPlanBuilder(kinematics, q_now, width=OPEN_WIDTH, max_joint_step=config.max_joint_step)
    phase = "pre_grasp"
    try:
        b.wait(0.2, "pre_grasp")
        b.move_linear(_above(grasp.X_WG, config.approach_height), speed=config.approach_speed,
                      label="pre_grasp", step=config.free_space_step)
        phase = "grasp"
        b.move_linear(grasp.X_WG, speed=config.grasp_speed, label="grasp")
        if closed:
            b.grip(CLOSED_WIDTH, 0.8, "grasp")
            b.wait(0.4, "grasp")
        phase = "carry"
        for X in waypoints[1:-1]:
            b.move_linear(X, speed=config.carry_speed, label="carry")
        if descending:
            b.wait(config.place_settle, "carry")
        if len(waypoints) > 1:
            b.move_linear(waypoints[-1], label="carry",
                          speed=config.grasp_speed if descending else config.carry_speed)
        b.wait(0.3, "carry")
        if closed and not warped.release:
            b.wait(1.0, "hold")  # The demonstration ends holding: so does the robot.
            return b.build(), waypoints
        phase = "release"
        if closed:
            b.grip(OPEN_WIDTH, 0.6, "release")
            b.wait(0.2, "release")
        phase = "retreat"
        b.move_linear(_above(b.X_WG, config.approach_height), speed=0.1, label="retreat",
                      step=config.free_space_step)
        b.move_joints(q_home, label="retreat")
        b.wait(0.3, "retreat")
    except IkError as e:
        mode = MISSED_GRASPING if phase in ("pre_grasp", "grasp") else UNSATISFIED_CONTACTS
        raise StepFailure(f"{phase}: {e}", mode, phase) from None
    return b.build(), waypoints
