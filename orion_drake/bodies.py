"""A scenario's ``bodies`` (``scenario.BodyConfig``: primitives with their
contact and colour) added to a plant before it is finalised; ``MakeStation``
calls ``add_bodies`` after the directives."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    Box,
    Cylinder,
    GeometryInstance,
    IllustrationProperties,
    MakePhongIllustrationProperties,
    PerceptionProperties,
    ProximityProperties,
    Rgba,
)
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia

from orion_drake.errors import ScenarioError
from orion_drake.scenario import BodyConfig, ShapeConfig

HYDROELASTIC_RESOLUTION = 0.01
"""Resolution hint of compliant hydroelastic meshes, m."""
DISSIPATION = 5.0
"""Hunt-Crossley dissipation of the bodies' contact, s/m."""


def drake_shape(shape: ShapeConfig, where: str):
    """The Drake shape of ``shape`` (``where`` names it in errors)."""
    sizes = {"box": 3, "cylinder": 2}
    if shape.kind not in sizes:
        raise ScenarioError(f"{where}.kind: unknown shape '{shape.kind}' (known: box, cylinder)")
    if len(shape.size) != sizes[shape.kind] or min(shape.size) <= 0:
        raise ScenarioError(f"{where}.size: a {shape.kind} takes {sizes[shape.kind]} "
                            f"positive sizes (m), got {shape.size}")
    return Box(*shape.size) if shape.kind == "box" else Cylinder(*shape.size)


def solid_unit_inertia(shape: ShapeConfig) -> UnitInertia:
    """The unit inertia (m^2) of ``shape`` as a uniform solid, about its centre
    of mass, in its own frame."""
    if shape.kind == "box":
        return UnitInertia.SolidBox(*shape.size)
    return UnitInertia.SolidCylinder(shape.size[0], shape.size[1], [0.0, 0.0, 1.0])


def add_bodies(plant: MultibodyPlant, bodies: list[BodyConfig]) -> None:
    """Adds each body (in order) to ``plant``."""
    for i, body in enumerate(bodies):
        where = f"bodies[{i}]"
        if not body.name:
            raise ScenarioError(f"{where}.name: a body needs a name")
        if not body.shapes:
            raise ScenarioError(f"{where}.shapes: body '{body.name}' has no shapes")
        shapes = [drake_shape(s, f"{where}.shapes[{k}]") for k, s in enumerate(body.shapes)]
        frame_body = plant.world_body() if body.mass == 0 else _add_free_body(plant, body, where)
        for k, (config, shape) in enumerate(zip(body.shapes, shapes)):
            X_BS = config.X_BS.rigid_transform()
            if config.visual:
                _visual(plant, frame_body, f"{body.name}_visual{k}", shape, X_BS, config.rgba)
            if config.friction is not None:
                _collision(plant, frame_body, f"{body.name}_collision{k}", shape, X_BS,
                           config.friction, config.hydroelastic_modulus)


def _add_free_body(plant: MultibodyPlant, body: BodyConfig, where: str):
    """The free rigid body of ``body`` in its own model instance."""
    if body.mass < 0:
        raise ScenarioError(f"{where}.mass: must be >= 0 kg, got {body.mass}")
    if body.unit_inertia:
        if len(body.unit_inertia) != 6:
            raise ScenarioError(f"{where}.unit_inertia: expected 6 values "
                                f"[Ixx, Iyy, Izz, Ixy, Ixz, Iyz], got {len(body.unit_inertia)}")
        unit, p_BoBcm = UnitInertia(*body.unit_inertia), np.asarray(body.p_BoBcm, float)
    else:  # The first shape as a uniform solid.
        first = body.shapes[0]
        p_BoBcm = np.asarray(first.X_BS.translation, float)
        unit = solid_unit_inertia(first).ReExpress(
            first.X_BS.rigid_transform().rotation()).ShiftFromCenterOfMass(-p_BoBcm)
    instance = plant.AddModelInstance(body.name)
    return plant.AddRigidBody(body.name, instance, SpatialInertia(body.mass, p_BoBcm, unit))


def _visual(plant: MultibodyPlant, body, name: str, shape, X_BG, rgba) -> None:
    instance = GeometryInstance(X_BG, shape, name)
    props = PerceptionProperties()
    props.AddProperty("phong", "diffuse", Rgba(*rgba))
    instance.set_perception_properties(props)
    illustration = MakePhongIllustrationProperties(np.asarray(rgba, float))
    instance.set_illustration_properties(illustration if illustration is not None
                                         else IllustrationProperties())
    plant.RegisterVisualGeometry(body, instance)


def _collision(plant: MultibodyPlant, body, name: str, shape, X_BG,
               mu: float, hydroelastic_modulus: float | None) -> None:
    props = ProximityProperties()
    AddContactMaterial(dissipation=DISSIPATION, friction=CoulombFriction(mu, mu), properties=props)
    if hydroelastic_modulus is not None:
        AddCompliantHydroelasticProperties(HYDROELASTIC_RESOLUTION, hydroelastic_modulus, props)
    plant.RegisterCollisionGeometry(body, X_BG, shape, name, props)
