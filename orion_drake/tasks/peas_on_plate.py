"""peas_on_plate: "the peas can upright in the large area of the plate"
(ORION appendix).

Objects (``models/can``, ``models/plate``; the numbers below match the SDF):
  peas_can  frame at the bottom centre, z along the axis.
  plate     a divided plate, frame at the bottom centre, z up; a low rib at
            x = -0.04 parts the large area (x > -0.037) from the small one.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform

from orion_drake.tasks.base import (
    DemoObject,
    ObjectInstance,
    PolarLayout,
    Task,
    TaskOutcome,
    body_pose,
    fingers_hold,
)

CAN_RADIUS = 0.033
CAN_HEIGHT = 0.11
PLATE_RADIUS = 0.11
PLATE_THICKNESS = 0.012
RIB_X = -0.04
"""Position of the rib along the plate's x, m."""
LARGE_AREA_X = -0.037
"""The large area is x > this in the plate frame, m."""
LARGE_AREA_CENTRE = (0.035, 0.0)
"""Where the person sets the can: the middle of the large area (plate frame), m."""

CAN_COLOUR = (0.20, 0.55, 0.25)
PLATE_COLOUR = (0.93, 0.93, 0.90)
CAN_VARIANT_COLOURS = (("red", (0.75, 0.15, 0.12)), ("blue", (0.18, 0.30, 0.70)),
                       ("yellow", (0.88, 0.72, 0.15)), ("orange", (0.90, 0.45, 0.12)))
MAX_TILT_RAD = np.radians(15.0)


def can_demo_object(colour_name: str, colour, radius: float, height: float) -> DemoObject:
    rgba = (*colour, 1.0)
    return DemoObject(
        name="peas_can", description=f"{colour_name} peas can",
        shapes=[(Cylinder(radius, height), RigidTransform([0, 0, height / 2]), rgba),
                (Cylinder(radius - 0.002, 0.001), RigidTransform([0, 0, height + 0.0005]),
                 (0.75, 0.75, 0.78, 1.0))],
        grasp_radius=radius, height=height, top_height=height, footprint_radius=radius)


def plate_demo_object() -> DemoObject:
    rgba = (*PLATE_COLOUR, 1.0)
    return DemoObject(
        name="plate", description="white plate",
        shapes=[(Cylinder(PLATE_RADIUS, PLATE_THICKNESS), RigidTransform([0, 0, PLATE_THICKNESS / 2]), rgba),
                (Box(0.006, 0.19, 0.008), RigidTransform([RIB_X, 0, PLATE_THICKNESS + 0.004]),
                 (0.80, 0.80, 0.77, 1.0))],
        grasp_radius=0.0, height=PLATE_THICKNESS + 0.008, top_height=PLATE_THICKNESS,
        footprint_radius=PLATE_RADIUS, place_offset=LARGE_AREA_CENTRE)


class PeasOnPlate(PolarLayout, Task):
    name = "peas_on_plate"
    scenario = "peas_on_plate"
    objects = ("peas_can", "plate")
    target = "peas_can"
    reference = "plate"

    radius_range = (0.42, 0.62)
    bearing_range = (np.radians(-40.0), np.radians(40.0))
    min_separation = CAN_RADIUS + PLATE_RADIUS + 0.05

    def footprint_radius(self, name: str) -> float:
        return {"peas_can": CAN_RADIUS, "plate": PLATE_RADIUS}[name]

    def instance_variants(self, rng: np.random.Generator) -> ObjectInstance:
        name, rgb = CAN_VARIANT_COLOURS[rng.integers(len(CAN_VARIANT_COLOURS))]
        radius, height = float(rng.uniform(0.029, 0.036)), float(rng.uniform(0.09, 0.12))
        mass = 0.35 * (radius / CAN_RADIUS) ** 2 * (height / CAN_HEIGHT)
        return ObjectInstance("peas_can", f"{name} peas can",
                              can_demo_object(name, rgb, radius, height), mass)

    def scripted_grasp_height(self) -> float:
        return CAN_HEIGHT - 0.03

    def scripted_place(self) -> tuple[np.ndarray, float]:
        return np.array(LARGE_AREA_CENTRE), PLATE_THICKNESS

    def demo_objects(self, rng: np.random.Generator | None = None) -> dict[str, DemoObject]:
        colour_name, colour, radius, height = "green", CAN_COLOUR, CAN_RADIUS, CAN_HEIGHT
        if rng is not None:
            colour_name, colour = CAN_VARIANT_COLOURS[rng.integers(len(CAN_VARIANT_COLOURS))]
            radius = float(rng.uniform(0.029, 0.036))
            height = float(rng.uniform(0.09, 0.12))
        return {"peas_can": can_demo_object(colour_name, colour, radius, height),
                "plate": plate_demo_object()}

    def demo_steps(self) -> list[tuple[str, str]]:
        return [("peas_can", "plate")]

    def evaluate(self, plant, plant_context, query_object, contact_results) -> TaskOutcome:
        X_WC = body_pose(plant, plant_context, "peas_can")
        X_WP = body_pose(plant, plant_context, "plate")
        return peas_on_plate_outcome(
            X_WC, X_WP, fingers_hold(plant, query_object, contact_results, "peas_can"))


def peas_on_plate_outcome(X_WC: RigidTransform, X_WP: RigidTransform, held: bool) -> TaskOutcome:
    """Upright (axis within 15 deg of vertical), the can's bottom resting on the
    plate's top, its centre in the large area and on the plate, not held."""
    axis = X_WC.rotation().col(2)
    tilt = float(np.arccos(np.clip(axis[2], -1.0, 1.0)))
    p_PC = X_WP.inverse() @ X_WC.translation()
    gap = float(p_PC[2] - PLATE_THICKNESS)
    radial = float(np.hypot(p_PC[0], p_PC[1]))
    details = {"tilt_deg": float(np.degrees(tilt)), "p_plate_m": [float(p_PC[0]), float(p_PC[1])],
               "bottom_gap_m": gap, "held": bool(held)}
    if tilt > MAX_TILT_RAD:
        return TaskOutcome(False, f"can tilted by {np.degrees(tilt):.1f} deg", details)
    if radial > PLATE_RADIUS - 0.01:
        return TaskOutcome(False, f"can centre {radial * 100:.1f} cm from the plate centre", details)
    if p_PC[0] <= LARGE_AREA_X:
        return TaskOutcome(False, "can in the small area of the plate", details)
    if abs(gap) > 0.01:
        return TaskOutcome(False, f"can bottom {gap * 100:.1f} cm from the plate top", details)
    if held:
        return TaskOutcome(False, "can still held by the fingers", details)
    return TaskOutcome(True, "peas can upright in the large area of the plate", details)
