"""cheese_on_plate: "the cream cheese box in the large area of the plate"
(ORION appendix).

Objects (``models/cheese``, ``models/plate``; the numbers below match the SDF):
  cheese_box  frame at the bottom centre, z up, its long side along x.
  plate       the divided plate of peas_on_plate (``plates.PLATE``).
"""

from __future__ import annotations

from functools import partial

import numpy as np
from pydrake.geometry import Box
from pydrake.math import RigidTransform

from orion_drake.tasks.base import DemoObject, TaskOutcome, TaskStep, Variants
from orion_drake.tasks.base import sample_coloured_size, scaled_mass
from orion_drake.tasks.peas_on_plate import PeasOnPlate
from orion_drake.tasks.plates import PLATE, plate_area_outcome

BOX_SIZE = (0.095, 0.055, 0.04)
"""Length (x), width (y) and height of the box, m."""
BOX_FOOTPRINT = float(np.hypot(*BOX_SIZE[:2]) / 2)
"""Radius of the circle about the box's origin holding its footprint, m."""
BOX_COLOUR = (0.85, 0.85, 0.92)
LABEL_COLOUR = (0.15, 0.35, 0.75)
BOX_VARIANTS = (("silver", (0.80, 0.80, 0.84), (0.70, 0.15, 0.15)),
                ("yellow", (0.92, 0.85, 0.45), (0.20, 0.45, 0.25)),
                ("red", (0.80, 0.25, 0.20), (0.95, 0.95, 0.92)))


def box_demo_object(colour_name: str, colour, label, size) -> DemoObject:
    """A cream cheese box of ``size`` (length, width, height; m) with a label
    on its top, drawn with primitives (as models/cheese/cheese.sdf)."""
    length, width, height = size
    return DemoObject(
        name="cheese_box", description=f"{colour_name} cream cheese box",
        shapes=[(Box(length, width, height), RigidTransform([0, 0, height / 2]), (*colour, 1.0)),
                (Box(0.75 * length, 0.75 * width, 0.001), RigidTransform([0, 0, height + 0.0005]),
                 (*label, 1.0))],
        grasp_radius=width / 2, height=height, top_height=height,
        footprint_radius=float(np.hypot(length, width) / 2))


#: The cream cheese box and its instances (colours, length, width, height; 0.12 kg
#: at the nominal size), also rearrange_mug_box's and prepare_breakfast's.
CHEESE_BOX = Variants(
    "cheese_box", box_demo_object, ("white", BOX_COLOUR, LABEL_COLOUR, BOX_SIZE),
    partial(sample_coloured_size, colours=BOX_VARIANTS,
            ranges=((0.085, 0.10), (0.048, 0.06), (0.035, 0.045))),
    lambda name, colour, label, size: scaled_mass(0.12, size, BOX_SIZE))


def cheese_on_plate_outcome(X_WB: RigidTransform, X_WP: RigidTransform, held: bool) -> TaskOutcome:
    """Lying flat (within 15 deg) on the plate's top, its centre in the large
    area and on the plate, not held."""
    return plate_area_outcome("box", X_WB, X_WP, held, "large", PLATE,
                              success="cream cheese box in the large area of the plate",
                              wrong_area="box in the small area of the plate")


class CheeseOnPlate(PeasOnPlate):
    name = "cheese_on_plate"
    objects = ("cheese_box", "plate")
    footprints = {"cheese_box": BOX_FOOTPRINT, "plate": PLATE.radius}
    variants = CHEESE_BOX
    outcome = staticmethod(cheese_on_plate_outcome)

    def steps(self) -> list[TaskStep]:
        return [TaskStep("cheese_box", "plate", BOX_SIZE[2] / 2, PLATE.large_area_centre,
                         PLATE.thickness)]
