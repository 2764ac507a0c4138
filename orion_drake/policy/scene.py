"""The robot's view of the scene as an Open-world Object Graph (the policy's
perception front-end, as plain functions; ``systems.perception`` wraps them).

From one RGB-D image of the robot camera (calibrated: ``X_WC`` known, the table
top is the world plane z = 0):

1. self-filter: pixels on the robot's own links (from its joint state) are
   dropped, as a real robot masks itself out of its depth image;
2. object proposals with the same label-free back-end as plan generation
   (``perception.objects.GeometricProposer``), or, as the ``oracle`` ablation,
   from the simulator's label image;
3. correspondence of the plan's objects with the observed ones by geometry and
   appearance (height, footprint, chromaticity): what the paper asks a VLM to
   do, robust to a novel instance of the same kind (another colour or size);
   where several observed objects contest a plan object (a distractor of the
   demo object's colour, a novel instance of another), the registration of
   the demo cloud onto each decides;
4. the observed OOG: object nodes in W, object-object contact edges (the same
   tests as plan generation: 1 cm apart, or one resting on the other).
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable

import numpy as np
from pydrake.math import RigidTransform
from scipy.ndimage import minimum_filter
from scipy.optimize import linear_sum_assignment
from scipy.spatial import Delaunay, QhullError, cKDTree

from orion_drake.geometry import CONTACT_DISTANCE, REST_GAP, depth_to_points, gap_above, rests_on
from orion_drake.oog import GraspNode, ManipulationPlan, ObjectNode, Oog
from orion_drake.perception.objects import (
    FirstFrame,
    GeometricProposer,
    TablePlane,
    chromaticity,
)
from orion_drake.policy.config import (
    CorrespondenceConfig,
    GraspConfig,
    PerceptionConfig,
    RegistrationConfig,
)
from orion_drake.policy.grasping import GraspError, plan_grasp
from orion_drake.policy.placement import footprint_centre, support_height
from orion_drake.policy.registration import (
    RegistrationError,
    handle_point,
    is_round,
    is_unround,
    peak_point,
    register,
)

_PERCEPTION = PerceptionConfig()
_CORRESPONDENCE = CorrespondenceConfig()


@dc.dataclass
class ObservedObject:
    """One object the robot camera sees."""

    points_W: np.ndarray
    """(N, 3) visible surface in the world frame, m (voxelised to 4 mm)."""
    colors: np.ndarray
    """(N, 3) RGB in [0, 1]."""
    mask: np.ndarray
    """(H, W) bool pixels."""
    name: str | None = None
    """Set by the oracle back-end only (the simulator's body name)."""


@dc.dataclass
class SceneObservation:
    """What the policy's perception hands on: the observed OOG (object ids are
    the plan's ids), the observed objects, and the correspondence."""

    oog: Oog
    objects: list[ObservedObject]
    correspondence: dict[str, int]
    """Plan object id -> index into ``objects``."""
    unmatched: list[str]
    """Plan object ids with no observed counterpart (missed tracking)."""
    costs: dict[str, float] = dc.field(default_factory=dict)
    """Correspondence cost of each matched plan object (0 = identical)."""
    timings_s: dict[str, float] = dc.field(default_factory=dict)
    depth: np.ndarray | None = None
    """The depth image (m) the scene was seen in, with ``K`` and ``X_WC``."""
    K: np.ndarray | None = None
    X_WC: RigidTransform | None = None
    measured: dict = dc.field(default_factory=dict)
    """What perception made of the measured depth (``policy.measured_view``)."""
    _eroded: dict[int, np.ndarray] = dc.field(default_factory=dict, init=False, repr=False,
                                              compare=False)
    """``depth`` min-filtered, per filter half-size (``seen_free``)."""

    def seen_free(self, points_W: np.ndarray, margin: float = 0.005,
                  erode_px: int = 0) -> np.ndarray:
        """(N,) whether the camera sees each point as free space: its pixel's
        depth lies beyond it (outside the image or without depth: not seen).
        ``erode_px``: the depth must lie beyond it over the pixel's
        (2 erode_px + 1)² neighbourhood, so that a point just off an object's
        silhouette does not count as free."""
        if self.depth is None:
            return np.ones(len(points_W), bool)
        depth = self._eroded_depth(erode_px)
        p_C = self.X_WC.inverse().multiply(np.asarray(points_W, float).T).T
        H, W = depth.shape
        z = p_C[:, 2]
        u = np.round(self.K[0, 0] * p_C[:, 0] / np.maximum(z, 1e-6) + self.K[0, 2]).astype(int)
        v = np.round(self.K[1, 1] * p_C[:, 1] / np.maximum(z, 1e-6) + self.K[1, 2]).astype(int)
        inside = (z > 0) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
        out = np.zeros(len(points_W), bool)
        d = depth[v[inside], u[inside]]
        out[inside] = (d > 0) & (d > z[inside] + margin)
        return out

    def _eroded_depth(self, erode_px: int) -> np.ndarray:
        """The depth image, unmeasured pixels at 0, min-filtered over
        (2 erode_px + 1)² pixels (cached per size)."""
        if erode_px not in self._eroded:
            d = np.where(np.isfinite(self.depth) & (self.depth > 0), self.depth, 0.0)
            if erode_px > 0:
                d = minimum_filter(d, size=2 * erode_px + 1, mode="nearest")
            self._eroded[erode_px] = d
        return self._eroded[erode_px]

    def cloud(self, object_id: str) -> np.ndarray:
        return self.objects[self.correspondence[object_id]].points_W

    @staticmethod
    def empty() -> SceneObservation:
        """An observation of nothing (the model value of a port)."""
        return SceneObservation(Oog(frame=-1, objects=[], grasp=GraspNode(None, False), points=[],
                                    object_contacts=[], hand_contacts=[]), [], {}, [])


def robot_pixels(depth: np.ndarray, K: np.ndarray, X_WC: RigidTransform,
                 link_points_W: np.ndarray, radius: float = 0.085,
                 base_radius: float = 0.13) -> np.ndarray:
    """(H, W) bool: pixels whose point lies within ``radius`` (m) of the robot's
    link chain (``link_points_W``: (L, 3) joint origins from base to tool, in
    order) or within ``base_radius`` of the base axis."""
    p_C, vu = depth_to_points(depth, K)
    p_W = X_WC.multiply(p_C.T).T
    # Only what stands above the table can be the robot (or hide an object).
    above = p_W[:, 2] > 0.002
    p_W, vu = p_W[above], vu[above]
    near = np.hypot(p_W[:, 0] - link_points_W[0, 0], p_W[:, 1] - link_points_W[0, 1]) < base_radius
    for a, b in zip(link_points_W[:-1], link_points_W[1:]):
        ab = b - a
        s = np.clip(((p_W - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        near |= np.einsum("ij,ij->i", d := p_W - (a + s[:, None] * ab), d) < radius * radius
    mask = np.zeros(depth.shape, bool)
    mask[vu[near, 0], vu[near, 1]] = True
    return mask


def _voxel(points: np.ndarray, colors: np.ndarray, size: float):
    keys = np.floor(points / size).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    first.sort()
    return points[first], colors[first]


def _objects_from_masks(masks, rgb, depth, K, X_WC, names=None,
                        config: PerceptionConfig = _PERCEPTION) -> list[ObservedObject]:
    out = []
    for k, mask in enumerate(masks):
        p_C, vu = depth_to_points(depth, K, mask)
        if len(p_C) < config.min_object_pixels:
            continue
        p_W = X_WC.multiply(p_C.T).T
        pts, cols = _voxel(p_W, rgb[vu[:, 0], vu[:, 1]] / 255.0, config.voxel)
        out.append(ObservedObject(pts, cols, mask, None if names is None else names[k]))
    return out


def propose_objects(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, X_WC: RigidTransform,
                    exclude: np.ndarray | None = None, seed: int = 0,
                    config: PerceptionConfig = _PERCEPTION,
                    min_height: float | None = None) -> list[ObservedObject]:
    """Label-free object proposals on the table (world plane z = 0):
    what stands ``min_height`` (m; default ``config.min_object_height``) over it."""
    depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    if exclude is not None:
        depth = np.where(exclude, 0.0, depth).astype(np.float32)
    plane = TablePlane(X_WC.inverse(), 1.0)
    # An object cut by the image border is still there (the robot is masked out).
    proposer = GeometricProposer(
        min_height=config.min_object_height if min_height is None else min_height,
        keep_border_cut=True)
    masks = [m.mask for m in proposer.propose(FirstFrame(rgb, depth, K, plane, seed))]
    return attach_fragments(_objects_from_masks(masks, rgb, depth, K, X_WC, config=config), config)


def attach_fragments(objects: list[ObservedObject],
                     config: PerceptionConfig = _PERCEPTION) -> list[ObservedObject]:
    """The objects with each fragment joined to the object it is part of.
    Nothing floats: a cluster that does not reach the table (its lowest
    points ``config.fragment_lift`` above it) and touches nothing is part of
    a nearby larger cluster (within ``fragment_distance``, at least
    1 / ``fragment_fraction`` times its points) when it lies beside it (its
    centre outside that one's footprint) and not above its top: a mug's
    handle seen apart from the body, its joins hidden. What stands in a slot
    (inside the footprint) or is held above something (over its top) stays
    apart. Smallest fragments first; the order of the rest is kept."""
    objects = list(objects)
    for i in sorted(range(len(objects)), key=lambda k: len(objects[k].points_W)):
        part = objects[i]
        if part is None or np.percentile(part.points_W[:, 2], 2) < config.fragment_lift:
            continue
        host = _fragment_host(part, objects, config)
        if host is not None:
            whole = objects[host]
            objects[host] = ObservedObject(np.vstack([whole.points_W, part.points_W]),
                                           np.vstack([whole.colors, part.colors]),
                                           whole.mask | part.mask, whole.name)
            objects[i] = None
    return [o for o in objects if o is not None]


def _fragment_host(part: ObservedObject, objects: list[ObservedObject | None],
                   config: PerceptionConfig) -> int | None:
    """Index of the object ``part`` is a fragment of (``attach_fragments``), or None."""
    best, best_distance = None, config.fragment_distance
    centre = part.points_W[:, :2].mean(axis=0)
    top = np.percentile(part.points_W[:, 2], 98)
    for k, other in enumerate(objects):
        if other is None or other is part or \
                len(part.points_W) > config.fragment_fraction * len(other.points_W):
            continue
        distance = _min_distance(part.points_W, other.points_W)
        if distance > best_distance or \
                top > np.percentile(other.points_W[:, 2], 98) + config.fragment_top_margin:
            continue
        try:
            inside = Delaunay(other.points_W[:, :2]).find_simplex(centre) >= 0
        except QhullError:  # A degenerate footprint (collinear points) holds nothing.
            inside = False
        if not inside:
            best, best_distance = k, distance
    return best


def oracle_objects(rgb: np.ndarray, depth: np.ndarray, label: np.ndarray, K: np.ndarray,
                   X_WC: RigidTransform, label_names: dict[int, str],
                   config: PerceptionConfig = _PERCEPTION) -> list[ObservedObject]:
    """Objects from the simulator's label image (the ``oracle`` ablation):
    ``label_names`` maps render labels to the task objects' names."""
    depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    masks, names = [], []
    for value, name in sorted(label_names.items()):
        mask = label == value
        if mask.sum() >= config.min_object_pixels:
            masks.append(mask)
            names.append(name)
    return _objects_from_masks(masks, rgb, depth, K, X_WC, names, config)


@dc.dataclass
class ShapeDescriptor:
    """What identifies an object across scenes and instances."""

    height: float
    """90th percentile of z above the table, m (robust to a few stray points)."""
    width: float
    """Largest horizontal extent (5th-95th percentile), m."""
    chroma: np.ndarray
    """(2,) mean chromaticity (r, g) / (r + g + b): brightness-free colour."""


def describe(points_W: np.ndarray, colors: np.ndarray) -> ShapeDescriptor:
    z = points_W[:, 2]
    xy = points_W[:, :2] - points_W[:, :2].mean(axis=0)
    _, evecs = np.linalg.eigh(np.cov(xy.T) if len(xy) > 2 else np.eye(2))
    major = xy @ evecs[:, -1]
    width = float(np.percentile(major, 95) - np.percentile(major, 5))
    c = colors.mean(axis=0) + 1e-3
    return ShapeDescriptor(float(np.percentile(z, 90)), max(width, 0.005), c[:2] / c.sum())


def shape_cost(a: ShapeDescriptor, b: ShapeDescriptor) -> float:
    """0 for the same shape; about 1 per factor e in height, 0.5 per factor e in width."""
    return (abs(np.log(max(a.height, 0.003) / max(b.height, 0.003)))
            + 0.5 * abs(np.log(a.width / b.width)))


def colour_cost(a: ShapeDescriptor, b: ShapeDescriptor,
                config: CorrespondenceConfig = _CORRESPONDENCE) -> float:
    """Chromaticity distance, capped so that colour breaks ties between objects
    of the same shape but never vetoes a novel instance (another colour)."""
    return config.colour_weight * min(float(np.linalg.norm(a.chroma - b.chroma)), config.colour_cap)


FitScore = Callable[[ObjectNode, ObservedObject], float]
"""How well a plan object's demo cloud registers onto an observed one (1: fully)."""
Graspable = Callable[[ObservedObject], bool]
"""Whether a top-down grasp of the robot's gripper fits an observed object."""


def gripper_fits(config: GraspConfig, seed: int = 0) -> Graspable:
    """A ``Graspable``: whether ``policy.grasping.plan_grasp`` finds a grasp on
    the observed cloud alone (whether one exists does not depend on where the
    robot base is, which only ranks the closing directions)."""
    def graspable(obj: ObservedObject) -> bool:
        try:
            plan_grasp(obj.points_W, None, np.zeros(3), config=config, seed=seed)
        except GraspError:
            return False
        return True
    return graspable


def correspond(plan_objects: list[ObjectNode], observed: list[ObservedObject],
               use_names: bool = False,
               fit_score: FitScore | None = None,
               memory: dict[str, np.ndarray] | None = None,
               config: CorrespondenceConfig = _CORRESPONDENCE,
               graspable: Graspable | None = None,
               grasped: frozenset[str] = frozenset(),
               ) -> tuple[dict[str, int], dict[str, float]]:
    """Plan object id -> observed index, by a minimum-cost assignment (or by
    name, for the oracle back-end). The cost is the shape and colour
    descriptors'; with ``fit_score``, where several observed objects contest a
    plan object (a distractor as tall as the mug, a box of the demo box's
    colour), registration decides between them. ``memory``: plan object id ->
    where the policy last knew it to be (W, m): what the robot did not move
    stays where it was seen, what it moved went where it was put
    (``config.memory_weight``). ``graspable``: where observed objects contest
    a plan object the plan grasps (an id in ``grasped``), one that no grasp of
    the gripper fits costs ``config.ungraspable_cost`` more (a distractor of
    the mug's size but wider than the gripper's opening)."""
    if use_names:
        out = {}
        for node in plan_objects:
            for i, obj in enumerate(observed):
                # A body "peas_can" is the plan's "can" (its description's noun).
                if obj.name is not None and node.name is not None and \
                        node.name in (obj.name, obj.name.split("_")[-1]):
                    out[node.id] = i
        return out, {k: 0.0 for k in out}
    if not plan_objects or not observed:
        return {}, {}
    demo = [describe(o.points_W, o.colors) for o in plan_objects]
    seen = [describe(o.points_W, o.colors) for o in observed]
    shape = np.array([[shape_cost(d, s) for s in seen] for d in demo])
    cost = shape + np.array([[colour_cost(d, s, config) for s in seen] for d in demo])
    if memory:
        cost = cost + _memory_cost(plan_objects, observed, memory, config)
    # Impossible pairs cost more than any possible assignment.
    cost = np.where(shape <= config.max_shape_cost, cost, 1e3)
    if fit_score is not None or graspable is not None:
        cost = _decide_contests(cost, shape, plan_objects, observed, config,
                                fit_score, graspable, grasped)
    rows, cols = linear_sum_assignment(cost)
    out, costs = {}, {}
    for r, c in zip(rows, cols):
        if shape[r, c] <= config.max_shape_cost:
            out[plan_objects[r].id] = int(c)
            costs[plan_objects[r].id] = float(cost[r, c])
    return out, costs


def _memory_cost(plan_objects: list[ObjectNode], observed: list[ObservedObject],
                 memory: dict[str, np.ndarray], config: CorrespondenceConfig) -> np.ndarray:
    """(plan objects, observed) the memory term of the correspondence cost."""
    seen_xy = np.array([o.points_W[:, :2].mean(axis=0) for o in observed])
    out = np.zeros((len(plan_objects), len(observed)))
    for r, node in enumerate(plan_objects):
        if node.id in memory:
            d = np.linalg.norm(seen_xy - np.asarray(memory[node.id], float)[:2], axis=1)
            out[r] = config.memory_weight * np.minimum(d / config.memory_distance, 1.0)
    return out


def _decide_contests(cost: np.ndarray, shape: np.ndarray,
                     plan_objects: list[ObjectNode], observed: list[ObservedObject],
                     config: CorrespondenceConfig, fit_score: FitScore | None,
                     graspable: Graspable | None, grasped: frozenset[str]) -> np.ndarray:
    """The cost matrix with, for each plan object's contested pairs, the
    registration term (its full weight to the other possible pairs) and, for
    a grasped plan object, the cost of an observed object no grasp fits."""
    cost = cost.copy()
    for r, node in enumerate(plan_objects):
        possible = shape[r] <= config.max_shape_cost
        if possible.sum() < 2:
            continue
        contested = possible & (cost[r] <= cost[r, possible].min() + config.contest_margin)
        if contested.sum() < 2:
            continue
        for c in np.flatnonzero(possible):
            if fit_score is not None:
                fit = float(np.clip(fit_score(node, observed[c]), 0.0, 1.0)) if contested[c] else 0.0
                cost[r, c] += config.registration_weight * (1.0 - fit)
            if graspable is not None and node.id in grasped and contested[c] and \
                    config.ungraspable_cost > 0 and not graspable(observed[c]):
                cost[r, c] += config.ungraspable_cost
    return cost


def registration_fit(config: RegistrationConfig, seen_free=None,
                     cameras: tuple[np.ndarray, np.ndarray] | None = None) -> FitScore:
    """A ``FitScore``: the score of ``policy.registration.register`` (0 when
    nothing registers), with the robot camera's free space and both cameras'
    positions as the policy registers with them; ``config.peakless_charge``
    less when the demo cloud has a peak (``registration.peak_point``: a
    juice box's spout) and the observed one has none (a plain box of its
    size), ``config.handleless_charge`` less when the demo cloud has a handle
    (``registration.handle_point``: a mug's) and the observed one shows none
    (a cylinder of its size; a mug with its handle out of view pays it too),
    ``config.unround_charge`` less when the demo cloud is round
    (``registration.is_round``: a can) and the observed one is clearly not
    (``registration.is_unround``: a box of its size)."""
    def fit(node: ObjectNode, obj: ObservedObject) -> float:
        try:
            score = register(node.points_W, obj.points_W, config, seen_free, cameras).score
        except RegistrationError:
            return 0.0
        if config.peak and peak_point(node.points_W, config) is not None and \
                peak_point(obj.points_W, config) is None:
            score -= config.peakless_charge
        if config.handle and handle_point(node.points_W, config) is not None and \
                handle_point(obj.points_W, config) is None:
            score -= config.handleless_charge
        if config.round and is_round(node.points_W, config) and is_unround(obj.points_W, config):
            score -= config.unround_charge
        return score
    return fit


def _two_means(x: np.ndarray, iterations: int = 20) -> np.ndarray:
    """Labels (0/1) of a deterministic 2-means of the rows of x (initialised
    at the extremes of the first principal direction)."""
    centred = x - x.mean(axis=0)
    axis = np.linalg.svd(centred, full_matrices=False)[2][0]
    proj = centred @ axis
    centres = np.stack([x[np.argmin(proj)], x[np.argmax(proj)]])
    labels = np.zeros(len(x), int)
    for _ in range(iterations):
        d = np.linalg.norm(x[:, None] - centres[None], axis=2)
        labels = np.argmin(d, axis=1)
        if labels.min() == labels.max():
            break
        centres = np.stack([x[labels == k].mean(axis=0) for k in (0, 1)])
    return labels


def _colour_split(obj: ObservedObject, config: PerceptionConfig) -> list[np.ndarray] | None:
    """Two masks of the points by a 2-means of chromaticity (None: one colour,
    or parts no two objects could be: one a shell raised off the table and
    less than ``config.min_part_height`` tall, such as a can's lid or a box's
    top face in a colour of its own; or the two interleaved, such as a
    label's colours). The support's points standing over the other part
    are the other's (``_over_the_other``)."""
    chroma = chromaticity(obj.colors)
    labels = _two_means(chroma)
    parts = [labels == k for k in (0, 1)]
    if min(int(p.sum()) for p in parts) < config.min_split_points:
        return None
    separation = float(np.linalg.norm(chroma[parts[0]].mean(0) - chroma[parts[1]].mean(0)))
    if separation < config.min_chroma_separation:
        return None
    if any(_is_shell(obj.points_W[m, 2], config) for m in parts) or \
            _interleaved(obj.points_W[parts[0]], obj.points_W[parts[1]], config):
        return None
    return _over_the_other(obj.points_W, parts, config)


def _over_the_other(points: np.ndarray, parts: list[np.ndarray], config: PerceptionConfig
                    ) -> list[np.ndarray]:
    """A colour split's two masks with the lower part's points that stand
    more than ``config.support_overhang`` above its top, within
    ``config.support_overhang`` (horizontally) of the other part, given to
    the other: the white top and label of a can standing on a white plate
    are the can's, not the plate's. The lower part is the one of the lower
    90th height percentile; its top is the highest surface of its points
    away from the other part (``placement.support_height``); what is given
    over grows from the other part through the raised points next to it."""
    tops = [float(np.percentile(points[m, 2], 90)) for m in parts]
    low, high = (0, 1) if tops[0] <= tops[1] else (1, 0)
    lower = np.flatnonzero(parts[low])
    d, _ = cKDTree(points[parts[high], :2]).query(points[lower, :2], k=1)
    away = lower[d > config.support_overhang]
    if len(away) < config.min_split_points:
        return parts
    top = support_height(points[away, 2])
    raised = lower[points[lower, 2] > top + config.support_overhang]
    taken = np.zeros(len(raised), bool)
    grown = points[parts[high], :2]
    while len(grown) and not taken.all():
        d, _ = cKDTree(grown).query(points[raised[~taken], :2], k=1)
        near = np.flatnonzero(~taken)[d < config.support_overhang]
        if len(near) == 0:
            break
        taken[near] = True
        grown = points[raised[near], :2]
    moved = raised[taken]
    if len(moved) == 0 or int(parts[low].sum()) - len(moved) < config.min_split_points:
        return parts
    out = [m.copy() for m in parts]
    out[low][moved] = False
    out[high][moved] = True
    return out


def _interleaved(a: np.ndarray, b: np.ndarray, config: PerceptionConfig) -> bool:
    """Whether two clouds (W, m) fill the same space: their horizontal centres
    within ``config.min_part_offset`` and their heights overlapping by more
    than half the shorter's. Two objects in one cluster stand side by side or
    one on the other."""
    if np.linalg.norm(a[:, :2].mean(axis=0) - b[:, :2].mean(axis=0)) >= config.min_part_offset:
        return False
    (a0, a1), (b0, b1) = np.percentile(a[:, 2], [5, 95]), np.percentile(b[:, 2], [5, 95])
    return bool(min(a1, b1) - max(a0, b0) > 0.5 * min(a1 - a0, b1 - b0))


def _is_shell(z: np.ndarray, config: PerceptionConfig) -> bool:
    """Whether points of heights ``z`` (m) are raised off the table
    (``config.elevated``) and span less than ``config.min_part_height``."""
    bottom, top = np.percentile(z, [5, 95])
    return bool(bottom >= config.elevated and top - bottom < config.min_part_height)


def _support_splits(obj: ObservedObject, config: PerceptionConfig) -> list[list[np.ndarray]]:
    """Candidate splits (lists of masks) of the points: objects standing on a
    support (a can on a plate; a part in a toy boat's slot, standing above the
    slot's walls). For each level of ``config.support_split_levels``: the upper object's
    footprint is that of the points above that fraction of the cluster's
    height; the support's top is where the points outside that footprint end;
    the upper objects are what stands above it inside the footprint, one per
    connected part; the support is the rest."""
    p = obj.points_W
    top = float(np.percentile(p[:, 2], 99))
    out = []
    n_min = config.min_split_points
    for level in config.support_split_levels:
        high = p[p[:, 2] > level * top]
        if len(high) < n_min // 2:
            continue
        d, _ = cKDTree(high[:, :2]).query(p[:, :2], k=1)
        outside = d > 0.01
        if outside.sum() < n_min:
            continue
        support_top = float(np.percentile(p[outside, 2], 95))
        upper = (d <= 0.01) & (p[:, 2] > support_top + 0.003)
        if (~upper).sum() < n_min or support_top > level * top:
            continue
        # Apart on the support, they are several objects (two parts in two
        # slots); a stray piece joins the nearest of them.
        pieces = _components(p, upper)
        parts = [m.copy() for m in pieces if m.sum() >= n_min]
        if not parts:
            continue
        for m in pieces:
            if m.sum() < n_min:
                k = int(np.argmin([_min_distance(p[m], p[q]) for q in parts]))
                parts[k] |= m
        if any(np.array_equal(parts[0], q[0]) for q in out):
            continue
        out.append(parts + [~upper])
    return out


def _components(points: np.ndarray, mask: np.ndarray, radius: float = 0.02) -> list[np.ndarray]:
    """Masks of the connected components (points within ``radius`` m) of the
    masked points, largest first."""
    from scipy.sparse.csgraph import connected_components

    idx = np.flatnonzero(mask)
    if len(idx) == 0:
        return []
    graph = cKDTree(points[idx]).sparse_distance_matrix(cKDTree(points[idx]), radius,
                                                        output_type="coo_matrix")
    n, labels = connected_components(graph, directed=False)
    out = []
    for k in range(n):
        m = np.zeros(len(points), bool)
        m[idx[labels == k]] = True
        out.append(m)
    return sorted(out, key=lambda m: -int(m.sum()))


def _split_score(candidate: list[ObservedObject], expected: int,
                 plan_objects: list[ObjectNode] | None,
                 memory: dict[str, np.ndarray] | None,
                 config: PerceptionConfig, correspondence_config: CorrespondenceConfig,
                 ) -> tuple[float, dict[str, int]]:
    # More parts than the plan has objects: a wall or rim split off.
    score = config.oversplit_cost * max(0, len(candidate) - expected)
    if not plan_objects:
        return score, {}
    correspondence, costs = correspond(plan_objects, candidate, memory=memory,
                                       config=correspondence_config)
    return score - len(costs) * 100.0 + sum(costs.values()), correspondence


def split_merged(objects: list[ObservedObject], expected: int,
                 plan_objects: list[ObjectNode] | None = None,
                 memory: dict[str, np.ndarray] | None = None,
                 config: PerceptionConfig = _PERCEPTION,
                 correspondence_config: CorrespondenceConfig = _CORRESPONDENCE,
                 ) -> list[ObservedObject]:
    """Objects in contact (a mug standing on a coaster, a can on a plate) come
    out of the proposer as one cluster. A cluster is split, in two by colour
    (a 2-means of chromaticity) or by support (what stands on what, at several
    heights); of the candidate splits, the one whose parts best match the
    plan's objects (``plan_objects``) wins. While fewer objects are seen than
    the plan has, the best split is taken; once there are as many (with
    distractors in view), only a split whose parts stand for two of the plan's
    objects and lowers the correspondence cost by ``config.split_gain``
    (``memory``: see ``correspond``)."""
    objects = list(objects)

    def score_of(candidate: list[ObservedObject], allowed: int):
        return _split_score(candidate, allowed, plan_objects, memory, config,
                            correspondence_config)

    for _ in range(2 * max(expected, 1)):
        short = len(objects) < expected
        if not short and not plan_objects:
            break
        # With as many in view, a split in two adds no extra part; a third is.
        allowed = expected if short else len(objects) + 1
        current, _ = score_of(objects, allowed)
        best = None
        for i, obj in enumerate(objects):
            if len(obj.points_W) < 2 * config.min_split_points:
                continue
            for parts in [_colour_split(obj, config), *_support_splits(obj, config)]:
                if parts is None:
                    continue
                new = [ObservedObject(obj.points_W[m], obj.colors[m], obj.mask, obj.name)
                       for m in parts]
                candidate = objects[:i] + new + objects[i + 1:]
                score, correspondence = score_of(candidate, allowed)
                if not short:
                    parts_matched = set(correspondence.values()) & set(range(i, i + len(new)))
                    if len(parts_matched) < 2 or score > current - config.split_gain:
                        continue
                if best is None or score < best[0]:
                    best = (score, candidate)
        if best is None:
            break
        objects = best[1]
    return objects


def _min_distance(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) == 0 or len(b) == 0:
        return float("inf")
    d, _ = cKDTree(b).query(a, k=1)
    return float(d.min())


def centre_over(top: np.ndarray, below: np.ndarray) -> bool:
    """Whether the middle of ``top``'s footprint (W) lies within the x-y
    convex hull of ``below``: what rests on an object stands over it, what
    stands against it does not."""
    if len(top) == 0 or len(below) < 3:
        return False
    try:
        return bool(Delaunay(np.asarray(below, float)[:, :2]).find_simplex(
            footprint_centre(top)[:2]) >= 0)
    except QhullError:  # A degenerate footprint (collinear points) holds nothing.
        return False


def rests_on_object(top: np.ndarray, below: np.ndarray, gripper_closed: bool,
                    config: PerceptionConfig) -> bool:
    """Whether ``top`` (W) rests on ``below``: its bottom within the rest gap
    of the top under it, or, with nothing held, standing clear of the table
    over it (nothing floats: what holds it up is what is under it; a part in
    a slot shows only above the slot's walls)."""
    if rests_on(top, below, REST_GAP, footprint=config.rest_footprint):
        return True
    if gripper_closed or len(top) < 10 or np.percentile(top[:, 2], 5) < config.elevated:
        return False
    return gap_above(top, below, footprint=config.rest_footprint) is not None


def observed_oog(plan: ManipulationPlan, objects: list[ObservedObject],
                 gripper_closed: bool = False, use_names: bool = False,
                 fit_score: FitScore | None = None,
                 memory: dict[str, np.ndarray] | None = None,
                 view: SceneObservation | None = None,
                 config: PerceptionConfig = _PERCEPTION,
                 correspondence_config: CorrespondenceConfig = _CORRESPONDENCE,
                 graspable: Graspable | None = None,
                 ) -> SceneObservation:
    """The scene's OOG with the plan's object ids (``fit_score``, ``memory``,
    ``graspable``: see ``correspond``; the plan's step targets are grasped). ``view``: an observation holding only the camera's
    view the objects were seen in (``depth``, ``K``, ``X_WC``); the result
    takes it over, with the free-space filtering already done on it."""
    plan_objects = plan.oogs[0].objects
    if not use_names:
        objects = split_merged(objects, len(plan_objects), plan_objects, memory, config,
                               correspondence_config)
    correspondence, costs = correspond(plan_objects, objects, use_names, fit_score, memory,
                                       correspondence_config, graspable,
                                       frozenset(step.target for step in plan.steps))
    nodes = [ObjectNode(pid, objects[i].points_W, objects[i].colors,
                        next(o.name for o in plan_objects if o.id == pid))
             for pid, i in sorted(correspondence.items())]
    contacts = []
    ids = [n.id for n in nodes]
    for i, a in enumerate(nodes):
        for b in nodes[i + 1:]:
            if _min_distance(a.points_W, b.points_W) < CONTACT_DISTANCE or \
                    rests_on_object(a.points_W, b.points_W, gripper_closed, config) or \
                    rests_on_object(b.points_W, a.points_W, gripper_closed, config):
                contacts.append(tuple(sorted((a.id, b.id))))
    oog = Oog(frame=-1, objects=nodes, grasp=GraspNode(None, bool(gripper_closed)), points=[],
              object_contacts=sorted(contacts), hand_contacts=[])
    unmatched = [o.id for o in plan_objects if o.id not in ids]
    out = SceneObservation(oog, objects, correspondence, unmatched, costs)
    if view is not None:
        out.depth, out.K, out.X_WC = view.depth, view.K, view.X_WC
        out._eroded = view._eroded
    return out
