"""peas_on_plate: "the peas can upright in the large area of the plate"
(ORION appendix).

Objects (``models/can``, ``models/plate``; the numbers below and in
``plates.PLATE`` match the SDF):
  peas_can  frame at the bottom centre, z along the axis.
  plate     a divided plate, frame at the bottom centre, z up; a low rib at
            x = -0.04 parts the large area (x > -0.037) from the small one.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Cylinder
from pydrake.math import RigidTransform

from orion_drake.tasks.base import DemoObject, PolarLayout, Task, TaskOutcome, TaskStep, Variants
from orion_drake.tasks.plates import PLATE, plate_area_outcome

CAN_RADIUS = 0.033
CAN_HEIGHT = 0.11

CAN_COLOUR = (0.20, 0.55, 0.25)
CAN_VARIANT_COLOURS = (("red", (0.75, 0.15, 0.12)), ("blue", (0.18, 0.30, 0.70)),
                       ("yellow", (0.88, 0.72, 0.15)), ("orange", (0.90, 0.45, 0.12)))


def can_demo_object(colour_name: str, colour, radius: float, height: float) -> DemoObject:
    """A peas can of ``radius`` and ``height`` (m) drawn with primitives (as
    models/can/can.sdf)."""
    rgba = (*colour, 1.0)
    return DemoObject(
        name="peas_can", description=f"{colour_name} peas can",
        shapes=[(Cylinder(radius, height), RigidTransform([0, 0, height / 2]), rgba),
                (Cylinder(radius - 0.002, 0.001), RigidTransform([0, 0, height + 0.0005]),
                 (0.75, 0.75, 0.78, 1.0))],
        grasp_radius=radius, height=height, top_height=height, footprint_radius=radius)


def plate_demo_object() -> DemoObject:
    """The divided plate (``plates.PLATE``)."""
    return PLATE.demo_object()


def _can_variant(rng: np.random.Generator) -> tuple:
    """(colour name, rgb, radius, height) of another can, m."""
    name, rgb = CAN_VARIANT_COLOURS[rng.integers(len(CAN_VARIANT_COLOURS))]
    return name, rgb, float(rng.uniform(0.029, 0.036)), float(rng.uniform(0.09, 0.12))


def _can_mass(colour_name, colour, radius: float, height: float) -> float:
    """The mass of a can of ``radius`` and ``height`` (the SDF's can's density), kg."""
    return 0.35 * (radius / CAN_RADIUS) ** 2 * (height / CAN_HEIGHT)


def peas_on_plate_outcome(X_WC: RigidTransform, X_WP: RigidTransform, held: bool) -> TaskOutcome:
    """Upright (axis within 15 deg of vertical), the can's bottom resting on the
    plate's top, its centre in the large area and on the plate, not held."""
    return plate_area_outcome("can", X_WC, X_WP, held, "large", PLATE,
                              success="peas can upright in the large area of the plate",
                              wrong_area="can in the small area of the plate")


class PeasOnPlate(PolarLayout, Task):
    name = "peas_on_plate"
    objects = ("peas_can", "plate")
    footprints = {"peas_can": CAN_RADIUS, "plate": PLATE.radius}
    variants = Variants("peas_can", can_demo_object, ("green", CAN_COLOUR, CAN_RADIUS, CAN_HEIGHT),
                        _can_variant, _can_mass, size_args=2)
    demo_builders = {"plate": plate_demo_object}
    outcome = staticmethod(peas_on_plate_outcome)

    def steps(self) -> list[TaskStep]:
        return [TaskStep("peas_can", "plate", CAN_HEIGHT - 0.03, PLATE.large_area_centre,
                         PLATE.thickness)]
