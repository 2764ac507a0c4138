"""Plan generation (ORION Algorithm 1): one demonstration video -> a
manipulation plan, a sequence of Open-world Object Graphs.

``build_plan`` runs the stages of ``PlanStages`` in order, each a plain
function of the ``PlanContext`` (demo, configuration, notes, timings) and the
earlier stages' typed outputs:
  1. objects     table plane and object proposals in the first frame
                 (``perception.objects``; boxes for RGB-only videos)
                 -> ``DetectedObjects``
  2. tracking    keypoints per object through the video, with visibility
                 (``perception.tracking``), back-projected to 3D with depth,
                 each object's rigid motion -> ``Tracks``
  3. keyframes   KernelCPD on keypoint velocity statistics (``planning.keyframes``)
                 -> ``Keyframes``
     lift        without depth, metric 3D: the table plane, the scale, the
                 objects' surfaces and 6-DoF motion (``planning.monocular``;
                 how, in ``ManipulationPlan.lift``)
     rest poses  with depth, where carried objects came to rest, corrected
                 once they are seen again -> ``Tracks``
  4. OOGs        object nodes, grasp node, point nodes and contact edges per
                 keyframe, in the table frame W; per step the target and the
                 reference -> ``ObjectGraphs``
Task-relevant objects are those that move and those they touch at a keyframe;
of them the plan keeps the steps' targets and references. The others
(distractors, fragments) are left out of the plan.

To swap a stage (another object back-end, another lifting to 3D), pass
``build_plan(demo, config, stages=dc.replace(PlanStages(), objects=my_stage))``.
"""

from __future__ import annotations

import dataclasses as dc
import re
import time
from typing import Callable, NamedTuple

import cv2
import numpy as np

from orion_drake.errors import OrionError
from orion_drake.geometry import (
    CONTACT_DISTANCE,
    REST_GAP,
    backproject,
    depth_to_points,
    gap_above,
    icp_point_to_point,
    project,
    rests_on,
    rotation_angle,
)
from pydrake.math import RigidTransform

from orion_drake.oog import GraspNode, ManipulationPlan, ObjectNode, Oog, PointNode, Step
from orion_drake.perception.hands import ObjectColours, contact_point, observe_hand, skin_mask
from orion_drake.perception.objects import (
    BoxProposer,
    FirstFrame,
    ObjectMask,
    TablePlane,
    chromaticity,
    estimate_table_plane,
    get_proposer,
)
from orion_drake.perception.tracking import TRACKERS, KeypointTracks, sample_keypoints
from orion_drake.planning.keyframes import (
    DEFAULT_MIN_SIZE,
    DEFAULT_PENALTY,
    detect_keyframes,
    motion_keyframes,
    velocity_signal,
)
from orion_drake.planning.monocular import (
    MetricLift,
    MonocularConfig,
    base_ring,
    box_around,
    colour_likelihood,
    combine_log_scales,
    cylinder_surface,
    fit_cylinder,
    flat_surface,
    hand_scale_cue,
    pixels_in_mask,
    plane_frame,
    points_on_cylinder,
    prior_scale_cues,
    refit_footprint,
    relocate_by_change,
    scale_motion,
    settle_on_support,
    size_prior,
    solve_motion,
    table_normal,
)
from orion_drake.video import Demo, open_demo


@dc.dataclass
class HeldRefitConfig:
    """Correcting the pose of an object still in the hand at a keyframe (a
    pour) against that frame's depth (``_refit_held``): the hand's motion,
    which a hidden object follows, and keypoints sliding over a turning
    face both leave the tracked turn short of the real one."""

    enabled: bool = True
    hand_distance: float = 0.03
    """The object is held at the keyframe when the hand is this close (m) to it."""
    turn_scales: tuple = (1.0, 0.75, 1.25, 1.5, 1.75, 2.0)
    """ICP starts from the tracked turn scaled by each of these..."""
    icp_distances: tuple = (0.012, 0.006)
    """...with these correspondence distances, coarse to fine, m..."""
    search_radius: float = 0.05
    colour_distance: float = 0.08
    """...against the frame's points within ``search_radius`` (m) of the
    tracked surface, of one of the object's first-frame colours
    (chromaticity L1 distance within ``colour_distance``)."""
    inlier_distance: float = 0.004
    min_fit: float = 0.5
    min_gain: float = 0.1
    """The best fit is kept when ``min_fit`` of those points lie within
    ``inlier_distance`` (m) of the corrected surface, ``min_gain`` more of
    them than of the tracked one..."""
    max_angle_deg: float = 45.0
    max_shift: float = 0.05
    """...and it turns by at most ``max_angle_deg`` and moves the centre by
    at most ``max_shift`` (m)."""


@dc.dataclass
class PlanConfig:
    keypoints_per_object: int = 40
    """Keypoints sampled in each object's first-frame mask (as the authors' code)."""
    tracker: str = "lk"
    """``lk`` (Lucas-Kanade, default) or ``dense`` (Farneback: the
    Dense-Correspondence baseline)."""
    objects: str = "default"
    """Object back-end: ``default`` (geometric, label-free; needs depth),
    ``appearance`` (from the first RGB frame alone, by contrast with the
    table) or ``oracle`` (names proposals from gt.json: an ablation only)."""
    boxes: list | None = None
    """First-frame boxes [(name, (x0, y0, x1, y1)), ...] px, instead of proposals."""
    penalty: float = DEFAULT_PENALTY
    min_size: int = DEFAULT_MIN_SIZE
    contact_distance: float = CONTACT_DISTANCE
    """Two clouds closer than this (m) are in contact (any image resolution)."""
    hand_contact_distance: float = 0.02
    """The hand touches an object closer than this, m."""
    max_over_gap: float = 0.25
    """A target that makes no contact takes as reference the object it ends
    over, up to this far above it, m."""
    beside_reach: float = 0.5
    """RGB-only: a target that neither makes contact nor ends over an object
    takes as reference the object beside it in the image at the step's end,
    its keypoints' box at most this many of the target box's diagonals away
    (``_beside_in_image``)."""
    relocalise: bool = True
    """Correct where a carried object came to rest once it is seen again."""
    held_refit: HeldRefitConfig = dc.field(default_factory=HeldRefitConfig)
    """Correcting the pose of an object still held at a keyframe (with ``relocalise``)."""
    object_colours_not_hand: bool = True
    """Re-localisation: skin-test pixels of an object's own first-frame colour
    are not the hand when asking whether the hand has left it
    (``perception.hands.ObjectColours``)."""
    rest_gap: float = REST_GAP
    """An object whose bottom is at most this far (m) above another's top,
    their footprints overlapping, rests on it (a contact): tracking a small
    object hidden in the hand can leave it hovering a little."""
    max_rest_tilt_deg: float = 30.0
    """An object the video ends with turned further than this from its
    first-frame pose (tilt from the vertical, deg) rests on nothing: it is
    still held, unless it touches something."""
    moving_distance: float = 0.02
    """An object moves if its keypoints travel this far (m) from where they started."""
    moving_pixels: float = 15.0
    """The same for RGB-only videos, px."""
    rgb_end_jitter_share: float = 0.05
    """RGB-only: a motion ends before its last bursts of speed that travel
    under this share of the motion (``keyframes.motion_keyframes``: the
    median keypoint shaken as the hand lets go; 0: they count)."""
    use_depth: bool = True
    """False: the tracking-only mode (keypoints in the image) even with depth."""
    hand_detector: str = "auto"
    """The hand of the grasp nodes: ``auto`` (MediaPipe's hand landmarks when
    installed, the skin-colour hand in frames where they find none),
    ``skin``, or a name given to
    ``perception.hand_landmarks.register_hand_detector``. With depth, the
    landmarks' contact point is lifted by the depth under it."""
    depth_estimator: str | None = None
    """RGB-only videos: a monocular depth network registered under this name
    (``perception.depth_estimation.register_depth_estimator``) gives each
    frame a depth, and the RGB-D stages run on it; None: the lift stage
    (``planning.monocular``)."""
    monocular: MonocularConfig = dc.field(default_factory=MonocularConfig)
    """RGB-only videos: how the plane, the scale and the objects' shapes and
    motion are estimated without depth (``planning.monocular``)."""
    hand_contact_pixels: float = 12.0
    """RGB-only: the landmarks' contact point (between thumb and index tips)
    touches an object's mask closer than this, px."""
    seed: int = 0
    progress: bool = False


@dc.dataclass
class PlanArtifacts:
    """What plan generation saw, for pictures and debugging."""

    demo: Demo
    tracks: KeypointTracks
    masks0: list[np.ndarray]
    signal: np.ndarray
    relevant: list[int]
    """Indices (into the proposals) of the task-relevant objects, in id order."""
    timings_s: dict[str, float]


MIN_FRAMES = 2 * DEFAULT_MIN_SIZE + 1


def _voxel(points: np.ndarray, colors: np.ndarray, size: float = 0.004):
    if len(points) == 0:
        return points, colors
    keys = np.floor(points / size).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    first.sort()
    return points[first], colors[first]


def _min_distance(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) == 0 or len(b) == 0:
        return float("inf")
    from scipy.spatial import cKDTree

    d, _ = cKDTree(b).query(a, k=1)
    return float(d.min())


def _oracle_masks(demo: Demo, proposals: list[ObjectMask], depth0, K) -> list[ObjectMask]:
    """Names geometric proposals from the simulator's ground truth (ablation)."""
    gt = demo.gt
    if gt is None or demo.camera.X_WC is None:
        raise OrionError(f"{demo.path}: the oracle object back-end needs gt.json and X_WC")
    X_CW = np.linalg.inv(demo.camera.X_WC)
    out = []
    for name, obj in gt["objects"].items():
        p_C = (X_CW @ np.array(obj["X_WO"][0]).reshape(4, 4))[:3, 3]
        best, best_d = None, 0.06
        for prop in proposals:
            pts, _ = depth_to_points(depth0, K, prop.mask, stride=2)
            d = np.linalg.norm(np.median(pts, axis=0)[:2] - p_C[:2]) if len(pts) else np.inf
            if d < best_d:
                best, best_d = prop, d
        if best is not None:
            out.append(ObjectMask(best.mask, name))
    return out


_COLOURS = {"red": (200, 40, 40), "orange": (230, 130, 40), "yellow": (225, 200, 50),
            "green": (50, 150, 70), "blue": (40, 80, 200), "purple": (130, 60, 170),
            "pink": (230, 130, 170), "brown": (130, 85, 50), "black": (25, 25, 28),
            "white": (235, 235, 232), "grey": (128, 128, 128), "gray": (128, 128, 128),
            "cork": (190, 140, 85)}


_ROLE = re.compile(r"\bthe ([a-z][a-z ]*?) (?:on|onto|in|into|over|above|inside|next to) "
                   r"(?:the |a )?([a-z][a-z ]*?)(?=,|\.|;|$| then\b| and\b)")


