"""The synthetic human demonstrator: renders with Drake a person's right hand
doing a task, and writes an orion-demo/1 folder with ground truth.

The hand enters the view, approaches the target, closes its fingers round it,
carries it along a human path (minimum-jerk segments through an arc, with the
small speed changes and tremor of a real hand), sets it down on the reference,
opens and leaves. The scene differs from the robot's: another table and
background, another light, a tripod camera at another height and angle, another
layout and, optionally, another object instance.

Demo world D (written as W in gt.json): the table top is z = 0, the person
stands at -x. Times in seconds, lengths in metres.
"""

from __future__ import annotations

import dataclasses as dc
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Box,
    ClippingRange,
    ColorRenderCamera,
    Cylinder,
    DepthRange,
    DepthRenderCamera,
    LightParameter,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
)
from pydrake.geometry import Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo as DrakeCameraInfo
from pydrake.geometry import (
    GeometryInstance,
    IllustrationProperties,
    PerceptionProperties,
    RenderLabel,
)
from tqdm import tqdm

from orion_drake.errors import OrionError
from orion_drake.geometry import look_at
from orion_drake.synth.hand import HumanHand
from orion_drake.synth.settings import SETTINGS, Setting, get_setting
from orion_drake.synth.textures import write_texture
from orion_drake.tasks import get_task
from orion_drake.tasks.base import DemoObject, DemoStep
from orion_drake.video import CameraInfo, DemoWriter

WIDTH, HEIGHT, FPS = 640, 480, 30
FX = FY = 615.0
DEPTH_SCALE = 0.001
RENDERER = "synth_vtk"
TABLE_SIZE = (1.2, 0.9)
WORKSPACE = ((-0.12, 0.12), (-0.20, 0.20))
"""x and y ranges of object centres on the demo table, m."""
WORKSPACE_MANY = ((-0.17, 0.17), (-0.28, 0.28))
"""The same for tasks with more than two objects, m."""
PERSON_DIRECTION = np.array([-1.0, 0.0, 0.0])
"""Where the person stands, seen from the workspace."""


@dc.dataclass
class DemoSpec:
    """What to synthesize."""

    task: str = "mug_on_coaster"
    seed: int = 0
    setting: str = "kitchen"
    depth: bool = True
    depth_noise: bool = False
    """Add D435-like noise (grows with depth squared), holes and flying
    pixels at edges (``orion_drake.sensors``, as on the robot's camera)."""
    novel_instance: bool = False
    """Draw another instance of the target (colour, size)."""


# ----------------------------------------------------------------------------
# Motion
# ----------------------------------------------------------------------------

