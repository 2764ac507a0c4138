"""The generalisation axes of a robot trial (ORION's evaluation protocol),
sampled per trial from a seed and recorded with the result.

- ``layout``: the task objects' poses (the task's own seeded sampler);
- ``camera``: the robot camera's pose, around the nominal one (bearing,
  height, distance, aim point);
- ``background``: the table's colour, the lights (intensity, direction, tint)
  and 0-3 distractor objects (boxes and cylinders of other sizes and colours);
- ``instance``: another instance of the target (the task's variants: the
  mug's or the can's colour, radius and height).

The lab's difficulties (``LAB_AXES``; ``lab`` is all eight), each scaled by
the trial's ``severity`` (1: the default; 0: none):

- ``depth_noise``: the robot camera's measurement errors (``sensors``: D435-
  like depth noise, holes and flying pixels, misregistration; exposure,
  white balance, sensor noise and motion blur in colour);
- ``calibration``: the reported camera pose off by a sampled error (1 cm and
  2 deg standard deviation) and the arm's encoders off by up to 0.5 deg per joint;
- ``physics``: each task object's mass (+-30 %), friction (0.3-1.0) and
  centre of mass (up to a quarter of its footprint radius off), and the varied
  object's size (``Task.variants``: a size from its instance range, its look
  kept; tasks without variants keep their sizes);
- ``disturbance``: the target pushed 3-10 cm and turned up to 30 deg before a
  grasp closes, or knocked out of the hand during a carry (``Disturbance``;
  the rollout applies it).

An axis that is not varied keeps the nominal station. A ``StationVariation``
is applied as an edit of the task's scenario (``apply_variation``): the
camera's pose (``camera_poses``), its renderer's lights (``renderer_class``),
the table cover, the distractors and the other instance as ``bodies`` (the
instance replacing its directive); ``MakeStation`` then builds the edited
scenario as any other.
"""

from __future__ import annotations

import copy
import dataclasses as dc

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.geometry import Box, LightParameter, RenderEngineVtkParams, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import SpatialInertia, UnitInertia

from orion_drake.errors import OrionError
from orion_drake.geometry import look_at
from orion_drake.scenario import BodyConfig, ObjectPhysics, Pose, Scenario, ShapeConfig
from orion_drake.sensors import ColourNoiseConfig, DepthNoiseConfig, SensorModelConfig

AXES = ("layout", "camera", "background", "instance")
"""The paper's four generalisation axes (``all``)."""
LAB_AXES = ("depth_noise", "calibration", "physics", "disturbance")
"""The lab's difficulties; ``lab`` is the paper's four and these."""
KNOWN_AXES = AXES + LAB_AXES


def parse_axes(text: str | None) -> tuple[str, ...]:
    """``"layout,camera"`` -> ("layout", "camera"); None or "all" -> the paper's
    four; "lab" -> all eight ("all" and "lab" may be combined with others)."""
    if text is None:
        return AXES
    axes: list[str] = []
    for a in (a.strip() for a in text.split(",") if a.strip()):
        group = {"all": AXES, "lab": KNOWN_AXES}.get(a, (a,))
        unknown = [g for g in group if g not in KNOWN_AXES]
        if unknown:
            raise OrionError(f"--axes: unknown axis {unknown[0]!r} (known: "
                             f"{', '.join(KNOWN_AXES)}, all, lab)")
        axes += [g for g in group if g not in axes]
    return tuple(axes)


def parse_severities(text: str | None) -> tuple[float, ...]:
    """``"0,0.5,1"`` -> (0.0, 0.5, 1.0); None -> (1.0,). Each >= 0."""
    if text is None:
        return (1.0,)
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise OrionError(f"--severity: expected numbers separated by commas, got {text!r}") from None
    if not values or any(not (0 <= v <= 10) for v in values):
        raise OrionError(f"--severity: each must be in [0, 10], got {text!r}")
    return values


