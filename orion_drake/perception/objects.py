"""Open-world object proposals, offline and without labels or model weights.

Default back-end (``GeometricProposer``), in the first frame of an RGB-D video:
estimate the table plane (seeded RANSAC + least squares), keep what stands on it,
cluster it in 3D (DBSCAN) and leave out clusters cut by the image border (an
arm entering the view, an object half in view). The first frame should show
the scene before the hand reaches in; skin colour is not used here, since
cork, wood and cardboard share it. With
first-frame boxes (``BoxProposer``, also the RGB-only path) each box becomes a
mask by GrabCut. The ``oracle`` back-end names the geometric proposals from the
simulator's ground truth: an ablation only.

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
        table = np.abs(h) < 0.004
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
            v, u = vu[sel, 0], vu[sel, 1]
            cut = v.min() <= 2 or u.min() <= 2 or v.max() >= H - 3 or u.max() >= W - 3
            if cut and not self.keep_border_cut:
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


_PROPOSERS: dict[str, Callable[..., ObjectProposer]] = {"default": GeometricProposer}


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