def min_jerk(s: np.ndarray | float) -> np.ndarray | float:
    """Minimum-jerk progress 10 s^3 - 15 s^4 + 6 s^5 on [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10 - 15 * s + 6 * s ** 2)


def _slerp_R(R0: RotationMatrix, R1: RotationMatrix, s: float) -> RotationMatrix:
    aa = R0.InvertAndCompose(R1).ToAngleAxis()
    from pydrake.common.eigen_geometry import AngleAxis

    return R0 @ RotationMatrix(AngleAxis(s * aa.angle(), aa.axis()))


@dc.dataclass
class Segment:
    """One phase of the hand's motion from ``t0`` for ``duration`` s: the palm
    frame follows a smooth curve from X0 through the ``via`` points to X1
    (Catmull-Rom, by arc length) with minimum-jerk progress, orientation by
    SLERP, finger closure from c0 to c1."""

    name: str
    t0: float
    duration: float
    X0: RigidTransform
    X1: RigidTransform
    via: np.ndarray | None = None
    """(M, 3) points the palm passes through, m."""
    c0: float = 0.0
    c1: float = 0.0
    tremor: bool = True
    warp: tuple[float, float] = (0.0, 0.0)
    """Amplitudes of two speed changes along the way (|a1| + |a2| < 1 keeps
    the motion monotonic)."""

    def __post_init__(self):
        points = [self.X0.translation()]
        if self.via is not None:
            points += list(np.atleast_2d(self.via))
        points.append(self.X1.translation())
        self._path = _catmull_rom(np.array(points))
        seg = np.linalg.norm(np.diff(self._path, axis=0), axis=1)
        self._arc = np.r_[0.0, np.cumsum(seg)]

    def at(self, t: float) -> tuple[RigidTransform, float]:
        tau = np.clip((t - self.t0) / self.duration, 0.0, 1.0)
        a1, a2 = self.warp
        tau = tau + a1 * np.sin(2 * np.pi * tau) / (2 * np.pi) + a2 * np.sin(4 * np.pi * tau) / (4 * np.pi)
        s = float(min_jerk(tau))
        if self._arc[-1] < 1e-9:
            p = self._path[0]
        else:
            target = s * self._arc[-1]
            p = np.array([np.interp(target, self._arc, self._path[:, d]) for d in range(3)])
        R = _slerp_R(self.X0.rotation(), self.X1.rotation(), s)
        closure = self.c0 + (self.c1 - self.c0) * s
        return RigidTransform(R, p), closure


def _catmull_rom(points: np.ndarray, samples: int = 60) -> np.ndarray:
    """A dense polyline through ``points`` (uniform Catmull-Rom spline)."""
    if len(points) == 2:
        return np.linspace(points[0], points[1], samples)
    padded = np.vstack([2 * points[0] - points[1], points, 2 * points[-1] - points[-2]])
    out = []
    for i in range(1, len(padded) - 2):
        p0, p1, p2, p3 = padded[i - 1:i + 3]
        for u in np.linspace(0.0, 1.0, samples, endpoint=False):
            out.append(0.5 * ((2 * p1) + (-p0 + p2) * u + (2 * p0 - 5 * p1 + 4 * p2 - p3) * u ** 2
                              + (-p0 + 3 * p1 - 3 * p2 + p3) * u ** 3))
    out.append(points[-1])
    return np.array(out)


@dc.dataclass
class HandTimeline:
    segments: list[Segment]
    grasp_time: float
    release_time: float
    X_HO: RigidTransform
    """Pose of the target in the palm frame while held."""

    @property
    def duration(self) -> float:
        """The time its last segment ends, s (from the demo's start)."""
        last = self.segments[-1]
        return last.t0 + last.duration

    def at(self, t: float) -> tuple[RigidTransform, float, bool]:
        for seg in self.segments:
            if t < seg.t0 + seg.duration:
                X, c = seg.at(t)
                return X, c, seg.tremor
        X, c = self.segments[-1].at(t)
        return X, c, self.segments[-1].tremor


def grasp_pose(X_WO: RigidTransform, obj: DemoObject, approach: np.ndarray,
               palm_thickness: float) -> RigidTransform:
    """Palm pose wrapping the object's body from the side ``approach`` (unit,
    horizontal, from the object's axis to the palm), thumb up."""
    u = approach / np.linalg.norm(approach)
    z_H = -u
    x_H = np.array([0.0, 0.0, 1.0])
    y_H = np.cross(z_H, x_H)
    height = min(0.53 * obj.height, obj.height - 0.035)
    p = X_WO.translation() + (obj.grasp_radius + palm_thickness / 2) * u + [0, 0, height]
    return RigidTransform(RotationMatrix(np.column_stack([x_H, y_H, z_H])), p)


def plan_hand_motion(rng: np.random.Generator, X_WT: RigidTransform, target: DemoObject,
                     X_WT_goal: RigidTransform, approach: np.ndarray, palm_thickness: float,
                     X_start: RigidTransform, X_exit: RigidTransform,
                     t0: float = 0.0, release: bool = True) -> HandTimeline:
    """Timeline of a pick-and-place by hand from time ``t0`` (s): target from
    X_WT to X_WT_goal, the hand coming from X_start and going to X_exit
    (``release`` False: pouring; it holds the target at the goal to the end)."""
    up = np.array([0.0, 0.0, 1.0])
    X_grasp = grasp_pose(X_WT, target, approach, palm_thickness)
    X_HO = X_grasp.InvertAndCompose(X_WT)
    X_place = X_WT_goal @ X_HO.inverse()
    u0 = approach / np.linalg.norm(approach)
    u1 = X_place.rotation() @ (X_grasp.rotation().inverse() @ u0)

    def shifted(X, d):
        return RigidTransform(X.rotation(), X.translation() + d)

    X_pre = shifted(X_grasp, 0.07 * u0 + 0.035 * up)
    lift = float(rng.uniform(0.10, 0.14))
    X_lift = shifted(X_grasp, lift * up)
    X_above = shifted(X_place, 0.06 * up)
    X_back = shifted(X_place, 0.08 * u1 + 0.05 * up)

    def d(nominal):  # A person's timing varies from phase to phase.
        return float(nominal * rng.uniform(0.88, 1.12))

    def warp():
        a1 = float(rng.uniform(-0.2, 0.2))
        return a1, float(rng.uniform(-0.15, 0.15))

    segments = []
    t = t0

    def add(name, duration, X0, X1, via=None, c0=0.0, c1=0.0, tremor=True, speed_change=True):
        nonlocal t
        segments.append(Segment(name, t, duration, X0, X1, via, c0, c1, tremor,
                                warp() if speed_change else (0.0, 0.0)))
        t += duration

    enter_via = 0.5 * (X_start.translation() + X_pre.translation()) + [0, 0, 0.10]
    add("enter", d(1.0), X_start, X_pre, enter_via)
    add("approach", d(0.45), X_pre, X_grasp, tremor=False)
    add("close", d(0.30), X_grasp, X_grasp, c0=0.0, c1=1.0, tremor=False, speed_change=False)
    grasp_time = t
    add("hold", d(0.15), X_grasp, X_grasp, c0=1.0, c1=1.0, tremor=False, speed_change=False)
    # Lift, arc over and set down: one smooth human movement.
    top = 0.5 * (X_lift.translation() + X_above.translation()) + [0, 0, float(rng.uniform(0.03, 0.07))]
    add("transport", d(1.9), X_grasp, X_place, np.array([X_lift.translation(), top, X_above.translation()]),
        c0=1.0, c1=1.0, tremor=False)
    add("settle", d(0.15), X_place, X_place, c0=1.0, c1=1.0, tremor=False, speed_change=False)
    if not release:
        add("pour", d(1.2), X_place, X_place, c0=1.0, c1=1.0, tremor=False, speed_change=False)
        return HandTimeline(segments, grasp_time, float("inf"), X_HO)
    release_time = t
    add("open", d(0.30), X_place, X_place, c0=1.0, c1=0.0, tremor=False, speed_change=False)
    add("back", d(0.35), X_place, X_back, tremor=False)
    exit_via = 0.5 * (X_back.translation() + X_exit.translation()) + [0, 0, 0.08]
    add("leave", d(0.8), X_back, X_exit, exit_via)
    return HandTimeline(segments, grasp_time, release_time, X_HO)


def _tremor(t: float, phases: np.ndarray, amplitude: float = 0.0015) -> np.ndarray:
    """A hand's small unsteadiness: a few incommensurate sines, m."""
    freqs = np.array([1.3, 2.9, 4.7])
    return amplitude * np.array([np.sum(np.sin(2 * np.pi * freqs * t + phases[k])) / 3
                                 for k in range(3)])


# ----------------------------------------------------------------------------
# Scene
# ----------------------------------------------------------------------------

def _visual(name: str, shape, X_PG: RigidTransform, rgb, texture: Path | None,
            label: RenderLabel) -> GeometryInstance:
    """A geometry drawn in Meshcat and by the renderer, optionally textured."""
    instance = GeometryInstance(X_PG, shape, name)
    for props in (IllustrationProperties(), PerceptionProperties()):
        props.AddProperty("phong", "diffuse", Rgba(*rgb, 1.0))
        if texture is not None and isinstance(props, PerceptionProperties):
            props.AddProperty("phong", "diffuse_map", str(texture))
        if isinstance(props, PerceptionProperties):
            props.AddProperty("label", "id", label)
            instance.set_perception_properties(props)
        else:
            instance.set_illustration_properties(props)
    return instance


class DemoScene:
    """The rendering scene: static setting, task objects and the hand as free
    bodies whose poses are set frame by frame (no physics)."""

    def __init__(self, setting: Setting, objects: dict[str, DemoObject], hand: HumanHand,
                 rng: np.random.Generator, texture_dir: Path, layout: dict[str, RigidTransform],
                 X_WC: RigidTransform):
        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        plant, sg = self.plant, self.scene_graph
        _add_setting(plant, setting, rng, texture_dir)
        self.prop_poses = _add_props(plant, setting, objects, rng, layout, X_WC)
        """Pose X_WP of each distractor on the table, by prop name."""
        self.object_bodies = {}
        for name, obj in objects.items():
            body = plant.AddRigidBody(name, plant.AddModelInstance(name), _unit_inertia())
            for k, (shape, X_OG, rgba) in enumerate(obj.shapes):
                plant.RegisterVisualGeometry(body, X_OG, shape, f"{name}_{k}", np.array(rgba))
            self.object_bodies[name] = body
        self.hand = hand
        self.hand_bodies = hand.add_to_plant(plant, setting.skin_tone, setting.sleeve)
        plant.Finalize()
        sg.AddRenderer(RENDERER, MakeRenderEngineVtk(_render_params(setting, X_WC)))
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        self.sg_context = sg.GetMyContextFromRoot(self.context)
        core = RenderCameraCore(RENDERER, DrakeCameraInfo(WIDTH, HEIGHT, FX, FY, (WIDTH - 1) / 2,
                                                          (HEIGHT - 1) / 2),
                                ClippingRange(0.02, 8.0), RigidTransform())
        self.color_camera = ColorRenderCamera(core, False)
        self.depth_camera = DepthRenderCamera(core, DepthRange(0.05, 5.0))

    def set_poses(self, object_poses: dict[str, RigidTransform],
                  hand_poses: dict[str, RigidTransform]) -> None:
        for name, X in object_poses.items():
            self.plant.SetFreeBodyPose(self.plant_context, self.object_bodies[name], X)
        for name, X in hand_poses.items():
            self.plant.SetFreeBodyPose(self.plant_context, self.hand_bodies[name], X)

    def render(self, X_WC: RigidTransform, depth: bool):
        query = self.scene_graph.get_query_output_port().Eval(self.sg_context)
        world = self.scene_graph.world_frame_id()
        rgb = query.RenderColorImage(self.color_camera, world, X_WC).data[:, :, :3].copy()
        d = query.RenderDepthImage(self.depth_camera, world, X_WC).data[:, :, 0].copy() if depth else None
        return rgb, d

    def render_labels(self, X_WC: RigidTransform) -> np.ndarray:
        query = self.scene_graph.get_query_output_port().Eval(self.sg_context)
        return query.RenderLabelImage(self.color_camera, self.scene_graph.world_frame_id(),
                                      X_WC).data[:, :, 0].copy()

    def label_of(self, name: str) -> int:
        """The label-image value of a task object (its body index)."""
        return int(self.object_bodies[name].index())


def _distance_to_segment(p, a, b) -> float:
    ab = b - a
    s = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + s * ab)))


