"""prepare_breakfast (long-horizon): "mug on the coaster, cream cheese box in
the large area of the plate, food can in the small area, as in the video"
(ORION appendix). The person does the mug, then the box, then the can.

Objects (``models/food_can``, ``models/breakfast_plate``; the numbers below
and in ``plates.BREAKFAST_PLATE`` match the SDF), with the mug, coaster and
cream cheese box of the other tasks:
  food_can         frame at the bottom centre, z along the axis.
  breakfast_plate  a large divided plate, frame at the bottom centre, z up; a
                   low rib at x = -0.025 parts the large area (x > -0.022)
                   from the small one (x < -0.028).
"""

from __future__ import annotations

from pydrake.geometry import Cylinder
from pydrake.math import RigidTransform

from orion_drake.tasks.base import DemoObject, TaskOutcome, TaskStep, combined_outcome
from orion_drake.tasks.base import objects_held
from orion_drake.tasks.mug_on_coaster import mug_on_coaster_outcome
from orion_drake.tasks.plates import BREAKFAST_PLATE, plate_area_outcome
from orion_drake.tasks.rearrange_mug_box import BOX_GRASP_HEIGHT, MUG_STEP, RearrangeMugBox

__all__ = ["PrepareBreakfast", "plate_area_outcome"]

CAN_RADIUS = 0.03
CAN_HEIGHT = 0.075
CAN_COLOUR = (0.80, 0.18, 0.12)
LABEL_COLOUR = (0.95, 0.85, 0.35)


def food_can_demo_object() -> DemoObject:
    """The red food can with its label band (as models/food_can/food_can.sdf)."""
    return DemoObject(
        name="food_can", description="red food can",
        shapes=[(Cylinder(CAN_RADIUS, CAN_HEIGHT), RigidTransform([0, 0, CAN_HEIGHT / 2]),
                 (*CAN_COLOUR, 1.0)),
                (Cylinder(CAN_RADIUS + 0.0005, 0.03), RigidTransform([0, 0, CAN_HEIGHT / 2]),
                 (*LABEL_COLOUR, 1.0)),
                (Cylinder(CAN_RADIUS - 0.002, 0.001), RigidTransform([0, 0, CAN_HEIGHT + 0.0005]),
                 (0.75, 0.75, 0.78, 1.0))],
        grasp_radius=CAN_RADIUS, height=CAN_HEIGHT, top_height=CAN_HEIGHT,
        footprint_radius=CAN_RADIUS)


def breakfast_plate_demo_object() -> DemoObject:
    """The large divided plate (``plates.BREAKFAST_PLATE``)."""
    return BREAKFAST_PLATE.demo_object()


class PrepareBreakfast(RearrangeMugBox):
    name = "prepare_breakfast"
    objects = ("mug", "coaster", "cheese_box", "food_can", "breakfast_plate")
    footprints = {**RearrangeMugBox.footprints, "food_can": CAN_RADIUS,
                  "breakfast_plate": BREAKFAST_PLATE.radius}
    demo_builders = {**RearrangeMugBox.demo_builders, "food_can": food_can_demo_object,
                     "breakfast_plate": breakfast_plate_demo_object}
    margin = 0.04

    def steps(self) -> list[TaskStep]:
        return [MUG_STEP,
                TaskStep("cheese_box", "breakfast_plate", BOX_GRASP_HEIGHT,
                         BREAKFAST_PLATE.large_area_centre, BREAKFAST_PLATE.thickness),
                TaskStep("food_can", "breakfast_plate", CAN_HEIGHT - 0.025,
                         BREAKFAST_PLATE.small_area_centre, BREAKFAST_PLATE.thickness)]

    def demo_steps(self) -> list[tuple]:
        return [("mug", "coaster"), ("cheese_box", "breakfast_plate"),
                ("food_can", "breakfast_plate", BREAKFAST_PLATE.small_area_centre)]

    def evaluate(self, plant, plant_context, query_object, contact_results) -> TaskOutcome:
        pose, held = objects_held(plant, plant_context, query_object, contact_results)
        plate = pose("breakfast_plate")
        return combined_outcome([
            ("mug", mug_on_coaster_outcome(pose("mug"), pose("coaster"), held("mug"))),
            ("cheese box", plate_area_outcome("cream cheese box", pose("cheese_box"), plate,
                                              held("cheese_box"), "large")),
            ("food can", plate_area_outcome("food can", pose("food_can"), plate,
                                            held("food_can"), "small"))])
