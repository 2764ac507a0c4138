"""rearrange_mug_box (long-horizon): "mug upright on the coaster and cream
cheese box on the plate" (ORION appendix). The person does the mug first,
then the box.

Objects: the mug and coaster of mug_on_coaster, the cream cheese box and the
divided plate of cheese_on_plate (the same models and frames).
"""

from __future__ import annotations

import numpy as np

from orion_drake.tasks.base import SpreadLayout, Task, TaskOutcome, TaskStep, combined_outcome
from orion_drake.tasks.base import objects_held
from orion_drake.tasks.cheese_on_plate import BOX_FOOTPRINT, BOX_SIZE, CHEESE_BOX
from orion_drake.tasks.cheese_on_plate import cheese_on_plate_outcome
from orion_drake.tasks.mug_on_coaster import COASTER_RADIUS, COASTER_THICKNESS, MUG_HANDLE_REACH
from orion_drake.tasks.mug_on_coaster import MUG_HEIGHT, MugOnCoaster, coaster_demo_object
from orion_drake.tasks.mug_on_coaster import mug_on_coaster_outcome
from orion_drake.tasks.plates import PLATE

__all__ = ["RearrangeMugBox", "combined_outcome"]

MUG_STEP = TaskStep("mug", "coaster", MUG_HEIGHT - 0.03, (0.0, 0.0), COASTER_THICKNESS)
"""The mug set on the coaster's centre, grasped 3 cm below its rim."""
BOX_GRASP_HEIGHT = BOX_SIZE[2] - 0.012
"""Tool height above the cream cheese box's bottom for the long-horizon tasks, m."""


class RearrangeMugBox(SpreadLayout, Task):
    name = "rearrange_mug_box"
    objects = ("mug", "coaster", "cheese_box", "plate")
    footprints = {"mug": MUG_HANDLE_REACH, "coaster": COASTER_RADIUS, "cheese_box": BOX_FOOTPRINT,
                  "plate": PLATE.radius}
    variants = MugOnCoaster.variants
    demo_builders = {"coaster": coaster_demo_object, "cheese_box": CHEESE_BOX.demo_object,
                     "plate": PLATE.demo_object}
    radius_range = (0.42, 0.64)
    bearing_range = (np.radians(-35.0), np.radians(35.0))

    def steps(self) -> list[TaskStep]:
        return [MUG_STEP, TaskStep("cheese_box", "plate", BOX_GRASP_HEIGHT,
                                   PLATE.large_area_centre, PLATE.thickness)]

    def evaluate(self, plant, plant_context, query_object, contact_results) -> TaskOutcome:
        pose, held = objects_held(plant, plant_context, query_object, contact_results)
        return combined_outcome([
            ("mug", mug_on_coaster_outcome(pose("mug"), pose("coaster"), held("mug"))),
            ("cheese box", cheese_on_plate_outcome(pose("cheese_box"), pose("plate"),
                                                   held("cheese_box")))])