def _unit_inertia():
    from pydrake.multibody.tree import SpatialInertia, UnitInertia

    return SpatialInertia(0.1, np.zeros(3), UnitInertia.SolidSphere(0.02))


def _add_static(plant, name: str, shape, X_WG: RigidTransform, rgb, texture: Path | None = None):
    """A visual geometry fixed to the world (label: don't care)."""
    return plant.RegisterVisualGeometry(
        plant.world_body(), _visual(name, shape, X_WG, rgb, texture, RenderLabel.kDontCare))


def _add_setting(plant, setting: Setting, rng: np.random.Generator, texture_dir: Path) -> None:
    """The setting's static scene: the table (top at z = 0), the ground, the
    walls or, outdoors, a hedge and a far fence; textures from ``rng``."""
    t_lo, t_hi = setting.table_tint
    table_tex = write_texture(texture_dir, "table", setting.table_texture, rng, **(
        {"dark": t_lo, "light": t_hi} if setting.table_texture not in ("tiles",) else {}))
    _add_static(plant, "table", Box(TABLE_SIZE[0], TABLE_SIZE[1], 0.04),
                RigidTransform([0, 0, -0.02]), (1, 1, 1), table_tex)
    ground_kind, ground_tint = setting.ground
    kwargs = {}
    if ground_kind == "tiles":
        kwargs = {"base": ground_tint[1], "grout": tuple(0.6 * c for c in ground_tint[1])}
    elif ground_tint:
        kwargs = {"dark": ground_tint[0], "light": ground_tint[1]}
    ground_tex = write_texture(texture_dir, "ground", ground_kind, rng, **kwargs)
    _add_static(plant, "ground", Box(6.0, 6.0, 0.02), RigidTransform([0, 0, -0.76]), (1, 1, 1), ground_tex)
    for k, (kind, tint) in enumerate(setting.walls):
        kwargs = {"base": tint[1], "grout": tuple(0.7 * c for c in tint[1])} if kind == "tiles" \
            else {"dark": tint[0], "light": tint[1]}
        tex = write_texture(texture_dir, f"wall{k}", kind, rng, **kwargs)
        if k == 0:  # behind the person
            _add_static(plant, f"wall{k}", Box(0.02, 4.0, 3.0), RigidTransform([-1.1, 0, 0.7]), (1, 1, 1), tex)
        else:  # to the side
            _add_static(plant, f"wall{k}", Box(4.0, 0.02, 3.0), RigidTransform([0, 1.3, 0.7]), (1, 1, 1), tex)
    if not setting.walls:  # outdoors: a hedge and a far fence for depth cues
        _add_static(plant, "hedge", Box(0.4, 5.0, 0.9), RigidTransform([-2.2, 0, -0.3]), (0.18, 0.36, 0.12))
        _add_static(plant, "fence", Box(5.0, 0.05, 0.5), RigidTransform([0, 2.4, -0.4]), (0.60, 0.50, 0.38))


