"""complex_boat_assembly (long-horizon): "the chimney part in the slot closest
to the front, the red block in the slot closest to the back, both upright"
(ORION appendix). The person puts the chimney in first, then the block.

Objects: the boat and red block of simple_boat_assembly and the chimney
(``models/chimney``: a cylinder, frame at the bottom centre, z along its
axis); the numbers are in ``orion_drake.tasks.boat``.
"""

from __future__ import annotations

import numpy as np

from orion_drake.tasks.base import (
    DemoObject,
    DemoStep,
    SpreadLayout,
    TaskOutcome,
    TaskStep,
    body_pose,
    fingers_hold,
)
from orion_drake.tasks.boat import (
    BACK_SLOT_CENTRE,
    BLOCK_SIZE,
    BOAT_FOOTPRINT_RADIUS,
    CHIMNEY_HEIGHT,
    CHIMNEY_RADIUS,
    DECK_TOP,
    FRONT_SLOT_CENTRE,
    chimney_demo_object,
    part_in_slot_outcome,
)
from orion_drake.tasks.rearrange_mug_box import combined_outcome
from orion_drake.tasks.simple_boat_assembly import (
    BLOCK_FOOTPRINT_RADIUS,
    GRASP_DEPTH,
    SimpleBoatAssembly,
)


class ComplexBoatAssembly(SpreadLayout, SimpleBoatAssembly):
    name = "complex_boat_assembly"
    scenario = "complex_boat_assembly"
    objects = ("chimney", "toy_block", "boat")
    target = "chimney"
    reference = "boat"
    margin = 0.05
    """Smallest gap between two objects' footprint circles, m."""

    def footprint_radius(self, name: str) -> float:
        return {"chimney": CHIMNEY_RADIUS, "toy_block": BLOCK_FOOTPRINT_RADIUS,
                "boat": BOAT_FOOTPRINT_RADIUS}[name]

    def scripted_grasp_height(self) -> float:
        return CHIMNEY_HEIGHT - GRASP_DEPTH

    def scripted_place(self) -> tuple[np.ndarray, float]:
        return np.array(FRONT_SLOT_CENTRE), DECK_TOP

    def steps(self) -> list[TaskStep]:
        return [TaskStep("chimney", "boat", CHIMNEY_HEIGHT - GRASP_DEPTH, FRONT_SLOT_CENTRE, DECK_TOP),
                TaskStep("toy_block", "boat", BLOCK_SIZE[2] - GRASP_DEPTH, BACK_SLOT_CENTRE,
                         DECK_TOP)]

    def demo_objects(self, rng: np.random.Generator | None = None) -> dict[str, DemoObject]:
        objects = super().demo_objects(rng)
        return {"chimney": chimney_demo_object(), **objects}

    def demo_steps(self) -> list[DemoStep]:
        return [DemoStep("chimney", "boat", FRONT_SLOT_CENTRE),
                DemoStep("toy_block", "boat", BACK_SLOT_CENTRE)]

    def evaluate(self, plant, plant_context, query_object, contact_results) -> TaskOutcome:
        X_WB = body_pose(plant, plant_context, "boat")

        def part(name, words, slot):
            return part_in_slot_outcome(
                words, body_pose(plant, plant_context, name), X_WB, slot,
                fingers_hold(plant, query_object, contact_results, name))

        return combined_outcome([("chimney", part("chimney", "chimney", "front")),
                                 ("block", part("toy_block", "block", "back"))])
