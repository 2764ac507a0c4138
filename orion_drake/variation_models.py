"""Geometry and lights of a trial's ``StationVariation``, added to the plant
before it is finalised (``station.MakeStation`` calls these)."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    Box,
    Cylinder,
    GeometryInstance,
    IllustrationProperties,
    LightParameter,
    MakePhongIllustrationProperties,
    PerceptionProperties,
    ProximityProperties,
    Rgba,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia

TABLE_COVER = (1.6, 1.2, 0.001)
"""A visual-only sheet over the table top (its colour), m."""


def _visual(plant: MultibodyPlant, body, name: str, shape, X_BG: RigidTransform, rgba) -> None:
    instance = GeometryInstance(X_BG, shape, name)
    props = PerceptionProperties()
    props.AddProperty("phong", "diffuse", Rgba(*rgba))
    instance.set_perception_properties(props)
    illustration = MakePhongIllustrationProperties(np.asarray(rgba, float))
    instance.set_illustration_properties(illustration if illustration is not None
                                         else IllustrationProperties())
    plant.RegisterVisualGeometry(body, instance)


def _collision(plant: MultibodyPlant, body, name: str, shape, X_BG: RigidTransform,
               mu: float, hydroelastic_modulus: float | None = None) -> None:
    props = ProximityProperties()
    AddContactMaterial(dissipation=5.0, friction=CoulombFriction(mu, mu), properties=props)
    if hydroelastic_modulus is not None:
        AddCompliantHydroelasticProperties(0.01, hydroelastic_modulus, props)
    plant.RegisterCollisionGeometry(body, X_BG, shape, name, props)


def add_variation_models(plant: MultibodyPlant, variation) -> None:
    if variation.table_rgb is not None:
        _visual(plant, plant.world_body(), "table_cover", Box(*TABLE_COVER),
                RigidTransform([0.25, 0.0, TABLE_COVER[2] / 2]), (*variation.table_rgb, 1.0))
    for d in variation.distractors:
        instance = plant.AddModelInstance(d.name)
        h = d.height
        if d.shape == "box":
            shape = Box(*d.size)
            inertia = SpatialInertia.SolidBoxWithMass(0.2, *d.size)
        else:
            shape = Cylinder(d.size[0], d.size[1])
            inertia = SpatialInertia.SolidCylinderWithMass(0.2, d.size[0], d.size[1], [0, 0, 1])
        # Body frame at the bottom centre; the inertia about the centre of mass.
        inertia = SpatialInertia(0.2, [0.0, 0.0, h / 2], inertia.get_unit_inertia().ShiftFromCenterOfMass(
            [0.0, 0.0, -h / 2]))
        body = plant.AddRigidBody(d.name, instance, inertia)
        X = RigidTransform([0.0, 0.0, h / 2])
        _collision(plant, body, d.name, shape, X, 0.6)
        _visual(plant, body, d.name, shape, X, d.rgba)
    if variation.instance is not None:
        _add_instance(plant, variation.instance)


def _add_instance(plant: MultibodyPlant, instance) -> None:
    """Another instance of a task object, from its shapes (frame at the bottom
    centre), as the model instance and body ``instance.name``; every shape is
    both visual and compliant-hydroelastic collision geometry."""
    d = instance.demo_object
    model = plant.AddModelInstance(instance.name)
    unit = UnitInertia.SolidCylinder(max(d.grasp_radius, d.footprint_radius * 0.7), d.height,
                                     [0, 0, 1]).ShiftFromCenterOfMass([0.0, 0.0, -d.height / 2])
    body = plant.AddRigidBody(instance.name, model,
                              SpatialInertia(instance.mass, [0.0, 0.0, d.height / 2], unit))
    for k, (shape, X, rgba) in enumerate(d.shapes):
        _visual(plant, body, f"{instance.name}_visual{k}", shape, X, rgba)
        _collision(plant, body, f"{instance.name}_collision{k}", shape, X, 0.9, 2.0e6)


def variation_lights(variation) -> list[LightParameter]:
    """The trial's key light (world frame) and a weaker fill light."""
    rgb = Rgba(*variation.light_rgb, 1.0)
    return [
        LightParameter(type="directional", color=rgb, intensity=variation.light_intensity,
                       direction=np.asarray(variation.light_direction, float), frame="world"),
        LightParameter(type="directional", color=Rgba(1, 1, 1, 1), intensity=0.6,
                       direction=np.array([-0.7, -0.1, -0.4]), frame="world"),
    ]
