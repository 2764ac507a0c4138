"""The interface every task implements."""

from __future__ import annotations

import dataclasses as dc
import zlib
from collections.abc import Callable

import numpy as np
from pydrake.geometry import QueryObject
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context

#: Failure modes as the ORION paper classifies them.
MISSED_TRACKING = "missed_tracking"
MISSED_GRASPING = "missed_grasping"
UNSATISFIED_CONTACTS = "unsatisfied_contacts"


@dc.dataclass
class TaskOutcome:
    """Result of a task's success predicate, judged from simulator ground truth."""

    success: bool
    reason: str
    """Why the predicate holds or fails, in words."""
    details: dict = dc.field(default_factory=dict)


@dc.dataclass(frozen=True)
class TaskStep:
    """One pick-and-place of a task: ``target`` is set on ``reference``.

    The numbers are for the scripted policy (ground truth) and the synthetic
    demonstrator: the tool ``grasp_height`` above the target's bottom, the
    target set at ``place_offset`` (x, y in the reference's frame) with its
    bottom ``place_height`` above the reference's bottom, m."""

    target: str
    reference: str
    grasp_height: float
    place_offset: tuple[float, float]
    place_height: float
    tilt: float = 0.0
    """Pouring: the target ends turned by this about its own y axis (its +x
    end down), rad, with ``target_point`` (x, y, z in its frame, m) over the
    place point; 0: set down upright."""
    release: bool = True
    """Whether the hand lets go at the end (False: it keeps holding, pouring)."""
    target_point: tuple[float, float, float] = (0.0, 0.0, 0.0)


class Task:
    """A tabletop task: scenario, free objects, layout sampler, success predicate."""

    name: str = ""
    objects: tuple[str, ...] = ()
    """Model instance (and body) names of the task's free objects."""
    footprints: dict[str, float] = {}
    """Radius (m) of a circle about each object's origin holding its footprint."""
    variants: Variants | None = None
    """The object the instance axis replaces and how its instances are drawn."""
    demo_builders: dict[str, Callable[[], DemoObject]] = {}
    """How the demonstrator draws each object but the varied one."""
    radius_range: tuple[float, float] = (0.42, 0.62)
    """Distance of an object's centre from the robot base axis, m."""
    bearing_range: tuple[float, float] = (np.radians(-40.0), np.radians(40.0))
    """Bearing of an object's centre from the robot's +x axis, rad."""

    @property
    def scenario(self) -> str:
        """Scenario name in ``diagrams/`` (the task's name)."""
        return self.name

    @property
    def target(self) -> str:
        """The object the hand moves (the first step's target)."""
        return self.steps()[0].target

    @property
    def reference(self) -> str:
        """The object the target is set on (the first step's reference)."""
        return self.steps()[0].reference

    def sample_layout(self, seed: int) -> dict[str, RigidTransform]:
        """Seeded initial poses X_WO of the task objects, resting on the table."""
        raise NotImplementedError

    def layout_stream(self, seed: int) -> np.random.Generator:
        """The random stream the layout of trial ``seed`` is drawn from."""
        return layout_rng(self, seed)

    def footprint_radius(self, name: str) -> float:
        """Radius (m) of a circle about the object's origin holding its footprint."""
        return self.footprints[name]

    def instance_variants(self, rng: np.random.Generator) -> ObjectInstance | None:
        """Another instance of the target for the robot scene (None: none)."""
        return None if self.variants is None else self.variants.instance(rng)

    def scripted_grasp_height(self) -> float:
        """Tool height above the target's bottom for the scripted top-down grasp
        (the first step's), m."""
        return self.steps()[0].grasp_height

    def scripted_place(self) -> tuple[np.ndarray, float]:
        """(x, y) offset in the reference's frame and height of the target's
        bottom above the reference's bottom where the scripted policy sets it
        (the first step's), m."""
        step = self.steps()[0]
        return np.array(step.place_offset), step.place_height

    def demo_objects(self, rng: np.random.Generator | None = None) -> dict[str, DemoObject]:
        """The objects as the synthetic demonstrator draws them: the robot's
        instances, or with ``rng`` another instance of the varied object."""
        return {name: self.variants.demo_object(rng) if name == self.variants.name
                else self.demo_builders[name]() for name in self.objects}

    def demo_steps(self) -> list:
        """What the synthetic person does: (target, reference) pairs, or
        (target, reference, place_offset) or ``DemoStep``s, in order."""
        return [(st.target, st.reference) for st in self.steps()]

    def steps(self) -> list[TaskStep]:
        """The task's pick-and-place steps in order."""
        raise NotImplementedError

    def evaluate(
        self, plant: MultibodyPlant, plant_context: Context,
        query_object: QueryObject, contact_results,
    ) -> TaskOutcome:
        """The ground-truth success predicate at the current state (default:
        ``outcome`` of the target's and the reference's poses and whether the
        fingers hold the target)."""
        pose, held = objects_held(plant, plant_context, query_object, contact_results)
        return self.outcome(pose(self.target), pose(self.reference), held(self.target))

    @staticmethod
    def outcome(X_WT: RigidTransform, X_WR: RigidTransform, held: bool) -> TaskOutcome:
        """The predicate from the target's and the reference's poses."""
        raise NotImplementedError


