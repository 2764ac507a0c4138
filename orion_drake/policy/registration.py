"""Global registration of a demo object's cloud to the observed one: Open3D
FPFH features + RANSAC (seeded, so repeatable), refined by ICP, with a
fitness check and retries.

Both clouds are in table-aligned frames (z up, the table at z = 0), so a
registration of an object at rest must keep it upright: hypotheses that tilt
it by more than ``max_tilt_deg`` are dropped. Symmetric or featureless objects
(a coaster, a plate) give FPFH little to hold on to, so the RANSAC hypothesis
competes with a sweep of yaw hypotheses (centroids aligned, each refined by
ICP). Every hypothesis is scored by its symmetric overlap (the mean of the
fractions of each cloud within ``icp_distance`` of the other).

Partial views make that overlap ambiguous: a boat seen from its port side by
the demo camera and from its starboard side by the robot's fits best turned
end for end, the seen sides laid on each other. Given ``seen_free`` (the
robot camera's free space: which points its depth image sees through), a
hypothesis is charged ``free_weight`` times the fraction of demo points it puts
where the camera sees nothing, and a coarse search over yaw and offsets from
the centroid, screened by that score, adds starting points for ICP near the
pose that explains both the surface and the free space.

Hypotheses are ranked by ``score`` (overlap less the charge); ``min_fitness``
applies to the overlap.

A juice box seen from its two opposite faces (the demo camera saw one, the
robot's the other) fits best turned by half a turn, the faces laid on each
other and its spout, the one cue, at the wrong end. Given both cameras'
positions, the yaw sweep's starts are also refined on, and every hypothesis
also scored by, the points each camera could have seen (normals facing it);
a hypothesis turned by more than ``visible_turn_deg`` from the best (a half
turn, or a quarter turn for a box of other proportions) replaces it only
when the best one puts demo points in seen free space and the turned one
does not, and its visible overlap is clearly higher (``visible_margin``):
otherwise the ranking above stands.

Where both clouds have a peak (``peak_point``: a small raised feature, the
box's spout), it decides last: of the hypotheses that lay the demo's peak on
the observed one, the one that best explains what both cameras saw
replaces the chosen one when it ranks higher (``_peak_choice``).
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable

import numpy as np
import open3d as o3d
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial import cKDTree

from orion_drake.errors import OrionError
from orion_drake.geometry import section_circle
from orion_drake.policy.config import RegistrationConfig

reg = o3d.pipelines.registration
# RANSAC on a few correspondences says so on every call; its result is judged
# here (fitness, free space), so its warnings only flood the output.
o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)


class RegistrationError(OrionError):
    """No registration of a demo object to the scene passes the fitness check."""


@dc.dataclass
class Hypothesis:
    X: RigidTransform
    fitness: float
    rmse: float
    method: str
    free: float = 0.0
    """Fraction of the moved demo points the camera sees as free space."""
    score: float = 0.0
    """fitness - free_weight * free: what hypotheses are ranked by."""
    visible: float | None = None
    """Overlap of what both cameras could have seen (None: not scored so)."""


@dc.dataclass
class Registration:
    """``X``: the transform that moves source points onto the target (here
    X_W'W: demo table frame to robot world), with its score."""

    X: RigidTransform
    fitness: float
    rmse: float
    method: str
    free: float
    score: float
    attempts: int
    hypotheses: list[Hypothesis]
    """All refined hypotheses, best first (for symmetric objects, several fit)."""

    def apply(self, points: np.ndarray) -> np.ndarray:
        return self.X.multiply(np.asarray(points, float).T).T


def _cloud(points: np.ndarray, voxel: float, normal_radius: float) -> o3d.geometry.PointCloud:
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, float)))
    pc = pc.voxel_down_sample(voxel)
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=normal_radius, max_nn=30))
    # Normals towards +z / outwards from the centroid, for a repeatable sign.
    pc.orient_normals_towards_camera_location(np.asarray(pc.points).mean(axis=0) + [0, 0, 0.5])
    return pc


