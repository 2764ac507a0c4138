"""chips_on_plate: "a bag of chips on the plate, not touching the table"
(ORION appendix).

Objects (``models/chips_bag``, ``models/round_plate``; the numbers below match
the SDF):
  chips_bag    a pillow-like bag, frame B at the bottom centre, z up, its long
               side (with a crimped seal at each end) along x.
  round_plate  a plain round plate, frame P at the bottom centre, z up.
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
    bodies_in_contact,
    body_pose,
    fingers_hold,
)

BAG_SIZE = (0.15, 0.065, 0.04)
"""Length (x, seals included), width (y) and height of the bag, m."""
BAG_MASS = 0.05
"""kg."""
END_LENGTH = 0.015
"""Length along x of each tapered shoulder and of each crimped seal, m."""
SHOULDER_HEIGHT = 0.022
SEAL_THICKNESS = 0.004
"""Heights of the shoulders and seals, centred at the core's mid-height, m."""
PUFF_HEIGHT = 0.006
"""The puffed top: this thick on the core, 0.02 m shorter and 0.01 m narrower, m."""
PLATE_RADIUS = 0.12
PLATE_THICKNESS = 0.012
WELL_RADIUS = 0.085
"""The plate's (drawn) well, m."""

BAG_COLOUR = (0.95, 0.78, 0.15)
LABEL_COLOUR = (0.80, 0.15, 0.12)
PLATE_COLOUR = (0.94, 0.94, 0.92)
WELL_COLOUR = (0.86, 0.87, 0.85)
#: Other brands (name, bag rgb, label rgb) for the novel-instance axis.
BAG_VARIANTS = (("red", (0.80, 0.12, 0.10), (0.95, 0.85, 0.20)),
                ("blue", (0.15, 0.30, 0.75), (0.95, 0.95, 0.95)),
                ("green", (0.15, 0.55, 0.25), (0.95, 0.90, 0.60)),
                ("purple", (0.45, 0.20, 0.60), (0.95, 0.75, 0.20)),
                ("silver", (0.78, 0.78, 0.82), (0.20, 0.35, 0.75)))
GAP_TOLERANCE = 0.01
"""Largest distance of the bag's bottom from the plate's top for "resting on
it" when the two are not in contact, m."""


def bag_footprint_radius(size=BAG_SIZE) -> float:
    """Radius of the circle about the bag's origin holding its footprint, m."""
    return float(np.hypot(size[0], size[1]) / 2)


def bag_demo_object(colour_name: str, colour, label, size=BAG_SIZE) -> DemoObject:
    """A bag of chips of ``size`` (length, width, height; m) drawn with
    primitives in its frame B (as models/chips_bag/chips_bag.sdf)."""
    length, width, height = size
    core_length, core_height = length - 4 * END_LENGTH, height - PUFF_HEIGHT
    rgba, seal = (*colour, 1.0), tuple(0.9 * c for c in colour) + (1.0,)
    mid = core_height / 2
    shapes = [
        (Box(core_length, width, core_height), RigidTransform([0, 0, mid]), rgba),
        (Box(core_length - 0.02, width - 0.01, PUFF_HEIGHT),
         RigidTransform([0, 0, core_height + PUFF_HEIGHT / 2]), rgba),
        (Box(core_length - 0.04, width - 0.025, 0.001), RigidTransform([0, 0, height + 0.0005]),
         (*label, 1.0)),
    ]
    for side in (1.0, -1.0):
        x_shoulder = side * (core_length + END_LENGTH) / 2
        shapes += [(Box(END_LENGTH, width, SHOULDER_HEIGHT), RigidTransform([x_shoulder, 0, mid]), rgba),
                   (Box(END_LENGTH, width, SEAL_THICKNESS),
                    RigidTransform([x_shoulder + side * END_LENGTH, 0, mid]), seal)]
    return DemoObject(
        name="chips_bag", description=f"{colour_name} bag of chips", shapes=shapes,
        grasp_radius=width / 2, height=height, top_height=height,
        footprint_radius=bag_footprint_radius(size))


def round_plate_demo_object() -> DemoObject:
    """The plain round plate (as models/round_plate/round_plate.sdf)."""
    return DemoObject(
        name="round_plate", description="white round plate",
        shapes=[(Cylinder(PLATE_RADIUS, PLATE_THICKNESS), RigidTransform([0, 0, PLATE_THICKNESS / 2]),
                 (*PLATE_COLOUR, 1.0)),
                (Cylinder(WELL_RADIUS, 0.0005), RigidTransform([0, 0, PLATE_THICKNESS + 0.00025]),
                 (*WELL_COLOUR, 1.0))],
        grasp_radius=0.0, height=PLATE_THICKNESS, top_height=PLATE_THICKNESS,
        footprint_radius=PLATE_RADIUS)