@dc.dataclass
class Disturbance:
    """Something that happens to the target during a trial (the rollout
    applies it; ``policy`` never reads it)."""

    kind: str
    """``push`` (before a grasp closes) or ``knock`` (out of the hand in a carry)."""
    attempt: int
    """Which grasp of the episode (0: the first; a retry counts)."""
    fraction: float
    """When: this fraction of the way through the approach (push) or carry (knock)."""
    distance: float
    """How far the target is moved on the table, m (a push; a knock lands it
    clear of the hand)."""
    direction: float
    """Bearing of the move in W, rad."""
    yaw: float
    """Turn about the vertical, rad."""

    def to_json(self) -> dict:
        return {"kind": self.kind, "attempt": self.attempt, "fraction": round(self.fraction, 3),
                "distance_m": round(self.distance, 4), "direction_rad": round(self.direction, 3),
                "yaw_rad": round(self.yaw, 3)}


@dc.dataclass
class Distractor:
    name: str
    shape: str
    """``box`` (size: x, y, z) or ``cylinder`` (size: radius, length), m."""
    size: tuple[float, ...]
    rgba: tuple[float, float, float, float]
    X_WO: RigidTransform
    """Pose of its bottom centre on the table."""

    @property
    def footprint_radius(self) -> float:
        return float(np.hypot(self.size[0], self.size[1]) / 2 if self.shape == "box" else self.size[0])

    @property
    def height(self) -> float:
        return float(self.size[2] if self.shape == "box" else self.size[1])


@dc.dataclass
class StationVariation:
    """What differs from the nominal station in one trial."""

    axes: tuple[str, ...] = ()
    X_WC: RigidTransform | None = None
    """Robot camera pose (camera axis)."""
    table_rgb: tuple[float, float, float] | None = None
    light_intensity: float = 1.0
    light_direction: tuple[float, float, float] = (0.0, 0.0, -1.0)
    light_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)
    distractors: list[Distractor] = dc.field(default_factory=list)
    instance: object | None = None
    """A ``tasks.base.ObjectInstance`` replacing the target (instance axis)."""
    severity: float = 1.0
    """How hard the lab's axes are (1: default)."""
    sensor: SensorModelConfig | None = None
    """The robot camera's measurement errors (depth_noise)."""
    X_CE: RigidTransform | None = None
    """Camera calibration error: the reported pose is X_WC X_CE (calibration)."""
    joint_offsets: list[float] = dc.field(default_factory=list)
    """Encoder offsets, rad (calibration)."""
    physics: dict[str, ObjectPhysics] = dc.field(default_factory=dict)
    resized: object | None = None
    """A ``tasks.base.ObjectInstance``: the varied object in another size, its
    look kept (physics; not drawn when the instance axis is on)."""
    disturbance: Disturbance | None = None

    def to_json(self) -> dict:
        out: dict = {"axes": list(self.axes)}
        if set(self.axes) & set(LAB_AXES):
            out["severity"] = self.severity
        if self.sensor is not None:
            out["sensor"] = {"subpixel": round(self.sensor.depth.subpixel, 4),
                             "shift_px": [round(v, 2) for v in self.sensor.depth.shift_px],
                             "gain": [round(v, 3) for v in self.sensor.colour.gain]}
        if self.X_CE is not None:
            out["calibration"] = {
                "camera_error_m": round(float(np.linalg.norm(self.X_CE.translation())), 4),
                "camera_error_deg": round(float(np.degrees(
                    self.X_CE.rotation().ToAngleAxis().angle())), 3),
                "joint_offsets_deg": [round(float(np.degrees(v)), 3) for v in self.joint_offsets]}
        if self.physics:
            out["physics"] = {k: {"mass_scale": round(v.mass_scale, 3),
                                  "friction": None if v.friction is None else round(v.friction, 3),
                                  "com_offset_m": [round(c, 4) for c in v.com_offset]}
                              for k, v in self.physics.items()}
            if self.resized is not None:
                out["physics"]["size"] = _instance_size(self.resized)
        if self.disturbance is not None:
            out["disturbance"] = self.disturbance.to_json()
        if self.X_WC is not None:
            p = self.X_WC.translation()
            out["camera_p_WC"] = [round(float(v), 4) for v in p]
        if self.table_rgb is not None:
            out["table_rgb"] = [round(v, 3) for v in self.table_rgb]
            out["light"] = {"intensity": round(self.light_intensity, 3),
                            "direction": [round(v, 3) for v in self.light_direction],
                            "rgb": [round(v, 3) for v in self.light_rgb]}
            out["distractors"] = [{"name": d.name, "shape": d.shape,
                                   "size": [round(v, 4) for v in d.size],
                                   "p_WO": [round(float(v), 4) for v in d.X_WO.translation()]}
                                  for d in self.distractors]
        if self.instance is not None:
            out["instance"] = {**_instance_size(self.instance),
                               "description": self.instance.description}
        return out