def _tilt_deg(T: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(T[2, 2], -1.0, 1.0))))


def _overlap(src: np.ndarray, dst: np.ndarray, T: np.ndarray, distance: float) -> tuple[float, float]:
    moved = src @ T[:3, :3].T + T[:3, 3]
    d_st, _ = cKDTree(dst).query(moved, k=1)
    d_ts, _ = cKDTree(moved).query(dst, k=1)
    fitness = 0.5 * (np.mean(d_st < distance) + np.mean(d_ts < distance))
    inl = np.concatenate([d_st[d_st < distance], d_ts[d_ts < distance]])
    return float(fitness), float(np.sqrt(np.mean(inl ** 2))) if len(inl) else float("inf")


SeenFree = Callable[[np.ndarray], np.ndarray]
"""(N, 3) points -> (N,) whether the camera sees through each point."""


def register(source: np.ndarray, target: np.ndarray,
             config: RegistrationConfig | None = None,
             seen_free: SeenFree | None = None,
             cameras: tuple[np.ndarray, np.ndarray] | None = None,
             priors: list[RigidTransform] | None = None) -> Registration:
    """Registers the ``source`` cloud (N, 3) onto the ``target`` cloud (M, 3),
    charging hypotheses for points in the camera's free space when
    ``seen_free`` is given; with ``cameras`` (the source camera's position in
    the source frame, the target camera's in the target frame, m), a half
    turn is judged on what both cameras could have seen (see the module
    docstring). ``priors``: more ICP starting transforms (an earlier
    registration of the same object); their hypotheses have method
    ``PRIOR``."""
    config = config or RegistrationConfig()
    if len(source) < 10 or len(target) < 10:
        raise RegistrationError(f"too few points to register ({len(source)} demo, "
                                f"{len(target)} observed)")
    best_fitness = None
    for attempt in range(1 + config.retries):
        scale = 1.0 + 0.5 * attempt
        hyps = _hypotheses(source, target, config, scale, config.seed + attempt, seen_free,
                           cameras, priors)
        if hyps:
            best_fitness = max(best_fitness or 0.0, max(h.fitness for h in hyps))
        # Visible-subset refinements only stand in for a half turn (below).
        fit = [h for h in hyps if h.fitness >= config.min_fitness and not _visible_only(h)]
        if fit:
            h = _visible_turn(fit, hyps, config)
            if h is None:
                h = fit[0]
            else:
                # What the visible overlap has ruled out does not come back
                # as a symmetric equivalent (a bowl's other yaws do).
                fit = [g for g in hyps if g.fitness >= config.min_fitness and
                       g.visible is not None and
                       _judged(g, config) >= _judged(h, config) - config.visible_margin]
            peaked = _peak_choice(h, hyps, source, target, config)
            if peaked is not None:
                h, fit = peaked
            return Registration(h.X, h.fitness, h.rmse, h.method, h.free, h.score,
                                attempt + 1, [h] + [g for g in fit if g is not h])
    got = "no upright hypothesis" if best_fitness is None else f"best overlap {best_fitness:.2f}"
    raise RegistrationError(f"registration failed after {1 + config.retries} attempts ({got}; "
                            f"needs {config.min_fitness:.2f})")


def _visible_turn(fit: list[Hypothesis], hyps: list[Hypothesis],
                  config: RegistrationConfig) -> Hypothesis | None:
    """The hypothesis that replaces the best one (``fit[0]``): one turned by
    more than ``visible_turn_deg`` about z from it, putting less of the demo
    in seen free space (by ``visible_free_margin``), whose visible overlap,
    less the free-space charge, beats the best one's by ``visible_margin`` (a
    box seen from its two opposite faces: overlap alone lays the faces on
    each other, a half turn off), or at all when the best one puts
    ``visible_free_decisive`` more of them there. None: keep the best."""
    best = fit[0]
    if best.visible is None:
        return None

    def judged(h):
        return _judged(h, config)

    turned = [h for h in hyps if h.visible is not None and
              max(h.fitness, h.visible) >= config.min_fitness and
              _turn_deg(h, best) > config.visible_turn_deg and
              best.free - h.free >= config.visible_free_margin]
    if not turned:
        return None
    h = max(turned, key=judged)
    margin = 0.0 if best.free - h.free >= config.visible_free_decisive else config.visible_margin
    return h if judged(h) >= judged(best) + margin else None


