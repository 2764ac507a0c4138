"""Geometry helpers: camera poses, back-projection, rigid transforms.

Monogram notation: X_WC is the pose of frame C in frame W, p_CQ the position of
point Q in frame C. Camera frames follow the OpenCV/Drake convention: +z
forward, +x right, +y down. Units: metres, radians, pixels.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix


def look_at(p_WC: np.ndarray, p_WT: np.ndarray, up_W=(0.0, 0.0, 1.0)) -> RigidTransform:
    """Pose X_WC of a camera at ``p_WC`` whose optical axis points at ``p_WT``,
    with image "up" as close to ``up_W`` as possible."""
    p_WC = np.asarray(p_WC, float)
    z = np.asarray(p_WT, float) - p_WC
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up_W, float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: the view direction is parallel to 'up'")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), p_WC)


def backproject(u: np.ndarray, v: np.ndarray, z: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Points p_CQ (N, 3) in the camera frame from pixels (u, v) and z-depth (m)."""
    u = np.asarray(u, float)
    v = np.asarray(v, float)
    z = np.asarray(z, float)
    return np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], axis=-1)


def project(p_C: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixels (N, 2) of points p_CQ (N, 3) in the camera frame."""
    p_C = np.asarray(p_C, float)
    z = np.where(np.abs(p_C[..., 2]) < 1e-9, 1e-9, p_C[..., 2])
    return np.stack([K[0, 0] * p_C[..., 0] / z + K[0, 2], K[1, 1] * p_C[..., 1] / z + K[1, 2]],
                    axis=-1)


def depth_to_points(depth: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None,
                    stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Points p_C (N, 3) of the valid depth pixels (optionally within ``mask``,
    every ``stride`` pixels) and their pixel indices (N, 2) as (v, u)."""
    valid = depth > 0
    if mask is not None:
        valid &= mask
    if stride > 1:
        sub = np.zeros_like(valid)
        sub[::stride, ::stride] = True
        valid &= sub
    v, u = np.nonzero(valid)
    return backproject(u, v, depth[v, u], K), np.stack([v, u], axis=1)


def table_frame(normal_C: np.ndarray, point_C: np.ndarray) -> RigidTransform:
    """X_CW of a table frame W: z along the plane normal (towards the camera),
    origin ``point_C`` on the plane, x along the camera's x projected on the plane."""
    n = np.asarray(normal_C, float)
    n /= np.linalg.norm(n)
    if np.dot(n, -np.asarray(point_C, float)) < 0:  # Make z point to the camera side.
        n = -n
    x = np.array([1.0, 0.0, 0.0]) - n[0] * n
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, 1.0, 0.0]) - n[1] * n
    x /= np.linalg.norm(x)
    y = np.cross(n, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, n])), np.asarray(point_C, float))


def slerp_quaternion(q0: Quaternion, q1: Quaternion, s: float) -> Quaternion:
    """Spherical interpolation from q0 (s = 0) to q1 (s = 1), the short way."""
    a = q0.wxyz()
    b = q1.wxyz()
    if np.dot(a, b) < 0:
        b = -b
    dot = float(np.clip(np.dot(a, b), -1.0, 1.0))
    if dot > 0.9995:
        out = a + s * (b - a)
    else:
        theta = np.arccos(dot)
        out = (np.sin((1 - s) * theta) * a + np.sin(s * theta) * b) / np.sin(theta)
    return Quaternion(out / np.linalg.norm(out))


def kabsch(P: np.ndarray, Q: np.ndarray, weights: np.ndarray | None = None) -> RigidTransform:
    """The rigid transform X minimising sum w |X P_i - Q_i|^2 (P, Q: (N, 3))."""
    P = np.asarray(P, float)
    Q = np.asarray(Q, float)
    w = np.ones(len(P)) if weights is None else np.asarray(weights, float)
    w = w / w.sum()
    cp, cq = w @ P, w @ Q
    H = ((P - cp) * w[:, None]).T @ (Q - cq)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return RigidTransform(RotationMatrix(R), cq - R @ cp)


def rotation_angle(R: np.ndarray) -> float:
    """The angle (rad) of the rotation R (3x3, or the top-left of a 4x4)."""
    return float(np.arccos(np.clip((np.trace(np.asarray(R)[:3, :3]) - 1) / 2, -1.0, 1.0)))