def _instance_size(instance) -> dict:
    """An ``ObjectInstance``'s name and size (grasp radius and height, m) for JSON."""
    d = instance.demo_object
    return {"object": instance.name, "radius": round(d.grasp_radius, 4),
            "height": round(d.height, 4)}


TABLE_COVER = (1.6, 1.2, 0.001)
"""A visual-only sheet over the table top (its colour), m."""
DISTRACTOR_MASS = 0.2
"""kg."""
DISTRACTOR_FRICTION = 0.6
INSTANCE_FRICTION = 0.9
INSTANCE_HYDROELASTIC_MODULUS = 2.0e6
"""Pa."""


def apply_variation(scenario: Scenario, variation: StationVariation | None) -> Scenario:
    """The trial's scenario: a copy of ``scenario`` with the variation's edits
    (the first camera's pose and lights, the table cover, the distractors,
    the other instance in place of its directive)."""
    if variation is None:
        return scenario
    out = copy.deepcopy(scenario)
    first_camera = next(iter(out.cameras), None)
    if variation.X_WC is not None and first_camera is not None:
        out.camera_poses[first_camera] = Pose.of(variation.X_WC)
    if variation.table_rgb is not None:
        for camera in out.cameras.values():
            camera.renderer_class = RenderEngineVtkParams(lights=variation_lights(variation))
        out.bodies.append(BodyConfig("table_cover", [ShapeConfig(
            "box", list(TABLE_COVER), Pose([0.25, 0.0, TABLE_COVER[2] / 2]),
            [*variation.table_rgb, 1.0])]))
    out.bodies += [distractor_body(d) for d in variation.distractors]
    if variation.sensor is not None and first_camera is not None:
        out.sensor_models[first_camera] = variation.sensor
    if variation.X_CE is not None and first_camera is not None:
        out.calibration.camera_pose_errors[first_camera] = Pose.of(variation.X_CE)
    if variation.joint_offsets:
        out.calibration.joint_offsets = list(variation.joint_offsets)
    out.physics.update(variation.physics)
    for instance in (variation.instance, variation.resized):
        if instance is not None:
            out.directives = [d for d in out.directives
                              if not (d.add_model is not None and d.add_model.name == instance.name)]
            out.bodies.append(instance_body(instance))
    return out


def variation_lights(variation: StationVariation) -> list[LightParameter]:
    """The trial's key light (world frame) and a weaker fill light."""
    rgb = Rgba(*variation.light_rgb, 1.0)
    return [
        LightParameter(type="directional", color=rgb, intensity=variation.light_intensity,
                       direction=np.asarray(variation.light_direction, float), frame="world"),
        LightParameter(type="directional", color=Rgba(1, 1, 1, 1), intensity=0.6,
                       direction=np.array([-0.7, -0.1, -0.4]), frame="world"),
    ]


def _unit_inertia_list(unit: UnitInertia) -> list[float]:
    return [float(v) for v in (*unit.get_moments(), *unit.get_products())]


def distractor_body(d: Distractor) -> BodyConfig:
    """A distractor as a scenario body: a uniform solid box or cylinder, its
    frame at the bottom centre, point contact."""
    h = d.height
    solid = (SpatialInertia.SolidBoxWithMass(DISTRACTOR_MASS, *d.size) if d.shape == "box" else
             SpatialInertia.SolidCylinderWithMass(DISTRACTOR_MASS, d.size[0], d.size[1], [0, 0, 1]))
    unit = solid.get_unit_inertia().ShiftFromCenterOfMass([0.0, 0.0, -h / 2])
    shape = ShapeConfig(d.shape, list(d.size), Pose([0.0, 0.0, h / 2]), list(d.rgba),
                        friction=DISTRACTOR_FRICTION)
    return BodyConfig(d.name, [shape], DISTRACTOR_MASS, [0.0, 0.0, h / 2], _unit_inertia_list(unit))


