"""chips_on_plate: "a bag of chips on the plate, not touching the table"
(ORION appendix).

Objects (``models/chips_bag``, ``models/round_plate``; the numbers below match
the SDF):
  chips_bag    a pillow-like bag, frame B at the bottom centre, z up, its long
               side (with a crimped seal at each end) along x.
  round_plate  a plain round plate, frame P at the bottom centre, z up.
"""

from __future__ import annotations

from functools import partial

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform

from orion_drake.tasks.base import DemoObject, PolarLayout, Task, TaskOutcome, TaskStep, Variants
from orion_drake.tasks.base import bodies_in_contact, first_failure, objects_held, pose_on
from orion_drake.tasks.base import sample_coloured_size, scaled_mass

BAG_SIZE = (0.15, 0.065, 0.04)
"""Length (x, seals included), width (y) and height of the bag, m."""
BAG_MASS = 0.05
"""kg."""
END_LENGTH = 0.015
"""Length along x of each tapered shoulder and of each crimped seal, m."""
SHOULDER_HEIGHT, SEAL_THICKNESS = 0.022, 0.004
"""Heights of the shoulders and seals, centred at the core's mid-height, m."""
PUFF_HEIGHT = 0.006
"""The puffed top: this thick on the core, 0.02 m shorter and 0.01 m narrower, m."""
PLATE_RADIUS, PLATE_THICKNESS, WELL_RADIUS = 0.12, 0.012, 0.085
"""Radius and thickness of the round plate, and radius of its (drawn) well, m."""
BAG_COLOUR, LABEL_COLOUR = (0.95, 0.78, 0.15), (0.80, 0.15, 0.12)
PLATE_COLOUR, WELL_COLOUR = (0.94, 0.94, 0.92), (0.86, 0.87, 0.85)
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


class ChipsOnPlate(PolarLayout, Task):
    name = "chips_on_plate"
    objects = ("chips_bag", "round_plate")
    footprints = {"chips_bag": bag_footprint_radius(), "round_plate": PLATE_RADIUS}
    variants = Variants(  # brands, length, width (at most 0.068: the gripper closes across it), height
        "chips_bag", bag_demo_object, ("yellow", BAG_COLOUR, LABEL_COLOUR, BAG_SIZE),
        partial(sample_coloured_size, colours=BAG_VARIANTS,
                ranges=((0.13, 0.165), (0.055, 0.068), (0.035, 0.045))),
        lambda name, colour, label, size: scaled_mass(BAG_MASS, size, BAG_SIZE))
    demo_builders = {"round_plate": round_plate_demo_object}

    def steps(self) -> list[TaskStep]:
        return [TaskStep("chips_bag", "round_plate", BAG_SIZE[2] / 2, (0.0, 0.0), PLATE_THICKNESS)]

    def evaluate(self, plant, plant_context, query_object, contact_results) -> TaskOutcome:
        bag = plant.GetBodyByName("chips_bag")
        pose, held = objects_held(plant, plant_context, query_object, contact_results)

        def touches(name: str) -> bool:
            return bodies_in_contact(plant, query_object, contact_results, [bag],
                                     [plant.GetBodyByName(name)])

        return chips_on_plate_outcome(
            pose("chips_bag"), pose("round_plate"), touching_table=touches("table_top"),
            touching_plate=touches("round_plate"), held=held("chips_bag"))


def chips_on_plate_outcome(X_WB: RigidTransform, X_WP: RigidTransform, touching_table: bool,
                           touching_plate: bool, held: bool) -> TaskOutcome:
    """The bag's centre within the plate's radius, the bag not touching the
    table, resting on the plate (touching it, or its bottom within 1 cm of the
    plate's top), and not held by the fingers. ``X_WB``, ``X_WP``: the bag's
    and the plate's poses; the flags from the contact results."""
    tilt, p_PB, gap = pose_on(X_WB, X_WP, PLATE_THICKNESS)
    radial = float(np.hypot(p_PB[0], p_PB[1]))
    details = {"tilt_deg": float(np.degrees(tilt)), "p_plate_m": [float(p_PB[0]), float(p_PB[1])],
               "bottom_gap_m": gap, "touching_table": bool(touching_table),
               "touching_plate": bool(touching_plate), "held": bool(held)}
    return first_failure([
        (radial > PLATE_RADIUS,
         f"bag centre {radial * 100:.1f} cm from the plate centre, off the plate"),
        (touching_table, "bag touches the table"),
        (not touching_plate and abs(gap) > GAP_TOLERANCE,
         f"bag not resting on the plate (bottom {gap * 100:.1f} cm from the plate top)"),
        (held, "bag still held by the fingers"),
    ], "bag of chips on the plate, not touching the table", details)
