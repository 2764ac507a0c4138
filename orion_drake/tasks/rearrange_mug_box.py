"""rearrange_mug_box (long-horizon): "mug upright on the coaster and cream
cheese box on the plate" (ORION appendix). The person does the mug first,
then the box.

Objects: the mug and coaster of mug_on_coaster, the cream cheese box and the
divided plate of cheese_on_plate (the same models and frames).
"""

from __future__ import annotations

import numpy as np

from orion_drake.tasks.base import (
    DemoObject,
    ObjectInstance,
    SpreadLayout,
    Task,
    TaskOutcome,
    TaskStep,
    body_pose,
    fingers_hold,
)
from orion_drake.tasks.cheese_on_plate import (
    BOX_SIZE,
    CheeseOnPlate,
    cheese_on_plate_outcome,
)
from orion_drake.tasks.mug_on_coaster import (
    COASTER_RADIUS,
    COASTER_THICKNESS,
    MUG_HANDLE_REACH,
    MUG_HEIGHT,
    MugOnCoaster,
    mug_on_coaster_outcome,
)
from orion_drake.tasks.peas_on_plate import LARGE_AREA_CENTRE, PLATE_RADIUS, PLATE_THICKNESS

BOX_FOOTPRINT = float(np.hypot(*BOX_SIZE[:2]) / 2)


def combined_outcome(parts: list[tuple[str, TaskOutcome]]) -> TaskOutcome:
    """Success when every part holds; the reason names the first that fails."""
    details = {name: outcome.details for name, outcome in parts}
    details["parts_done"] = [name for name, outcome in parts if outcome.success]
    for name, outcome in parts:
        if not outcome.success:
            return TaskOutcome(False, f"{name}: {outcome.reason}", details)
    return TaskOutcome(True, "; ".join(outcome.reason for _, outcome in parts), details)


class RearrangeMugBox(SpreadLayout, Task):
    name = "rearrange_mug_box"
    scenario = "rearrange_mug_box"
    objects = ("mug", "coaster", "cheese_box", "plate")
    target = "mug"
    reference = "coaster"

    radius_range = (0.42, 0.64)
    """Distance of an object's centre from the robot base axis, m."""
    bearing_range = (np.radians(-35.0), np.radians(35.0))
    """Bearing of an object's centre from the robot's +x axis, rad."""
    margin = 0.05
    """Smallest gap between two objects' footprint circles, m."""

    def footprint_radius(self, name: str) -> float:
        return {"mug": MUG_HANDLE_REACH, "coaster": COASTER_RADIUS, "cheese_box": BOX_FOOTPRINT,
                "plate": PLATE_RADIUS}[name]

    def instance_variants(self, rng: np.random.Generator) -> ObjectInstance:
        return MugOnCoaster().instance_variants(rng)

    def scripted_grasp_height(self) -> float:
        return MUG_HEIGHT - 0.03

    def scripted_place(self) -> tuple[np.ndarray, float]:
        return np.zeros(2), COASTER_THICKNESS

    def steps(self) -> list[TaskStep]:
        return [TaskStep("mug", "coaster", MUG_HEIGHT - 0.03, (0.0, 0.0), COASTER_THICKNESS),
                TaskStep("cheese_box", "plate", BOX_SIZE[2] - 0.012, LARGE_AREA_CENTRE, PLATE_THICKNESS)]

    def demo_objects(self, rng: np.random.Generator | None = None) -> dict[str, DemoObject]:
        objects = MugOnCoaster().demo_objects(rng)
        objects.update(CheeseOnPlate().demo_objects(None))
        return objects

    def demo_steps(self) -> list[tuple[str, str]]:
        return [("mug", "coaster"), ("cheese_box", "plate")]

    def evaluate(self, plant, plant_context, query_object, contact_results) -> TaskOutcome:
        def pose(name):
            return body_pose(plant, plant_context, name)

        def held(name):
            return fingers_hold(plant, query_object, contact_results, name)

        return combined_outcome([
            ("mug", mug_on_coaster_outcome(pose("mug"), pose("coaster"), held("mug"))),
            ("cheese box", cheese_on_plate_outcome(pose("cheese_box"), pose("plate"),
                                                   held("cheese_box")))])
