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
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import open3d as o3d
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial import cKDTree

from orion_drake.errors import OrionError

reg = o3d.pipelines.registration


class RegistrationError(OrionError):
    """No registration of a demo object to the scene passes the fitness check."""


@dc.dataclass
class RegistrationConfig:
    voxel: float = 0.004
    """Voxel size of the downsampled clouds, m."""
    normal_radius: float = 0.012
    feature_radius: float = 0.025
    """FPFH support radius, m."""
    ransac_distance: float = 0.008
    ransac_iterations: int = 50000
    ransac_confidence: float = 0.999
    icp_distance: float = 0.008
    """Correspondence distance of ICP and of the overlap score, m."""
    icp_iterations: int = 40
    yaw_hypotheses: int = 12
    min_fitness: float = 0.35
    """Smallest symmetric overlap a registration must reach."""
    retries: int = 2
    """Further attempts with coarser voxels and another seed when it does not."""
    max_tilt_deg: float = 20.0
    seed: int = 0


@dc.dataclass
class Hypothesis:
    X: RigidTransform
    fitness: float
    rmse: float
    method: str


@dc.dataclass
class Registration:
    """``X``: the transform that moves source points onto the target (here
    X_W'W: demo table frame to robot world), with its score."""

    X: RigidTransform
    fitness: float
    rmse: float
    method: str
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


def register(source: np.ndarray, target: np.ndarray,
             config: RegistrationConfig | None = None) -> Registration:
    """Registers the ``source`` cloud (N, 3) onto the ``target`` cloud (M, 3)."""
    config = config or RegistrationConfig()
    if len(source) < 10 or len(target) < 10:
        raise RegistrationError(f"too few points to register ({len(source)} demo, "
                                f"{len(target)} observed)")
    best = None
    for attempt in range(1 + config.retries):
        scale = 1.0 + 0.5 * attempt
        hyps = _hypotheses(source, target, config, scale, config.seed + attempt)
        if hyps and (best is None or hyps[0].fitness > best[0].fitness):
            best = hyps
        if best and best[0].fitness >= config.min_fitness:
            h = best[0]
            return Registration(h.X, h.fitness, h.rmse, h.method, attempt + 1, best)
    got = "no upright hypothesis" if not best else f"best overlap {best[0].fitness:.2f}"
    raise RegistrationError(f"registration failed after {1 + config.retries} attempts ({got}; "
                            f"needs {config.min_fitness:.2f})")


def _hypotheses(source, target, config: RegistrationConfig, scale: float,
                seed: int) -> list[Hypothesis]:
    voxel = config.voxel * scale
    src = _cloud(source, voxel, config.normal_radius * scale)
    dst = _cloud(target, voxel, config.normal_radius * scale)
    src_pts, dst_pts = np.asarray(src.points), np.asarray(dst.points)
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

    # Point-to-point: point-to-plane slides freely over flat objects (a coaster).
    icp = reg.TransformationEstimationPointToPoint(False)
    criteria = reg.ICPConvergenceCriteria(max_iteration=config.icp_iterations)
    out = []
    for T0, method in initial:
        if _tilt_deg(T0) > config.max_tilt_deg:
            continue
        result = reg.registration_icp(src, dst, config.icp_distance * scale, T0, icp, criteria)
        T = np.asarray(result.transformation).copy()
        if _tilt_deg(T) > config.max_tilt_deg:
            continue
        fitness, rmse = _overlap(src_pts, dst_pts, T, config.icp_distance)
        out.append(Hypothesis(RigidTransform(T), fitness, rmse, method))
    out.sort(key=lambda h: (-round(h.fitness, 6), h.rmse))
    return out


def yaw_of(X: RigidTransform) -> float:
    """Rotation of X about the world z axis, rad."""
    R = X.rotation().matrix()
    return float(np.arctan2(R[1, 0], R[0, 0]))