class PolarLayout:
    """Mixin: ``sample_layout`` places the two objects by ``sample_polar_layout``
    from the class's ``radius_range``, ``bearing_range`` and
    ``min_separation``, on the task's own random stream (``layout_stream``)."""

    clearance: float = 0.05
    """Smallest gap between the two objects' footprint circles, m."""

    @property
    def min_separation(self) -> float:
        """Smallest distance between the two objects' centres, m."""
        first, second = self.objects
        return self.footprint_radius(first) + self.footprint_radius(second) + self.clearance

    def sample_layout(self, seed: int) -> dict[str, RigidTransform]:
        return sample_polar_layout(self.layout_stream(seed), self.objects, self.radius_range,
                                   self.bearing_range, self.min_separation)


class SpreadLayout:
    """Mixin: ``sample_layout`` places any number of objects by
    ``sample_spread_layout`` (footprints from ``footprint_radius``, gaps of
    ``margin``) on the task's own random stream."""

    margin: float = 0.05
    """Smallest gap between two objects' footprint circles, m."""

    def sample_layout(self, seed: int) -> dict[str, RigidTransform]:
        return sample_spread_layout(self.layout_stream(seed),
                                    {n: self.footprint_radius(n) for n in self.objects},
                                    self.radius_range, self.bearing_range, self.margin)


def layout_rng(task: Task, seed: int) -> np.random.Generator:
    """The layout's random stream of trial ``seed``, the task's own (tasks
    that share a sampler still get different layouts)."""
    return np.random.default_rng([seed, zlib.crc32(task.name.encode())])


def _draw_centres(rng: np.random.Generator, count: int, radius_range,
                  bearing_range) -> list[np.ndarray]:
    """``count`` points (x, y) on the table at polar (radius, bearing) about
    the robot base, m."""
    centres = []
    for _ in range(count):
        r = rng.uniform(*radius_range)
        bearing = rng.uniform(*bearing_range)
        centres.append(np.array([r * np.cos(bearing), r * np.sin(bearing)]))
    return centres


def _upright_poses(rng: np.random.Generator, names, centres) -> dict[str, RigidTransform]:
    """Poses X_WO at ``centres`` on the table, each turned by a drawn yaw."""
    yaws = rng.uniform(-np.pi, np.pi, size=len(names))
    return {name: RigidTransform(RotationMatrix.MakeZRotation(yaw), [c[0], c[1], 0.0])
            for name, c, yaw in zip(names, centres, yaws)}


def sample_polar_layout(rng: np.random.Generator, names, radius_range, bearing_range,
                        min_separation: float) -> dict[str, RigidTransform]:
    """Upright poses on the table for two objects ``names``: centres at polar
    (radius, bearing) about the robot base drawn until they are at least
    ``min_separation`` (m) apart, then a yaw each."""
    for _ in range(1000):
        centres = _draw_centres(rng, len(names), radius_range, bearing_range)
        if np.linalg.norm(centres[0] - centres[1]) >= min_separation:
            return _upright_poses(rng, names, centres)
    raise RuntimeError("could not sample a non-overlapping layout")  # pragma: no cover


def sample_spread_layout(rng: np.random.Generator, footprints: dict[str, float],
                         radius_range, bearing_range, margin: float) -> dict[str, RigidTransform]:
    """Upright poses on the table for any number of objects: centres at polar
    (radius, bearing) about the robot base, drawn until every two footprints
    (circles of the given radii, m) are ``margin`` (m) apart, then a yaw each."""
    names = list(footprints)
    for _ in range(5000):
        centres = _draw_centres(rng, len(names), radius_range, bearing_range)
        if all(np.linalg.norm(centres[i] - centres[j])
               >= footprints[names[i]] + footprints[names[j]] + margin
               for i in range(len(names)) for j in range(i + 1, len(names))):
            return _upright_poses(rng, names, centres)
    raise RuntimeError("could not sample a non-overlapping layout")  # pragma: no cover