def peak_point(points: np.ndarray, config: RegistrationConfig) -> np.ndarray | None:
    """The centre (3,) of the cloud's peak: its points within
    ``config.peak_depth`` of its top, when they are at least
    ``peak_min_points`` and 90 % of them lie within ``peak_max_radius`` of
    their centre (horizontally): a small raised feature, such as a spout on
    a box's top. None when the top is broad (a box's face, a mug's rim)."""
    points = np.asarray(points, float)
    if len(points) < 10:
        return None
    top = points[points[:, 2] >= np.percentile(points[:, 2], 99.5) - config.peak_depth]
    if len(top) < config.peak_min_points:
        return None
    centre = top.mean(axis=0)
    if np.percentile(np.linalg.norm(top[:, :2] - centre[:2], axis=1), 90) > config.peak_max_radius:
        return None
    return centre


def _section_circle(points: np.ndarray, config: RegistrationConfig):
    """``geometry.section_circle`` with the shape cues' ``section_band``,
    ``section_tolerance`` and ``seed``."""
    return section_circle(points, tuple(config.section_band), config.section_tolerance,
                          config.seed)


def roundness(points: np.ndarray, config: RegistrationConfig) -> tuple[float, float, float] | None:
    """(the fraction of the cloud's section on one circle, that circle's
    radius (m), the angle (deg) the section spans round it) or None without a
    circle (``_section_circle``). A can or a pot seen from one side: about 1,
    3 cm, 150 deg or more; a box's two seen faces or a mug with its handle in
    view: 0.6-0.85; a box's one face: a short arc of a wide circle."""
    fit = _section_circle(points, config)
    if fit is None:
        return None
    section, centre, radius, on = fit
    angle = np.sort(np.arctan2(*(section[:, :2] - centre).T[::-1]))
    gaps = np.diff(np.concatenate([angle, [angle[0] + 2 * np.pi]]))
    return on, radius, float(np.degrees(2 * np.pi - gaps.max()))


def is_round(points: np.ndarray, config: RegistrationConfig) -> bool:
    """Whether a cloud is clearly round (a can, a pot, a bowl): its section
    on one circle (``round_demo``) of at least ``round_min_radius``,
    spanning ``round_min_span_deg`` round it (a small box fits any circle
    within the tolerance; one face of a box, a wide circle over a short arc)."""
    shape = roundness(points, config)
    return shape is not None and shape[0] >= config.round_demo and \
        shape[1] >= config.round_min_radius and shape[2] >= config.round_min_span_deg


def is_unround(points: np.ndarray, config: RegistrationConfig) -> bool:
    """Whether a cloud is clearly not round: its section has a circle, but
    less than ``round_observed`` of it lies on it, and no handle explains the
    rest (a box's two faces; not a mug)."""
    shape = roundness(points, config)
    return shape is not None and shape[0] < config.round_observed and \
        handle_point(points, config) is None


def handle_point(points: np.ndarray, config: RegistrationConfig) -> np.ndarray | None:
    """The centre (3,) of the cloud's handle, W m: in its section (see
    ``_section_circle``), a round body (``handle_round`` of the section on
    its circle) with a part outside it (farther than ``handle_clearance``)
    that makes up ``handle_fraction`` of the section, lies to one side
    (``handle_spread_deg``) and reaches out ``handle_reach`` of the radius:
    a mug's handle. None for a plain cylinder, a box (its corners lie on all
    sides and reach 0.41 of the radius) or too few points."""
    fit = _section_circle(points, config)
    if fit is None or fit[3] < config.handle_round:
        return None
    section, centre, radius, _ = fit
    off = section[:, :2] - centre
    distance = np.linalg.norm(off, axis=1)
    outside = distance > radius + config.handle_clearance
    if not config.handle_fraction[0] <= outside.mean() <= config.handle_fraction[1]:
        return None
    angle = np.arctan2(off[outside, 1], off[outside, 0])
    mean = np.angle(np.mean(np.exp(1j * angle)))
    spread = np.degrees(np.percentile(np.abs(np.angle(np.exp(1j * (angle - mean)))), 90))
    reach = np.percentile(distance, 99) - radius
    if spread > config.handle_spread_deg or reach < config.handle_reach * radius:
        return None
    return section[outside].mean(axis=0)


