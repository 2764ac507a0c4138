"""cheese_on_plate: "the cream cheese box in the large area of the plate"
(ORION appendix).

Objects (``models/cheese``, ``models/plate``; the numbers below match the SDF):
  cheese_box  frame at the bottom centre, z up, its long side along x.
  plate       the divided plate of peas_on_plate.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box
from pydrake.math import RigidTransform

from orion_drake.tasks.base import (
    DemoObject,
    ObjectInstance,
    TaskOutcome,
    body_pose,
    fingers_hold,
)
from orion_drake.tasks.peas_on_plate import (
    LARGE_AREA_CENTRE,
    LARGE_AREA_X,
    PLATE_RADIUS,
    PLATE_THICKNESS,
    PeasOnPlate,
    plate_demo_object,
)

BOX_SIZE = (0.095, 0.055, 0.04)
"""Length (x), width (y) and height of the box, m."""
BOX_COLOUR = (0.85, 0.85, 0.92)
LABEL_COLOUR = (0.15, 0.35, 0.75)
BOX_VARIANTS = (("silver", (0.80, 0.80, 0.84), (0.70, 0.15, 0.15)),
                ("yellow", (0.92, 0.85, 0.45), (0.20, 0.45, 0.25)),
                ("red", (0.80, 0.25, 0.20), (0.95, 0.95, 0.92)))
MAX_TILT_RAD = np.radians(15.0)


def box_demo_object(colour_name: str, colour, label, size) -> DemoObject:
    length, width, height = size
    return DemoObject(
        name="cheese_box", description=f"{colour_name} cream cheese box",
        shapes=[(Box(length, width, height), RigidTransform([0, 0, height / 2]), (*colour, 1.0)),
                (Box(0.75 * length, 0.75 * width, 0.001), RigidTransform([0, 0, height + 0.0005]),
                 (*label, 1.0))],
        grasp_radius=width / 2, height=height, top_height=height,
        footprint_radius=float(np.hypot(length, width) / 2))


class CheeseOnPlate(PeasOnPlate):
    name = "cheese_on_plate"
    scenario = "cheese_on_plate"
    objects = ("cheese_box", "plate")
    target = "cheese_box"
    reference = "plate"
    min_separation = float(np.hypot(*BOX_SIZE[:2]) / 2) + PLATE_RADIUS + 0.05

    def footprint_radius(self, name: str) -> float:
        return {"cheese_box": float(np.hypot(*BOX_SIZE[:2]) / 2), "plate": PLATE_RADIUS}[name]

    def instance_variants(self, rng: np.random.Generator) -> ObjectInstance:
        name, colour, label = BOX_VARIANTS[rng.integers(len(BOX_VARIANTS))]
        size = (float(rng.uniform(0.085, 0.10)), float(rng.uniform(0.048, 0.06)),
                float(rng.uniform(0.035, 0.045)))
        mass = 0.12 * np.prod(size) / np.prod(BOX_SIZE)
        return ObjectInstance("cheese_box", f"{name} cream cheese box",
                              box_demo_object(name, colour, label, size), float(mass))

    def scripted_grasp_height(self) -> float:
        return BOX_SIZE[2] / 2

    def scripted_place(self) -> tuple[np.ndarray, float]:
        return np.array(LARGE_AREA_CENTRE), PLATE_THICKNESS

    def demo_objects(self, rng: np.random.Generator | None = None) -> dict[str, DemoObject]:
        name, colour, label, size = "white", BOX_COLOUR, LABEL_COLOUR, BOX_SIZE
        if rng is not None:
            name, colour, label = BOX_VARIANTS[rng.integers(len(BOX_VARIANTS))]
            size = (float(rng.uniform(0.085, 0.10)), float(rng.uniform(0.048, 0.06)),
                    float(rng.uniform(0.035, 0.045)))
        return {"cheese_box": box_demo_object(name, colour, label, size),
                "plate": plate_demo_object()}

    def demo_steps(self) -> list[tuple[str, str]]:
        return [("cheese_box", "plate")]

    def evaluate(self, plant, plant_context, query_object, contact_results) -> TaskOutcome:
        X_WB = body_pose(plant, plant_context, "cheese_box")
        X_WP = body_pose(plant, plant_context, "plate")
        return cheese_on_plate_outcome(
            X_WB, X_WP, fingers_hold(plant, query_object, contact_results, "cheese_box"))


def cheese_on_plate_outcome(X_WB: RigidTransform, X_WP: RigidTransform, held: bool) -> TaskOutcome:
    """Lying flat (within 15 deg) on the plate's top, its centre in the large
    area and on the plate, not held."""
    tilt = float(np.arccos(np.clip(X_WB.rotation().col(2)[2], -1.0, 1.0)))
    p_PB = X_WP.inverse() @ X_WB.translation()
    gap = float(p_PB[2] - PLATE_THICKNESS)
    radial = float(np.hypot(p_PB[0], p_PB[1]))
    details = {"tilt_deg": float(np.degrees(tilt)), "p_plate_m": [float(p_PB[0]), float(p_PB[1])],
               "bottom_gap_m": gap, "held": bool(held)}
    if tilt > MAX_TILT_RAD:
        return TaskOutcome(False, f"box tilted by {np.degrees(tilt):.1f} deg", details)
    if radial > PLATE_RADIUS - 0.01:
        return TaskOutcome(False, f"box centre {radial * 100:.1f} cm from the plate centre", details)
    if p_PB[0] <= LARGE_AREA_X:
        return TaskOutcome(False, "box in the small area of the plate", details)
    if abs(gap) > 0.01:
        return TaskOutcome(False, f"box bottom {gap * 100:.1f} cm from the plate top", details)
    if held:
        return TaskOutcome(False, "box still held by the fingers", details)
    return TaskOutcome(True, "cream cheese box in the large area of the plate", details)
