"""The camera's pose refined against the robot's own body in view.

The camera sees part of the arm at the home configuration. Where the arm's
depth points lie is known twice: measured (through the calibrated camera pose
X_WC) and predicted (the Panda's surface at its joint readings). Registering
the first onto the second (point-to-plane ICP) gives the rigid correction
X_W'W of the camera pose in the robot's frame: the hand-eye error, including
what the encoders' offsets move the hand by, which is what a grasp needs.
The table plane (``policy.measured_view``) then fixes the tilt and height
again, which the table constrains better than the small part of the arm.

The correction is used only when it is well supported (enough arm points,
most of them explained after it, clearly more than before it) and moves some point of the workspace by
more than ``PerceptionConfig.self_calibration_min_shift`` plus
``self_calibration_noise_factor`` times the depth noise: with an exact
calibration (where the registration's own error, which grows with the depth
noise, is all it finds) the pose is left as it is (``docs/tuning.md``).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import open3d as o3d
from scipy import ndimage
from pydrake.geometry import Box, Cylinder, Role, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from orion_drake.geometry import depth_to_points
from orion_drake.policy.config import PerceptionConfig
from orion_drake.policy.ik import PANDA_URL
from orion_drake.resources import add_models_package

SPACING = 0.006
"""Spacing of the model's surface points, m."""
WORKSPACE = np.array([[x, y, 0.0] for x in (0.25, 0.75) for y in (-0.4, 0.4)])
"""Corners of the table area within the arm's reach (W, m; the base at the
origin): a correction counts by how far it moves them."""


def _surface_points(shape, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """(points, outward normals) on a primitive's surface in its own frame."""
    if isinstance(shape, Box):
        size = np.array([shape.width(), shape.depth(), shape.height()])
        pts, nrm = [], []
        for axis in range(3):
            a, b = [i for i in range(3) if i != axis]
            ua = np.arange(-size[a] / 2, size[a] / 2 + 1e-9, spacing)
            ub = np.arange(-size[b] / 2, size[b] / 2 + 1e-9, spacing)
            A, B = np.meshgrid(ua, ub)
            for side in (-1, 1):
                p = np.zeros((A.size, 3))
                p[:, a], p[:, b], p[:, axis] = A.ravel(), B.ravel(), side * size[axis] / 2
                n = np.zeros_like(p)
                n[:, axis] = side
                pts.append(p)
                nrm.append(n)
        return np.vstack(pts), np.vstack(nrm)
    if isinstance(shape, Cylinder):
        r, h = shape.radius(), shape.length()
        angles = np.arange(0, 2 * np.pi, spacing / r)
        zs = np.arange(-h / 2, h / 2 + 1e-9, spacing)
        A, Z = np.meshgrid(angles, zs)
        side = np.c_[r * np.cos(A.ravel()), r * np.sin(A.ravel()), Z.ravel()]
        side_n = np.c_[np.cos(A.ravel()), np.sin(A.ravel()), np.zeros(A.size)]
        caps, caps_n = [], []
        for radius in np.arange(spacing, r, spacing):
            t = np.arange(0, 2 * np.pi, spacing / radius)
            for sign in (-1, 1):
                caps.append(np.c_[radius * np.cos(t), radius * np.sin(t), np.full(t.size, sign * h / 2)])
                caps_n.append(np.tile([0.0, 0.0, sign], (t.size, 1)))
        return np.vstack([side] + caps), np.vstack([side_n] + caps_n)
    if isinstance(shape, Sphere):
        n = max(20, int(4 * np.pi * shape.radius() ** 2 / spacing ** 2))
        k = np.arange(n) + 0.5
        phi, theta = np.arccos(1 - 2 * k / n), np.pi * (1 + 5 ** 0.5) * k
        unit = np.c_[np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)]
        return shape.radius() * unit, unit
    return np.zeros((0, 3)), np.zeros((0, 3))


