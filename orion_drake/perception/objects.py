"""Open-world object proposals, offline and without labels or model weights.

Default back-end (``GeometricProposer``), in the first frame of an RGB-D video:
estimate the table plane (seeded RANSAC + least squares), keep what stands on it,
cluster it in 3D (DBSCAN) and leave out clusters cut by the image border (an
arm entering the view, an object half in view). The first frame should show
the scene before the hand reaches in; skin colour is not used here, since
cork, wood and cardboard share it. With
first-frame boxes (``BoxProposer``, also the RGB-only path) each box becomes a
mask by GrabCut. Without depth or boxes, ``AppearanceProposer``
(``appearance``) finds the objects in the first RGB frame by their contrast
with the table's appearance (reliable on plain or evenly textured tables seen
from above their near edge, not on cluttered real scenes: see its docstring).
The ``oracle`` back-end names the geometric proposals from the simulator's
ground truth: an ablation only.

Plug-ins: any object with ``propose(frame: FirstFrame) -> list[ObjectMask]``
can be registered with ``register_proposer(name, factory)`` (for example a
Grounded-SAM wrapper that turns meta.json words into masks).
"""

from __future__ import annotations

import dataclasses as dc
from typing import Callable, Protocol

import cv2
import numpy as np
import open3d as o3d
from scipy import ndimage

from orion_drake.errors import OrionError
from orion_drake.geometry import depth_to_points, table_frame
from pydrake.math import RigidTransform


@dc.dataclass
class TablePlane:
    """The support plane: ``X_CW`` puts the table frame W (z up, the plane is
    z = 0) in the camera frame."""

    X_CW: RigidTransform
    inlier_fraction: float

    def heights(self, p_C: np.ndarray) -> np.ndarray:
        """Height (m) of camera-frame points above the plane."""
        return (self.X_CW.inverse() @ np.asarray(p_C, float).T)[2]


@dc.dataclass
class FirstFrame:
    """What a proposer sees: the first frame and the camera."""

    rgb: np.ndarray
    depth: np.ndarray | None
    K: np.ndarray
    plane: TablePlane | None
    seed: int = 0


@dc.dataclass
class ObjectMask:
    mask: np.ndarray
    """(H, W) bool pixels of the object in the first frame."""
    name: str | None = None


def estimate_table_plane(depth: np.ndarray, K: np.ndarray, seed: int = 0,
                         distance_threshold: float = 0.005) -> TablePlane:
    """The table: of the planes found by (seeded) RANSAC whose normal points up in the
    image (against +y of the camera), the one with the most points (flat
    objects on the table, such as a closed laptop, are smaller planes)."""
    p_C, _ = depth_to_points(depth, K, stride=4)
    if len(p_C) < 500:
        raise OrionError("too few depth readings in the first frame to find the table plane")
    rng = np.random.default_rng(seed)
    remaining = p_C
    total = len(p_C)
    best = None
    for _ in range(5):
        if len(remaining) < 0.05 * total:
            break
        n, d, inliers = _ransac_plane(remaining, distance_threshold, 1000, rng)
        fraction = inliers.sum() / total
        # "Up" in the image is -y of the camera; the table faces the camera.
        if fraction >= 0.05 and -n[1] > 0.35:
            if best is None or fraction > best[2]:
                best = (n, d, fraction)
        remaining = remaining[~inliers]
    if best is None:
        raise OrionError("no table plane found in the first frame (no large up-facing plane)")
    n, d, fraction = best
    point = -d * n  # The plane point closest to the camera.
    # Origin under the middle of the image, on the plane.
    ray = np.linalg.inv(K) @ [K[0, 2], K[1, 2] * 1.3, 1.0]
    s = -d / float(np.dot(n, ray)) if abs(np.dot(n, ray)) > 1e-6 else None
    if s is not None and s > 0:
        point = s * ray
    return TablePlane(table_frame(n, point), float(fraction))


def _ransac_plane(points: np.ndarray, threshold: float, iterations: int,
                  rng: np.random.Generator) -> tuple[np.ndarray, float, np.ndarray]:
    """The plane n.p + d = 0 (n towards the camera at the origin) with the most
    points within ``threshold`` (m), refined by least squares on them.
    Deterministic for a given ``rng`` (Open3D's parallel RANSAC is not)."""
    triples = rng.integers(0, len(points), size=(iterations, 3))
    a, b, c = points[triples[:, 0]], points[triples[:, 1]], points[triples[:, 2]]
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    good = norms > 1e-9
    normals = normals[good] / norms[good, None]
    offsets = -np.einsum("ij,ij->i", normals, a[good])
    best, best_count = None, -1
    for n, d in zip(normals, offsets):
        count = int(np.count_nonzero(np.abs(points @ n + d) < threshold))
        if count > best_count:
            best, best_count = (n, d), count
    n, d = best
    inliers = np.abs(points @ n + d) < threshold
    centre = points[inliers].mean(axis=0)
    n = np.linalg.svd(points[inliers] - centre, full_matrices=False)[2][2]
    d = -float(n @ centre)
    if d < 0:  # Orient the normal towards the camera (origin).
        n, d = -n, -d
    return n, d, np.abs(points @ n + d) < threshold