def _variant_size(rng: np.random.Generator) -> tuple[float, float, float]:
    """Another bag's length, width (at most 0.068: the gripper closes across
    it) and height, m."""
    return (float(rng.uniform(0.13, 0.165)), float(rng.uniform(0.055, 0.068)),
            float(rng.uniform(0.035, 0.045)))


class ChipsOnPlate(PolarLayout, Task):
    name = "chips_on_plate"
    scenario = "chips_on_plate"
    objects = ("chips_bag", "round_plate")
    target = "chips_bag"
    reference = "round_plate"

    radius_range = (0.42, 0.62)
    """Distance of an object's centre from the robot base axis, m."""
    bearing_range = (np.radians(-40.0), np.radians(40.0))
    """Bearing of an object's centre from the robot's +x axis, rad."""
    min_separation = bag_footprint_radius() + PLATE_RADIUS + 0.05
    """Smallest distance between the bag's and the plate's centres, m."""

    def footprint_radius(self, name: str) -> float:
        return {"chips_bag": bag_footprint_radius(), "round_plate": PLATE_RADIUS}[name]

    def instance_variants(self, rng: np.random.Generator) -> ObjectInstance:
        """Another bag (brand colours, length, width, height) for the robot scene."""
        name, colour, label = BAG_VARIANTS[rng.integers(len(BAG_VARIANTS))]
        size = _variant_size(rng)
        mass = BAG_MASS * np.prod(size) / np.prod(BAG_SIZE)
        return ObjectInstance("chips_bag", f"{name} bag of chips",
                              bag_demo_object(name, colour, label, size), float(mass))

    def scripted_grasp_height(self) -> float:
        return BAG_SIZE[2] / 2

    def scripted_place(self) -> tuple[np.ndarray, float]:
        return np.zeros(2), PLATE_THICKNESS

    def demo_objects(self, rng: np.random.Generator | None = None) -> dict[str, DemoObject]:
        """The objects as the synthetic demonstrator draws them: the robot's
        instances, or with ``rng`` another bag (brand colours and size)."""
        name, colour, label, size = "yellow", BAG_COLOUR, LABEL_COLOUR, BAG_SIZE
        if rng is not None:
            name, colour, label = BAG_VARIANTS[rng.integers(len(BAG_VARIANTS))]
            size = _variant_size(rng)
        return {"chips_bag": bag_demo_object(name, colour, label, size),
                "round_plate": round_plate_demo_object()}

    def demo_steps(self) -> list[tuple[str, str]]:
        return [("chips_bag", "round_plate")]

    def evaluate(self, plant, plant_context, query_object, contact_results) -> TaskOutcome:
        bag = plant.GetBodyByName("chips_bag")

        def touches(name: str) -> bool:
            return bodies_in_contact(plant, query_object, contact_results, [bag],
                                     [plant.GetBodyByName(name)])

        return chips_on_plate_outcome(
            body_pose(plant, plant_context, "chips_bag"),
            body_pose(plant, plant_context, "round_plate"),
            touching_table=touches("table_top"), touching_plate=touches("round_plate"),
            held=fingers_hold(plant, query_object, contact_results, "chips_bag"))


def chips_on_plate_outcome(X_WB: RigidTransform, X_WP: RigidTransform, touching_table: bool,
                           touching_plate: bool, held: bool) -> TaskOutcome:
    """The bag's centre within the plate's radius, the bag not touching the
    table, resting on the plate (touching it, or its bottom within 1 cm of the
    plate's top), and not held by the fingers. ``X_WB``, ``X_WP``: the bag's
    and the plate's poses; the flags from the contact results."""
    tilt = float(np.arccos(np.clip(X_WB.rotation().col(2)[2], -1.0, 1.0)))
    p_PB = X_WP.inverse() @ X_WB.translation()
    gap = float(p_PB[2] - PLATE_THICKNESS)
    radial = float(np.hypot(p_PB[0], p_PB[1]))
    details = {"tilt_deg": float(np.degrees(tilt)), "p_plate_m": [float(p_PB[0]), float(p_PB[1])],
               "bottom_gap_m": gap, "touching_table": bool(touching_table),
               "touching_plate": bool(touching_plate), "held": bool(held)}
    if radial > PLATE_RADIUS:
        return TaskOutcome(False, f"bag centre {radial * 100:.1f} cm from the plate centre, "
                                  "off the plate", details)
    if touching_table:
        return TaskOutcome(False, "bag touches the table", details)
    if not touching_plate and abs(gap) > GAP_TOLERANCE:
        return TaskOutcome(False, f"bag not resting on the plate (bottom {gap * 100:.1f} cm "
                                  "from the plate top)", details)
    if held:
        return TaskOutcome(False, "bag still held by the fingers", details)
    return TaskOutcome(True, "bag of chips on the plate, not touching the table", details)
