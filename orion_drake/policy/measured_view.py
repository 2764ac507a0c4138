"""What the policy makes of a measured depth image before it looks for
objects: the depth noise it sees on the table, the image filtered where that
noise is large, and the table plane fitted again where the calibrated camera
pose disagrees with the table the camera sees.

The calibrated pose X_WC puts the table top at z = 0. A real camera's pose
is known to a centimetre and a degree or two: the table then seems tilted or
raised, and what stands on it is cut at the wrong height. The table is the
largest plane in view, so its measured plane corrects the pose's tilt and
height (three of its six degrees of freedom; its yaw and horizontal offset
stay as calibrated). With an ideal camera nothing changes: the noise is
below ``PerceptionConfig.filter_above_noise`` and the plane within
``replane_tilt_deg`` and ``replane_height`` of the calibrated one.
"""

from __future__ import annotations

import dataclasses as dc

import cv2
import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy import ndimage

from orion_drake.geometry import depth_to_points
from orion_drake.policy.config import PerceptionConfig

TABLE_BAND = 0.03
"""Points within this of the calibrated table plane are searched for the table, m."""
PLANE_INLIER = 0.006
"""RANSAC inlier distance of the table plane, m."""


@dc.dataclass
class MeasuredView:
    """The depth image and camera pose the policy perceives with."""

    depth: np.ndarray
    """(H, W) m, 0 where there is no reading (filtered where noisy)."""
    X_WC: RigidTransform
    """The camera pose, its tilt and height corrected to the measured table."""
    table_noise: float
    """Robust standard deviation of the table's points about their plane, m (after filtering)."""
    min_height: float
    """What stands this high over the table is an object's, m."""
    filtered: bool
    replaned: bool
    tilt_deg: float
    """Angle between the calibrated and the measured table normal, deg."""
    height: float
    """Height of the measured table over the calibrated one (at its inliers' centre), m."""

    def to_json(self) -> dict:
        return {"table_noise_mm": round(float(self.table_noise) * 1000, 2),
                "filtered": bool(self.filtered), "replaned": bool(self.replaned),
                "tilt_deg": round(float(self.tilt_deg), 3),
                "height_mm": round(float(self.height) * 1000, 2)}


def median_filter_depth(depth: np.ndarray, size: int = 5) -> np.ndarray:
    """``depth`` (m, 0: none) median-filtered over ``size`` px (3 or 5); a
    pixel without a reading stays without one, and holes do not pull their
    neighbours towards the camera (they are filled with the local maximum
    first)."""
    valid = depth > 0
    filled = np.where(valid, depth, ndimage.maximum_filter(depth, size=size)).astype(np.float32)
    out = cv2.medianBlur(filled, size)
    return np.where(valid, out, 0.0).astype(np.float32)


def fit_table(p_W: np.ndarray, rng: np.random.Generator,
              iterations: int = 200) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(unit normal n (up), a point on the plane, inlier mask) of the largest
    plane among ``p_W`` (N, 3, m) with a normal within 30 deg of +z
    (seeded RANSAC, then least squares on the inliers); None if too few points."""
    if len(p_W) < 200:
        return None
    best, best_count = None, 0
    for _ in range(iterations):
        a, b, c = p_W[rng.choice(len(p_W), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-9:
            continue
        n = n / norm * np.sign(n[2] or 1.0)
        if n[2] < np.cos(np.radians(30)):
            continue
        inliers = np.abs((p_W - a) @ n) < PLANE_INLIER
        if inliers.sum() > best_count:
            best, best_count = inliers, int(inliers.sum())
    if best is None or best_count < 100:
        return None
    centre = p_W[best].mean(axis=0)
    _, _, vt = np.linalg.svd(p_W[best] - centre, full_matrices=False)
    n = vt[2] * np.sign(vt[2][2] or 1.0)
    return n, centre, best


def _robust_std(x: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(x - np.median(x)))) if len(x) else 0.0


def _table_points(depth: np.ndarray, K: np.ndarray, X_WC: RigidTransform,
                  exclude: np.ndarray | None):
    """(points in W near the calibrated table, their pixels)."""
    d = depth if exclude is None else np.where(exclude, 0.0, depth)
    p_C, vu = depth_to_points(d.astype(np.float32), K, stride=3)
    p_W = X_WC.multiply(p_C.T).T
    near = np.abs(p_W[:, 2]) < TABLE_BAND
    return p_W[near], vu[near]


def leveling_transform(n: np.ndarray, centre: np.ndarray) -> RigidTransform:
    """The least motion X_W'W that turns the plane (normal ``n`` through
    ``centre``, W) into z = 0: a rotation about the horizontal axis n x z
    through ``centre``, then a vertical shift."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(n, z)
    s, c = np.linalg.norm(axis), float(np.dot(n, z))
    if s < 1e-12:
        R = RotationMatrix()
    else:
        from pydrake.common.eigen_geometry import AngleAxis

        R = RotationMatrix(AngleAxis(float(np.arctan2(s, c)), axis / s))
    p = centre - R.multiply(centre)
    X = RigidTransform(R, p)
    return RigidTransform([0.0, 0.0, -float(X.multiply(centre)[2])]) @ X


def measured_view(depth: np.ndarray, K: np.ndarray, X_WC: RigidTransform,
                  exclude: np.ndarray | None, config: PerceptionConfig,
                  seed: int = 0) -> MeasuredView:
    """The depth image and camera pose to perceive with (see the module);
    ``exclude``: pixels of the robot (never table)."""
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    view = level_to_table(depth, K, X_WC, exclude, config, seed)
    if view.table_noise > config.filter_above_noise:
        view = level_to_table(median_filter_depth(depth, config.filter_size_px), K, X_WC,
                              exclude, config, seed)
        view.filtered = True
    view.min_height = max(config.min_object_height, config.noise_height_factor * view.table_noise)
    return view


def level_to_table(depth: np.ndarray, K: np.ndarray, X_WC: RigidTransform,
                   exclude: np.ndarray | None, config: PerceptionConfig,
                   seed: int = 0) -> MeasuredView:
    """``X_WC`` levelled to the table plane seen in ``depth`` (m, 0: none)
    when the two disagree by more than ``replane_tilt_deg`` or ``replane_height``."""
    p_W, _ = _table_points(depth, K, X_WC, exclude)
    fit = fit_table(p_W, np.random.default_rng(seed))
    if fit is None:
        return MeasuredView(depth, X_WC, 0.0, config.min_object_height, False, False, 0.0, 0.0)
    n, centre, inliers = fit
    noise = _robust_std((p_W[inliers] - centre) @ n)
    tilt = float(np.degrees(np.arccos(np.clip(n[2], -1.0, 1.0))))
    height = float(centre[2])
    replaned = tilt > config.replane_tilt_deg or abs(height) > config.replane_height
    if replaned:
        X_WC = leveling_transform(n, centre) @ X_WC
    return MeasuredView(depth, X_WC, noise, config.min_object_height, False, replaned, tilt, height)