def _step_roles(sentence: str, descriptions: list[str]) -> list[tuple[str | None, str | None]]:
    """meta.json's description, "... puts the mug on the coaster, then the box
    on the plate.", as (target, reference) descriptions per step in order;
    a phrase names the description that holds all its words (None: none, or
    several, do)."""
    def named(phrase: str) -> str | None:
        words = set(phrase.split())
        hits = [d for d in descriptions if words <= set(d.lower().split())]
        return hits[0] if len(hits) == 1 else None

    return [(named(a), named(b)) for a, b in _ROLE.findall(sentence.lower())]


def _assign_descriptions(descriptions: list[str], colours: dict[int, np.ndarray],
                         order: list[int], sentence: str = "",
                         steps: list[tuple[int, int | None]] = ()) -> dict[int, str]:
    """meta.json words to objects: the description sentence's roles first
    (step by step, "the <target> on the <reference>"), then a colour word picks
    the object of that colour, the rest go in plan order (targets first)."""
    out: dict[int, str] = {}
    left = list(descriptions)

    def give(k, desc):
        if k is not None and desc is not None and k not in out and desc in left:
            out[k] = desc
            left.remove(desc)

    roles = _step_roles(sentence, descriptions) if sentence else []
    if len(roles) == len(steps):  # A sentence that tells other steps is not used.
        for (target, reference), (t_desc, r_desc) in zip(steps, roles):
            give(target, t_desc)
            give(reference, r_desc)
    for desc in list(left):
        words = [w for w in desc.lower().split() if w in _COLOURS]
        if not words:
            continue
        ref = np.array(_COLOURS[words[0]], float)
        candidates = [k for k in order if k not in out]
        if not candidates:
            break
        give(min(candidates, key=lambda k: np.linalg.norm(colours[k] * 255 - ref)), desc)
    for k in order:
        if k not in out and left:
            out[k] = left.pop(0)
    return out


# ----------------------------------------------------------------------------
# The stages' inputs and outputs
# ----------------------------------------------------------------------------

@dc.dataclass
class PlanContext:
    """What every stage of plan generation reads, and the records it adds to."""

    demo: Demo
    config: PlanConfig
    use_depth: bool
    """Whether the stages use the demo's depth (it has depth and the
    configuration does not ask for the tracking-only mode)."""
    notes: list[str]
    """The plan's notes (``ManipulationPlan.notes``), in the order the stages
    write them."""
    timings_s: dict[str, float]
    """Wall time per stage, s (``PlanArtifacts.timings_s``); the tracking
    stage adds ``decode``, the time spent decoding the video."""
    lift: MetricLift | None = None
    """How an RGB-only video's 3D was estimated (the lift stage sets it)."""
    landmarks_by_frame: dict = dc.field(default_factory=dict)
    """Frame -> the hand landmarks found in it (or None), each frame's found once."""

    def hand_landmarks(self, f: int):
        """The likeliest hand's landmarks in frame ``f`` (``_hand_landmarks``),
        detected once per frame whichever stage asks first."""
        if f not in self.landmarks_by_frame:
            self.landmarks_by_frame[f] = _hand_landmarks(self.demo.rgb(f), self.config.hand_detector)
        return self.landmarks_by_frame[f]

    @property
    def metric(self) -> bool:
        """Whether the stages have metric 3D: from depth, or lifted without."""
        return self.use_depth or self.lift is not None


@dc.dataclass
class DetectedObjects:
    """Stage 1, objects: the table plane and the objects on it in the first
    frame."""

    rgb0: np.ndarray
    """(H, W, 3) uint8 first frame."""
    depth0: np.ndarray | None
    """(H, W) first-frame depth, m (0: no reading); None without depth."""
    K: np.ndarray
    """(3, 3) camera intrinsics, px."""
    plane: TablePlane | None
    """The table plane (``X_CW``: the table frame W in the camera frame C);
    None without depth."""
    proposals: list[ObjectMask]
    """One first-frame mask per object (pixels, a name where first-frame boxes
    gave one); the object index k everywhere below is the index here."""
    surfaces_C: list[tuple[np.ndarray, np.ndarray]]
    """Per object, its first-frame surface: (M, 3) points p_C (camera frame, m)
    of the valid depth pixels in its mask and their (M, 2) pixel indices
    (v, u); empty without depth."""

    @property
    def masks0(self) -> list[np.ndarray]:
        """(H, W) bool first-frame mask per object."""
        return [p.mask for p in self.proposals]

    @property
    def X_WC(self) -> np.ndarray:
        """(4, 4) the camera C in the table frame W; identity without a plane."""
        return np.linalg.inv(self.plane.X_CW.GetAsMatrix4()) if self.plane is not None else np.eye(4)


@dc.dataclass
class Tracks:
    """Stage 2, tracking: each object's keypoints through the video, with
    visibility, and (with depth) each object's rigid motion."""

    keypoints: KeypointTracks
    """Keypoint pixels and visibility; with depth, camera-frame positions (m)
    and each object's rigid motion X_C0C (camera frame, from frame 0)."""
    hand: HandInView | None
    """The hand observer tracking used (depth only; None without depth)."""
    likely_hand_colours: np.ndarray
    """(M, 3) uint8 RGB of pixels likely the hand, from frames spread over the
    video; empty unless re-localisation tells object colours from the hand's
    (``PlanConfig.object_colours_not_hand``)."""

    def positions(self) -> np.ndarray:
        """Keypoint positions (T, N, D): camera frame, m (D = 3) with depth;
        pixels (D = 2) without."""
        k = self.keypoints
        return k.p_C if k.p_C is not None else k.uv.astype(float)


@dc.dataclass
class Keyframes:
    """Stage 3, keyframes: the changepoints of the objects' motion."""

    frames: list[int]
    """Keyframe indices into the video, increasing."""
    signal: np.ndarray
    """(T, n_objects) the velocity statistic that was segmented: each
    object's mean keypoint speed, m/s with depth, px/s without."""
    moving: list[int]
    """Objects whose keypoints travel further than ``moving_threshold`` from
    where they started, in index order."""
    moving_threshold: float
    """How far an object must travel to move: m with depth, px without."""


class StepObjects(NamedTuple):
    """The objects of one step: the segment between keyframes ``segment``
    and ``segment + 1``, the object it moves and the one it is put on."""

    segment: int
    target: int
    reference: int | None


@dc.dataclass
class ObjectGraphs:
    """Stage 4, OOGs: one Open-world Object Graph per keyframe (table frame
    W) and the steps between keyframes."""

    oogs: list[Oog]
    steps: list[Step]
    plan_objects: list[int]
    """Object indices of the plan's objects in id order (o0, o1, ...)."""
    object_p_C: dict[str, list[float] | None]
    """Per plan object id, its first-frame centroid in the camera frame, m;
    None without depth."""


# ----------------------------------------------------------------------------
# Stage 1: objects
# ----------------------------------------------------------------------------

def detect_objects(ctx: PlanContext) -> DetectedObjects:
    """The table plane and the object proposals of the first frame: from
    first-frame boxes where given (needed without depth), else from the
    configured object back-end."""
    demo, config, use_depth = ctx.demo, ctx.config, ctx.use_depth
    K = demo.camera.K
    rgb0 = demo.rgb(0)
    depth0 = demo.depth(0) if use_depth else None
    try:
        plane = estimate_table_plane(depth0, K, seed=config.seed) if use_depth else None
        frame0 = FirstFrame(rgb0, depth0, K, plane, config.seed)
        if config.boxes:
            proposals = BoxProposer(config.boxes).propose(frame0)
        elif config.objects not in ("default", "oracle"):
            proposals = get_proposer(config.objects).propose(frame0)
        elif not use_depth:
            raise OrionError("an RGB-only video needs first-frame object boxes (--boxes), or "
                             "--objects appearance (objects by their contrast with the table: "
                             "plain or evenly textured tables, the hand out of view)")
        else:
            proposals = get_proposer("default").propose(frame0)
            if config.objects == "oracle":
                proposals = _oracle_masks(demo, proposals, depth0, K)
    except OrionError as e:
        message = str(e)
        raise OrionError(message if message.startswith(str(demo.path)) else f"{demo.path}: {message}") from None
    if not proposals:
        hint = "" if use_depth or config.boxes else "; give first-frame object boxes (--boxes)"
        raise OrionError(f"{demo.path}: no objects found on the table in the first frame{hint}")
    surfaces = [depth_to_points(depth0, K, p.mask) for p in proposals] if use_depth else []
    return DetectedObjects(rgb0, depth0, K, plane, proposals, surfaces)


# ----------------------------------------------------------------------------
# Stage 2: tracking
# ----------------------------------------------------------------------------