def fingers_hold(plant: MultibodyPlant, query_object: QueryObject, contact_results,
                 name: str) -> bool:
    """Whether the Panda's fingers touch the body ``name``."""
    return bodies_in_contact(
        plant, query_object, contact_results, [plant.GetBodyByName(name)],
        [plant.GetBodyByName("panda_leftfinger"), plant.GetBodyByName("panda_rightfinger")])


def set_layout(plant: MultibodyPlant, plant_context: Context,
               layout: dict[str, RigidTransform]) -> None:
    """Puts each object at its pose, at rest."""
    for name, X_WO in layout.items():
        body = plant.GetBodyByName(name, plant.GetModelInstanceByName(name))
        plant.SetFreeBodyPose(plant_context, body, X_WO)
        plant.SetFreeBodySpatialVelocity(plant_context, body, _zero_spatial_velocity())


def _zero_spatial_velocity():
    from pydrake.multibody.math import SpatialVelocity

    return SpatialVelocity(np.zeros(3), np.zeros(3))


def body_pose(plant: MultibodyPlant, plant_context: Context, name: str) -> RigidTransform:
    """X_WB of the body named like its model instance (task objects)."""
    body = plant.GetBodyByName(name, plant.GetModelInstanceByName(name))
    return plant.EvalBodyPoseInWorld(plant_context, body)


def bodies_in_contact(
    plant: MultibodyPlant, query_object: QueryObject, contact_results, bodies_a, bodies_b
) -> bool:
    """Whether any body of ``bodies_a`` touches any body of ``bodies_b``, from the
    plant's contact results (point and hydroelastic contacts)."""
    ids_a = {b.index() for b in bodies_a}
    ids_b = {b.index() for b in bodies_b}

    def touching(i, j):
        return (i in ids_a and j in ids_b) or (i in ids_b and j in ids_a)

    for k in range(contact_results.num_point_pair_contacts()):
        info = contact_results.point_pair_contact_info(k)
        if touching(info.bodyA_index(), info.bodyB_index()):
            return True
    inspector = query_object.inspector()

    def body_of(geometry_id):
        return plant.GetBodyFromFrameId(inspector.GetFrameId(geometry_id)).index()

    for k in range(contact_results.num_hydroelastic_contacts()):
        surface = contact_results.hydroelastic_contact_info(k).contact_surface()
        if touching(body_of(surface.id_M()), body_of(surface.id_N())):
            return True
    return False


@dc.dataclass(frozen=True)
class DemoStep:
    """One step of the synthetic demonstration."""

    target: str
    reference: str
    place_offset: tuple[float, float] | None = None
    """Where on the reference (x, y in its frame, m); None: its ``place_offset``."""
    pour: tuple | None = None
    """Pouring instead of setting down: (target_point (x, y, z) in the target's
    frame, tilt about its y axis (rad), height of the point above the
    reference's top (m)); the hand keeps holding to the end of the video."""


@dc.dataclass
class DemoObject:
    """How a task object looks in a synthetic demonstration (primitives in its
    frame O, origin at the bottom centre, z up) and how a hand holds it."""

    name: str
    description: str
    """Words for meta.json, e.g. "blue mug"."""
    shapes: list
    """(drake Shape, X_OG, rgba) triples."""
    grasp_radius: float
    """Radius of the cylindrical part the hand wraps, m (0: not graspable)."""
    height: float
    """Height of the object, m."""
    top_height: float
    """Height of its top surface above its bottom, where objects are set, m."""
    footprint_radius: float
    """Radius of a circle around the origin that holds its footprint, m."""
    handle_yaw: float | None = None
    """Direction of a handle in O (rad about z), which the hand avoids."""
    place_offset: tuple[float, float] = (0.0, 0.0)
    """Where on this object (x, y in O, m) another is set when it is the reference."""


@dc.dataclass
class ObjectInstance:
    """Another instance of a task object for the robot scene (instance axis)."""

    name: str
    """The task object it replaces (model instance and body name)."""
    description: str
    """Words, e.g. "red mug"."""
    demo_object: DemoObject
    """Its shapes (visual and collision) and size."""
    mass: float
    """kg."""