def instance_body(instance) -> BodyConfig:
    """Another instance of a task object (``tasks.base.ObjectInstance``) as a
    scenario body: its shapes (frame at the bottom centre), each visual and
    compliant-hydroelastic collision geometry."""
    d = instance.demo_object
    unit = UnitInertia.SolidCylinder(max(d.grasp_radius, d.footprint_radius * 0.7), d.height,
                                     [0, 0, 1]).ShiftFromCenterOfMass([0.0, 0.0, -d.height / 2])
    shapes = []
    for shape, X_OS, rgba in d.shapes:
        if isinstance(shape, Box):
            kind, size = "box", [shape.width(), shape.depth(), shape.height()]
        else:
            kind, size = "cylinder", [shape.radius(), shape.length()]
        shapes.append(ShapeConfig(kind, size, Pose.of(X_OS), list(rgba),
                                  friction=INSTANCE_FRICTION,
                                  hydroelastic_modulus=INSTANCE_HYDROELASTIC_MODULUS))
    return BodyConfig(instance.name, shapes, instance.mass, [0.0, 0.0, d.height / 2],
                      _unit_inertia_list(unit))


NOMINAL_CAMERA = (np.array([1.2, 0.2, 0.65]), np.array([0.45, 0.0, 0.1]))
"""The scenario's camera position and aim point in W, m."""

_TABLE_COLOURS = ((0.62, 0.47, 0.32), (0.80, 0.80, 0.78), (0.30, 0.32, 0.36),
                  (0.55, 0.62, 0.50), (0.72, 0.60, 0.48), (0.45, 0.30, 0.22))
_DISTRACTOR_COLOURS = ((0.85, 0.20, 0.20), (0.20, 0.65, 0.30), (0.90, 0.80, 0.20),
                       (0.55, 0.25, 0.65), (0.95, 0.55, 0.15), (0.90, 0.90, 0.90))


def sample_camera(rng: np.random.Generator) -> RigidTransform:
    """A robot camera pose around the nominal one: bearing +-25 deg about the
    workspace centre, height and distance +-15 %, aim point +-5 cm."""
    p, aim = NOMINAL_CAMERA
    offset = p - aim
    bearing = np.arctan2(offset[1], offset[0]) + rng.uniform(np.radians(-25), np.radians(25))
    horizontal = np.hypot(offset[0], offset[1]) * rng.uniform(0.85, 1.1)
    height = offset[2] * rng.uniform(0.85, 1.15)
    aim = aim + np.r_[rng.uniform(-0.05, 0.05, 2), 0.0]
    position = aim + [horizontal * np.cos(bearing), horizontal * np.sin(bearing), height]
    return look_at(position, aim)


def _intrinsics(task) -> np.ndarray:
    from orion_drake.scenario import load_scenario
    from orion_drake.station import camera_intrinsics

    return camera_intrinsics(load_scenario(task.scenario))


def _sees_layout(X_WC: RigidTransform, K: np.ndarray, task, layout, margin: float = 10.0) -> bool:
    """Whether the camera sees every task object's footprint circle (8 points
    each on the table), ``margin`` px inside the image."""
    return all(footprint_in_view(X_WC, K, X_WO, task.footprint_radius(name), margin)
               for name, X_WO in layout.items())


def footprint_in_view(X_WC: RigidTransform, K: np.ndarray, X_WO: RigidTransform, radius: float,
                      margin: float = 10.0) -> bool:
    """Whether a camera at X_WC with intrinsics K (px) sees the circle of
    ``radius`` (m) about X_WO's origin in its horizontal plane (8 points),
    ``margin`` px inside the image."""
    width, height = 2 * K[0, 2] + 1, 2 * K[1, 2] + 1
    X_CW = X_WC.inverse()
    for a in np.linspace(0, 2 * np.pi, 8, endpoint=False):
        p_C = X_CW.multiply(X_WO.translation() + [radius * np.cos(a), radius * np.sin(a), 0.0])
        if p_C[2] <= 0:
            return False
        u, v = K[0, 0] * p_C[0] / p_C[2] + K[0, 2], K[1, 1] * p_C[1] / p_C[2] + K[1, 2]
        if not (margin <= u <= width - margin and margin <= v <= height - margin):
            return False
    return True


