"""Plan generation (ORION Algorithm 1): one demonstration video -> a
manipulation plan, a sequence of Open-world Object Graphs.

Stages (each a module with its own interface):
  1. objects     table plane and object proposals in the first frame
                 (``perception.objects``; boxes for RGB-only videos)
  2. tracking    keypoints per object through the video, with visibility
                 (``perception.tracking``), back-projected to 3D with depth
  3. keyframes   KernelCPD on keypoint velocity statistics (``planning.keyframes``)
  4. OOGs        object nodes, grasp node, point nodes and contact edges per
                 keyframe, in the table frame W; per step the target and the
                 reference
Task-relevant objects are those that move and those they touch at a keyframe;
of them the plan keeps the steps' targets and references. The others
(distractors, fragments) are left out of the plan.
"""

from __future__ import annotations

import dataclasses as dc
import re
import time

import cv2
import numpy as np

from orion_drake.errors import OrionError
from orion_drake.geometry import (
    CONTACT_DISTANCE,
    REST_GAP,
    depth_to_points,
    gap_above,
    icp_point_to_point,
    project,
    rests_on,
    rotation_angle,
)
from orion_drake.oog import GraspNode, ManipulationPlan, ObjectNode, Oog, PointNode, Step
from orion_drake.perception.hands import ObjectColours, contact_point, observe_hand, skin_mask
from orion_drake.perception.objects import (
    BoxProposer,
    FirstFrame,
    ObjectMask,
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
from orion_drake.video import Demo, open_demo


@dc.dataclass
class PlanConfig:
    keypoints_per_object: int = 40
    """Keypoints sampled in each object's first-frame mask (as the authors' code)."""
    tracker: str = "lk"
    """``lk`` (Lucas-Kanade, default) or ``dense`` (Farneback: the
    Dense-Correspondence baseline)."""
    objects: str = "default"
    """Object back-end: ``default`` (geometric, label-free) or ``oracle``
    (names proposals from gt.json: an ablation only)."""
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
    relocalise: bool = True
    """Correct where a carried object came to rest once it is seen again."""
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
    use_depth: bool = True
    """False: the tracking-only mode (keypoints in the image) even with depth."""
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


def build_plan(demo_or_path, config: PlanConfig | None = None) -> tuple[ManipulationPlan, PlanArtifacts]:
    """Extracts the manipulation plan of one demonstration video."""
    config = config or PlanConfig()
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    demo = demo_or_path if isinstance(demo_or_path, Demo) else open_demo(demo_or_path)
    if demo.num_frames < MIN_FRAMES:
        raise OrionError(f"{demo.path}: the video has {demo.num_frames} frame(s); plan "
                         f"extraction needs at least {MIN_FRAMES} to find keyframes")
    if config.tracker not in TRACKERS:
        raise OrionError(f"unknown tracker '{config.tracker}' (known: {', '.join(TRACKERS)})")
    K = demo.camera.K
    use_depth = demo.has_depth and config.use_depth
    notes: list[str] = []
    if demo.has_depth and not config.use_depth:
        notes.append("tracking-only mode: depth ignored")

    # 1. Objects in the first frame.
    rgb0 = demo.rgb(0)
    depth0 = demo.depth(0) if use_depth else None
    try:
        plane = estimate_table_plane(depth0, K, seed=config.seed) if use_depth else None
        frame0 = FirstFrame(rgb0, depth0, K, plane, config.seed)
        if config.boxes:
            proposals = BoxProposer(config.boxes).propose(frame0)
        elif not use_depth:
            raise OrionError("an RGB-only video needs first-frame object boxes (--boxes)")
        else:
            proposals = get_proposer("default").propose(frame0)
            if config.objects == "oracle":
                proposals = _oracle_masks(demo, proposals, depth0, K)
            elif config.objects != "default":
                proposals = get_proposer(config.objects).propose(frame0)
    except OrionError as e:
        message = str(e)
        raise OrionError(message if message.startswith(str(demo.path)) else f"{demo.path}: {message}") from None
    if not proposals:
        raise OrionError(f"{demo.path}: no objects found on the table in the first frame")
    masks0 = [p.mask for p in proposals]
    timings["objects"] = time.perf_counter() - t0

    # 2. Keypoints, tracked.
    t1 = time.perf_counter()
    rng = np.random.default_rng(config.seed)
    uv0, index = [], []
    for k, mask in enumerate(masks0):
        pts = sample_keypoints(mask, rgb0, config.keypoints_per_object, rng)
        if len(pts) == 0:
            raise OrionError(f"{demo.path}: object {k} has an empty first-frame mask")
        uv0.append(pts)
        index += [k] * len(pts)
    uv0 = np.concatenate(uv0)
    index = np.array(index)
    if use_depth:
        z0 = np.array([depth0[int(round(v)), int(round(u))] for u, v in uv0])
        for k in range(len(masks0)):
            sel = index == k
            missing = sel & (z0 <= 0)
            if missing.sum() > 0.5 * sel.sum():
                notes.append(f"object {k}: depth missing under {int(missing.sum())} of "
                             f"{int(sel.sum())} keypoints in frame 0; filled from nearby readings")

    decode = {"t": 0.0}
    # Colours of likely hand pixels, from frames the tracker decodes anyway
    # (for re-localisation's ObjectColours).
    hand_samples = set(np.linspace(0, demo.num_frames - 1, HAND_COLOUR_SAMPLES).astype(int).tolist())
    hand_colours = []

    def frames():
        it = demo.frames()
        while True:
            ts = time.perf_counter()
            try:
                item = next(it)
            except StopIteration:
                return
            decode["t"] += time.perf_counter() - ts
            i, rgb, depth = item
            if use_depth and i in hand_samples and config.relocalise and \
                    config.object_colours_not_hand:
                hand_colours.append(_likely_hand_colours(rgb, depth, depth0, K, plane))
            yield item

    hand_fn = None
    # Each object's first-frame surface (camera frame) and its pixels.
    points0 = [depth_to_points(depth0, K, m) for m in masks0] if use_depth else []
    if use_depth:
        # The hand: skin above the table that is not one of the objects where
        # it stood at first (skin-coloured objects - wood, cork - are not
        # hands; a hand in front of an object is nearer than the object was).
        still = np.zeros(depth0.shape, bool)
        for m in masks0:
            still |= cv2.dilate(m.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0

        # Re-localisation asks whether the hand has left an object set down;
        # there skin of an object's own colour (an orange part in shade
        # passes the skin test) is the object, unless the hand has that
        # colour too (``own_colours``, made once tracking has seen the hand).
        # Tracking keeps the plain test: it has been tuned to it, and
        # measured worse with this one.
        own_colours = None

        def hand_fn(rgb, depth, own_colours_excluded=False):
            exclude = [still & (np.abs(depth - depth0) < 0.015)]
            if own_colours_excluded and own_colours is not None:
                exclude.append(own_colours.mask(rgb))
            return observe_hand(rgb, depth, K, plane, exclude, stride=3).points_C

    tracker = TRACKERS[config.tracker]()
    if use_depth:
        surfaces = [_voxel(pts, pts, 0.006)[0] for pts, _ in points0]
        tracks = tracker.track(demo, uv0, index, K, progress=config.progress, frames=frames(),
                               hand_points=hand_fn, up_C=plane.X_CW.rotation().col(2),
                               object_clouds=surfaces)
    else:
        demo_rgb_only = _RgbOnly(demo)
        tracks = tracker.track(demo_rgb_only, uv0, index, K, progress=config.progress,
                               frames=((i, rgb, None) for i, rgb, _ in frames()))
    timings["decode"] = decode["t"]
    timings["tracking"] = time.perf_counter() - t1 - decode["t"]

    # Objects leaving the view.
    T = demo.num_frames
    H, W = rgb0.shape[:2]
    for k in range(len(masks0)):
        sel = index == k
        u, v = tracks.uv[:, sel, 0], tracks.uv[:, sel, 1]
        outside = ((u < 0) | (u > W - 1) | (v < 0) | (v > H - 1)).mean(axis=1)
        if outside.max() > 0.5:
            notes.append(f"object {k} leaves the view (frames {int(np.argmax(outside > 0.5))}-"
                         f"{int(T - 1 - np.argmax(outside[::-1] > 0.5))}); its keypoints there "
                         "are predicted, not seen")

    # 3. Keyframes.
    t2 = time.perf_counter()
    positions = tracks.p_C if use_depth else tracks.uv.astype(float)
    signal = velocity_signal(positions, index, demo.fps)
    displacement = np.stack([np.linalg.norm(positions[:, index == k] - positions[0, index == k],
                                            axis=2).mean(axis=1)
                             for k in range(len(masks0))], axis=1)  # (T, n)
    threshold = config.moving_distance if use_depth else config.moving_pixels
    moving = [k for k in range(len(masks0)) if displacement[:, k].max() > threshold]
    if not moving:
        raise OrionError(f"{demo.path}: nothing moves in the video (no object travels more than "
                         f"{threshold:g} {'m' if use_depth else 'px'}); no plan to extract")
    changepoints = detect_keyframes(signal, config.penalty, config.min_size)
    keyframes = motion_keyframes(signal, changepoints)
    penalty = config.penalty
    while not keyframes and penalty > config.penalty / 16:
        # Something moves but the default penalty finds no change point (a
        # short or slow motion): look again with a smaller penalty.
        penalty /= 2
        keyframes = motion_keyframes(signal, detect_keyframes(signal, penalty, config.min_size))
        if keyframes:
            notes.append(f"keyframes found with the KernelCPD penalty lowered to {penalty:g}")
    if not keyframes:
        raise OrionError(f"{demo.path}: no keyframes found (the motion shows no change point)")
    timings["keyframes"] = time.perf_counter() - t2

    # 4. OOGs.
    t3 = time.perf_counter()
    X_WC = np.linalg.inv(plane.X_CW.GetAsMatrix4()) if use_depth else np.eye(4)
    clouds0_C = []
    if use_depth:
        for k in range(len(masks0)):
            pts, vu = points0[k]
            clouds0_C.append((pts, rgb0[vu[:, 0], vu[:, 1]] / 255.0))
    clouds0 = []
    for k in range(len(masks0)):
        if use_depth:
            pts, vu = points0[k]
            clouds0.append(_voxel(pts, rgb0[vu[:, 0], vu[:, 1]] / 255.0))
        else:
            clouds0.append((np.zeros((0, 3)), np.zeros((0, 3))))

    if use_depth and config.relocalise:
        if config.object_colours_not_hand:
            colours = np.concatenate(hand_colours) if hand_colours else np.zeros((0, 3), np.uint8)
            own_colours = ObjectColours.from_frame(rgb0, masks0, colours)
        # An object carried hidden in the hand is tracked by the hand's motion,
        # which lags; once the hand has let go and left, the object is seen
        # again: its pose where it came to rest is corrected by fitting its
        # first-frame surface to that view (ramped in over the carry).
        for k in moving:
            for l in range(1, len(keyframes)):
                f0, f1 = keyframes[l - 1], keyframes[l]
                if np.linalg.norm(tracks.X_C0C[k, f1][:3, 3] - tracks.X_C0C[k, f0][:3, 3]) < threshold:
                    continue
                f_end = keyframes[l + 1] if l + 1 < len(keyframes) else T - 1
                # Whether the hand has left: skin of the object's own
                # colour where it now stands is the object.
                C = _relocalise(demo, k, f1, f_end, clouds0_C[k], tracks, K,
                                lambda rgb, depth: hand_fn(rgb, depth, True), plane)
                if C is None:
                    continue
                c = tracks.p_C[f1, index == k].mean(axis=0)
                shift = np.linalg.norm(C[:3, :3] @ c + C[:3, 3] - c)
                notes.append(f"object {k}: pose at frame {f1} corrected by "
                             f"{shift * 100:.1f} cm when seen again")
                _apply_correction(tracks, k, index, K, f0, f1, C)

    def cloud_at(k: int, frame: int) -> np.ndarray:
        X = tracks.X_C0C[k, frame]
        return (X[:3, :3] @ clouds0[k][0].T).T + X[:3, 3]

    def mask_at(k: int, frame: int) -> np.ndarray:
        """The object's pixels at ``frame``: its first-frame mask moved with it."""
        if use_depth:
            uv = project(cloud_at(k, frame), K)
            m = np.zeros((H, W), np.uint8)
            ok = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
            m[uv[ok, 1].astype(int), uv[ok, 0].astype(int)] = 1
            return cv2.dilate(m, np.ones((5, 5), np.uint8)) > 0
        sel = index == k
        A, _ = cv2.estimateAffinePartial2D(tracks.uv[0, sel], tracks.uv[frame, sel])
        if A is None:
            return masks0[k]
        return cv2.warpAffine(masks0[k].astype(np.uint8), A, (W, H)) > 0

    def contacts_at(frame: int, objs: list[int]) -> set[tuple[int, int]]:
        out = set()
        for i, a in enumerate(objs):
            for b in objs[i + 1:]:
                if use_depth:
                    A, B = cloud_at(a, frame), cloud_at(b, frame)
                    touching = _min_distance(A, B) < config.contact_distance or \
                        rests_on(A, B, config.rest_gap, X_WC) or rests_on(B, A, config.rest_gap, X_WC)
                else:
                    grow = cv2.dilate(mask_at(a, frame).astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
                    touching = bool((grow & mask_at(b, frame)).any())
                if touching:
                    out.add((min(a, b), max(a, b)))
        return out

    all_objs = list(range(len(masks0)))
    contacts = {f: contacts_at(f, all_objs) for f in keyframes}
    relevant = list(moving)
    for f in keyframes:
        for a, b in contacts[f]:
            for x, y in ((a, b), (b, a)):
                if x in moving and y not in relevant:
                    relevant.append(y)

    # Steps between consecutive keyframes in which something moves.
    raw_steps = []
    for l in range(len(keyframes) - 1):
        f0, f1 = keyframes[l], keyframes[l + 1]
        travel = {k: float(np.linalg.norm(positions[f1, index == k] - positions[f0, index == k],
                                          axis=1).mean()) for k in relevant}
        target = max(travel, key=travel.get)
        if travel[target] < 0.5 * threshold:
            continue
        before = {b for pair in contacts[f0] if target in pair for b in pair if b != target}
        after = {b for pair in contacts[f1] if target in pair for b in pair if b != target}
        changed = sorted(after - before) or sorted(before - after)
        reference = changed[0] if changed else None
        if reference is None and use_depth:
            # No contact made or broken (pouring, or a target let go above its
            # support): the object it ends over, if any.
            gaps = {b: gap_above(cloud_at(target, f1), cloud_at(b, f1), X_WC)
                    for b in all_objs if b != target}
            gaps = {b: g for b, g in gaps.items() if g is not None and g < config.max_over_gap}
            reference = min(gaps, key=gaps.get) if gaps else None
        raw_steps.append((l, target, reference))
    if not raw_steps:
        raise OrionError(f"{demo.path}: no object moves between keyframes {keyframes}")

    # Ids in plan order: targets and references as they first appear.
    order: list[int] = []
    for _, target, reference in raw_steps:
        for k in (target, reference):
            if k is not None and k not in order:
                order.append(k)
    # Other objects that touched a moving one at a keyframe (a fragment of
    # the table, a neighbour brushed against) take no part in any step: the
    # OOGs keep the steps' objects only.
    ids = {k: f"o{i}" for i, k in enumerate(order)}
    mean_colours = {k: (clouds0[k][1].mean(axis=0) if len(clouds0[k][1])
                        else rgb0[masks0[k]].mean(axis=0) / 255.0) for k in order}
    meta = demo.meta or {}
    descriptions = _assign_descriptions(list(meta.get("objects", [])), mean_colours, order,
                                        str(meta.get("description", "")),
                                        [(t, r) for _, t, r in raw_steps])
    for k in order:  # Names given with first-frame boxes win.
        if proposals[k].name:
            descriptions[k] = proposals[k].name

    oogs = []
    for l, f in enumerate(keyframes):
        f_next = keyframes[l + 1] if l + 1 < len(keyframes) else f
        rgb, depth = demo.rgb(f), (demo.depth(f) if use_depth else None)
        masks_f = {k: mask_at(k, f) for k in order}
        nodes, points = [], []
        for k in order:
            desc = descriptions.get(k)
            if use_depth:
                pts_W = (X_WC[:3, :3] @ cloud_at(k, f).T).T + X_WC[:3, 3]
                uv_pix = None
            else:
                pts_W = np.zeros((0, 3))
                vv, uu = np.nonzero(masks_f[k])
                uv_pix = np.stack([uu, vv], axis=1)[::4].astype(np.float32)
            nodes.append(ObjectNode(ids[k], pts_W, clouds0[k][1] if use_depth else np.zeros((0, 3)),
                                    None if desc is None else desc.split()[-1].lower(),
                                    desc, uv_pix))
            sel = index == k
            span = slice(f, f_next + 1)
            if use_depth:
                traj = tracks.p_C[span][:, sel]
                traj_W = traj @ X_WC[:3, :3].T + X_WC[:3, 3]
            else:
                traj_W = np.full((f_next + 1 - f, int(sel.sum()), 3), np.nan)
            points.append(PointNode(ids[k], traj_W[0], traj_W, tracks.visible[span][:, sel],
                                    tracks.uv[span][:, sel]))
        # The hand: its contact point and whether it holds an object.
        grasp = _grasp_node(rgb, depth, K, plane, masks_f, order, ids, tracks, index, f,
                            use_depth, X_WC, config, moving_near=_moving_near(
                                displacement, positions, index, order, f, keyframes, l, threshold),
                            rgb0=rgb0, cloud_at=cloud_at)
        hand_contacts = [grasp.object_id] if grasp.closed and grasp.object_id else []
        oogs.append(Oog(f, nodes, grasp, points,
                        sorted((ids[a], ids[b]) if ids[a] < ids[b] else (ids[b], ids[a])
                               for a, b in contacts[f] if a in ids and b in ids),
                        hand_contacts))

    steps = []
    for l, target, reference in raw_steps:
        grip = "closed" if (oogs[l].grasp.closed and oogs[l].grasp.object_id == ids[target]) or \
            (oogs[l + 1].grasp.closed and oogs[l + 1].grasp.object_id == ids[target]) else "open"
        steps.append(Step(ids[target], None if reference is None else ids[reference],
                          keyframes[l], keyframes[l + 1], grip))
    if use_depth and steps:
        # Does the video end with the last target still in the hand (pouring)?
        # Only a held object ends in the air: off the table and on nothing.
        # Tilted far (a box pouring over a bowl), it rests on nothing: only
        # touching counts, not being within the rests-on gap of a rim.
        k_last = raw_steps[-1][1]
        end = cloud_at(k_last, T - 1)
        end_W = end @ X_WC[:3, :3].T + X_WC[:3, 3]
        tilted = _tilt_deg(tracks.X_C0C[k_last, T - 1], X_WC) > config.max_rest_tilt_deg
        if tilted:
            supported = any(_min_distance(end, cloud_at(k, T - 1)) < config.contact_distance
                            for k in all_objs if k != k_last)
        else:
            supported = any(k_last in pair for pair in contacts_at(T - 1, all_objs))
        in_air = len(end_W) > 0 and float(np.percentile(end_W[:, 2], 5)) > config.rest_gap
        steps[-1] = dc.replace(steps[-1], release=not (in_air and not supported))
    object_p_C = {ids[k]: (clouds0[k][0].mean(axis=0).tolist() if use_depth else None) for k in order}
    plan = ManipulationPlan(oogs, steps, T, demo.fps, X_WC, K, use_depth, object_p_C,
                            str(demo.path), notes)
    timings["oogs"] = time.perf_counter() - t3
    artifacts = PlanArtifacts(demo, tracks, masks0, signal, order, timings)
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
        uv = project(model, K)
        u0, v0 = np.clip(uv.min(axis=0) - 90, 0, [W - 1, H - 1]).astype(int)
        u1, v1 = np.clip(uv.max(axis=0) + 90, 0, [W - 1, H - 1]).astype(int)
        mask = np.zeros((H, W), bool)
        mask[v0:v1 + 1, u0:u1 + 1] = True
        scene, vu = depth_to_points(depth, K, mask, stride=2)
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


def _moving_near(displacement, positions, index, order, f, keyframes, l, threshold) -> set[int]:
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
                config, moving_near, rgb0, cloud_at) -> GraspNode:
    """The grasp node of one keyframe, from the frame itself: the hand point
    nearest to an object it touches; closed if that object moves with it."""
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


class _RgbOnly:
    """A view of a demo without its depth (the tracking-only mode)."""

    def __init__(self, demo: Demo):
        self._demo = demo
        self.num_frames = demo.num_frames
        self.has_depth = False