@dc.dataclass(frozen=True)
class Variants:
    """Instances of one task object for the instance axis: ``build(*args)``
    draws it, ``nominal`` are the robot's instance's args, ``sample(rng)``
    draws another's, ``mass(*args)`` its mass (kg)."""

    name: str
    """The task object replaced (model instance and body name)."""
    build: Callable[..., DemoObject]
    nominal: tuple
    sample: Callable[[np.random.Generator], tuple]
    mass: Callable[..., float]
    size_args: int = 1
    """How many of the args, at their end, give the size (m: a number each, or
    a tuple); the others give the look (colour, label)."""

    def demo_object(self, rng: np.random.Generator | None = None) -> DemoObject:
        """The robot's instance, or with ``rng`` another one."""
        return self.build(*(self.nominal if rng is None else self.sample(rng)))

    def instance(self, rng: np.random.Generator) -> ObjectInstance:
        """Another instance for the robot scene, drawn from ``rng``."""
        return self._instance(self.sample(rng))

    def resized(self, rng: np.random.Generator, fraction: float = 1.0) -> ObjectInstance:
        """The robot's instance in another size from the instance range: its
        look kept, each size arg moved ``fraction`` (0-1) of the way from the
        nominal to one drawn from ``rng``."""
        k = self.size_args
        drawn = self.sample(rng)[-k:]
        sizes = tuple(_towards(n, d, fraction) for n, d in zip(self.nominal[-k:], drawn))
        return self._instance((*self.nominal[:-k], *sizes))

    def _instance(self, args: tuple) -> ObjectInstance:
        demo_object = self.build(*args)
        return ObjectInstance(self.name, demo_object.description, demo_object,
                              self.mass(*args))


def _towards(nominal, drawn, fraction: float):
    """``nominal + fraction (drawn - nominal)``, a number or a tuple as given."""
    value = np.asarray(nominal, float) + fraction * (np.asarray(drawn, float) - np.asarray(nominal, float))
    return float(value) if value.ndim == 0 else tuple(float(v) for v in value)


def sample_coloured_size(rng: np.random.Generator, colours, ranges) -> tuple:
    """(*colours[k], size): one of ``colours`` (tuples: name, rgb, ...) drawn,
    then each of the size's values uniform in its range of ``ranges``, m."""
    return (*colours[rng.integers(len(colours))], tuple(float(rng.uniform(*r)) for r in ranges))


def scaled_mass(mass: float, size, nominal_size) -> float:
    """The mass of an object of ``size`` with the density of one of
    ``nominal_size`` and ``mass``, kg."""
    return float(mass * np.prod(size) / np.prod(nominal_size))


def tilt_from_vertical(X_WO: RigidTransform) -> float:
    """Angle between the object's z axis and the world's vertical, rad."""
    return float(np.arccos(np.clip(X_WO.rotation().col(2)[2], -1.0, 1.0)))


def pose_on(X_WO: RigidTransform, X_WR: RigidTransform, top_height: float):
    """(tilt (rad), p_RO (m), gap (m)) of an object O standing on a reference R:
    its axis from vertical, its origin in R, and its bottom's height above R's
    top (``top_height`` above R's origin)."""
    p_RO = X_WR.inverse() @ X_WO.translation()
    return tilt_from_vertical(X_WO), p_RO, float(p_RO[2] - top_height)


def first_failure(checks, success: str, details: dict) -> TaskOutcome:
    """The outcome of a predicate of ordered ``checks`` ((failed, reason)
    pairs): the first failed one's reason, else success with ``success``."""
    for failed, reason in checks:
        if failed:
            return TaskOutcome(False, reason, details)
    return TaskOutcome(True, success, details)


def combined_outcome(parts: list[tuple[str, TaskOutcome]]) -> TaskOutcome:
    """Success when every part holds; the reason names the first that fails."""
    details = {name: outcome.details for name, outcome in parts}
    details["parts_done"] = [name for name, outcome in parts if outcome.success]
    for name, outcome in parts:
        if not outcome.success:
            return TaskOutcome(False, f"{name}: {outcome.reason}", details)
    return TaskOutcome(True, "; ".join(outcome.reason for _, outcome in parts), details)


def objects_held(plant: MultibodyPlant, plant_context: Context, query_object: QueryObject,
                 contact_results):
    """(pose, held): functions of an object's name giving its pose X_WO and
    whether the fingers hold it, at the current state."""
    def pose(name: str) -> RigidTransform:
        return body_pose(plant, plant_context, name)

    def held(name: str) -> bool:
        return fingers_hold(plant, query_object, contact_results, name)

    return pose, held
