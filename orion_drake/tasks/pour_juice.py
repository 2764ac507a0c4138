"""pour_juice: "the juice box tilted 45 degrees towards its opening, the
opening above a container" (ORION appendix). Judged while the robot holds
the box: nothing is poured in simulation, the pose is what counts.

Objects (``models/juice_box``, ``models/bowl``; the numbers below match the SDF):
  juice_box  frame at the bottom centre, z up; its opening (a spout) on top
             at x = +0.02.
  bowl       frame at the bottom centre, z up.
"""

from __future__ import annotations

from functools import partial

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform

from orion_drake.tasks.base import DemoObject, DemoStep, PolarLayout, Task, TaskOutcome, TaskStep
from orion_drake.tasks.base import Variants, bodies_in_contact, body_pose, first_failure
from orion_drake.tasks.base import sample_coloured_size, scaled_mass, tilt_from_vertical

BOX_SIZE = (0.065, 0.045, 0.11)
"""Length (x), width (y, across the grip) and height of the juice box, m."""
SPOUT_X, SPOUT_RADIUS, SPOUT_HEIGHT = 0.02, 0.012, 0.02
"""The spout (the opening) on the box's top: its axis's x in the box frame,
its radius and height, m."""
BOWL_RADIUS, BOWL_HEIGHT = 0.06, 0.05
"""Outer radius and height (its rim) of the bowl, m."""
BOX_COLOUR, LABEL_COLOUR, BOWL_COLOUR = (0.95, 0.60, 0.10), (0.20, 0.55, 0.20), (0.85, 0.20, 0.25)
BOX_VARIANTS = (("apple", (0.85, 0.80, 0.20), (0.75, 0.15, 0.12)),
                ("grape", (0.45, 0.20, 0.55), (0.90, 0.90, 0.90)),
                ("mango", (0.95, 0.75, 0.15), (0.15, 0.40, 0.70)))
POUR_TILT = np.radians(60.0)
"""How far the person tilts the box (about its y axis, the spout end down), rad."""
POUR_HEIGHT = 0.10
"""Height of the opening above the bowl's rim when pouring, m."""
TILT_RANGE = (np.radians(30.0), np.radians(75.0))
"""Tilts that count as "tilted 45 degrees" (±15 degrees and more), rad."""


def spout_point(size=BOX_SIZE) -> np.ndarray:
    """The opening's top centre in the box frame, m."""
    return np.array([SPOUT_X * size[0] / BOX_SIZE[0], 0.0, size[2] + SPOUT_HEIGHT])


def juice_box_demo_object(name: str, colour, label, size) -> DemoObject:
    length, width, height = size
    return DemoObject(
        name="juice_box", description=f"{name} juice box",
        shapes=[(Box(length, width, height), RigidTransform([0, 0, height / 2]), (*colour, 1.0)),
                (Box(length + 0.001, width + 0.001, 0.36 * height),
                 RigidTransform([0, 0, 0.45 * height]), (*label, 1.0)),
                (Cylinder(SPOUT_RADIUS, SPOUT_HEIGHT),
                 RigidTransform([spout_point(size)[0], 0, height + SPOUT_HEIGHT / 2]),
                 (0.95, 0.95, 0.95, 1.0))],
        grasp_radius=width / 2, height=height + SPOUT_HEIGHT, top_height=height,
        footprint_radius=float(np.hypot(length, width) / 2))


def bowl_demo_object() -> DemoObject:
    return DemoObject(
        name="bowl", description="red bowl",
        shapes=[(Cylinder(BOWL_RADIUS, BOWL_HEIGHT), RigidTransform([0, 0, BOWL_HEIGHT / 2]),
                 (*BOWL_COLOUR, 1.0)),
                (Cylinder(BOWL_RADIUS - 0.006, 0.001), RigidTransform([0, 0, BOWL_HEIGHT + 0.0005]),
                 (0.35, 0.08, 0.10, 1.0))],
        grasp_radius=0.0, height=BOWL_HEIGHT, top_height=BOWL_HEIGHT,
        footprint_radius=BOWL_RADIUS)


class PourJuice(PolarLayout, Task):
    name = "pour_juice"
    objects = ("juice_box", "bowl")
    footprints = {"juice_box": float(np.hypot(*BOX_SIZE[:2]) / 2), "bowl": BOWL_RADIUS}
    variants = Variants(  # flavours, length, width, height; 0.2 kg at the nominal size
        "juice_box", juice_box_demo_object, ("orange", BOX_COLOUR, LABEL_COLOUR, BOX_SIZE),
        partial(sample_coloured_size, colours=BOX_VARIANTS,
                ranges=((0.058, 0.07), (0.04, 0.05), (0.10, 0.12))),
        lambda name, colour, label, size: scaled_mass(0.2, size, BOX_SIZE))
    demo_builders = {"bowl": bowl_demo_object}
    radius_range = (0.42, 0.60)
    bearing_range = (np.radians(-35.0), np.radians(35.0))
    clearance = 0.08

    def steps(self) -> list[TaskStep]:
        return [TaskStep("juice_box", "bowl", BOX_SIZE[2] - 0.03, (0.0, 0.0),
                         BOWL_HEIGHT + POUR_HEIGHT, tilt=float(POUR_TILT), release=False,
                         target_point=tuple(float(v) for v in spout_point()))]

    def demo_steps(self) -> list[DemoStep]:
        return [DemoStep("juice_box", "bowl",
                         pour=(tuple(spout_point()), float(POUR_TILT), POUR_HEIGHT))]

    def evaluate(self, plant, plant_context, query_object, contact_results) -> TaskOutcome:
        on_table = bodies_in_contact(plant, query_object, contact_results,
                                     [plant.GetBodyByName("juice_box")],
                                     [plant.GetBodyByName("table_top")])
        return pour_juice_outcome(body_pose(plant, plant_context, "juice_box"),
                                  body_pose(plant, plant_context, "bowl"), on_table)


def pour_juice_outcome(X_WJ: RigidTransform, X_WB: RigidTransform, on_table: bool,
                       size=BOX_SIZE) -> TaskOutcome:
    """The box off the table, tilted (its axis 30-75 deg from vertical) towards
    its opening (the opening the lowest part of its top), and the opening over
    the bowl (within its rim, horizontally) and above its rim."""
    tilt = tilt_from_vertical(X_WJ)
    p_WS = X_WJ.multiply(spout_point(size))
    p_WT = X_WJ.multiply(np.array([0.0, 0.0, size[2]]))  # the top's centre
    p_WO = X_WJ.multiply(spout_point(size) - [0.0, 0.0, SPOUT_HEIGHT])  # the opening's base
    p_BS = X_WB.inverse().multiply(p_WS)
    radial = float(np.hypot(p_BS[0], p_BS[1]))
    details = {"tilt_deg": float(np.degrees(tilt)), "opening_p_bowl_m": [float(v) for v in p_BS],
               "on_table": bool(on_table)}
    return first_failure([
        (on_table, "juice box on the table"),
        (not TILT_RANGE[0] <= tilt <= TILT_RANGE[1],
         f"juice box tilted by {np.degrees(tilt):.1f} deg"),
        (p_WO[2] >= p_WT[2], "juice box tilted away from its opening"),
        (radial > BOWL_RADIUS, f"opening {radial * 100:.1f} cm from the bowl's axis"),
        (p_BS[2] <= BOWL_HEIGHT, "opening below the bowl's rim"),
    ], "juice box tilted towards its opening over the bowl", details)