class HandInView:
    """The hand in a frame (with depth): skin above the table that is not
    one of the objects where it stood at first (skin-coloured objects - wood,
    cork - are not hands; a hand in front of an object is nearer than the
    object was)."""

    def __init__(self, objects: DetectedObjects):
        self._objects = objects
        self._still = np.zeros(objects.depth0.shape, bool)
        for m in objects.masks0:
            self._still |= cv2.dilate(m.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0

    def points_C(self, rgb: np.ndarray, depth: np.ndarray,
                 own_colours: ObjectColours | None = None) -> np.ndarray:
        """(M, 3) the hand's points in the camera frame, m. With
        ``own_colours``, skin-test pixels of an object's own first-frame
        colour are not the hand."""
        o = self._objects
        exclude = [self._still & (np.abs(depth - o.depth0) < 0.015)]
        if own_colours is not None:
            exclude.append(own_colours.mask(rgb))
        return observe_hand(rgb, depth, o.K, o.plane, exclude, stride=3).points_C


class _TimedFrames:
    """The demo's frames (i, rgb, depth) as tracking reads them: the time
    spent decoding them is added up (s), and with ``objects`` given, the
    likely hand colours of ``HAND_COLOUR_SAMPLES`` frames spread over the
    video are kept (``_likely_hand_colours``)."""

    def __init__(self, demo: Demo, objects: DetectedObjects | None):
        self._demo = demo
        self._objects = objects
        self._samples = set(np.linspace(0, demo.num_frames - 1, HAND_COLOUR_SAMPLES).astype(int).tolist())
        self.decode_s = 0.0
        self.hand_colours: list[np.ndarray] = []

    def __iter__(self):
        it = self._demo.frames()
        while True:
            ts = time.perf_counter()
            try:
                item = next(it)
            except StopIteration:
                return
            self.decode_s += time.perf_counter() - ts
            i, rgb, depth = item
            o = self._objects
            if o is not None and i in self._samples:
                self.hand_colours.append(_likely_hand_colours(rgb, depth, o.depth0, o.K, o.plane))
            yield item


def _object_keypoints(ctx: PlanContext, objects: DetectedObjects) -> tuple[np.ndarray, np.ndarray]:
    """First-frame keypoints (N, 2) px of all objects, and (N,) the object
    index of each; notes objects with depth missing under most of theirs."""
    rng = np.random.default_rng(ctx.config.seed)
    uv0, index = [], []
    for k, mask in enumerate(objects.masks0):
        pts = sample_keypoints(mask, objects.rgb0, ctx.config.keypoints_per_object, rng)
        if len(pts) == 0:
            raise OrionError(f"{ctx.demo.path}: object {k} has an empty first-frame mask")
        uv0.append(pts)
        index += [k] * len(pts)
    uv0 = np.concatenate(uv0)
    index = np.array(index)
    if ctx.use_depth:
        z0 = np.array([objects.depth0[int(round(v)), int(round(u))] for u, v in uv0])
        for k in range(len(objects.proposals)):
            sel = index == k
            missing = sel & (z0 <= 0)
            if missing.sum() > 0.5 * sel.sum():
                ctx.notes.append(f"object {k}: depth missing under {int(missing.sum())} of "
                                 f"{int(sel.sum())} keypoints in frame 0; filled from nearby readings")
    return uv0, index


def _note_objects_leaving_view(ctx: PlanContext, objects: DetectedObjects,
                               keypoints: KeypointTracks) -> None:
    """Notes each object whose keypoints are mostly outside the image for a while."""
    T = ctx.demo.num_frames
    H, W = objects.rgb0.shape[:2]
    for k in range(len(objects.proposals)):
        sel = keypoints.object_index == k
        u, v = keypoints.uv[:, sel, 0], keypoints.uv[:, sel, 1]
        outside = ((u < 0) | (u > W - 1) | (v < 0) | (v > H - 1)).mean(axis=1)
        if outside.max() > 0.5:
            ctx.notes.append(f"object {k} leaves the view (frames {int(np.argmax(outside > 0.5))}-"
                             f"{int(T - 1 - np.argmax(outside[::-1] > 0.5))}); its keypoints there "
                             "are predicted, not seen")


def track_keypoints(ctx: PlanContext, objects: DetectedObjects) -> Tracks:
    """Keypoints sampled in each object's first-frame mask, tracked through
    the video (``PlanConfig.tracker``); with depth, lifted to 3D and moved by
    each object's rigid motion, the hand carrying what it holds."""
    demo, config = ctx.demo, ctx.config
    uv0, index = _object_keypoints(ctx, objects)
    sample_hand = ctx.use_depth and config.relocalise and config.object_colours_not_hand
    frames = _TimedFrames(demo, objects if sample_hand else None)
    tracker = TRACKERS[config.tracker]()
    hand = None
    if ctx.use_depth:
        hand = HandInView(objects)
        surfaces = [_voxel(pts, pts, 0.006)[0] for pts, _ in objects.surfaces_C]
        keypoints = tracker.track(demo, uv0, index, objects.K, progress=config.progress,
                                  frames=iter(frames), hand_points=hand.points_C,
                                  up_C=objects.plane.X_CW.rotation().col(2), object_clouds=surfaces)
    else:
        keypoints = tracker.track(_RgbOnly(demo), uv0, index, objects.K, progress=config.progress,
                                  frames=((i, rgb, None) for i, rgb, _ in frames))
    ctx.timings_s["decode"] = frames.decode_s
    _note_objects_leaving_view(ctx, objects, keypoints)
    colours = np.concatenate(frames.hand_colours) if frames.hand_colours else np.zeros((0, 3), np.uint8)
    return Tracks(keypoints, hand, colours)


# ----------------------------------------------------------------------------
# Stage 3: keyframes
# ----------------------------------------------------------------------------

def find_keyframes(ctx: PlanContext, tracks: Tracks) -> Keyframes:
    """KernelCPD changepoints of the objects' keypoint speeds, kept where
    motion starts or stops; the penalty is lowered (down to 1/16) when it
    finds none though something moves."""
    demo, config = ctx.demo, ctx.config
    positions, index = tracks.positions(), tracks.keypoints.object_index
    n_objects = int(index.max()) + 1
    if ctx.use_depth:
        signal = velocity_signal(positions, index, demo.fps)
        displacement = np.stack([np.linalg.norm(positions[:, index == k] - positions[0, index == k],
                                                axis=2).mean(axis=1)
                                 for k in range(n_objects)], axis=1)  # (T, n)
    else:
        signal, displacement = _robust_pixel_motion(tracks.keypoints, demo.fps)
    threshold = config.moving_distance if ctx.use_depth else config.moving_pixels
    moving = [k for k in range(n_objects) if displacement[:, k].max() > threshold]
    if not moving:
        raise OrionError(f"{demo.path}: nothing moves in the video (no object travels more than "
                         f"{threshold:g} {'m' if ctx.use_depth else 'px'}); no plan to extract")
    changepoints = detect_keyframes(signal, config.penalty, config.min_size)
    jitter = 0.0 if ctx.use_depth else config.rgb_end_jitter_share
    keyframes = motion_keyframes(signal, changepoints, jitter)
    penalty = config.penalty
    while not keyframes and penalty > config.penalty / 16:
        # Something moves but the default penalty finds no change point (a
        # short or slow motion): look again with a smaller penalty.
        penalty /= 2
        keyframes = motion_keyframes(signal, detect_keyframes(signal, penalty, config.min_size), jitter)
        if keyframes:
            ctx.notes.append(f"keyframes found with the KernelCPD penalty lowered to {penalty:g}")
    if not keyframes:
        raise OrionError(f"{demo.path}: no keyframes found (the motion shows no change point)")
    return Keyframes(keyframes, signal, moving, threshold)


def _robust_pixel_motion(kp: KeypointTracks, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """RGB-only: ((T, n) each object's median keypoint speed, px/s; (T, n)
    the median distance of its keypoints from where they started, px).
    Without depth, keypoints dragged off their object by the hand (or by an
    object set on it) cannot be told apart: the median keypoint tells how
    the object moves."""
    n = int(kp.object_index.max()) + 1
    uv = kp.uv.astype(float)
    moved = np.linalg.norm(uv - uv[0], axis=2)  # (T, N)
    displacement = np.stack([np.median(moved[:, kp.object_index == k], axis=1) for k in range(n)], axis=1)
    return velocity_signal(uv, kp.object_index, fps, statistic="median"), displacement


# ----------------------------------------------------------------------------
# Stage 3b: metric 3D without depth
# ----------------------------------------------------------------------------

def lift_without_depth(ctx: PlanContext, objects: DetectedObjects, tracks: Tracks,
                       keyframes: Keyframes) -> tuple[DetectedObjects, Tracks, Keyframes]:
    """RGB-only: the table plane, the scale, each object's surface (a
    cylinder on the plane) and each moving object's 6-DoF motion
    (``planning.monocular``); sets ``ctx.lift``; the keyframes' moving
    threshold becomes metric (``PlanConfig.moving_distance``). With depth:
    unchanged."""
    if ctx.use_depth:
        return objects, tracks, keyframes
    config, K, kp = ctx.config.monocular, objects.K, tracks.keypoints
    names = [p.name for p in objects.proposals]
    try:
        normal_C, normal_source, normal_sigma = table_normal(objects.masks0, names, K, config)
        X_CW1 = plane_frame(normal_C, K, 1.0)
        X_WC1 = np.linalg.inv(X_CW1)
        proxies = [fit_cylinder(m, K, X_WC1) for m in objects.masks0]
    except ValueError as e:
        raise OrionError(f"{ctx.demo.path}: no metric 3D without depth: {e}") from None
    models = [_keypoint_model(kp, k, proxies[k], K, X_WC1) for k in range(len(proxies))]
    motion = np.tile(np.eye(4), (len(proxies), ctx.demo.num_frames, 1, 1))
    for k in keyframes.moving:
        sel = kp.object_index == k
        base_C = base_ring(proxies[k]) @ X_CW1[:3, :3].T + X_CW1[:3, 3]
        motion[k] = solve_motion(models[k], kp.uv[:, sel], kp.visible[:, sel], K, X_CW1[:3, 2],
                                 config, base=(base_C, X_CW1[:3, 3]))
    s, scale_source, scale_sigma = _scale(ctx, objects, keyframes, proxies, motion, X_WC1)
    ctx.lift = MetricLift(normal_source, normal_sigma, scale_source, scale_sigma, s)
    ctx.notes.append("RGB-only metric 3D: " + ctx.lift.describe())
    objects, tracks = _lifted(ctx, objects, tracks, keyframes, proxies, models, motion, X_CW1, s)
    return objects, tracks, dc.replace(keyframes, moving_threshold=ctx.config.moving_distance)


def _keypoint_model(kp: KeypointTracks, k: int, proxy, K: np.ndarray, X_WC1: np.ndarray) -> np.ndarray:
    """(N, 3) object ``k``'s keypoints on its cylinder at frame 0, C, unit scale."""
    p_W = points_on_cylinder(kp.uv[0, kp.object_index == k], proxy, K, X_WC1)
    X_CW1 = np.linalg.inv(X_WC1)
    return p_W @ X_CW1[:3, :3].T + X_CW1[:3, 3]


def _scale(ctx: PlanContext, objects: DetectedObjects, keyframes: Keyframes, proxies,
           motion: np.ndarray, X_WC1: np.ndarray) -> tuple[float, str, float]:
    """(the camera's height above the table m, the scale's sources, its
    relative uncertainty) from the size priors and the hand at the grasps."""
    config = ctx.config.monocular
    cues = prior_scale_cues(proxies, [p.name for p in objects.proposals])
    for f, s in _hand_scale_cues(ctx, objects, keyframes, proxies, motion, X_WC1):
        cues.append((f"the hand at frame {f}", s, config.hand_relative_sigma))
    if not cues:
        return (config.assumed_camera_height,
                f"an assumed camera height of {config.assumed_camera_height:g} m (no size prior "
                "for the objects' names, no hand landmarks at a grasp)", config.assumed_height_sigma)
    s, sigma = combine_log_scales([(c[1], c[2]) for c in cues])
    return s, ", ".join(c[0] for c in cues), sigma


def _hand_scale_cues(ctx: PlanContext, objects: DetectedObjects, keyframes: Keyframes, proxies,
                     motion: np.ndarray, X_WC1: np.ndarray) -> list[tuple[int, float]]:
    """(frame, scale) where, at a keyframe, the hand landmarks' contact
    point lies on a moving object that has not moved yet (a grasp)."""
    out = []
    K = objects.K
    for f in keyframes.frames:
        still = [k for k in keyframes.moving
                 if np.linalg.norm(motion[k, f][:3, 3]) < 0.02 and
                 rotation_angle(motion[k, f][:3, :3]) < np.radians(5.0)]
        if not still:
            continue
        landmarks = ctx.hand_landmarks(f)
        if landmarks is None:
            continue
        p_C = landmarks.landmarks_in_camera(K)
        if p_C is None:
            continue
        uv = landmarks.contact_uv()
        contact_C = 0.5 * (p_C[4] + p_C[8])
        for k in still:
            mask = cv2.dilate(objects.masks0[k].astype(np.uint8), np.ones((25, 25), np.uint8)) > 0
            u, v = int(round(uv[0])), int(round(uv[1]))
            if 0 <= v < mask.shape[0] and 0 <= u < mask.shape[1] and mask[v, u]:
                s = hand_scale_cue(contact_C, uv, proxies[k], K, X_WC1)
                if s is not None:
                    out.append((f, s))
                break
    return out


def _lifted(ctx: PlanContext, objects: DetectedObjects, tracks: Tracks, keyframes: Keyframes, proxies,
            models, motion: np.ndarray, X_CW1: np.ndarray, s: float) -> tuple[DetectedObjects, Tracks]:
    """The stages' records at scale ``s``: the plane, the objects' surfaces
    and pixels, the objects' motions and the keypoints' positions. Each
    moving object the hand lets go of rests, from the keyframe its last
    motion ends (``_rest_schedule``), upright, on what is under it where the
    video's last frame shows it (``monocular.settle_on_support``)."""
    moving, frames = keyframes.moving, keyframes.frames
    config = ctx.config.monocular
    X_CW = X_CW1.copy()
    X_CW[:3, 3] *= s
    X_WC = np.linalg.inv(X_CW)
    scaled = [dc.replace(p.scaled(s), height=max(p.height * s, config.min_height)) for p in proxies]
    surfaces = []
    for k, proxy in enumerate(scaled):
        prior = size_prior(objects.proposals[k].name)
        if proxy.height < config.flat_height and prior is not None and prior.height < config.flat_height:
            # One view hardly shows a flat object's thickness: its kind's.
            proxy = dc.replace(proxy, height=prior.height)
        if proxy.height < config.flat_height:
            pts_W = flat_surface(objects.masks0[k], proxy.height, objects.K, X_WC, config.proxy_points)
        else:
            pts_W = cylinder_surface(proxy, X_WC[:3, 3], config.proxy_points, whole=True)
        pts_C = pts_W @ X_CW[:3, :3].T + X_CW[:3, 3]
        surfaces.append((pts_C, pixels_in_mask(pts_C, objects.masks0[k], objects.K)))
    kp = tracks.keypoints
    X_C0C = scale_motion(motion, s)
    last = ctx.demo.rgb(ctx.demo.num_frames - 1)
    boxes = _rest_boxes(objects, surfaces, X_C0C, moving, last)
    landmarks = ctx.hand_landmarks(ctx.demo.num_frames - 1)
    _, displacement = _robust_pixel_motion(kp, ctx.demo.fps)
    for k in moving:
        if _held_at_end(landmarks, last, boxes[k], objects.masks0[k], objects.rgb0):
            continue  # Still held (pouring): it rests on nothing.
        start, rest = _rest_schedule(displacement[:, k], frames, ctx.config.moving_pixels)
        start = _left_its_place(start, displacement[:, k], ctx.config.moving_pixels)
        centre0_C = X_CW[:3, :3] @ scaled[k].centre_W + X_CW[:3, 3]
        last_pose = X_C0C[k, -1].copy()
        moved_centre = last_pose[:3, :3] @ centre0_C + last_pose[:3, 3]
        X_C0C[k, rest:] = _upright(last_pose, moved_centre, X_WC) @ last_pose
        others = [surfaces[j][0] @ X_C0C[j, -1, :3, :3].T + X_C0C[j, -1, :3, 3]
                  for j in range(len(surfaces)) if j != k]
        def refit(support, box=boxes[k], height=scaled[k].height):
            return refit_footprint(last, box, objects.K, X_WC, support, height, seed=ctx.config.seed)

        weight = np.clip((np.arange(len(X_C0C[k])) - start) / max(rest - start, 1), 0.0, 1.0)
        X_C0C[k] = settle_on_support(X_C0C[k], surfaces[k][0], others, X_WC, weight,
                                     refit=refit, centre0_C=centre0_C)
    p_C = np.zeros(kp.uv.shape[:2] + (3,))
    for k, model in enumerate(models):
        sel = kp.object_index == k
        p_C[:, sel] = np.einsum("tij,nj->tni", X_C0C[k, :, :3, :3], s * model) + X_C0C[k, :, None, :3, 3]
    lifted = dc.replace(kp, p_C=p_C, X_C0C=X_C0C)
    plane = TablePlane(RigidTransform(X_CW), 0.0)
    return dc.replace(objects, plane=plane, surfaces_C=surfaces), dc.replace(tracks, keypoints=lifted)


def _held_at_end(landmarks, last: np.ndarray, box, mask0: np.ndarray, rgb0: np.ndarray,
                 skin_fraction: float = 0.1, own_ratio: float = 2.0) -> bool:
    """Whether the hand still holds an object in the video's last frame
    (pouring): the hand landmarks' contact point within the object's box
    (``box``, px, as ``_rest_boxes`` pads them, the padding left out), or,
    without landmarks, more than ``skin_fraction`` of the box skin that was
    not skin in the first frame and is not of the object's own colours
    (``monocular.colour_likelihood`` under ``own_ratio``: an orange box
    passes the skin test)."""
    if box is None:
        return False
    x0, y0, x1, y1 = box
    if landmarks is not None:
        # The boxes are padded by 15 % of the object's size each side.
        du, dv = 0.115 * (x1 - x0), 0.115 * (y1 - y0)
        u, v = landmarks.contact_uv()
        return bool(x0 + du <= u <= x1 - du and y0 + dv <= v <= y1 - dv)
    # Skin that was not there in the first frame (a wooden table passes the
    # skin test), nor the object's colours (moved into the box).
    now, before = (skin_mask(img[y0:y1 + 1, x0:x1 + 1]) for img in (last, rgb0))
    own = colour_likelihood(last[y0:y1 + 1, x0:x1 + 1], mask0, rgb0) >= own_ratio
    return float((now & ~before & ~own).mean()) > skin_fraction


def _rest_schedule(displacement: np.ndarray, frames: list[int], threshold: float,
                   settled_share: float = 0.25) -> tuple[int, int]:
    """(the keyframe at which an object's last motion starts, the one from
    which it rests), from its median keypoint distance from where it started
    (``displacement`` (T,), px): it rests from the keyframe after the last
    one still more than ``threshold`` px from where it ends, and its motion
    starts at the last keyframe before that within ``threshold`` / 2 of
    where it started; the video's first and last frames where none is. The
    last keyframe ends the motion, though it is that far from the end, where
    what the object still moves after it is under ``settled_share`` of its
    motion from the start (the hand leaving drags a few of its keypoints)."""
    T = len(displacement)
    end = displacement[-1]
    away = [f for f in frames if abs(displacement[f] - end) > threshold]
    rest = min((f for f in frames if away and f > away[-1]), default=T - 1)
    before = [f for f in frames if f < rest and displacement[f] < 0.5 * threshold]
    start = before[-1] if before else 0
    last = frames[-1] if frames else T - 1
    if rest == T - 1 and start < last and abs(end - displacement[last]) < \
            settled_share * abs(displacement[last] - displacement[start]):
        rest = last
    return start, rest


def _left_its_place(start: int, displacement: np.ndarray, threshold: float) -> int:
    """The frame from which an object's settling onto its support is spread
    (``_lifted``): ``start`` (``_rest_schedule``'s), or, if later, the first
    frame its median keypoint lies ``threshold`` px from where it started
    (``displacement`` (T,), px): an object is not settled before it moves."""
    left = np.nonzero(displacement > threshold)[0]
    return max(start, int(left[0])) if len(left) else start


def _rest_boxes(objects: DetectedObjects, surfaces, X_C0C: np.ndarray, moving: list[int],
               last: np.ndarray) -> dict[int, tuple[int, int, int, int] | None]:
    """Per moving object, the box (px) to find it in in the video's last
    frame: around where the image changed in its colour
    (``monocular.relocate_by_change``; where the image changed is often a
    part of it only), joined with the box around where its tracked motion
    puts its surface where the two overlap; else the one found."""
    K, shape = objects.K, last.shape[:2]
    projected = {k: project(surfaces[k][0] @ X_C0C[k, -1, :3, :3].T + X_C0C[k, -1, :3, 3], K)
                 for k in moving}
    found = relocate_by_change(objects.rgb0, last, [objects.masks0[k] for k in moving],
                               [projected[k].mean(axis=0) for k in moving])
    boxes = {}
    for k, region in zip(moving, found):
        tracked = box_around(projected[k], shape, 0.15)
        if region is None:
            boxes[k] = tracked
            continue
        vv, uu = np.nonzero(region)
        changed = box_around(np.stack([uu, vv], axis=1), shape, 0.15)
        boxes[k] = _union(changed, tracked) if _overlap(changed, tracked) else changed
    return boxes


def _overlap(a, b) -> bool:
    """Whether boxes (x0, y0, x1, y1) overlap (None never does)."""
    return a is not None and b is not None and a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _union(a, b) -> tuple[int, int, int, int]:
    return min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])


