"""prepare_breakfast (long-horizon): "mug on the coaster, cream cheese box in
the large area of the plate, food can in the small area, as in the video"
(ORION appendix). The person does the mug, then the box, then the can.

Objects (``models/food_can``, ``models/breakfast_plate``; the numbers below
match the SDF), with the mug, coaster and cream cheese box of the other tasks:
  food_can         frame at the bottom centre, z along the axis.
  breakfast_plate  a large divided plate, frame at the bottom centre, z up; a
                   low rib at x = -0.025 parts the large area (x > -0.022)
                   from the small one (x < -0.028).
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform

from orion_drake.tasks.base import (
    DemoObject,
    TaskOutcome,
    TaskStep,
    body_pose,
    fingers_hold,
)
from orion_drake.tasks.cheese_on_plate import BOX_SIZE, CheeseOnPlate
from orion_drake.tasks.mug_on_coaster import (
    COASTER_THICKNESS,
    MUG_HEIGHT,
    MugOnCoaster,
    mug_on_coaster_outcome,
)
from orion_drake.tasks.rearrange_mug_box import RearrangeMugBox, combined_outcome

CAN_RADIUS = 0.03
CAN_HEIGHT = 0.075
PLATE_RADIUS = 0.13
PLATE_THICKNESS = 0.012
RIB_X = -0.025
LARGE_AREA_X = -0.022
"""The large area is x > this in the plate frame, m."""
SMALL_AREA_X = -0.028
"""The small area is x < this in the plate frame, m."""
LARGE_AREA_CENTRE = (0.054, 0.0)
SMALL_AREA_CENTRE = (-0.079, 0.0)
"""Where the person sets the box and the can (plate frame), m."""
PLATE_COLOUR = (0.95, 0.92, 0.84)
CAN_COLOUR = (0.80, 0.18, 0.12)
LABEL_COLOUR = (0.95, 0.85, 0.35)
MAX_TILT_RAD = np.radians(15.0)


def food_can_demo_object() -> DemoObject:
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
    return DemoObject(
        name="breakfast_plate", description="cream breakfast plate",
        shapes=[(Cylinder(PLATE_RADIUS, PLATE_THICKNESS), RigidTransform([0, 0, PLATE_THICKNESS / 2]),
                 (*PLATE_COLOUR, 1.0)),
                (Box(0.006, 0.23, 0.008), RigidTransform([RIB_X, 0, PLATE_THICKNESS + 0.004]),
                 (0.78, 0.72, 0.60, 1.0))],
        grasp_radius=0.0, height=PLATE_THICKNESS + 0.008, top_height=PLATE_THICKNESS,
        footprint_radius=PLATE_RADIUS, place_offset=LARGE_AREA_CENTRE)


def plate_area_outcome(what: str, X_WO: RigidTransform, X_WP: RigidTransform, held: bool,
                       area: str) -> TaskOutcome:
    """``what`` (an object standing on its bottom) upright within 15 deg on the
    breakfast plate's top, its centre in the ``area`` ("large" or "small") and
    on the plate, not held."""
    tilt = float(np.arccos(np.clip(X_WO.rotation().col(2)[2], -1.0, 1.0)))
    p_PO = X_WP.inverse() @ X_WO.translation()
    gap = float(p_PO[2] - PLATE_THICKNESS)
    radial = float(np.hypot(p_PO[0], p_PO[1]))
    details = {"tilt_deg": float(np.degrees(tilt)), "p_plate_m": [float(p_PO[0]), float(p_PO[1])],
               "bottom_gap_m": gap, "held": bool(held)}
    if tilt > MAX_TILT_RAD:
        return TaskOutcome(False, f"{what} tilted by {np.degrees(tilt):.1f} deg", details)
    if radial > PLATE_RADIUS - 0.01:
        return TaskOutcome(False, f"{what} centre {radial * 100:.1f} cm from the plate centre",
                           details)
    if area == "large" and p_PO[0] <= LARGE_AREA_X:
        return TaskOutcome(False, f"{what} not in the large area of the plate", details)
    if area == "small" and p_PO[0] >= SMALL_AREA_X:
        return TaskOutcome(False, f"{what} not in the small area of the plate", details)
    if abs(gap) > 0.01:
        return TaskOutcome(False, f"{what} bottom {gap * 100:.1f} cm from the plate top", details)
    if held:
        return TaskOutcome(False, f"{what} still held by the fingers", details)
    return TaskOutcome(True, f"{what} in the {area} area of the plate", details)


class PrepareBreakfast(RearrangeMugBox):
    name = "prepare_breakfast"
    scenario = "prepare_breakfast"
    objects = ("mug", "coaster", "cheese_box", "food_can", "breakfast_plate")
    target = "mug"
    reference = "coaster"
    margin = 0.04

    def footprint_radius(self, name: str) -> float:
        if name in ("food_can", "breakfast_plate"):
            return {"food_can": CAN_RADIUS, "breakfast_plate": PLATE_RADIUS}[name]
        return super().footprint_radius(name)

    def steps(self) -> list[TaskStep]:
        return [TaskStep("mug", "coaster", MUG_HEIGHT - 0.03, (0.0, 0.0), COASTER_THICKNESS),
                TaskStep("cheese_box", "breakfast_plate", BOX_SIZE[2] - 0.012, LARGE_AREA_CENTRE,
                         PLATE_THICKNESS),
                TaskStep("food_can", "breakfast_plate", CAN_HEIGHT - 0.025, SMALL_AREA_CENTRE,
                         PLATE_THICKNESS)]

    def demo_objects(self, rng: np.random.Generator | None = None) -> dict[str, DemoObject]:
        objects = MugOnCoaster().demo_objects(rng)
        objects["cheese_box"] = CheeseOnPlate().demo_objects(None)["cheese_box"]
        objects["food_can"] = food_can_demo_object()
        objects["breakfast_plate"] = breakfast_plate_demo_object()
        return objects

    def demo_steps(self) -> list[tuple]:
        return [("mug", "coaster"), ("cheese_box", "breakfast_plate"),
                ("food_can", "breakfast_plate", SMALL_AREA_CENTRE)]

    def evaluate(self, plant, plant_context, query_object, contact_results) -> TaskOutcome:
        def pose(name):
            return body_pose(plant, plant_context, name)

        def held(name):
            return fingers_hold(plant, query_object, contact_results, name)

        plate = pose("breakfast_plate")
        return combined_outcome([
            ("mug", mug_on_coaster_outcome(pose("mug"), pose("coaster"), held("mug"))),
            ("cheese box", plate_area_outcome("cream cheese box", pose("cheese_box"), plate,
                                              held("cheese_box"), "large")),
            ("food can", plate_area_outcome("food can", pose("food_can"), plate,
                                            held("food_can"), "small"))])