def _add_props(plant, setting: Setting, objects: dict[str, DemoObject], rng: np.random.Generator,
               layout: dict[str, RigidTransform], X_WC: RigidTransform) -> dict[str, RigidTransform]:
    """Props (distractors) on the table, away from the task objects and out
    of the line of sight from the camera to the workspace; returns their
    poses X_WP by name (a prop with no room is left out)."""
    prop_poses = {}
    taken = [(X.translation()[:2], objects[n].footprint_radius) for n, X in layout.items()]
    eye = X_WC.translation()[:2]
    centre = np.mean([c for c, _ in taken], axis=0)
    for prop in setting.props:
        r_prop = 0.5 * np.hypot(*prop.size[:2]) if prop.shape == "box" else prop.size[0]
        for _ in range(500):
            xy = np.array([rng.uniform(-0.45, 0.45), rng.uniform(-0.35, 0.35)])
            if all(np.linalg.norm(xy - c) > r + r_prop + 0.05 for c, r in taken) \
                    and _distance_to_segment(xy, eye, centre) > r_prop + 0.15 \
                    and np.linalg.norm(xy - eye) > np.linalg.norm(centre - eye) - 0.05 \
                    and abs(xy[0]) + r_prop < TABLE_SIZE[0] / 2 and abs(xy[1]) + r_prop < TABLE_SIZE[1] / 2:
                break
        else:
            continue  # No room: leave the prop out (it is decoration only).
        taken.append((xy, r_prop))
        height = prop.size[2] if prop.shape == "box" else prop.size[1]
        shape = Box(*prop.size) if prop.shape == "box" else Cylinder(*prop.size)
        X = RigidTransform(RotationMatrix.MakeZRotation(rng.uniform(-np.pi, np.pi)),
                           [xy[0], xy[1], height / 2])
        _add_static(plant, f"prop_{prop.name}", shape, X, prop.colour)
        prop_poses[prop.name] = X
    return prop_poses


