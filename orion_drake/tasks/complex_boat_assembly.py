"""complex_boat_assembly (long-horizon): "the chimney part in the slot closest
to the front, the red block in the slot closest to the back, both upright"
(ORION appendix). The person puts the chimney in first, then the block.

Objects: the boat and red block of simple_boat_assembly and the chimney
(``models/chimney``: a cylinder, frame at the bottom centre, z along its
axis); the numbers are in ``orion_drake.tasks.boat``.
"""

from __future__ import annotations


from orion_drake.tasks.base import DemoStep, SpreadLayout, TaskOutcome, TaskStep, combined_outcome
from orion_drake.tasks.base import objects_held
from orion_drake.tasks.boat import BACK_SLOT_CENTRE, BLOCK_SIZE, BOAT_FOOTPRINT_RADIUS
from orion_drake.tasks.boat import CHIMNEY_HEIGHT, CHIMNEY_RADIUS, DECK_TOP, FRONT_SLOT_CENTRE
from orion_drake.tasks.boat import chimney_demo_object, part_in_slot_outcome
from orion_drake.tasks.simple_boat_assembly import BLOCK_FOOTPRINT_RADIUS, GRASP_DEPTH
from orion_drake.tasks.simple_boat_assembly import SimpleBoatAssembly


class ComplexBoatAssembly(SpreadLayout, SimpleBoatAssembly):
    name = "complex_boat_assembly"
    objects = ("chimney", "toy_block", "boat")
    footprints = {"chimney": CHIMNEY_RADIUS, "toy_block": BLOCK_FOOTPRINT_RADIUS,
                  "boat": BOAT_FOOTPRINT_RADIUS}
    demo_builders = {"chimney": chimney_demo_object, **SimpleBoatAssembly.demo_builders}

    def steps(self) -> list[TaskStep]:
        return [TaskStep("chimney", "boat", CHIMNEY_HEIGHT - GRASP_DEPTH, FRONT_SLOT_CENTRE, DECK_TOP),
                TaskStep("toy_block", "boat", BLOCK_SIZE[2] - GRASP_DEPTH, BACK_SLOT_CENTRE,
                         DECK_TOP)]

    def demo_steps(self) -> list[DemoStep]:
        return [DemoStep("chimney", "boat", FRONT_SLOT_CENTRE),
                DemoStep("toy_block", "boat", BACK_SLOT_CENTRE)]

    def evaluate(self, plant, plant_context, query_object, contact_results) -> TaskOutcome:
        pose, held = objects_held(plant, plant_context, query_object, contact_results)

        def part(name, words, slot):
            return part_in_slot_outcome(words, pose(name), pose("boat"), slot, held(name))

        return combined_outcome([("chimney", part("chimney", "chimney", "front")),
                                 ("block", part("toy_block", "block", "back"))])