def sample_variation(task, seed: int, axes: tuple[str, ...],
                     layout: dict[str, RigidTransform], severity: float = 1.0) -> StationVariation:
    """The trial's variation, from its own stream of the seed (the layout
    keeps the task's sampler, so an axis added does not move the objects)."""
    rng = np.random.default_rng([seed, 7919])
    v = StationVariation(axes=tuple(axes))
    if "camera" in axes:
        # As an experimenter would, the camera is set where it sees the task's
        # objects: a pose that leaves a footprint out of view is drawn again.
        K = _intrinsics(task)
        for _ in range(50):
            v.X_WC = sample_camera(rng)
            if _sees_layout(v.X_WC, K, task, layout):
                break
    if "background" in axes:
        v.table_rgb = tuple(float(c) for c in
                            np.clip(np.array(_TABLE_COLOURS[rng.integers(len(_TABLE_COLOURS))])
                                    * rng.uniform(0.85, 1.15), 0, 1))
        v.light_intensity = float(rng.uniform(0.7, 1.3))
        d = np.r_[rng.uniform(-0.6, 0.6, 2), -1.0]
        v.light_direction = tuple(float(x) for x in d / np.linalg.norm(d))
        v.light_rgb = tuple(float(x) for x in rng.uniform(0.85, 1.0, 3))
        v.distractors = _sample_distractors(rng, task, layout, int(rng.integers(0, 4)))
    if "instance" in axes:
        v.instance = task.instance_variants(rng)
    _sample_lab(v, task, seed, severity)
    return v


def _sample_lab(v: StationVariation, task, seed: int, severity: float) -> None:
    """The lab axes of ``v.axes``, each from its own stream of the seed (an
    axis added does not change another's draw), scaled by ``severity``."""
    v.severity = float(severity)
    stream = {a: np.random.default_rng([seed, 104729, i]) for i, a in enumerate(LAB_AXES)}
    if "depth_noise" in v.axes:
        v.sensor = sample_sensor(stream["depth_noise"], seed, severity)
    if "calibration" in v.axes:
        v.X_CE, v.joint_offsets = sample_calibration(stream["calibration"], severity)
    if "physics" in v.axes:
        v.physics = sample_physics(stream["physics"], task, severity)
        if task.variants is not None and "instance" not in v.axes and severity > 0:
            v.resized = task.variants.resized(stream["physics"], min(float(severity), 1.0))
    if "disturbance" in v.axes:
        v.disturbance = sample_disturbance(stream["disturbance"], task, severity)


def sample_sensor(rng: np.random.Generator, seed: int, severity: float) -> SensorModelConfig:
    """D435-like errors at ``severity`` (1: the white paper's typical depth
    noise, 3.6 mm at 1 m; up to 1 px misregistration; exposure and white
    balance off by 10 % and 3 % standard deviation)."""
    s = float(severity)
    edge_invalid, flying = min(0.5 * s, 0.8), min(0.2 * s, 0.2)
    depth = DepthNoiseConfig(
        subpixel=0.08 * s, edge_invalid_probability=edge_invalid,
        flying_pixel_probability=flying,
        grazing_angle_deg=float(np.clip(90.0 - 15.0 * s, 45.0, 90.0)),
        grazing_invalid_probability=min(0.5 * s, 1.0),
        dark_invalid_probability=min(0.5 * s, 1.0), dropout_probability=0.002 * s,
        shift_px=[float(v) for v in rng.uniform(-1.0, 1.0, 2) * s])
    gain = np.exp(rng.normal(0.0, 0.1 * s)) * np.exp(rng.normal(0.0, 0.03 * s, 3))
    colour = ColourNoiseConfig(gain=[float(g) for g in gain], read_noise=0.006 * s,
                               shot_noise=0.0004 * s, exposure_s=0.015 * min(s, 2.0))
    return SensorModelConfig(seed=int(seed), depth=depth, colour=colour)


CAMERA_ERROR = (0.01, np.radians(2.0))
"""Standard deviations of the camera's calibration error at severity 1: its
translation (norm, m) and its rotation (angle about a random axis, rad)."""
JOINT_OFFSET_MAX = np.radians(0.5)
"""Largest encoder offset of one joint at severity 1, rad."""