# ----------------------------------------------------------------------------
# Between stages 3 and 4: where carried objects came to rest
# ----------------------------------------------------------------------------

def correct_rest_poses(ctx: PlanContext, objects: DetectedObjects, tracks: Tracks,
                       keyframes: Keyframes) -> Tracks:
    """With depth (and ``PlanConfig.relocalise``): an object carried hidden
    in the hand is tracked by the hand's motion, which lags; once the hand has
    let go and left, the object is seen again: its pose where it came to rest
    is corrected by fitting its first-frame surface to that view, ramped in
    over the carry. One still held at the step's end (a pour) is corrected on
    that frame's view instead (``_refit_held``). Returns ``tracks``,
    corrected in place."""
    if not (ctx.use_depth and ctx.config.relocalise):
        return tracks
    demo, kp, frames = ctx.demo, tracks.keypoints, keyframes.frames
    T = demo.num_frames
    rgb0 = objects.rgb0
    clouds0_C = [(pts, rgb0[vu[:, 0], vu[:, 1]] / 255.0) for pts, vu in objects.surfaces_C]
    own_colours = None
    if ctx.config.object_colours_not_hand:
        # Whether the hand has left: skin of the object's own colour where it
        # now stands is the object, unless the hand has that colour too.
        own_colours = ObjectColours.from_frame(rgb0, objects.masks0, tracks.likely_hand_colours)

    def hand_fn(rgb, depth):
        return tracks.hand.points_C(rgb, depth, own_colours)

    for k in keyframes.moving:
        for l in range(1, len(frames)):
            f0, f1 = frames[l - 1], frames[l]
            if np.linalg.norm(kp.X_C0C[k, f1][:3, 3] - kp.X_C0C[k, f0][:3, 3]) < keyframes.moving_threshold:
                continue
            f_end = frames[l + 1] if l + 1 < len(frames) else T - 1
            C = _relocalise(demo, k, f1, f_end, clouds0_C[k], kp, objects.K, hand_fn,
                            objects.plane)
            held = None
            if C is None:
                C = held = _refit_held(demo, k, f1, clouds0_C[k], kp, objects.K, hand_fn,
                                       objects.plane, ctx.config.held_refit)
            if C is None:
                continue
            c = kp.p_C[f1, kp.object_index == k].mean(axis=0)
            shift = np.linalg.norm(C[:3, :3] @ c + C[:3, 3] - c)
            ctx.notes.append(f"object {k}: pose at frame {f1} corrected by "
                             f"{shift * 100:.1f} cm when seen again" if held is None else
                             f"object {k}: pose at frame {f1}, still held, corrected by "
                             f"{np.degrees(rotation_angle(C)):.0f} deg on its view")
            _apply_correction(kp, k, kp.object_index, objects.K, f0, f1, C)
    return tracks