def _peak_choice(h: Hypothesis, hyps: list[Hypothesis], source, target,
                 config: RegistrationConfig) -> tuple[Hypothesis, list[Hypothesis]] | None:
    """When both clouds have a peak (``peak_point``): of the hypotheses that
    lay the demo's within ``peak_distance`` of the observed one (their
    overlap, or visible overlap, at least ``min_fitness``; no more of the
    demo in seen free space than ``h``), the best by visible overlap less
    the free-space charge, when it ranks above ``h``: (it, all of them);
    None to keep ``h``. A box whose body fits as well turned a half (or a
    quarter) turn has one cue to its yaw, the feature on its top; the
    overlap of the rest outvotes it."""
    if not config.peak:
        return None
    p_src, p_dst = peak_point(source, config), peak_point(target, config)
    if p_src is None or p_dst is None:
        return None

    def off(g: Hypothesis) -> float:
        return float(np.linalg.norm((g.X.multiply(p_src) - p_dst)[:2]))

    def rank(g: Hypothesis) -> float:
        return _judged(g, config) if g.visible is not None else g.score

    # ``h`` is one of ``hyps``: it is among them when it lays the peak too.
    laid = [g for g in hyps if off(g) <= config.peak_distance and g.free <= h.free
            and max(g.fitness, g.visible or 0.0) >= config.min_fitness]
    laid.sort(key=lambda g: -rank(g))
    if not laid or laid[0] is h or rank(laid[0]) <= rank(h):
        return None
    return laid[0], laid


PRIOR = "prior"
"""The method name of hypotheses refined from a given prior transform."""
VISIBLE_ICP = "yaw_sweep_visible"
"""The method name of hypotheses refined on the mutually visible points."""


def _visible_only(h: Hypothesis) -> bool:
    return h.method == VISIBLE_ICP


def _judged(h: Hypothesis, config: RegistrationConfig) -> float:
    """The visible overlap less the free-space charge."""
    return h.visible - config.free_weight * h.free


def _turn_deg(a: Hypothesis, b: Hypothesis) -> float:
    """The turn about z between two hypotheses, deg."""
    return float(np.degrees(abs(np.angle(np.exp(1j * (yaw_of(a.X) - yaw_of(b.X)))))))


def _facing(pc: o3d.geometry.PointCloud, eye: np.ndarray) -> np.ndarray:
    """The cloud's normals, each turned to face the camera at ``eye``."""
    n = np.asarray(pc.normals).copy()
    n[np.einsum("ij,ij->i", n, np.asarray(eye, float) - np.asarray(pc.points)) < 0] *= -1
    return n


def _seen(src, dst, n_src, n_dst, T, cameras):
    """Masks of the source points (moved by T) facing the target camera and
    of the target points (taken back by T) facing the source camera."""
    R, t = T[:3, :3], T[:3, 3]
    moved = src @ R.T + t
    src_seen = np.einsum("ij,ij->i", n_src @ R.T, np.asarray(cameras[1], float) - moved) > 0
    dst_seen = np.einsum("ij,ij->i", n_dst @ R, np.asarray(cameras[0], float) - (dst - t) @ R) > 0
    return src_seen, dst_seen