def sample_calibration(rng: np.random.Generator, severity: float) -> tuple[RigidTransform, list[float]]:
    """(X_CE, joint offsets in rad) at ``severity``."""
    s = float(severity)
    p = rng.normal(0.0, CAMERA_ERROR[0] * s / np.sqrt(3.0), 3)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = rng.normal(0.0, CAMERA_ERROR[1] * s)
    X_CE = RigidTransform(RotationMatrix(AngleAxis(angle, axis)), p)
    offsets = rng.uniform(-JOINT_OFFSET_MAX, JOINT_OFFSET_MAX, 7) * s
    return X_CE, [float(v) for v in offsets]


FRICTION_RANGE = (0.3, 1.0)
"""Coulomb friction of the task objects at severity 1."""


def sample_physics(rng: np.random.Generator, task, severity: float) -> dict[str, ObjectPhysics]:
    """Each task object's mass (x 1 +- 0.3 s), friction (``FRICTION_RANGE``
    widened or narrowed about its middle by s) and centre of mass (up to
    0.25 s of its footprint radius off, horizontally)."""
    s = float(severity)
    middle, half = np.mean(FRICTION_RANGE), np.diff(FRICTION_RANGE)[0] / 2
    out = {}
    for name in task.objects:
        mass = float(rng.uniform(max(0.1, 1 - 0.3 * s), 1 + 0.3 * s))
        friction = float(rng.uniform(max(0.05, middle - half * s), middle + half * s))
        r = np.sqrt(rng.random()) * 0.25 * s * task.footprint_radius(name)
        a = rng.uniform(-np.pi, np.pi)
        out[name] = ObjectPhysics(mass, friction, [float(r * np.cos(a)), float(r * np.sin(a)), 0.0])
    return out


def sample_disturbance(rng: np.random.Generator, task, severity: float) -> Disturbance:
    """A push (half the trials) or a knock, at one of the task's grasps."""
    s = float(severity)
    kind = "push" if rng.random() < 0.5 else "knock"
    return Disturbance(
        kind=kind, attempt=int(rng.integers(len(task.steps()))),
        fraction=float(rng.uniform(0.2, 0.9) if kind == "push" else rng.uniform(0.2, 0.8)),
        distance=float(rng.uniform(0.03, 0.10) * s), direction=float(rng.uniform(-np.pi, np.pi)),
        yaw=float(rng.uniform(-1.0, 1.0) * np.radians(30.0) * s))


def _sample_distractors(rng, task, layout, count: int) -> list[Distractor]:
    out: list[Distractor] = []
    occupied = [(X.translation()[:2], task.footprint_radius(name)) for name, X in layout.items()]
    carries = [(layout[st.target].translation()[:2], layout[st.reference].translation()[:2])
               for st in task.steps() if st.target in layout and st.reference in layout]
    for k in range(count):
        for _ in range(200):
            if rng.random() < 0.5:
                size = (float(rng.uniform(0.04, 0.09)), float(rng.uniform(0.04, 0.09)),
                        float(rng.uniform(0.03, 0.14)))
                shape = "box"
            else:
                size = (float(rng.uniform(0.02, 0.045)), float(rng.uniform(0.04, 0.16)))
                shape = "cylinder"
            r = float(rng.uniform(0.40, 0.68))
            bearing = float(rng.uniform(np.radians(-50), np.radians(50)))
            c = np.array([r * np.cos(bearing), r * np.sin(bearing)])
            d = Distractor(f"distractor{k}", shape, size,
                           (*_DISTRACTOR_COLOURS[rng.integers(len(_DISTRACTOR_COLOURS))], 1.0),
                           RigidTransform(RotationMatrix.MakeZRotation(rng.uniform(-np.pi, np.pi)),
                                          [c[0], c[1], 0.0]))
            clear = all(np.linalg.norm(c - p) > radius + d.footprint_radius + 0.06
                        for p, radius in occupied)
            # Nor in the way of a carry from a target to its reference.
            for a, b in carries:
                t = np.clip(np.dot(c - a, b - a) / max(np.dot(b - a, b - a), 1e-9), 0, 1)
                clear &= np.linalg.norm(c - (a + t * (b - a))) > d.footprint_radius + 0.10
            if clear:
                out.append(d)
                occupied.append((c, d.footprint_radius))
                break
    return out
