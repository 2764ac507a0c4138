"""The interface every task implements."""

from __future__ import annotations

import dataclasses as dc
import zlib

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
    scenario: str = ""
    """Scenario name in ``diagrams/``."""
    objects: tuple[str, ...] = ()
    """Model instance (and body) names of the task's free objects."""
    target: str = ""
    """The object the hand moves (the first step's target)."""
    reference: str = ""
    """The object the target is set on (the first step's reference)."""

    def sample_layout(self, seed: int) -> dict[str, RigidTransform]:
        """Seeded initial poses X_WO of the task objects, resting on the table."""
        raise NotImplementedError

    def footprint_radius(self, name: str) -> float:
        """Radius (m) of a circle about the object's origin holding its footprint."""
        raise NotImplementedError

    def instance_variants(self, rng: np.random.Generator) -> ObjectInstance | None:
        """Another instance of the target for the robot scene (None: none)."""
        return None

    def scripted_grasp_height(self) -> float:
        """Tool height above the target's bottom for the scripted top-down grasp, m."""
        raise NotImplementedError

    def scripted_place(self) -> tuple[np.ndarray, float]:
        """(x, y) offset in the reference's frame and height of the target's
        bottom above the reference's bottom where the scripted policy sets it, m."""
        raise NotImplementedError

    def demo_steps(self) -> list:
        """What the synthetic person does: (target, reference) pairs, or
        (target, reference, place_offset) or ``DemoStep``s, in order."""
        return [(st.target, st.reference) for st in self.steps()]

    def steps(self) -> list[TaskStep]:
        """The task's pick-and-place steps in order (default: the one step
        ``target`` -> ``reference`` with the scripted grasp and place)."""
        offset, height = self.scripted_place()
        return [TaskStep(self.target, self.reference, float(self.scripted_grasp_height()),
                         (float(offset[0]), float(offset[1])), float(height))]

    def evaluate(
        self, plant: MultibodyPlant, plant_context: Context,
        query_object: QueryObject, contact_results,
    ) -> TaskOutcome:
        """The ground-truth success predicate at the current state."""
        raise NotImplementedError


class PolarLayout:
    """Mixin: ``sample_layout`` places the two objects by ``sample_polar_layout``
    from the class's ``radius_range``, ``bearing_range`` and
    ``min_separation``, on the task's own random stream (``layout_rng``)."""

    def sample_layout(self, seed: int) -> dict[str, RigidTransform]:
        return sample_polar_layout(layout_rng(self, seed), self.objects, self.radius_range,
                                   self.bearing_range, self.min_separation)


class SpreadLayout:
    """Mixin: ``sample_layout`` places any number of objects by
    ``sample_spread_layout`` (footprints from ``footprint_radius``, gaps of
    ``margin``) on the task's own random stream."""

    def sample_layout(self, seed: int) -> dict[str, RigidTransform]:
        return sample_spread_layout(layout_rng(self, seed),
                                    {n: self.footprint_radius(n) for n in self.objects},
                                    self.radius_range, self.bearing_range, self.margin)


def layout_rng(task: Task, seed: int) -> np.random.Generator:
    """The layout's random stream of trial ``seed``, the task's own (tasks
    that share a sampler still get different layouts)."""
    return np.random.default_rng([seed, zlib.crc32(task.name.encode())])


def sample_polar_layout(rng: np.random.Generator, names, radius_range, bearing_range,
                        min_separation: float) -> dict[str, RigidTransform]:
    """Upright poses on the table for two objects ``names``: centres at polar
    (radius, bearing) about the robot base drawn until they are at least
    ``min_separation`` (m) apart, then a yaw each."""
    for _ in range(1000):
        centres = []
        for _name in names:
            r = rng.uniform(*radius_range)
            bearing = rng.uniform(*bearing_range)
            centres.append(np.array([r * np.cos(bearing), r * np.sin(bearing)]))
        if np.linalg.norm(centres[0] - centres[1]) >= min_separation:
            break
    else:  # pragma: no cover - the region is large enough
        raise RuntimeError("could not sample a non-overlapping layout")
    yaws = rng.uniform(-np.pi, np.pi, size=len(names))
    return {name: RigidTransform(RotationMatrix.MakeZRotation(yaw), [c[0], c[1], 0.0])
            for name, c, yaw in zip(names, centres, yaws)}


def sample_spread_layout(rng: np.random.Generator, footprints: dict[str, float],
                         radius_range, bearing_range, margin: float) -> dict[str, RigidTransform]:
    """Upright poses on the table for any number of objects: centres at polar
    (radius, bearing) about the robot base, drawn until every two footprints
    (circles of the given radii, m) are ``margin`` (m) apart, then a yaw each."""
    names = list(footprints)
    for _ in range(5000):
        centres = []
        for _name in names:
            r = rng.uniform(*radius_range)
            bearing = rng.uniform(*bearing_range)
            centres.append(np.array([r * np.cos(bearing), r * np.sin(bearing)]))
        if all(np.linalg.norm(centres[i] - centres[j])
               >= footprints[names[i]] + footprints[names[j]] + margin
               for i in range(len(names)) for j in range(i + 1, len(names))):
            break
    else:  # pragma: no cover - the region is large enough
        raise RuntimeError("could not sample a non-overlapping layout")
    yaws = rng.uniform(-np.pi, np.pi, size=len(names))
    return {name: RigidTransform(RotationMatrix.MakeZRotation(yaw), [c[0], c[1], 0.0])
            for name, c, yaw in zip(names, centres, yaws)}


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