class ObjectProposer(Protocol):
    def propose(self, frame: FirstFrame) -> list[ObjectMask]: ...


def cut_by_border(v: np.ndarray, u: np.ndarray, H: int, W: int) -> bool:
    """Whether pixels (rows ``v``, columns ``u``) reach within 2 px of the
    border of an H x W image (an object cut by it)."""
    return bool(v.min() <= 2 or u.min() <= 2 or v.max() >= H - 3 or u.max() >= W - 3)


class GeometricProposer:
    """Clusters of what stands on the table in the first RGB-D frame."""

    def __init__(self, min_height: float = 0.004, max_height: float = 0.35,
                 cluster_eps: float = 0.012, min_points: int = 60, max_extent: float = 0.35,
                 keep_border_cut: bool = False):
        """``keep_border_cut``: keep clusters cut by the image border (a
        robot's view, where the arm is masked out; in a demo's first frame
        such a cluster is an arm, or an object not fully in view)."""
        self.min_height = min_height
        self.max_height = max_height
        self.cluster_eps = cluster_eps
        self.min_points = min_points
        self.max_extent = max_extent
        self.keep_border_cut = keep_border_cut

    def propose(self, frame: FirstFrame) -> list[ObjectMask]:
        if frame.depth is None or frame.plane is None:
            raise OrionError("the geometric object proposer needs depth; give first-frame "
                             "object boxes for an RGB-only video (--boxes)")
        depth, K = frame.depth, frame.K
        H, W = depth.shape
        p_C, vu = depth_to_points(depth, K, stride=2)
        h = frame.plane.heights(p_C)
        keep = (h > self.min_height) & (h < self.max_height)
        # Only what stands over the table: its footprint near the table's inliers.
        p_W = frame.plane.X_CW.inverse() @ p_C.T
        table = np.abs(h) < max(0.004, self.min_height)
        if table.sum() > 100:
            lo = np.percentile(p_W[:2, table], 1, axis=1) - 0.02
            hi = np.percentile(p_W[:2, table], 99, axis=1) + 0.02
            keep &= np.all((p_W[:2].T >= lo) & (p_W[:2].T <= hi), axis=1)
        pts, vu = p_C[keep], vu[keep]
        if len(pts) < self.min_points:
            return []
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        labels = np.asarray(cloud.cluster_dbscan(self.cluster_eps, 8))
        kept = []
        for label in range(labels.max() + 1 if len(labels) else 0):
            sel = labels == label
            if sel.sum() < self.min_points:
                continue
            extent = np.ptp(pts[sel], axis=0)
            if np.max(extent) > self.max_extent:
                continue
            if cut_by_border(vu[sel, 0], vu[sel, 1], H, W) and not self.keep_border_cut:
                continue  # Cut by the border: an arm, or an object not fully in view.
            kept.append(label)
        if not kept:
            return []
        # Every pixel above the table joins the nearest kept cluster within
        # the clustering distance: full-resolution masks that never overlap.
        from scipy.spatial import cKDTree

        full, full_vu = depth_to_points(depth, K)
        full_h = frame.plane.heights(full)
        band = (full_h > self.min_height) & (full_h < self.max_height)
        full, full_vu = full[band], full_vu[band]
        in_kept = np.isin(labels, kept)
        tree = cKDTree(pts[in_kept])
        d, nearest = tree.query(full, k=1, distance_upper_bound=self.cluster_eps)
        ok = np.isfinite(d)
        owner = labels[in_kept][nearest[ok]]
        proposals = []
        for label in kept:
            mask = np.zeros((H, W), bool)
            pix = full_vu[ok][owner == label]
            mask[pix[:, 0], pix[:, 1]] = True
            proposals.append(ObjectMask(mask))
        # Left to right for a stable order.
        proposals.sort(key=lambda m: np.nonzero(m.mask)[1].mean())
        return proposals