class RobotSurface:
    """Points and normals on the Panda's rendered surface (its perception
    geometry), posed at arm joints ``q`` in W."""

    def __init__(self, X_WBase: RigidTransform = RigidTransform(), finger_q: float = 0.04,
                 spacing: float = SPACING):
        builder = DiagramBuilder()
        self.plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        parser = Parser(self.plant)
        add_models_package(parser.package_map())
        (model,) = parser.AddModels(url=PANDA_URL)
        self.plant.WeldFrames(self.plant.world_frame(),
                              self.plant.GetFrameByName("panda_link0", model), X_WBase)
        self.plant.Finalize()
        self.finger_q = finger_q
        self.context = self.plant.CreateDefaultContext()
        inspector = scene_graph.model_inspector()
        self.parts = []  # (body, points in B, normals in B)
        for geometry in inspector.GetAllGeometryIds(Role.kPerception):
            body = self.plant.GetBodyFromFrameId(inspector.GetFrameId(geometry))
            X_BG = inspector.GetPoseInFrame(geometry)
            p_G, n_G = _surface_points(inspector.GetShape(geometry), spacing)
            if len(p_G):
                self.parts.append((body, X_BG.multiply(p_G.T).T, X_BG.rotation().multiply(n_G.T).T))

    def at(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(points, normals) in W at arm joints ``q`` (rad)."""
        self.plant.SetPositions(self.context, np.r_[np.asarray(q, float)[:7],
                                                    self.finger_q, self.finger_q])
        pts, nrm = [], []
        for body, p_B, n_B in self.parts:
            X_WB = self.plant.EvalBodyPoseInWorld(self.context, body)
            pts.append(X_WB.multiply(p_B.T).T)
            nrm.append(X_WB.rotation().multiply(n_B.T).T)
        return np.vstack(pts), np.vstack(nrm)


@dc.dataclass
class SelfCalibration:
    """The camera pose refined against the arm, and how well it is supported."""

    X_WC: RigidTransform
    applied: bool
    points: int
    """Arm points measured."""
    fitness: float
    """Share of them within the last ICP distance of the arm's surface after the correction."""
    fitness_before: float
    """... and before it."""
    shift: float
    """How far the correction moves the farthest ``WORKSPACE`` corner, m."""
    turn_deg: float
    """The correction's rotation, deg."""

    def to_json(self) -> dict:
        return {"applied": self.applied, "points": self.points, "fitness": round(self.fitness, 3),
                "fitness_before": round(self.fitness_before, 3),
                "shift_mm": round(self.shift * 1000, 2), "turn_deg": round(self.turn_deg, 3)}


def self_calibrate(depth: np.ndarray, K: np.ndarray, X_WC: RigidTransform, robot_mask: np.ndarray,
                   surface: RobotSurface, q: np.ndarray, config: PerceptionConfig,
                   noise: float = 0.0) -> SelfCalibration:
    """The camera pose X_WC corrected by registering the arm's measured depth
    points (``robot_mask`` pixels) onto its surface at joints ``q``;
    ``noise``: the depth noise measured on the table, m."""
    d = np.where(robot_mask & np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    # Not the arm's silhouette: a real camera's depth is least sure there
    # (flying pixels, holes, depth shifted against its edges).
    full = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0)
    spread = ndimage.maximum_filter(full, size=5) - ndimage.minimum_filter(
        np.where(full > 0, full, np.inf), size=5)
    d[spread > config.self_calibration_edge_jump] = 0.0
    p_C, _ = depth_to_points(d, K, stride=2)
    none = SelfCalibration(X_WC, False, len(p_C), 0.0, 0.0, 0.0, 0.0)
    if len(p_C) < config.self_calibration_min_points:
        return none
    p_W = X_WC.multiply(p_C.T).T
    model, normals = surface.at(q)
    source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p_W))
    target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(model))
    target.normals = o3d.utility.Vector3dVector(normals)
    icp = o3d.pipelines.registration
    before = icp.evaluate_registration(source, target, config.self_calibration_distances[-1],
                                       np.eye(4)).fitness
    transform = np.eye(4)
    for k, distance in enumerate(config.self_calibration_distances):
        # Tukey's loss: what the mask holds besides the arm does not pull.
        estimation = (icp.TransformationEstimationPointToPoint() if k == 0 else
                      icp.TransformationEstimationPointToPlane(icp.TukeyLoss(k=distance / 2)))
        result = icp.registration_icp(source, target, distance, transform, estimation,
                                      icp.ICPConvergenceCriteria(max_iteration=50))
        transform = result.transformation
    T = RigidTransform(np.asarray(transform))
    shift = float(np.max(np.linalg.norm(T.multiply(WORKSPACE.T).T - WORKSPACE, axis=1)))
    turn = float(np.degrees(T.rotation().ToAngleAxis().angle()))
    supported = (result.fitness >= config.self_calibration_min_fitness
                 and result.fitness - before >= config.self_calibration_min_gain)
    threshold = config.self_calibration_min_shift + config.self_calibration_noise_factor * noise
    applied = bool(supported and shift > threshold)
    return SelfCalibration(T @ X_WC if applied else X_WC, applied, len(p_C), float(result.fitness),
                           float(before), shift, turn)