# ----------------------------------------------------------------------------
# Stage 4: OOGs
# ----------------------------------------------------------------------------

class TrackedObjects:
    """Each object's first-frame surface moved by its tracked motion: its
    points and pixels at any frame, and which objects touch."""

    def __init__(self, ctx: PlanContext, objects: DetectedObjects, tracks: Tracks):
        self.metric = ctx.metric
        self.config = ctx.config
        self.objects = objects
        self.keypoints = tracks.keypoints
        self.X_WC = objects.X_WC
        rgb0 = objects.rgb0
        self.clouds0 = [_voxel(pts, rgb0[vu[:, 0], vu[:, 1]] / 255.0) for pts, vu in objects.surfaces_C] \
            if ctx.metric else [(np.zeros((0, 3)), np.zeros((0, 3))) for _ in objects.proposals]
        """Per object, its first-frame surface (4 mm voxels): (M, 3) points
        p_C, m, and their (M, 3) RGB colours in [0, 1]; empty without depth."""

    def cloud_C(self, k: int, frame: int) -> np.ndarray:
        """(M, 3) object ``k``'s surface at ``frame``, camera frame, m."""
        X = self.keypoints.X_C0C[k, frame]
        return (X[:3, :3] @ self.clouds0[k][0].T).T + X[:3, 3]

    def mask(self, k: int, frame: int) -> np.ndarray:
        """(H, W) bool: the object's pixels at ``frame``, its first-frame
        mask moved with it."""
        H, W = self.objects.rgb0.shape[:2]
        if self.metric:
            uv = project(self.cloud_C(k, frame), self.objects.K)
            m = np.zeros((H, W), np.uint8)
            ok = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
            m[uv[ok, 1].astype(int), uv[ok, 0].astype(int)] = 1
            return cv2.dilate(m, np.ones((5, 5), np.uint8)) > 0
        sel = self.keypoints.object_index == k
        A, _ = cv2.estimateAffinePartial2D(self.keypoints.uv[0, sel], self.keypoints.uv[frame, sel])
        if A is None:
            return self.objects.masks0[k]
        return cv2.warpAffine(self.objects.masks0[k].astype(np.uint8), A, (W, H)) > 0

    def contacts(self, frame: int, objs: list[int]) -> set[tuple[int, int]]:
        """Pairs (a < b) of ``objs`` in contact at ``frame``: with depth,
        surfaces within the contact distance or one resting on the other;
        without, masks within 3 px."""
        config, out = self.config, set()
        for i, a in enumerate(objs):
            for b in objs[i + 1:]:
                if self.metric:
                    A, B = self.cloud_C(a, frame), self.cloud_C(b, frame)
                    touching = _min_distance(A, B) < config.contact_distance or \
                        rests_on(A, B, config.rest_gap, self.X_WC) or \
                        rests_on(B, A, config.rest_gap, self.X_WC)
                else:
                    grow = cv2.dilate(self.mask(a, frame).astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
                    touching = bool((grow & self.mask(b, frame)).any())
                if touching:
                    out.add((min(a, b), max(a, b)))
        return out


def _relevant_objects(moving: list[int], contacts: dict[int, set[tuple[int, int]]]) -> list[int]:
    """The task-relevant objects: those that move, then those they touch at
    a keyframe, in the order found."""
    relevant = list(moving)
    for pairs in contacts.values():
        for a, b in pairs:
            for x, y in ((a, b), (b, a)):
                if x in moving and y not in relevant:
                    relevant.append(y)
    return relevant


def _step_objects(ctx: PlanContext, scene: TrackedObjects, keyframes: Keyframes,
                  contacts: dict[int, set[tuple[int, int]]], relevant: list[int],
                  positions: np.ndarray) -> list[StepObjects]:
    """Steps between consecutive keyframes in which something moves: the
    relevant object that travels furthest, and the object it makes (or
    breaks) contact with, else, with depth, the one it ends over."""
    frames, index = keyframes.frames, scene.keypoints.object_index
    threshold = keyframes.moving_threshold
    steps = []
    for l in range(len(frames) - 1):
        f0, f1 = frames[l], frames[l + 1]
        travel = {k: float(np.linalg.norm(positions[f1, index == k] - positions[f0, index == k],
                                          axis=1).mean()) for k in relevant}
        target = max(travel, key=travel.get)
        if travel[target] < 0.5 * threshold:
            continue
        before = {b for pair in contacts[f0] if target in pair for b in pair if b != target}
        after = {b for pair in contacts[f1] if target in pair for b in pair if b != target}
        changed = sorted(after - before) or sorted(before - after)
        reference = changed[0] if changed else None
        if reference is None and ctx.metric:
            # No contact made or broken (pouring, or a target let go above its
            # support): the object it ends over, if any.
            gaps = {b: gap_above(scene.cloud_C(target, f1), scene.cloud_C(b, f1), scene.X_WC)
                    for b in range(len(scene.clouds0)) if b != target}
            gaps = {b: g for b, g in gaps.items() if g is not None and g < ctx.config.max_over_gap}
            reference = min(gaps, key=gaps.get) if gaps else None
        if reference is None and not ctx.use_depth:
            reference = _beside_in_image(scene.keypoints, target, f1, ctx.config.beside_reach)
        steps.append(StepObjects(l, target, reference))
    if not steps:
        raise OrionError(f"{ctx.demo.path}: no object moves between keyframes {frames}")
    return steps


def _keypoint_box(kp: KeypointTracks, k: int, f: int) -> np.ndarray:
    """(4,) u0, v0, u1, v1: the image box of all object ``k``'s keypoints
    in frame ``f`` (hidden ones where its tracks put them), px."""
    uv = kp.uv[f, kp.object_index == k]
    return np.r_[uv.min(axis=0), uv.max(axis=0)]


def _beside_in_image(kp: KeypointTracks, target: int, f: int, reach: float) -> int | None:
    """RGB-only: the object whose keypoints' image box comes nearest the
    target's in frame ``f``, where the gap between the two boxes is under
    ``reach`` times the target box's diagonal (a carton tilted at a bowl's
    rim: its lifted pose is too coarse to find it over the bowl); else None."""
    box = _keypoint_box(kp, target, f)
    size = float(np.linalg.norm(box[2:] - box[:2]))
    best, best_gap = None, reach * size
    for k in range(int(kp.object_index.max()) + 1):
        if k == target:
            continue
        other = _keypoint_box(kp, k, f)
        apart = np.maximum(0.0, np.maximum(other[:2] - box[2:], box[:2] - other[2:]))  # (du, dv) px
        gap = float(np.linalg.norm(apart))
        if gap < best_gap:
            best, best_gap = k, gap
    return best


def _repeated_target_cuts(keyframes: Keyframes, step_objects: list[StepObjects]) -> set[int]:
    """RGB-only: the keyframes between two consecutive steps that move the
    same object (one carry cut in two where its tracking faltered in the hand)."""
    return {keyframes.frames[b.segment] for a, b in zip(step_objects, step_objects[1:])
            if a.target == b.target and b.segment == a.segment + 1}


def _support_move_ends(keyframes: Keyframes, step_objects: list[StepObjects]) -> set[int]:
    """RGB-only: the keyframes ending a step that moves, right after a step
    put its target on it, the object under that target (it could not move
    without carrying the target along: what moved was the target's, or the
    hand's, keypoints dragging the support's), and those ending the steps
    right after that go on moving it (one drag cut in two)."""
    ends = set()
    for i, (a, b) in enumerate(zip(step_objects, step_objects[1:])):
        if a.reference is None or b.target != a.reference or b.segment != a.segment + 1:
            continue
        ends.add(keyframes.frames[b.segment + 1])
        for prev, c in zip(step_objects[i + 1:], step_objects[i + 2:]):
            if c.target != b.target or c.segment != prev.segment + 1:
                break
            ends.add(keyframes.frames[c.segment + 1])
    return ends


def _less(keyframes: Keyframes, drop: set[int]) -> Keyframes:
    """``keyframes`` less the frames ``drop``; ``keyframes`` itself when none is."""
    if not drop:
        return keyframes
    return dc.replace(keyframes, frames=[f for f in keyframes.frames if f not in drop])


def _rgb_only_keyframes(keyframes: Keyframes, step_objects: list[StepObjects]
                        ) -> tuple[Keyframes, list[str]]:
    """RGB-only: the keyframes less those inside one object's carry
    (``_repeated_target_cuts``) and those ending a support's move
    (``_support_move_ends``), both found against the keyframes the steps'
    segments index; ``keyframes`` itself when none is dropped; and the
    plan's notes saying which were dropped and why."""
    cuts = _repeated_target_cuts(keyframes, step_objects)
    ends = _support_move_ends(keyframes, step_objects)
    notes = []
    if cuts:
        notes.append(f"RGB-only: keyframes {sorted(cuts)} dropped inside one object's carry "
                     "(its steps merged)")
    if ends:
        notes.append(f"RGB-only: keyframes {sorted(ends)} dropped: they ended a move of the object "
                     "the step before had just put its target on (the target's keypoints "
                     "dragging the support's)")
    return _less(keyframes, cuts | ends), notes


def _plan_order(step_objects: list[StepObjects]) -> list[int]:
    """The plan's objects in id order: targets and references as they first
    appear. Other objects that touched a moving one at a keyframe (a fragment
    of the table, a neighbour brushed against) take no part in any step: the
    OOGs keep the steps' objects only."""
    order: list[int] = []
    for _, target, reference in step_objects:
        for k in (target, reference):
            if k is not None and k not in order:
                order.append(k)
    return order


def _object_descriptions(ctx: PlanContext, scene: TrackedObjects, order: list[int],
                         step_objects: list[StepObjects]) -> dict[int, str]:
    """Descriptions of the plan's objects: meta.json's words
    (``_assign_descriptions``), names given with first-frame boxes winning."""
    objects = scene.objects
    mean_colours = {k: (scene.clouds0[k][1].mean(axis=0) if len(scene.clouds0[k][1])
                        else objects.rgb0[objects.masks0[k]].mean(axis=0) / 255.0) for k in order}
    meta = ctx.demo.meta or {}
    descriptions = _assign_descriptions(list(meta.get("objects", [])), mean_colours, order,
                                        str(meta.get("description", "")),
                                        [(t, r) for _, t, r in step_objects])
    for k in order:
        if objects.proposals[k].name:
            descriptions[k] = objects.proposals[k].name
    return descriptions


def _object_and_point_node(scene: TrackedObjects, k: int, object_id: str, description: str | None,
                           f: int, f_next: int, mask: np.ndarray) -> tuple[ObjectNode, PointNode]:
    """Object ``k``'s nodes in the OOG of keyframe ``f``: its surface (table
    frame W, with depth) or pixels (without), and its keypoints from ``f`` to
    the next keyframe ``f_next``."""
    metric, X_WC, kp = scene.metric, scene.X_WC, scene.keypoints
    if metric:
        pts_W = (X_WC[:3, :3] @ scene.cloud_C(k, f).T).T + X_WC[:3, 3]
        uv_pix = None
    else:
        pts_W = np.zeros((0, 3))
        vv, uu = np.nonzero(mask)
        uv_pix = np.stack([uu, vv], axis=1)[::4].astype(np.float32)
    node = ObjectNode(object_id, pts_W, scene.clouds0[k][1] if metric else np.zeros((0, 3)),
                      None if description is None else description.split()[-1].lower(),
                      description, uv_pix)
    sel = kp.object_index == k
    span = slice(f, f_next + 1)
    poses_W = None
    if metric:
        traj = kp.p_C[span][:, sel]
        traj_W = traj @ X_WC[:3, :3].T + X_WC[:3, 3]
        poses_W = _motion_in_table_frame(kp.X_C0C[k, span], X_WC)
    else:
        traj_W = np.full((f_next + 1 - f, int(sel.sum()), 3), np.nan)
    return node, PointNode(object_id, traj_W[0], traj_W, kp.visible[span][:, sel],
                           kp.uv[span][:, sel], poses_W)


def _motion_in_table_frame(X_C0C: np.ndarray, X_WC: np.ndarray) -> np.ndarray:
    """(T, 4, 4) an object's rigid motion from the first of the frames of
    ``X_C0C`` ((T, 4, 4): its motion since the video's first frame, camera
    frame) to each of them, in the table frame W (``X_WC``: the camera in W)."""
    X_CW = np.linalg.inv(X_WC)
    start_inv = np.linalg.inv(X_C0C[0])
    poses = X_WC @ X_C0C @ start_inv @ X_CW
    poses[:, 3] = [0.0, 0.0, 0.0, 1.0]
    return poses


def _keyframe_oog(ctx: PlanContext, scene: TrackedObjects, keyframes: Keyframes, l: int,
                  ids: dict[int, str], descriptions: dict[int, str],
                  contacts: set[tuple[int, int]], positions: np.ndarray) -> Oog:
    """The OOG of keyframe ``l``: object and point nodes of the plan's
    objects, the grasp node, and the contacts among them."""
    demo, frames, order = ctx.demo, keyframes.frames, list(ids)
    f = frames[l]
    f_next = frames[l + 1] if l + 1 < len(frames) else f
    rgb, depth = demo.rgb(f), (demo.depth(f) if ctx.use_depth else None)
    masks_f = {k: scene.mask(k, f) for k in order}
    nodes, points = [], []
    for k in order:
        node, point = _object_and_point_node(scene, k, ids[k], descriptions.get(k), f, f_next, masks_f[k])
        nodes.append(node)
        points.append(point)
    # The hand: its contact point and whether it holds an object.
    kp = scene.keypoints
    grasp = _grasp_node(rgb, depth, scene.objects.K, scene.objects.plane, masks_f, order, ids, kp,
                        kp.object_index, f, ctx.use_depth, scene.X_WC, ctx.config,
                        ctx.hand_landmarks(f),
                        moving_near=_moving_near(positions, kp.object_index, order, f, frames, l,
                                                 keyframes.moving_threshold),
                        rgb0=scene.objects.rgb0, cloud_at=scene.cloud_C)
    hand_contacts = [grasp.object_id] if grasp.closed and grasp.object_id else []
    return Oog(f, nodes, grasp, points,
               sorted((ids[a], ids[b]) if ids[a] < ids[b] else (ids[b], ids[a])
                      for a, b in contacts if a in ids and b in ids),
               hand_contacts)


def _plan_steps(oogs: list[Oog], step_objects: list[StepObjects], ids: dict[int, str],
                frames: list[int], lifted_carry: float | None = None) -> list[Step]:
    """One Step per step's objects; its grip is closed where the hand holds
    the target at either keyframe of the segment. ``lifted_carry`` (m;
    RGB-only plans): also where the target's keypoints rise that far above
    where they started, or where it ends on its reference: an object that
    leaves the table, or is put on another, was carried (a hand's landmarks
    are not found in every frame)."""
    steps = []
    for l, target, reference in step_objects:
        held = any(g.grasp.closed and g.grasp.object_id == ids[target] for g in (oogs[l], oogs[l + 1]))
        if not held and lifted_carry is not None:
            z = oogs[l].point_node(ids[target]).trajectory_W[..., 2]
            lifted = bool(np.nanmax(np.nanmedian(z, axis=1) - np.nanmedian(z[0])) > lifted_carry)
            put_on = reference is not None and \
                any(set(c) == {ids[target], ids[reference]} for c in oogs[l + 1].object_contacts)
            held = lifted or put_on
        steps.append(Step(ids[target], None if reference is None else ids[reference],
                          frames[l], frames[l + 1], "closed" if held else "open"))
    return steps


def _released_at_end(ctx: PlanContext, scene: TrackedObjects, k_last: int) -> bool:
    """Whether the last target is let go, not still in the hand when the
    video ends (pouring). Only a held object ends in the air: off the table
    and on nothing. Tilted far (a box pouring over a bowl), it rests on
    nothing: only touching counts, not being within the rests-on gap of a rim."""
    config, X_WC = ctx.config, scene.X_WC
    T = ctx.demo.num_frames
    all_objs = list(range(len(scene.clouds0)))
    end = scene.cloud_C(k_last, T - 1)
    end_W = end @ X_WC[:3, :3].T + X_WC[:3, 3]
    tilted = _tilt_deg(scene.keypoints.X_C0C[k_last, T - 1], X_WC) > config.max_rest_tilt_deg
    if tilted:
        supported = any(_min_distance(end, scene.cloud_C(k, T - 1)) < config.contact_distance
                        for k in all_objs if k != k_last)
    else:
        supported = any(k_last in pair for pair in scene.contacts(T - 1, all_objs))
    in_air = len(end_W) > 0 and float(np.percentile(end_W[:, 2], 5)) > config.rest_gap
    return not (in_air and not supported)


def build_oogs(ctx: PlanContext, objects: DetectedObjects, tracks: Tracks,
               keyframes: Keyframes) -> ObjectGraphs:
    """One OOG per keyframe of the task-relevant objects (those that move
    and those they touch at a keyframe), and the steps between keyframes;
    the plan keeps the steps' targets and references."""
    scene = TrackedObjects(ctx, objects, tracks)
    positions = tracks.positions()
    all_objs = list(range(len(objects.proposals)))
    contacts = {f: scene.contacts(f, all_objs) for f in keyframes.frames}
    relevant = _relevant_objects(keyframes.moving, contacts)
    step_objects = _step_objects(ctx, scene, keyframes, contacts, relevant, positions)
    if not ctx.use_depth:
        kept, notes = _rgb_only_keyframes(keyframes, step_objects)
        ctx.notes += notes
        if kept is not keyframes:
            keyframes = kept
            contacts = {f: contacts[f] for f in keyframes.frames}
            relevant = _relevant_objects(keyframes.moving, contacts)
            step_objects = _step_objects(ctx, scene, keyframes, contacts, relevant, positions)
    order = _plan_order(step_objects)
    ids = {k: f"o{i}" for i, k in enumerate(order)}
    descriptions = _object_descriptions(ctx, scene, order, step_objects)
    oogs = [_keyframe_oog(ctx, scene, keyframes, l, ids, descriptions, contacts[f], positions)
            for l, f in enumerate(keyframes.frames)]
    steps = _plan_steps(oogs, step_objects, ids, keyframes.frames,
                        None if ctx.use_depth else ctx.config.rest_gap)
    if ctx.metric and steps:
        steps[-1] = dc.replace(steps[-1], release=_released_at_end(ctx, scene, step_objects[-1].target))
    object_p_C = {ids[k]: (scene.clouds0[k][0].mean(axis=0).tolist() if ctx.metric else None)
                  for k in order}
    return ObjectGraphs(oogs, steps, order, object_p_C)


# ----------------------------------------------------------------------------
# The driver
# ----------------------------------------------------------------------------

@dc.dataclass(frozen=True)
class PlanStages:
    """The stages of plan generation, plain functions that ``build_plan``
    runs in this order, each given the ``PlanContext`` and the earlier
    stages' outputs. Swap one and keep the others:
    ``dc.replace(PlanStages(), tracking=my_tracking)``."""

    objects: Callable[[PlanContext], DetectedObjects] = detect_objects
    """Table plane and first-frame object masks (and their surfaces)."""
    tracking: Callable[[PlanContext, DetectedObjects], Tracks] = track_keypoints
    """Keypoints with visibility through the video; rigid motion with depth."""
    keyframes: Callable[[PlanContext, Tracks], Keyframes] = find_keyframes
    """Changepoints of the objects' motion."""
    lift: Callable[[PlanContext, DetectedObjects, Tracks, Keyframes],
                   tuple[DetectedObjects, Tracks, Keyframes]] = lift_without_depth
    """RGB-only: metric 3D (plane, scale, surfaces, 6-DoF motion); with depth, nothing."""
    rest_poses: Callable[[PlanContext, DetectedObjects, Tracks, Keyframes], Tracks] = correct_rest_poses
    """Corrects where carried objects came to rest (depth only)."""
    oogs: Callable[[PlanContext, DetectedObjects, Tracks, Keyframes], ObjectGraphs] = build_oogs
    """One OOG per keyframe, and the steps."""


def _open_for_planning(demo_or_path, config: PlanConfig) -> Demo:
    """The demo, checked to be long enough for keyframes; the config's
    tracker, hand detector and depth estimator checked (before the demo is read)."""
    from orion_drake.perception.hand_landmarks import HAND_DETECTORS

    if config.depth_estimator is not None:
        from orion_drake.perception.depth_estimation import depth_estimator_factory

        depth_estimator_factory(config.depth_estimator)  # An unknown name: one error, now.
    if config.hand_detector not in ("auto", "skin", *HAND_DETECTORS):
        raise OrionError(f"unknown hand detector '{config.hand_detector}' (known: auto, skin, "
                         f"{', '.join(HAND_DETECTORS)})")
    demo = demo_or_path if isinstance(demo_or_path, Demo) else open_demo(demo_or_path)
    if demo.num_frames < MIN_FRAMES:
        raise OrionError(f"{demo.path}: the video has {demo.num_frames} frame(s); plan "
                         f"extraction needs at least {MIN_FRAMES} to find keyframes")
    if config.tracker not in TRACKERS:
        raise OrionError(f"unknown tracker '{config.tracker}' (known: {', '.join(TRACKERS)})")
    return demo


def _hand_note(config: PlanConfig) -> str:
    """Which hand the grasp nodes come from (a plan note)."""
    from orion_drake.perception.hand_landmarks import mediapipe_available

    name = config.hand_detector
    if name == "auto":
        name = "mediapipe" if mediapipe_available() else "skin"
    return ("grasp nodes: the skin-colour hand" if name == "skin" else
            f"grasp nodes: hand landmarks ({name}), the skin-colour hand where none is found")


def _timed(ctx: PlanContext, name: str, stage: Callable, *inputs):
    """Runs ``stage(ctx, *inputs)``, its wall time (less the video decoding
    it recorded) going to ``ctx.timings_s[name]``."""
    t0, decode0 = time.perf_counter(), ctx.timings_s.get("decode", 0.0)
    out = stage(ctx, *inputs)
    decoded = ctx.timings_s.get("decode", 0.0) - decode0
    ctx.timings_s[name] = time.perf_counter() - t0 - decoded
    return out


def build_plan(demo_or_path, config: PlanConfig | None = None, *,
               stages: PlanStages | None = None) -> tuple[ManipulationPlan, PlanArtifacts]:
    """Extracts the manipulation plan of one demonstration video, running
    ``stages`` (default: ``PlanStages()``) in order."""
    config = config or PlanConfig()
    stages = stages or PlanStages()
    t0 = time.perf_counter()
    demo = _open_for_planning(demo_or_path, config)
    estimated = None
    if config.depth_estimator is not None and not demo.has_depth:
        from orion_drake.perception.depth_estimation import EstimatedDepthDemo, get_depth_estimator

        demo = EstimatedDepthDemo(demo, get_depth_estimator(config.depth_estimator), config.depth_estimator)
        estimated = f"depth from the estimator '{config.depth_estimator}' (the video has none)"
    elif config.depth_estimator is not None:
        estimated = f"depth estimator '{config.depth_estimator}' not used: the video has depth"
    ctx = PlanContext(demo, config, demo.has_depth and config.use_depth, [], {})
    if estimated is not None:
        ctx.notes.append(estimated)
    if demo.has_depth and not config.use_depth:
        ctx.notes.append("tracking-only mode: depth ignored")
    ctx.notes.append(_hand_note(config))
    objects = stages.objects(ctx)
    ctx.timings_s["objects"] = time.perf_counter() - t0  # Opening the demo included.
    tracks = _timed(ctx, "tracking", stages.tracking, objects)
    keyframes = _timed(ctx, "keyframes", stages.keyframes, tracks)
    objects, tracks, keyframes = _timed(ctx, "lift", stages.lift, objects, tracks, keyframes)
    tracks = _timed(ctx, "rest_poses", stages.rest_poses, objects, tracks, keyframes)
    graphs = _timed(ctx, "oogs", stages.oogs, objects, tracks, keyframes)
    plan = ManipulationPlan(graphs.oogs, graphs.steps, demo.num_frames, demo.fps, objects.X_WC,
                            objects.K, ctx.use_depth, graphs.object_p_C, str(demo.path), ctx.notes,
                            ctx.lift)
    artifacts = PlanArtifacts(demo, tracks.keypoints, objects.masks0, keyframes.signal,
                              graphs.plan_objects, ctx.timings_s)
    return plan, artifacts


HAND_COLOUR_SAMPLES = 12
"""Frames, spread over the video, whose likely hand pixels give its colours."""


def _likely_hand_colours(rgb: np.ndarray, depth: np.ndarray, depth0: np.ndarray,
                         K: np.ndarray, plane) -> np.ndarray:
    """(N, 3) uint8 colours of one frame's skin-test pixels that are likely
    the hand: above the table and nearer than what the first frame saw there
    (something came in front: mostly the hand, whose pixels far outnumber
    those of a moved object)."""
    new = skin_mask(rgb) & (depth > 0) & ((depth0 <= 0) | (depth < depth0 - 0.015))
    p_C, vu = depth_to_points(depth, K, new, stride=2)
    if len(p_C) == 0:
        return np.zeros((0, 3), np.uint8)
    above = plane.heights(p_C) > 0.012
    return rgb[vu[above, 0], vu[above, 1]]


def _relocalise(demo, k, f1, f_end, cloud0, tracks, K, hand_fn, plane,
                max_shift: float = 0.2, max_tilt_deg: float = 15.0,
                hand_clearance: float = 0.05) -> np.ndarray | None:
    """The correction C (4x4, camera frame) of object ``k``'s pose at ``f1``
    from the latest frame in [f1, f_end] where no hand is near it (within
    ``hand_clearance`` m of it, tracked or found): its
    first-frame surface (``cloud0``: points, colours) at the tracked pose is
    moved over a 1 cm grid of translations (table frame, within ``max_shift``
    m) to where most of it meets scene points of its own colour, then refined
    by point-to-point ICP against that frame's points above the table; from
    the upright pose too when the tracked one is tilted by more than
    ``max_tilt_deg``, the better fit winning. None when no such frame, or the
    fit is poor or implausible."""
    from scipy.spatial import cKDTree

    pts0, cols0 = cloud0
    if len(pts0) < 50:
        return None
    X = tracks.X_C0C[k, f1]
    model = pts0 @ X[:3, :3].T + X[:3, 3]
    centre = model.mean(axis=0)
    X_WC = np.linalg.inv(plane.X_CW.GetAsMatrix4())
    # Objects are set down the way up they stood: tracked hidden in the hand,
    # a pose may have turned over; the upright pose (its yaw kept) is tried too.
    candidates = [np.eye(4)]
    if _tilt_deg(X, X_WC) > max_tilt_deg:
        candidates.append(_upright(X, centre, X_WC))
    H, W = demo.camera.height, demo.camera.width
    for fc in range(f_end, f1 - 1, -3):
        rgb, depth = demo.rgb(fc), demo.depth(fc)
        hand = hand_fn(rgb, depth)
        if len(hand) and _min_distance(hand, model) < hand_clearance:
            continue
        scene, vu = depth_to_points(depth, K, _box_around(project(model, K), 90, (H, W)), stride=2)
        if len(scene) < 50:
            return None
        # Points above the table.
        z_W = scene @ X_WC[2, :3] + X_WC[2, 3]
        keep = (z_W > 0.004) & (np.linalg.norm(scene - centre, axis=1) < max_shift + 0.08)
        scene, colours = scene[keep], rgb[vu[keep, 0], vu[keep, 1]] / 255.0
        if len(scene) < 50:
            return None

        if len(hand):
            # The hand's own points are not the object's.
            d_hand, _ = cKDTree(hand).query(scene, k=1)
            scene, colours = scene[d_hand > 0.01], colours[d_hand > 0.01]
            if len(scene) < 50:
                continue
        best = None
        for C0 in candidates:
            C = _fit_at_rest(model, cols0, C0, scene, colours, centre, X_WC, max_shift)
            if C is not None and (best is None or C[1] > best[1]):
                best = C
        if best is None:
            return None
        C = best[0]
        if len(hand) and _min_distance(hand, model @ C[:3, :3].T + C[:3, 3]) < hand_clearance:
            continue  # Where it was found, the hand is still at it: an earlier frame.
        return C
    return None


def _refit_held(demo, k, f1, cloud0, tracks, K, hand_fn, plane,
                config: HeldRefitConfig) -> np.ndarray | None:
    """The correction C (4x4, camera frame) of object ``k``'s tracked pose at
    ``f1`` while the hand still holds it (within ``config.hand_distance``):
    point-to-point ICP, coarse to fine, of its first-frame surface
    (``cloud0``: points, colours) against the frame's points of its own
    colours near it, the hand's left out, from the tracked turn scaled by
    each of ``config.turn_scales``; the best fit kept when it lays clearly
    more of those points on the surface than the tracked pose does. None
    when not held, or no fit is clearly better."""
    from scipy.spatial import cKDTree

    pts0, cols0 = cloud0
    if not config.enabled or len(pts0) < 50:
        return None
    X = tracks.X_C0C[k, f1]
    model = pts0 @ X[:3, :3].T + X[:3, 3]
    rgb, depth = demo.rgb(f1), demo.depth(f1)
    hand = hand_fn(rgb, depth)
    if len(hand) == 0 or _min_distance(hand, model) > config.hand_distance:
        return None
    scene = _object_points_near(rgb, depth, K, plane, model, cols0, hand, config)
    if len(scene) < 50:
        return None

    def fit_of(C):
        moved = model @ C[:3, :3].T + C[:3, 3]
        return float(np.mean(cKDTree(moved).query(scene, k=1)[0] < config.inlier_distance))

    centre = model.mean(axis=0)
    best, fit = np.eye(4), -1.0
    for C0 in _turn_scaled(X, centre, config.turn_scales):
        C = C0
        for distance in config.icp_distances:
            C, _ = icp_point_to_point(model, scene, distance, C, 30)
        f = fit_of(C)
        if f > fit:
            best, fit = C, f
    C = best
    fit_before = fit_of(np.eye(4))
    shift = np.linalg.norm(C[:3, :3] @ centre + C[:3, 3] - centre)
    if (fit < config.min_fit or fit - fit_before < config.min_gain or shift > config.max_shift
            or np.degrees(rotation_angle(C)) > config.max_angle_deg):
        return None
    return C


def _turn_scaled(X: np.ndarray, centre: np.ndarray, scales) -> list[np.ndarray]:
    """Corrections (4x4, about ``centre``) that scale the turn of the tracked
    motion X (4x4) by each of ``scales``: the turn seen continued or undone
    in part (the tracked turn lags the real one, or overshoots it)."""
    from scipy.spatial.transform import Rotation

    rotvec = Rotation.from_matrix(X[:3, :3]).as_rotvec()
    out = []
    for s in scales:
        C = np.eye(4)
        C[:3, :3] = Rotation.from_rotvec((s - 1.0) * rotvec).as_matrix()
        C[:3, 3] = centre - C[:3, :3] @ centre
        out.append(C)
    return out


def _box_around(uv: np.ndarray, margin: int, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) mask: the box round the pixels ``uv`` (N, 2), widened by ``margin`` px."""
    H, W = shape
    u0, v0 = np.clip(uv.min(axis=0) - margin, 0, [W - 1, H - 1]).astype(int)
    u1, v1 = np.clip(uv.max(axis=0) + margin, 0, [W - 1, H - 1]).astype(int)
    mask = np.zeros((H, W), bool)
    mask[v0:v1 + 1, u0:u1 + 1] = True
    return mask


def _object_points_near(rgb, depth, K, plane, model, cols0, hand,
                        config: HeldRefitConfig) -> np.ndarray:
    """(M, 3) the frame's points (camera frame) above the table, within
    ``config.search_radius`` of ``model``, of one of the colours ``cols0``,
    and not the hand's."""
    from scipy.spatial import cKDTree

    scene, vu = depth_to_points(depth, K, _box_around(project(model, K), 30, depth.shape), stride=2)
    if len(scene) == 0:
        return scene
    X_WC = np.linalg.inv(plane.X_CW.GetAsMatrix4())
    keep = (scene @ X_WC[2, :3] + X_WC[2, 3] > 0.004) & \
        (cKDTree(model).query(scene, k=1)[0] < config.search_radius)
    if len(hand):
        keep &= cKDTree(hand).query(scene, k=1)[0] > 0.01
    scene, colours = scene[keep], chromaticity(rgb[vu[keep, 0], vu[keep, 1]] / 255.0)
    palette = chromaticity(np.asarray(cols0)[:: max(1, len(cols0) // 200)])
    if len(scene) == 0:
        return scene
    d, _ = cKDTree(palette).query(colours, k=1, p=1)
    return scene[d < config.colour_distance]


def _tilt_deg(X_C0C: np.ndarray, X_WC: np.ndarray) -> float:
    """How far the tracked motion X_C0C (camera frame) tilts an object from
    the vertical of the table frame (X_WC: the camera in it), deg."""
    R_W = X_WC[:3, :3] @ X_C0C[:3, :3] @ X_WC[:3, :3].T
    return float(np.degrees(np.arccos(np.clip(R_W[2, 2], -1.0, 1.0))))


def _upright(X_C0C: np.ndarray, centre: np.ndarray, X_WC: np.ndarray) -> np.ndarray:
    """The rotation (4x4, camera frame, about ``centre``) that undoes the
    tilt of the tracked motion X_C0C, keeping its yaw about the table normal."""
    R_W = X_WC[:3, :3] @ X_C0C[:3, :3] @ X_WC[:3, :3].T
    yaw = np.arctan2(R_W[1, 0], R_W[0, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    R_yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    R_C = X_WC[:3, :3].T @ (R_yaw @ R_W.T) @ X_WC[:3, :3]
    F = np.eye(4)
    F[:3, :3] = R_C
    F[:3, 3] = centre - R_C @ centre
    return F


def _fit_at_rest(model, cols0, C0, scene, colours, centre, X_WC, max_shift):
    """(C, fit) for one starting correction C0 of the model, or None: the
    coarse translation search and ICP of ``_relocalise``."""
    from scipy.spatial import cKDTree

    start = model @ C0[:3, :3].T + C0[:3, 3]
    # Coarse: the translation (in the table frame, 1 cm grid) under which
    # most of the model lands on scene points of its own colour.
    tree = cKDTree(scene)
    sub = start[:: max(1, len(start) // 300)]
    sub_c = chromaticity(cols0[:: max(1, len(start) // 300)])
    scene_c = chromaticity(colours)
    R_CW = X_WC[:3, :3].T
    best, T_acc = -1.0, np.eye(4)
    for dz in (-0.02, -0.01, 0.0, 0.01, 0.02):
        for dx in np.arange(-max_shift, max_shift + 1e-9, 0.01):
            for dy in np.arange(-max_shift, max_shift + 1e-9, 0.01):
                shift = R_CW @ np.array([dx, dy, dz])
                d, j = tree.query(sub + shift, k=1, distance_upper_bound=0.006)
                ok = np.isfinite(d)
                score = float(np.mean(ok & (np.abs(scene_c[np.minimum(j, len(scene) - 1)]
                                                   - sub_c).sum(axis=1) < 0.08)))
                if score > best:
                    best, T_acc = score, np.eye(4)
                    T_acc[:3, 3] = shift
    # Fine: point-to-point ICP from there.
    T_icp, fitness = icp_point_to_point(start, scene, 0.01, T_acc, 30)
    if fitness > 0.3:
        T_acc = T_icp
    angle = np.degrees(rotation_angle(T_acc))
    C = T_acc @ C0
    moved = np.linalg.norm(C[:3, :3] @ centre + C[:3, 3] - centre)
    # The object rests as it was set down: its fit must be close, and it
    # is not turned much beyond the starting correction (the lag is a
    # translation).
    d, _ = cKDTree(scene).query(start @ T_acc[:3, :3].T + T_acc[:3, 3], k=1)
    fit = float(np.mean(d < 0.006))
    turned = not np.allclose(C0, np.eye(4))
    if fit < 0.6 or angle > 20 or moved > max_shift or (moved < 0.005 and not turned):
        return None
    return C, fit


def _apply_correction(tracks, k, index, K, f0, f1, C) -> None:
    """Applies the correction C of object ``k`` from frame f1 on, ramped in
    (the centre's shift and the rotation angle about the centre in
    proportion) over the carry f0..f1; the keypoints of the object follow."""
    from scipy.spatial.transform import Rotation

    rotvec = Rotation.from_matrix(C[:3, :3]).as_rotvec()
    T = tracks.X_C0C.shape[1]
    sel = index == k
    p0 = tracks.p_C[0, sel]  # p_C(t) = X(t) p_C(0)
    c = tracks.p_C[f1, sel].mean(axis=0)
    shift = C[:3, :3] @ c + C[:3, 3] - c
    for t in range(f0 + 1, T):
        s = min(1.0, (t - f0) / max(1, f1 - f0))
        Cs = np.eye(4)
        Cs[:3, :3] = Rotation.from_rotvec(s * rotvec).as_matrix()
        Cs[:3, 3] = c + s * shift - Cs[:3, :3] @ c
        tracks.X_C0C[k, t] = Cs @ tracks.X_C0C[k, t]
        X = tracks.X_C0C[k, t]
        tracks.p_C[t, sel] = p0 @ X[:3, :3].T + X[:3, 3]
        tracks.uv[t, sel] = project(tracks.p_C[t, sel], K)


def _moving_near(positions, index, order, f, keyframes, l, threshold) -> set[int]:
    """Objects that move in a segment touching keyframe ``l``."""
    out = set()
    lo = keyframes[l - 1] if l > 0 else keyframes[l]
    hi = keyframes[l + 1] if l + 1 < len(keyframes) else keyframes[l]
    for k in order:
        sel = index == k
        for a, b in ((lo, f), (f, hi)):
            if b > a and np.linalg.norm(positions[b, sel] - positions[a, sel], axis=1).mean() > 0.5 * threshold:
                out.add(k)
    return out


def _grasp_node(rgb, depth, K, plane, masks, order, ids, tracks, index, f, use_depth, X_WC,
                config, landmarks, moving_near, rgb0, cloud_at) -> GraspNode:
    """The grasp node of one keyframe, from the frame itself (``landmarks``:
    the hand landmarks found in it, or None): the hand point nearest to an
    object it touches; closed if that object moves with it."""
    if use_depth and landmarks is not None:
        node = _landmark_grasp_node_3d(landmarks, depth, K, X_WC, order, ids,
                                       lambda k: cloud_at(k, f), moving_near,
                                       config.hand_contact_distance)
        if node is not None:
            return node
    if use_depth:
        hand = observe_hand(rgb, depth, K, plane, list(masks.values()))
        if len(hand.points_C) == 0:
            return GraspNode(None, False, None, None)
        best = (None, float("inf"), None)
        for k in order:
            p, d = contact_point(hand.points_C, cloud_at(k, f))
            if d < best[1]:
                best = (k, d, p)
        k, d, p = best
        p_W = X_WC[:3, :3] @ p + X_WC[:3, 3]
        uv = project(p[None], K)[0]
        closed = d < config.hand_contact_distance and k in moving_near
        return GraspNode(p_W, bool(closed), ids[k] if closed else None, uv)
    if landmarks is not None:
        return _landmark_grasp_node(landmarks, masks, order, ids, moving_near,
                                    config.hand_contact_pixels)
    # RGB-only: skin that has changed since the first frame, outside the objects.
    changed = np.linalg.norm(rgb.astype(float) - rgb0.astype(float), axis=2) > 30
    hand = skin_mask(rgb) & changed
    for m in masks.values():
        hand &= ~m
    if hand.sum() < 100:
        return GraspNode(None, False, None, None)
    vv, uu = np.nonzero(hand)
    best = (None, float("inf"), None)
    for k in order:
        ov, ou = np.nonzero(masks[k])
        if len(ou) == 0:
            continue
        from scipy.spatial import cKDTree

        d, i = cKDTree(np.stack([ou, ov], 1)).query(np.stack([uu, vv], 1), k=1)
        j = int(np.argmin(d))
        if d[j] < best[1]:
            best = (k, float(d[j]), np.array([uu[j], vv[j]], float))
    k, d, uv = best
    closed = k is not None and d < 6 and k in moving_near
    return GraspNode(None, bool(closed), ids[k] if closed else None, uv)


def _hand_landmarks(rgb: np.ndarray, detector_name: str):
    """The likeliest hand's landmarks in one frame (a detector of
    ``detector_name`` made for the frame alone), or None: no detector, or
    no hand found."""
    from orion_drake.perception.hand_landmarks import make_hand_detector

    detector = make_hand_detector(detector_name, static=True)
    if detector is None:
        return None
    try:
        hands = detector.detect(rgb)
    finally:
        detector.close()
    return hands[0] if hands else None


def _landmark_grasp_node(landmarks, masks, order, ids, moving_near,
                         contact_pixels: float) -> GraspNode:
    """RGB-only grasp node from hand landmarks: the contact point between
    thumb and index tips (px); closed on the object whose mask it touches
    (within ``contact_pixels``) if that object moves with the hand."""
    from scipy.spatial import cKDTree

    uv = landmarks.contact_uv()
    best = (None, float("inf"))
    for k in order:
        ov, ou = np.nonzero(masks[k])
        if len(ou) == 0:
            continue
        d, _ = cKDTree(np.stack([ou, ov], 1)).query(uv, k=1)
        if d < best[1]:
            best = (k, float(d))
    k, d = best
    closed = k is not None and d < contact_pixels and k in moving_near
    return GraspNode(None, bool(closed), ids[k] if closed else None, uv)


def _landmark_grasp_node_3d(landmarks, depth, K, X_WC, order, ids, cloud_at, moving_near,
                            contact_distance: float, window: int = 3) -> GraspNode | None:
    """RGB-D grasp node from hand landmarks: the contact pixel between thumb
    and index tips lifted by the median valid depth within ``window`` px of
    it (camera frame, then the table frame W); closed on the object whose
    surface (``cloud_at(k)``: camera frame, m) lies within
    ``contact_distance`` m of that point, if it moves with the hand. None
    when the depth shows nothing there."""
    uv = landmarks.contact_uv()
    H, W = depth.shape[:2]
    u, v = int(round(uv[0])), int(round(uv[1]))
    if not (0 <= u < W and 0 <= v < H):
        return None
    patch = depth[max(v - window, 0):v + window + 1, max(u - window, 0):u + window + 1]
    z = patch[patch > 0]
    if len(z) == 0:
        return None
    p_C = backproject(np.array([uv[0]]), np.array([uv[1]]), np.array([np.median(z)]), K)[0]
    distances = {k: contact_point(p_C[None], cloud_at(k))[1] for k in order}
    k = min(distances, key=distances.get) if distances else None
    d = distances[k] if k is not None else float("inf")
    k = k if np.isfinite(d) else None
    closed = k is not None and d < contact_distance and k in moving_near
    p_W = X_WC[:3, :3] @ p_C + X_WC[:3, 3]
    return GraspNode(p_W, bool(closed), ids[k] if closed else None, uv)


class _RgbOnly:
    """A view of a demo without its depth (the tracking-only mode)."""

    def __init__(self, demo: Demo):
        self._demo = demo
        self.num_frames = demo.num_frames
        self.has_depth = False