def grabcut_in_box(rgb: np.ndarray, box: tuple[int, int, int, int], seed: int = 0) -> np.ndarray:
    """(H, W) bool: the object GrabCut (colour only, seeded) cuts out of the
    box (x0, y0, x1, y1 px, inside the image) of an (H, W, 3) uint8 RGB
    image; empty where it fails."""
    H, W = rgb.shape[:2]
    x0, y0, x1, y1 = box
    mask = np.zeros((H, W), np.uint8)
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(seed)
    try:
        cv2.grabCut(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), mask, (x0, y0, x1 - x0, y1 - y0),
                    bgd, fgd, 4, cv2.GC_INIT_WITH_RECT)
    except cv2.error:
        return np.zeros((H, W), bool)
    return (mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD)


class BoxProposer:
    """Objects from first-frame boxes ``[(name, (x0, y0, x1, y1)), ...]`` (px):
    each box is cut to the object by GrabCut (colour only, works without depth)."""

    def __init__(self, boxes: list[tuple[str | None, tuple[float, float, float, float]]]):
        self.boxes = boxes

    def propose(self, frame: FirstFrame) -> list[ObjectMask]:
        H, W = frame.rgb.shape[:2]
        out = []
        for name, (x0, y0, x1, y1) in self.boxes:
            x0, y0 = max(0, int(x0)), max(0, int(y0))
            x1, y1 = min(W - 1, int(x1)), min(H - 1, int(y1))
            if x1 - x0 < 4 or y1 - y0 < 4:
                raise OrionError(f"box of '{name}' is empty or outside the image: {(x0, y0, x1, y1)}")
            obj = grabcut_in_box(frame.rgb, (x0, y0, x1, y1), frame.seed)
            box = np.zeros((H, W), bool)
            box[y0:y1 + 1, x0:x1 + 1] = True
            if obj.sum() < 0.1 * box.sum():  # GrabCut found nothing: the box itself.
                obj = box
            out.append(ObjectMask(obj, name))
        return out