def icp_point_to_point(source: np.ndarray, target: np.ndarray, distance: float,
                       X0: np.ndarray, iterations: int) -> tuple[np.ndarray, float]:
    """Open3D point-to-point ICP of the ``source`` points (N, 3) onto
    ``target`` (M, 3) from X0 (4x4), correspondences within ``distance`` m:
    (X 4x4, fitness: the fraction of source points with a correspondence)."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    result = reg.registration_icp(
        o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(source, float))),
        o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(target, float))),
        distance, np.asarray(X0, float), reg.TransformationEstimationPointToPoint(),
        reg.ICPConvergenceCriteria(max_iteration=iterations))
    return np.asarray(result.transformation).copy(), float(result.fitness)


def gap_above(top: np.ndarray, below: np.ndarray, X_WF: np.ndarray | None = None,
              footprint: float = 0.01) -> float | None:
    """How far (m) the cloud ``top`` stands above ``below`` (both in frame F;
    ``X_WF`` (4x4) puts them in the table frame W, z up; identity when None):
    the upper one's bottom less the top of the lower one's points under its
    footprint (within ``footprint`` m of it); None when it is not over it."""
    if len(top) < 10 or len(below) < 10:
        return None
    from scipy.spatial import cKDTree

    X = np.eye(4) if X_WF is None else np.asarray(X_WF, float)
    T = top @ X[:3, :3].T + X[:3, 3]
    B = below @ X[:3, :3].T + X[:3, 3]
    d, _ = cKDTree(T[:, :2]).query(B[:, :2], k=1, distance_upper_bound=footprint)
    under = B[np.isfinite(d)]
    if len(under) < 10:
        return None
    bottom = float(np.percentile(T[:, 2], 5))
    if bottom <= float(np.median(under[:, 2])):
        return None
    return bottom - float(np.percentile(under[:, 2], 90))


CONTACT_DISTANCE = 0.01
"""Two clouds closer than this (m) are in contact: in the plan's OOGs
(``PlanConfig.contact_distance``) and in the robot's (``policy.scene``)."""
REST_GAP = 0.03
"""One cloud whose bottom is at most this far (m) above the other's top under
it rests on it, a contact (``PlanConfig.rest_gap``, ``policy.scene``): a part
in a slot touches only the slot's floor, hidden from the camera; tracking a
small object hidden in the hand can leave it hovering a little."""


def rests_on(top: np.ndarray, below: np.ndarray, gap: float, X_WF: np.ndarray | None = None,
             footprint: float = 0.01) -> bool:
    """Whether the cloud ``top`` stands on ``below`` (frames and ``footprint``
    as in ``gap_above``): over it, its bottom within [-gap/2, gap] m of the
    top under it."""
    g = gap_above(top, below, X_WF, footprint)
    return g is not None and -gap / 2 < g < gap


def circle_fit(xy: np.ndarray, rng: np.random.Generator, threshold: float = 0.003,
               iterations: int = 300, radius_range: tuple[float, float] = (0.01, 0.06),
               ) -> tuple[np.ndarray, float, float] | None:
    """RANSAC circle of (N, 2) points (m): (centre (2,), radius, the fraction
    of the points within ``threshold`` of it), refined by least squares on
    those; circles with a radius outside ``radius_range`` (m) are not
    considered. None: fewer than 10 points, or no circle."""
    if len(xy) < 10:
        return None
    best = None
    for _ in range(iterations):
        a, b, c = xy[rng.choice(len(xy), 3, replace=False)]
        A = 2 * np.array([b - a, c - a])
        if abs(np.linalg.det(A)) < 1e-10:
            continue
        centre = np.linalg.solve(A, [b @ b - a @ a, c @ c - a @ a])
        r = np.linalg.norm(a - centre)
        if not radius_range[0] < r < radius_range[1]:
            continue
        inl = np.abs(np.linalg.norm(xy - centre, axis=1) - r) < threshold
        if best is None or inl.sum() > best[2].sum():
            best = (centre, r, inl)
    if best is None:
        return None
    centre, r, inl = best
    # Least squares (Kasa) on the inliers.
    p = xy[inl]
    A = np.column_stack([2 * p, np.ones(len(p))])
    sol, *_ = np.linalg.lstsq(A, (p ** 2).sum(axis=1), rcond=None)
    centre = sol[:2]
    r = float(np.sqrt(max(sol[2] + centre @ centre, 1e-12)))
    return centre, r, float(inl.mean())


def section_circle(points: np.ndarray, band: tuple[float, float] = (0.3, 0.8),
                   tolerance: float = 0.006, seed: int = 0,
                   radius_range: tuple[float, float] = (0.01, 0.06)):
    """The horizontal section of an object's cloud (N, 3), W m, z up from its
    support: its points between ``band`` fractions of its height (the 98th
    percentile), as (section (M, 3), the circle fitted to their xy (centre
    (2,), radius, m: ``circle_fit``), the fraction of the section within
    ``tolerance`` (m) of it); None with fewer than 30 points or section
    points, or no circle."""
    points = np.asarray(points, float)
    if len(points) < 30:
        return None
    top = float(np.percentile(points[:, 2], 98))
    lo, hi = band
    section = points[(points[:, 2] > lo * top) & (points[:, 2] < hi * top)]
    fit = circle_fit(section[:, :2], np.random.default_rng(seed), radius_range=radius_range) \
        if len(section) >= 30 else None
    if fit is None:
        return None
    centre, radius, _ = fit
    on = np.abs(np.linalg.norm(section[:, :2] - centre, axis=1) - radius) < tolerance
    return section, centre, radius, float(on.mean())