def _visible_overlap(src, dst, n_src, n_dst, T, cameras, distance, min_visible) -> float | None:
    """The symmetric overlap under T of the points each camera could have
    seen; None when fewer than ``min_visible`` of either cloud are left."""
    src_seen, dst_seen = _seen(src, dst, n_src, n_dst, T, cameras)
    if src_seen.mean() < min_visible or dst_seen.mean() < min_visible:
        return None
    moved = src @ T[:3, :3].T + T[:3, 3]
    d_st, _ = cKDTree(dst).query(moved[src_seen], k=1)
    d_ts, _ = cKDTree(moved).query(dst[dst_seen], k=1)
    return float(0.5 * (np.mean(d_st < distance) + np.mean(d_ts < distance)))


def _visible_icp(src, dst, n_src, n_dst, T, cameras, distance, iterations, min_visible):
    """Point-to-point ICP of the points each camera could have seen (the
    subsets re-chosen at every step), coarse to fine (4, 2, 1 times
    ``distance``: a start with the centroids aligned is a box's width off);
    None when too few are left."""
    from orion_drake.geometry import kabsch

    tree = cKDTree(dst)
    T = T.copy()
    # Start with the centroids of the parts both cameras could have seen
    # aligned (the clouds' own centroids lie on different faces).
    for _ in range(2):
        src_seen, dst_seen = _seen(src, dst, n_src, n_dst, T, cameras)
        if src_seen.mean() < min_visible or dst_seen.mean() < min_visible:
            return None
        moved = src[src_seen] @ T[:3, :3].T + T[:3, 3]
        T[:3, 3] += dst[dst_seen].mean(axis=0) - moved.mean(axis=0)
    for k in range(iterations):
        distance_k = distance * (4.0 if k < iterations // 3 else 2.0 if k < 2 * iterations // 3 else 1.0)
        src_seen, dst_seen = _seen(src, dst, n_src, n_dst, T, cameras)
        if src_seen.mean() < min_visible or dst_seen.mean() < min_visible:
            return None
        moved = src[src_seen] @ T[:3, :3].T + T[:3, 3]
        d, j = tree.query(moved, k=1, distance_upper_bound=distance_k)
        ok = np.isfinite(d)
        ok[ok] = dst_seen[j[ok]]
        if ok.sum() < 10:
            return None
        T = kabsch(moved[ok], dst[j[ok]]).GetAsMatrix4() @ T
    return T


def _hypotheses(source, target, config: RegistrationConfig, scale: float,
                seed: int, seen_free: SeenFree | None,
                cameras: tuple[np.ndarray, np.ndarray] | None = None,
                priors: list[RigidTransform] | None = None) -> list[Hypothesis]:
    voxel = config.voxel * scale
    src = _cloud(source, voxel, config.normal_radius * scale)
    dst = _cloud(target, voxel, config.normal_radius * scale)
    src_pts, dst_pts = np.asarray(src.points), np.asarray(dst.points)
    normals = (_facing(src, cameras[0]), _facing(dst, cameras[1])) if cameras is not None else None
    feature = o3d.geometry.KDTreeSearchParamHybrid(radius=config.feature_radius * scale, max_nn=100)
    f_src = reg.compute_fpfh_feature(src, feature)
    f_dst = reg.compute_fpfh_feature(dst, feature)

    initial: list[tuple[np.ndarray, str]] = []
    o3d.utility.random.seed(seed)
    # Open3D's RANSAC spreads its iterations over threads as they come free:
    # seeded, it repeats only on one thread (under load it would not).
    threads = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(1)
    try:
        ransac = reg.registration_ransac_based_on_feature_matching(
            src, dst, f_src, f_dst, True, config.ransac_distance * scale,
            reg.TransformationEstimationPointToPoint(False), 3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
             reg.CorrespondenceCheckerBasedOnDistance(config.ransac_distance * scale)],
            reg.RANSACConvergenceCriteria(config.ransac_iterations, config.ransac_confidence))
    finally:
        o3d.utility.set_max_threads(threads)
    initial.append((np.asarray(ransac.transformation).copy(), "fpfh_ransac"))
    c_src, c_dst = src_pts.mean(axis=0), dst_pts.mean(axis=0)
    for k in range(config.yaw_hypotheses):
        yaw = 2 * np.pi * k / config.yaw_hypotheses
        R = RotationMatrix.MakeZRotation(yaw).matrix()
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = c_dst - R @ c_src
        initial.append((T, "yaw_sweep"))
    if seen_free is not None:
        initial += _free_space_search(src_pts, dst_pts, config, seen_free)
    initial += [(np.asarray(X.GetAsMatrix4(), float), PRIOR) for X in priors or ()]

    # Point-to-point: point-to-plane slides freely over flat objects (a coaster).
    icp = reg.TransformationEstimationPointToPoint(False)
    criteria = reg.ICPConvergenceCriteria(max_iteration=config.icp_iterations)
    out = []
    for T0, method in initial:
        if _tilt_deg(T0) > config.max_tilt_deg:
            continue
        result = reg.registration_icp(src, dst, config.icp_distance * scale, T0, icp, criteria)
        refined = [(np.asarray(result.transformation).copy(), method)]
        if normals is not None and method == "yaw_sweep":
            T_v = _visible_icp(src_pts, dst_pts, *normals, T0, cameras,
                               config.icp_distance * scale, config.icp_iterations,
                               config.min_visible)
            if T_v is not None:
                refined.append((T_v, VISIBLE_ICP))
        for T, how in refined:
            if _tilt_deg(T) > config.max_tilt_deg:
                continue
            fitness, rmse = _overlap(src_pts, dst_pts, T, config.icp_distance)
            free = _free_fraction(src_pts, T, seen_free)
            visible = None if normals is None else _visible_overlap(
                src_pts, dst_pts, *normals, T, cameras, config.icp_distance, config.min_visible)
            out.append(Hypothesis(RigidTransform(T), fitness, rmse, how, free,
                                  fitness - config.free_weight * free, visible))
    out.sort(key=lambda h: (-round(h.score, 6), h.rmse))
    return out