class AppearanceProposer:
    """Objects in the first RGB frame, without depth, by their contrast with
    the table. The table's appearance is learnt from the bottom middle of the
    image (``seed_rows`` of its height, ``seed_cols`` of its width): k-means
    colours (Lab, lightness weighted ``lightness_weight``) of the image
    blurred by ``blur_px`` (a wood grain or a speckle is one appearance). The
    table is the connected region of pixels within ``tolerance`` times the
    seed's 99th-percentile colour distance (at least ``min_tolerance``) that
    holds most of the seed. The objects are what lies inside the table's
    convex hull and is not table, ``min_area_px`` to ``max_area_fraction`` of
    the image, not cut by the image border (an arm, an object half in view),
    standing on the table (at least ``min_table_below`` of the pixels
    ``below_px`` under it are table); each is cut out of its box by GrabCut.

    It assumes the camera looks down at the table with the table filling the
    bottom middle of the image and the hand out of view or at the border.
    Measured (``benchmarks/rgb_proposer.py``): on the synthetic demos it finds
    most task objects; on the authors' real videos (a person or the floor in
    the bottom middle of the view) it finds no table, and asks for boxes."""

    def __init__(self, blur_px: float = 5.0, clusters: int = 4, lightness_weight: float = 0.5,
                 seed_rows: float = 0.15, seed_cols: tuple[float, float] = (0.25, 0.75),
                 tolerance: float = 2.0, min_tolerance: float = 8.0, min_area_px: int = 120,
                 max_area_fraction: float = 0.12, below_px: int = 6, min_table_below: float = 0.6,
                 table_fraction: tuple[float, float] = (0.1, 0.92), max_seed_spread: float = 18.0):
        """``table_fraction``: the share of the image a table can take;
        ``max_seed_spread``: the most the seed's colours may lie from their
        mean (95th percentile, weighted Lab units) for it to be one surface
        (a person, the floor or an object there is not). Outside either, no
        table is found (an OrionError asking for boxes)."""
        self.blur_px, self.clusters, self.lightness_weight = blur_px, clusters, lightness_weight
        self.seed_rows, self.seed_cols = seed_rows, seed_cols
        self.tolerance, self.min_tolerance = tolerance, min_tolerance
        self.min_area_px, self.max_area_fraction = min_area_px, max_area_fraction
        self.below_px, self.min_table_below = below_px, min_table_below
        self.table_fraction = table_fraction
        self.max_seed_spread = max_seed_spread

    def _seed(self, shape: tuple[int, int]) -> tuple[slice, slice]:
        H, W = shape
        return (slice(int(H * (1 - self.seed_rows)), H),
                slice(int(W * self.seed_cols[0]), int(W * self.seed_cols[1])))

    def table_mask(self, rgb: np.ndarray, seed: int = 0) -> np.ndarray:
        """(H, W) bool: the table's pixels in an (H, W, 3) uint8 RGB image
        (an OrionError where the seed is not one surface)."""
        lab = cv2.cvtColor(cv2.GaussianBlur(rgb, (0, 0), self.blur_px), cv2.COLOR_RGB2LAB)
        lab = lab.astype(np.float32) * np.array([self.lightness_weight, 1.0, 1.0], np.float32)
        rows, cols = self._seed(rgb.shape[:2])
        sample = np.ascontiguousarray(lab[rows, cols].reshape(-1, 3))
        spread = float(np.percentile(np.linalg.norm(sample - sample.mean(axis=0), axis=1), 95))
        if spread > self.max_seed_spread:
            raise OrionError(f"no table found in the first frame by its appearance (the bottom middle "
                             f"of the image is not one surface: colour spread {spread:.0f} > "
                             f"{self.max_seed_spread:.0f}); give first-frame object boxes (--boxes)")
        cv2.setRNGSeed(seed)
        criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.1)
        _, _, centres = cv2.kmeans(sample, self.clusters, None, criteria, 3, cv2.KMEANS_PP_CENTERS)

        def distance(x):
            return np.min(np.linalg.norm(x[:, None] - centres[None], axis=2), axis=1)

        limit = max(self.tolerance * float(np.percentile(distance(sample), 99)), self.min_tolerance)
        near = distance(lab.reshape(-1, 3)).reshape(rgb.shape[:2]) < limit
        labels, _ = ndimage.label(near)
        counts = np.bincount(labels[rows, cols].ravel())
        counts[0] = 0
        return ndimage.binary_closing(labels == int(np.argmax(counts)), iterations=2)

    def propose(self, frame: FirstFrame) -> list[ObjectMask]:
        rgb = frame.rgb
        H, W = rgb.shape[:2]
        table = self.table_mask(rgb, frame.seed)
        share = float(table.mean())
        if not self.table_fraction[0] <= share <= self.table_fraction[1]:
            raise OrionError(f"no table found in the first frame by its appearance ({100 * share:.0f} % "
                             "of the image looks like the bottom of the image); give first-frame "
                             "object boxes (--boxes)")
        hull = np.zeros((H, W), np.uint8)
        cv2.fillPoly(hull, [cv2.convexHull(np.argwhere(table)[:, ::-1].astype(np.int32))], 1)
        blobs, count = ndimage.label(ndimage.binary_opening((hull > 0) & ~table, iterations=2))
        out = []
        for label in range(1, count + 1):
            blob = blobs == label
            box = self._standing_box(blob, table)
            if box is None:
                continue
            mask = grabcut_in_box(rgb, box, frame.seed)
            out.append(ObjectMask(mask if mask.sum() >= 0.3 * blob.sum() else blob))
        out.sort(key=lambda m: np.nonzero(m.mask)[1].mean())
        return out

    def _standing_box(self, blob: np.ndarray, table: np.ndarray) -> tuple[int, int, int, int] | None:
        """The box (x0, y0, x1, y1 px, padded by 3 px) of a blob that is an
        object standing on the table; None for one too small or large, cut by
        the border, or without the table under it."""
        H, W = blob.shape
        area = int(blob.sum())
        if area < self.min_area_px or area > self.max_area_fraction * H * W:
            return None
        vv, uu = np.nonzero(blob)
        if cut_by_border(vv, uu, H, W):
            return None
        below = np.zeros_like(blob)
        below[self.below_px:] = blob[:-self.below_px]
        below &= ~blob
        if not below.any() or table[below].mean() < self.min_table_below:
            return None
        return (max(int(uu.min()) - 3, 0), max(int(vv.min()) - 3, 0),
                min(int(uu.max()) + 3, W - 1), min(int(vv.max()) + 3, H - 1))


_PROPOSERS: dict[str, Callable[..., ObjectProposer]] = {"default": GeometricProposer,
                                                        "appearance": AppearanceProposer}


def register_proposer(name: str, factory: Callable[..., ObjectProposer]) -> None:
    """Adds an object-proposal back-end usable as ``--objects NAME``."""
    _PROPOSERS[name] = factory


def get_proposer(name: str, **kwargs) -> ObjectProposer:
    try:
        return _PROPOSERS[name](**kwargs)
    except KeyError:
        raise OrionError(f"unknown object back-end '{name}' (known: {', '.join(_PROPOSERS)})") from None


def chromaticity(colours: np.ndarray, eps: float = 1e-3) -> np.ndarray:
    """(N, 2) r and g chromaticity of (N, 3) RGB colours (brightness removed):
    ``eps`` is added to each channel first (black has none), 1e-3 for colours
    in [0, 1], 1 for uint8 ones."""
    c = np.asarray(colours, float) + eps
    return c[:, :2] / c.sum(axis=1, keepdims=True)
