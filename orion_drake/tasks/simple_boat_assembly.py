"""simple_boat_assembly: "a red block placed upright in the slot closest to the
back of a toy boat" (ORION appendix).

Objects (``models/toy_block``, ``models/boat``; the numbers are in
``orion_drake.tasks.boat`` and match the SDF):
  toy_block  0.04 x 0.04 x 0.065 m, frame at the bottom centre, z up.
  boat       frame B at the bottom centre, z up, bow towards +x; the back slot
             (the goal) at x = -0.072, the front slot at x = 0.022, their floor
             the deck top (0.035 m), their coaming 0.015 m high.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform

from orion_drake.tasks.base import (
    ObjectInstance,
    PolarLayout,
    Task,
    TaskOutcome,
    body_pose,
    fingers_hold,
)
from orion_drake.tasks.boat import (
    BACK_SLOT_CENTRE,
    BLOCK_COLOUR,
    BLOCK_HEIGHT_RANGE,
    BLOCK_MASS,
    BLOCK_SIZE,
    BLOCK_VARIANT_COLOURS,
    BLOCK_WIDTH_RANGE,
    BOAT_FOOTPRINT_RADIUS,
    DECK_TOP,
    block_demo_object,
    boat_demo_object,
    part_in_slot_outcome,
)

BLOCK_FOOTPRINT_RADIUS = float(np.hypot(*BLOCK_SIZE[:2]) / 2)
GRASP_DEPTH = 0.025
"""The scripted tool point this far below the block's top, m (the fingertips
reach 9 mm below it: 1.6 cm above the coaming when the block is in its slot)."""


def _block_variant(rng: np.random.Generator):
    """(colour name, rgb, size) of another block instance."""
    name, rgb = BLOCK_VARIANT_COLOURS[rng.integers(len(BLOCK_VARIANT_COLOURS))]
    width = float(rng.uniform(*BLOCK_WIDTH_RANGE))
    return name, rgb, (width, width, float(rng.uniform(*BLOCK_HEIGHT_RANGE)))


class SimpleBoatAssembly(PolarLayout, Task):
    name = "simple_boat_assembly"
    scenario = "simple_boat_assembly"
    objects = ("toy_block", "boat")
    target = "toy_block"
    reference = "boat"

    radius_range = (0.42, 0.62)
    """Distance of an object's centre from the robot base axis, m."""
    bearing_range = (np.radians(-40.0), np.radians(40.0))
    """Bearing of an object's centre from the robot's +x axis, rad."""
    min_separation = BLOCK_FOOTPRINT_RADIUS + BOAT_FOOTPRINT_RADIUS + 0.05
    """Smallest distance between the block's and the boat's origins, m."""

    def footprint_radius(self, name: str) -> float:
        return {"toy_block": BLOCK_FOOTPRINT_RADIUS, "boat": BOAT_FOOTPRINT_RADIUS}[name]

    def instance_variants(self, rng: np.random.Generator) -> ObjectInstance:
        name, rgb, size = _block_variant(rng)
        mass = BLOCK_MASS * np.prod(size) / np.prod(BLOCK_SIZE)
        return ObjectInstance("toy_block", f"{name} toy block",
                              block_demo_object(name, rgb, size), float(mass))

    def scripted_grasp_height(self) -> float:
        return BLOCK_SIZE[2] - GRASP_DEPTH

    def scripted_place(self) -> tuple[np.ndarray, float]:
        return np.array(BACK_SLOT_CENTRE), DECK_TOP

    def demo_objects(self, rng: np.random.Generator | None = None) -> dict:
        """The objects as the demonstrator draws them: the robot's instances,
        or with ``rng`` another block (colour and size)."""
        block = block_demo_object("red", BLOCK_COLOUR, BLOCK_SIZE)
        if rng is not None:
            block = block_demo_object(*_block_variant(rng))
        return {"toy_block": block, "boat": boat_demo_object("back")}

    def demo_steps(self) -> list[tuple[str, str]]:
        return [("toy_block", "boat")]

    def evaluate(self, plant, plant_context, query_object, contact_results) -> TaskOutcome:
        X_WT = body_pose(plant, plant_context, "toy_block")
        X_WB = body_pose(plant, plant_context, "boat")
        return simple_boat_assembly_outcome(
            X_WT, X_WB, fingers_hold(plant, query_object, contact_results, "toy_block"))


def simple_boat_assembly_outcome(X_WT: RigidTransform, X_WB: RigidTransform,
                                 held: bool) -> TaskOutcome:
    """The predicate from poses (block frame T, boat frame B in W): the block's
    bottom centre inside the back slot's opening, upright (within 15 deg),
    inserted (bottom within 6 mm of the deck) and not held."""
    return part_in_slot_outcome("block", X_WT, X_WB, "back", held)
