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

from orion_drake.tasks.base import PolarLayout, Task, TaskOutcome, TaskStep, Variants, scaled_mass
from orion_drake.tasks.boat import BACK_SLOT_CENTRE, BLOCK_COLOUR, BLOCK_HEIGHT_RANGE, BLOCK_MASS
from orion_drake.tasks.boat import BLOCK_SIZE, BLOCK_VARIANT_COLOURS, BLOCK_WIDTH_RANGE
from orion_drake.tasks.boat import BOAT_FOOTPRINT_RADIUS, DECK_TOP, block_demo_object
from orion_drake.tasks.boat import boat_demo_object, part_in_slot_outcome

BLOCK_FOOTPRINT_RADIUS = float(np.hypot(*BLOCK_SIZE[:2]) / 2)
GRASP_DEPTH = 0.025
"""The scripted tool point this far below the block's top, m (the fingertips
reach 9 mm below it: 1.6 cm above the coaming when the block is in its slot)."""


def _block_variant(rng: np.random.Generator):
    """(colour name, rgb, size) of another block instance."""
    name, rgb = BLOCK_VARIANT_COLOURS[rng.integers(len(BLOCK_VARIANT_COLOURS))]
    width = float(rng.uniform(*BLOCK_WIDTH_RANGE))
    return name, rgb, (width, width, float(rng.uniform(*BLOCK_HEIGHT_RANGE)))


def simple_boat_assembly_outcome(X_WT: RigidTransform, X_WB: RigidTransform,
                                 held: bool) -> TaskOutcome:
    """The predicate from poses (block frame T, boat frame B in W): the block's
    bottom centre inside the back slot's opening, upright (within 15 deg),
    inserted (bottom within 6 mm of the deck) and not held."""
    return part_in_slot_outcome("block", X_WT, X_WB, "back", held)


class SimpleBoatAssembly(PolarLayout, Task):
    name = "simple_boat_assembly"
    objects = ("toy_block", "boat")
    footprints = {"toy_block": BLOCK_FOOTPRINT_RADIUS, "boat": BOAT_FOOTPRINT_RADIUS}
    variants = Variants("toy_block", block_demo_object, ("red", BLOCK_COLOUR, BLOCK_SIZE),
                        _block_variant,
                        lambda name, colour, size: scaled_mass(BLOCK_MASS, size, BLOCK_SIZE))
    demo_builders = {"boat": boat_demo_object}
    outcome = staticmethod(simple_boat_assembly_outcome)

    def steps(self) -> list[TaskStep]:
        return [TaskStep("toy_block", "boat", BLOCK_SIZE[2] - GRASP_DEPTH, BACK_SLOT_CENTRE,
                         DECK_TOP)]