def _free_fraction(points: np.ndarray, T: np.ndarray, seen_free: SeenFree | None) -> float:
    if seen_free is None:
        return 0.0
    return float(np.mean(seen_free(points @ T[:3, :3].T + T[:3, 3])))


def _free_space_search(src: np.ndarray, dst: np.ndarray, config: RegistrationConfig,
                       seen_free: SeenFree) -> list[tuple[np.ndarray, str]]:
    """ICP starting points from a grid over yaw and horizontal offsets of the
    aligned centroids, ranked by the one-sided overlap less the free-space
    charge (no ICP: a KD-tree query per candidate)."""
    tree = cKDTree(dst)
    c_src, c_dst = src.mean(axis=0), dst.mean(axis=0)
    src = src[np.linspace(0, len(src) - 1, min(len(src), config.search_points)).astype(int)]
    n = round(config.search_offset / config.search_step)
    offsets = [(i * config.search_step, j * config.search_step)
               for i in range(-n, n + 1) for j in range(-n, n + 1)]
    best_per_yaw = []
    for k in range(config.search_yaws):
        R = RotationMatrix.MakeZRotation(2 * np.pi * k / config.search_yaws).matrix()
        base = (src - c_src) @ R.T + c_dst
        scored = []
        for dx, dy in offsets:
            moved = base + [dx, dy, 0.0]
            d, _ = tree.query(moved, k=1, distance_upper_bound=config.search_step)
            score = np.mean(np.isfinite(d)) - config.free_weight * np.mean(seen_free(moved))
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = c_dst + [dx, dy, 0.0] - R @ c_src
            scored.append((score, k, T))
        best_per_yaw.append(max(scored, key=lambda x: x[0]))
    best_per_yaw.sort(key=lambda x: -x[0])
    return [(T, "free_space_search") for _, _, T in best_per_yaw[:config.search_starts]]


def yaw_of(X: RigidTransform) -> float:
    """Rotation of X about the world z axis, rad."""
    R = X.rotation().matrix()
    return float(np.arctan2(R[1, 0], R[0, 0]))