def _render_params(setting: Setting, X_WC: RigidTransform) -> RenderEngineVtkParams:
    """The VTK renderer of the setting: its background, lights (and a soft
    light from the camera, as the room's walls would scatter) and shadows."""
    params = RenderEngineVtkParams()
    params.default_clear_color = list(setting.background)
    lights = [
        LightParameter(type=l.kind, color=Rgba(*l.colour, 1.0), intensity=l.intensity,
                       direction=np.asarray(l.direction, float),
                       position=np.asarray(l.position, float), frame="world",
                       attenuation_values=[1.0, 0.0, 0.0])
        for l in setting.lights]
    lights.append(LightParameter(type="directional", color=Rgba(1, 1, 1, 1),
                                 intensity=0.45, frame="world",
                                 direction=X_WC.rotation().col(2)))
    params.lights = lights  # (A copy: appending to params.lights would be lost.)
    params.cast_shadows = setting.shadows
    params.shadow_map_size = 512
    return params


# ----------------------------------------------------------------------------
# Depth noise
# ----------------------------------------------------------------------------

def add_depth_noise(depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """RealSense-D435-like depth (``orion_drake.sensors``, its typical
    figures: 3.6 mm at 1 m, growing as z^2; holes and flying pixels at depth
    edges, 1 mm steps), 0 where there is no reading."""
    from orion_drake.sensors import DepthNoiseConfig, measure_depth

    K = np.array([[FX, 0.0, (WIDTH - 1) / 2], [0.0, FY, (HEIGHT - 1) / 2], [0.0, 0.0, 1.0]])
    return measure_depth(depth, np.ones(depth.shape), K, DepthNoiseConfig(), rng)


# ----------------------------------------------------------------------------
# Synthesis
# ----------------------------------------------------------------------------

def _project(X_WC: RigidTransform, p_W: np.ndarray) -> np.ndarray:
    p_C = X_WC.inverse() @ np.asarray(p_W, float)
    return np.array([FX * p_C[0] / p_C[2] + (WIDTH - 1) / 2, FY * p_C[1] / p_C[2] + (HEIGHT - 1) / 2,
                     p_C[2]])


def _in_view(X_WC, p_W, margin=0.0) -> bool:
    u, v, z = _project(X_WC, p_W)
    return z > 0.05 and -margin <= u <= WIDTH - 1 + margin and -margin <= v <= HEIGHT - 1 + margin


def _sample_layout(rng, task, objects, steps) -> tuple[dict[str, RigidTransform], np.ndarray]:
    """Object poses on the demo table and the approach direction of the hand."""
    names = list(objects)
    area = WORKSPACE if len(names) <= 2 else WORKSPACE_MANY
    for _ in range(2000):
        centres = {n: np.array([rng.uniform(*area[0]), rng.uniform(*area[1])]) for n in names}
        ok = all(np.linalg.norm(centres[a] - centres[b]) >= objects[a].footprint_radius
                 + objects[b].footprint_radius + 0.06
                 for i, a in enumerate(names) for b in names[i + 1:])
        if ok:
            break
    else:  # pragma: no cover
        raise OrionError("could not sample a demonstration layout")
    # The right hand comes from the person's right (palm on that side of the
    # object, fingers pointing away from the person); a handle points away from it.
    psi = rng.uniform(np.radians(-25), np.radians(25))
    approach = RotationMatrix.MakeZRotation(psi) @ np.cross(np.array([0.0, 0.0, 1.0]), PERSON_DIRECTION)
    layout = {}
    for n in names:
        yaw = rng.uniform(-np.pi, np.pi)
        if objects[n].handle_yaw is not None:
            away = np.arctan2(-approach[1], -approach[0])
            yaw = away - objects[n].handle_yaw + rng.uniform(np.radians(-30), np.radians(30))
        layout[n] = RigidTransform(RotationMatrix.MakeZRotation(yaw), [*centres[n], 0.0])
    return layout, approach


def _sample_camera(rng, setting: Setting, points_W: list[np.ndarray]) -> RigidTransform:
    centre = np.mean(points_W, axis=0)
    # A wide layout (a long-horizon task) may need the tripod further back.
    for scale in (1.0, 1.15, 1.3, 1.5):
        for _ in range(200):
            a = rng.uniform(*setting.camera_azimuth)
            dist = scale * rng.uniform(*setting.camera_distance)
            h = scale * rng.uniform(*setting.camera_height)
            eye = centre + [dist * np.cos(a), dist * np.sin(a), h]
            X_WC = look_at(eye, centre + [0, 0, 0.05])
            if all(_in_view(X_WC, p, margin=-40) for p in points_W):
                return X_WC
    raise OrionError(f"setting {setting.name}: no camera pose sees the whole workspace")


def _off_view_point(X_WC, start: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """The first point from ``start`` along ``direction`` outside the image,
    with some margin (where the hand enters or leaves)."""
    for k in range(1, 200):
        p = start + 0.02 * k * direction
        if not _in_view(X_WC, p, margin=200):
            return p + 0.10 * direction
    return start + 4.0 * direction


@dc.dataclass
class DemoPlan:
    """Everything about a demonstration but its pixels: the scene, the camera,
    the per-frame poses and the ground truth, all from the spec's seed."""

    spec: DemoSpec
    setting: Setting
    objects: dict[str, DemoObject]
    hand: HumanHand
    layout: dict[str, RigidTransform]
    X_WC: RigidTransform
    target: str
    reference: str
    object_poses: dict[str, list[RigidTransform]]
    hand_poses: list[RigidTransform]
    closures: list[float]
    grip_closed: list[bool]
    fingertips_W: np.ndarray
    steps: list[dict]
    grasp_radii: list[float]
    """Per frame, the grasp radius of the object the hand reaches for (m)."""
    scene_rng: np.random.Generator
    """Seeded generator for the scene's textures and props."""

    @property
    def num_frames(self) -> int:
        return len(self.hand_poses)

    def camera_info(self) -> CameraInfo:
        return CameraInfo(width=WIDTH, height=HEIGHT, fx=FX, fy=FY, cx=(WIDTH - 1) / 2,
                          cy=(HEIGHT - 1) / 2, fps=FPS,
                          depth_scale=DEPTH_SCALE if self.spec.depth else None,
                          X_WC=self.X_WC.GetAsMatrix4())

    def meta_json(self) -> dict:
        moves = [f"the {self.objects[s['target']].description} on the "
                 f"{self.objects[s['reference']].description}" for s in self.steps]
        return {"objects": [o.description for o in self.objects.values()],
                "description": f"A person puts {', then '.join(moves)}."}

    def gt_json(self, prop_poses: dict[str, RigidTransform]) -> dict:
        def rows(poses):
            return [X.GetAsMatrix4().ravel().round(6).tolist() for X in poses]

        return {
            "frames": self.num_frames,
            "objects": {n: {"X_WO": rows(self.object_poses[n]),
                            "description": self.objects[n].description} for n in self.objects},
            "steps": self.steps,
            "hand": {"grip_closed": self.grip_closed, "X_WH": rows(self.hand_poses),
                     "closure": np.round(self.closures, 4).tolist(),
                     "fingertips_W": np.round(self.fingertips_W, 5).tolist()},
            "setting": self.setting.name, "seed": self.spec.seed,
            "novel_instance": self.spec.novel_instance,
            "distractors": {k: v.GetAsMatrix4().ravel().round(6).tolist()
                            for k, v in prop_poses.items()},
        }


def plan_demo(spec: DemoSpec) -> DemoPlan:
    """Samples the scene and the person's motion of ``spec`` (deterministic):
    the task's steps one after another, the hand going straight from one
    step's release to the next step's grasp."""
    task = get_task(spec.task)
    setting = get_setting(spec.setting)
    setting_index = list(SETTINGS).index(setting.name)
    rng = np.random.default_rng([spec.seed, setting_index, 7919])
    objects = task.demo_objects(rng if spec.novel_instance else None)
    demo_steps = _demo_steps(spec.task, task, objects)
    steps = [(st.target, st.reference, st.place_offset) for st in demo_steps]
    hand = HumanHand(scale=float(rng.uniform(0.95, 1.05)))
    layout, approach = _sample_layout(rng, task, objects, steps)
    goals = _step_goals(rng, objects, layout, demo_steps)
    X_WC = _sample_camera(rng, setting, _workspace_points(objects, layout, demo_steps, goals))
    timelines = _hand_timelines(rng, objects, layout, demo_steps, goals, approach,
                                hand.palm_size[2], X_WC)
    frames = _frame_poses(rng, hand, objects, layout, demo_steps, goals, timelines)
    steps_gt = _steps_ground_truth(layout, demo_steps, goals, timelines, frames)
    return DemoPlan(spec, setting, objects, hand, layout, X_WC, steps[0][0], steps[0][1],
                    frames.object_poses, frames.hand_poses, frames.closures, frames.grip_closed,
                    np.array(frames.fingertips_W), steps_gt, frames.grasp_radii, rng)


def _demo_steps(task_name: str, task, objects: dict[str, DemoObject]) -> list[DemoStep]:
    """The task's demonstration steps, checked: at least one, only the last
    pouring, every object one of the demo's."""
    demo_steps = [st if isinstance(st, DemoStep) else DemoStep(*st) for st in task.demo_steps()]
    if not demo_steps:
        raise OrionError(f"task {task_name}: no demonstration steps")
    if any(st.pour is not None for st in demo_steps[:-1]):
        raise OrionError(f"task {task_name}: only the last demonstration step may pour")
    for st in demo_steps:
        for name in (st.target, st.reference):
            if name not in objects:
                raise OrionError(f"task {task_name}: step object '{name}' has no demo object")
    return demo_steps


def _step_goals(rng: np.random.Generator, objects: dict[str, DemoObject],
                layout: dict[str, RigidTransform], demo_steps: list[DemoStep]) -> list[RigidTransform]:
    """Where each step sets its target X_WT (on the reference where it
    stands then, jittered and turned a little; a pour holds the target's
    opening over the place point, tilted about its y axis)."""
    current = dict(layout)
    goals = []
    for st in demo_steps:
        reference = objects[st.reference]
        X_WR = current[st.reference]
        jitter = rng.uniform(-0.008, 0.008, size=2)
        turn = rng.uniform(np.radians(-20), np.radians(20))
        offset = reference.place_offset if st.place_offset is None else st.place_offset
        p_place = X_WR.multiply(np.r_[offset, 0.0])
        R_goal = RotationMatrix.MakeZRotation(turn) @ current[st.target].rotation()
        X_goal = RigidTransform(R_goal, p_place + [jitter[0], jitter[1], reference.top_height])
        if st.pour is not None:
            point, tilt, height = st.pour
            R_pour = R_goal @ RotationMatrix.MakeYRotation(tilt)
            p_point = p_place + [jitter[0], jitter[1], reference.top_height + height]
            X_goal = RigidTransform(R_pour, p_point - R_pour.multiply(np.asarray(point, float)))
        goals.append(X_goal)
        current[st.target] = X_goal
    return goals


def _workspace_points(objects: dict[str, DemoObject], layout: dict[str, RigidTransform],
                      demo_steps: list[DemoStep], goals: list[RigidTransform]) -> list[np.ndarray]:
    """Points p_W the camera must see: round the foot and the top of every
    object where it starts and where each step sets it, m."""
    points = []
    for name, X in list(layout.items()) + [(st.target, X) for st, X in zip(demo_steps, goals)]:
        for ang in np.linspace(0, 2 * np.pi, 8, endpoint=False):
            r = objects[name].footprint_radius
            points.append(X.translation() + [r * np.cos(ang), r * np.sin(ang), 0.0])
            points.append(X.translation() + [r * np.cos(ang), r * np.sin(ang), objects[name].height])
    return points


def _hand_timelines(rng: np.random.Generator, objects: dict[str, DemoObject],
                    layout: dict[str, RigidTransform], demo_steps: list[DemoStep],
                    goals: list[RigidTransform], approach: np.ndarray, palm: float,
                    X_WC: RigidTransform) -> list[HandTimeline]:
    """One hand timeline per step, each starting where the last ended: the
    hand enters from out of view, goes over to the next target between steps,
    and leaves the view after the last (``palm``: palm thickness, m)."""
    away = PERSON_DIRECTION + 0.8 * approach + np.array([0, 0, 0.5])
    away /= np.linalg.norm(away)
    timelines = []
    X_start = None
    pose_before = dict(layout)
    for k, (st, X_goal) in enumerate(zip(demo_steps, goals)):
        X_WT = pose_before[st.target]
        X_grasp = grasp_pose(X_WT, objects[st.target], approach, palm)
        if X_start is None:
            X_start = RigidTransform(X_grasp.rotation(),
                                     _off_view_point(X_WC, X_grasp.translation(), away))
        if k + 1 < len(demo_steps):
            # Between steps the hand goes over to the next target.
            next_target = demo_steps[k + 1].target
            X_next = grasp_pose(goals[k] if next_target == st.target else pose_before[next_target],
                                objects[next_target], approach, palm)
            p_mid = 0.5 * (X_goal.translation() + X_next.translation()) + [0, 0, 0.16]
            X_exit = RigidTransform(X_next.rotation(), p_mid)
        else:
            X_exit = RigidTransform(X_grasp.rotation(), _off_view_point(
                X_WC, X_goal.translation() + [0, 0, 0.1], away))
        t0 = timelines[-1].duration if timelines else 0.0
        timelines.append(plan_hand_motion(rng, X_WT, objects[st.target], X_goal, approach,
                                          palm, X_start, X_exit, t0=t0, release=st.pour is None))
        pose_before[st.target] = X_goal
        X_start = X_exit
    return timelines


@dc.dataclass
class _FramePoses:
    """Per video frame (at ``FPS``): the hand and the objects."""

    hand_poses: list[RigidTransform] = dc.field(default_factory=list)
    """X_WH, the palm in the demo world."""
    closures: list[float] = dc.field(default_factory=list)
    """Finger closure, 0 (open) to 1 (closed)."""
    grip_closed: list[bool] = dc.field(default_factory=list)
    """Whether the hand holds an object."""
    fingertips_W: list[np.ndarray] = dc.field(default_factory=list)
    """The fingertips' positions in the demo world, m."""
    grasp_radii: list[float] = dc.field(default_factory=list)
    """The grasp radius of the object the hand reaches for, m."""
    object_poses: dict[str, list[RigidTransform]] = dc.field(default_factory=dict)
    """X_WO per object name."""


def _frame_poses(rng: np.random.Generator, hand: HumanHand, objects: dict[str, DemoObject],
                 layout: dict[str, RigidTransform], demo_steps: list[DemoStep],
                 goals: list[RigidTransform], timelines: list[HandTimeline]) -> _FramePoses:
    """Samples the timelines at every frame: the hand (with tremor where its
    segment has some), and each object where it stands, in the hand while
    held, or at its goal once let go."""
    num_frames = int(np.ceil(timelines[-1].duration * FPS))
    tremor_phases = rng.uniform(0, 2 * np.pi, size=(3, 3))
    out = _FramePoses(object_poses={n: [] for n in objects})
    for i in range(num_frames):
        t = i / FPS
        k_active = next((k for k, tl in enumerate(timelines) if t < tl.duration), len(timelines) - 1)
        X_WH, closure, tremor = timelines[k_active].at(t)
        if tremor:
            X_WH = RigidTransform(X_WH.rotation(), X_WH.translation() + _tremor(t, tremor_phases))
        held_any = False
        for name in objects:
            X = layout[name]
            for st, tl, X_goal in zip(demo_steps, timelines, goals):
                if name != st.target or t < tl.grasp_time:
                    continue
                if t < tl.release_time:
                    X = X_WH @ tl.X_HO
                    held_any = True
                else:
                    X = X_goal
            out.object_poses[name].append(X)
        radius = objects[demo_steps[k_active].target].grasp_radius
        out.hand_poses.append(X_WH)
        out.closures.append(float(closure))
        out.grip_closed.append(bool(held_any))
        out.grasp_radii.append(float(radius))
        out.fingertips_W.append(hand.fingertips_W(X_WH, closure, radius))
    return out


def _steps_ground_truth(layout: dict[str, RigidTransform], demo_steps: list[DemoStep],
                        goals: list[RigidTransform], timelines: list[HandTimeline],
                        frames: _FramePoses) -> list[dict]:
    """Ground-truth events of each step (gt.json), read off the per-frame
    poses: grasp and release frames, and the frames the target's motion
    starts (it is lifted) and ends (it reaches its goal, within 1 mm)."""
    num_frames, object_poses = len(frames.hand_poses), frames.object_poses
    times = np.arange(num_frames) / FPS
    steps_gt = []
    rest = dict(layout)
    for st, tl, X_goal in zip(demo_steps, timelines, goals):
        grasp_frame = int(np.argmax(times >= tl.grasp_time))
        # A pour keeps holding: its release frame is the video's length.
        release_frame = int(np.argmax(times >= tl.release_time)) if np.isfinite(tl.release_time) \
            else num_frames
        z_rest = rest[st.target].translation()[2]
        heights = np.array([X.translation()[2] for X in object_poses[st.target]])
        lifted = np.nonzero((heights > z_rest + 0.002) & (np.arange(num_frames) >= grasp_frame))[0]
        motion_start = int(lifted[0])
        final = X_goal.translation()
        motion_end = next(i for i, X in enumerate(object_poses[st.target])
                          if i > motion_start and np.linalg.norm(X.translation() - final) < 1e-3)
        steps_gt.append({"target": st.target, "reference": st.reference,
                         "motion_start_frame": motion_start, "motion_end_frame": int(motion_end),
                         "grasp_frame": grasp_frame, "release_frame": release_frame})
        rest[st.target] = X_goal
    return steps_gt


def synthesize(spec: DemoSpec, out: str | Path, *, overwrite: bool = False,
               progress: bool = True) -> dict:
    """Renders the demonstration ``spec`` to the folder ``out`` (written to a
    temporary folder, renamed when complete). Returns a summary: frames,
    seconds of video, wall and render times."""
    t_start = time.perf_counter()
    plan = plan_demo(spec)
    setting_index = list(SETTINGS).index(plan.setting.name)
    t_render = 0.0
    with tempfile.TemporaryDirectory(prefix="orion_textures_") as texture_dir:
        scene = DemoScene(plan.setting, plan.objects, plan.hand, plan.scene_rng,
                          Path(texture_dir), plan.layout, plan.X_WC)
        noise_rng = np.random.default_rng([spec.seed, setting_index, 104729])
        with DemoWriter(out, plan.camera_info(), with_depth=spec.depth, overwrite=overwrite) as writer:
            for i in tqdm(range(plan.num_frames), desc=f"synth {spec.task} ({spec.setting})",
                          unit="frame", disable=not progress, leave=False):
                t0 = time.perf_counter()
                scene.set_poses({n: plan.object_poses[n][i] for n in plan.objects},
                                plan.hand.segment_poses(plan.hand_poses[i], plan.closures[i],
                                                        plan.grasp_radii[i]))
                rgb, depth = scene.render(plan.X_WC, spec.depth)
                t_render += time.perf_counter() - t0
                if depth is not None and spec.depth_noise:
                    depth = add_depth_noise(depth, noise_rng)
                writer.add_frame(rgb, depth)
            writer.write_json("meta.json", plan.meta_json())
            writer.write_json("gt.json", plan.gt_json(scene.prop_poses))
    return {"frames": plan.num_frames, "seconds": plan.num_frames / FPS,
            "wall_time_s": time.perf_counter() - t_start, "render_time_s": t_render,
            "path": str(out)}
