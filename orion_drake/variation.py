"""The generalisation axes of a robot trial (ORION's evaluation protocol),
sampled per trial from a seed and recorded with the result.

- ``layout``: the task objects' poses (the task's own seeded sampler);
- ``camera``: the robot camera's pose, around the nominal one (bearing,
  height, distance, aim point);
- ``background``: the table's colour, the lights (intensity, direction, tint)
  and 0-3 distractor objects (boxes and cylinders of other sizes and colours);
- ``instance``: another instance of the target (the task's variants: the
  mug's or the can's colour, radius and height).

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
from pydrake.geometry import Box, LightParameter, RenderEngineVtkParams, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import SpatialInertia, UnitInertia

from orion_drake.errors import OrionError
from orion_drake.geometry import look_at
from orion_drake.scenario import BodyConfig, Pose, Scenario, ShapeConfig

AXES = ("layout", "camera", "background", "instance")


def parse_axes(text: str | None) -> tuple[str, ...]:
    """``"layout,camera"`` -> ("layout", "camera"); None or "all" -> all four."""
    if text is None or text == "all":
        return AXES
    axes = tuple(a.strip() for a in text.split(",") if a.strip())
    unknown = [a for a in axes if a not in AXES]
    if unknown:
        raise OrionError(f"--axes: unknown axis {unknown[0]!r} (known: {', '.join(AXES)})")
    return axes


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

    def to_json(self) -> dict:
        out: dict = {"axes": list(self.axes)}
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
            d = self.instance.demo_object
            out["instance"] = {"object": self.instance.name,
                               "description": self.instance.description,
                               "radius": round(d.grasp_radius, 4), "height": round(d.height, 4)}
        return out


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
    if variation.instance is not None:
        name = variation.instance.name
        out.directives = [d for d in out.directives
                          if not (d.add_model is not None and d.add_model.name == name)]
        out.bodies.append(instance_body(variation.instance))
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
    width, height = 2 * K[0, 2] + 1, 2 * K[1, 2] + 1
    X_CW = X_WC.inverse()
    for name, X_WO in layout.items():
        r = task.footprint_radius(name)
        for a in np.linspace(0, 2 * np.pi, 8, endpoint=False):
            p_C = X_CW.multiply(X_WO.translation() + [r * np.cos(a), r * np.sin(a), 0.0])
            if p_C[2] <= 0:
                return False
            u, v = K[0, 0] * p_C[0] / p_C[2] + K[0, 2], K[1, 1] * p_C[1] / p_C[2] + K[1, 2]
            if not (margin <= u <= width - margin and margin <= v <= height - margin):
                return False
    return True


def sample_variation(task, seed: int, axes: tuple[str, ...],
                     layout: dict[str, RigidTransform]) -> StationVariation:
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
    return v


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
