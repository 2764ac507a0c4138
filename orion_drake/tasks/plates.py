"""Divided plates (a low rib parts a large area from a small one), shared by
the plate tasks (peas_on_plate, cheese_on_plate, rearrange_mug_box,
prepare_breakfast): each plate's description, the demonstrator's
``DemoObject`` and the "object in an area of the plate" predicate.

A plate's frame P is at its bottom centre, z up; its rib runs along y at
``rib_x``. The SDF models (``models/plate``, ``models/breakfast_plate``) have
these numbers (``tests/test_object_models.py`` checks them).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform

from orion_drake.tasks.base import DemoObject, TaskOutcome, first_failure, pose_on

MAX_TILT_RAD = np.radians(15.0)
"""Largest angle between an object's axis and the vertical for "upright"."""


@dc.dataclass(frozen=True)
class DividedPlate:
    """A divided plate's size, areas and colours."""

    name: str
    description: str
    radius: float
    thickness: float
    """Height of the plate's top (where objects are set) above its bottom, m."""
    rib_x: float
    """Position of the rib along the plate's x, m."""
    rib_size: tuple[float, float, float]
    """Width (x), length (y) and height (above the top) of the rib, m."""
    large_area_x: float
    """The large area is x > this in P, m."""
    large_area_centre: tuple[float, float]
    """Where the person sets an object in the large area (x, y in P), m."""
    rgb: tuple[float, float, float]
    rib_rgb: tuple[float, float, float]
    small_area_x: float | None = None
    """The small area is x < this in P, m (None: no object goes there)."""
    small_area_centre: tuple[float, float] | None = None

    def demo_object(self) -> DemoObject:
        """The plate drawn with primitives (as its SDF); another object is set
        in its large area."""
        rib_height = self.rib_size[2]
        return DemoObject(
            name=self.name, description=self.description,
            shapes=[(Cylinder(self.radius, self.thickness),
                     RigidTransform([0, 0, self.thickness / 2]), (*self.rgb, 1.0)),
                    (Box(*self.rib_size),
                     RigidTransform([self.rib_x, 0, self.thickness + rib_height / 2]),
                     (*self.rib_rgb, 1.0))],
            grasp_radius=0.0, height=self.thickness + rib_height, top_height=self.thickness,
            footprint_radius=self.radius, place_offset=self.large_area_centre)


PLATE = DividedPlate("plate", "white plate", radius=0.11, thickness=0.012, rib_x=-0.04,
                     rib_size=(0.006, 0.19, 0.008), large_area_x=-0.037,
                     large_area_centre=(0.035, 0.0), rgb=(0.93, 0.93, 0.90),
                     rib_rgb=(0.80, 0.80, 0.77))
"""The divided plate of peas_on_plate, cheese_on_plate and rearrange_mug_box
(``models/plate``)."""
BREAKFAST_PLATE = DividedPlate(
    "breakfast_plate", "cream breakfast plate", radius=0.13, thickness=0.012, rib_x=-0.025,
    rib_size=(0.006, 0.23, 0.008), large_area_x=-0.022, large_area_centre=(0.054, 0.0),
    rgb=(0.95, 0.92, 0.84), rib_rgb=(0.78, 0.72, 0.60), small_area_x=-0.028,
    small_area_centre=(-0.079, 0.0))
"""The large divided plate of prepare_breakfast (``models/breakfast_plate``)."""


def plate_area_outcome(what: str, X_WO: RigidTransform, X_WP: RigidTransform, held: bool,
                       area: str, plate: DividedPlate = BREAKFAST_PLATE,
                       success: str | None = None,
                       wrong_area: str | None = None) -> TaskOutcome:
    """``what`` (an object standing on its bottom) upright within 15 deg on the
    plate's top, its centre in the ``area`` ("large" or "small") and on the
    plate, not held. ``success``, ``wrong_area``: the reasons when it holds and
    when the object is in the other area (default: "<what> in/not in the
    <area> area of the plate")."""
    tilt, p_PO, gap = pose_on(X_WO, X_WP, plate.thickness)
    radial = float(np.hypot(p_PO[0], p_PO[1]))
    details = {"tilt_deg": float(np.degrees(tilt)), "p_plate_m": [float(p_PO[0]), float(p_PO[1])],
               "bottom_gap_m": gap, "held": bool(held)}
    outside = p_PO[0] <= plate.large_area_x if area == "large" else p_PO[0] >= plate.small_area_x
    return first_failure([
        (tilt > MAX_TILT_RAD, f"{what} tilted by {np.degrees(tilt):.1f} deg"),
        (radial > plate.radius - 0.01,
         f"{what} centre {radial * 100:.1f} cm from the plate centre"),
        (outside, wrong_area or f"{what} not in the {area} area of the plate"),
        (abs(gap) > 0.01, f"{what} bottom {gap * 100:.1f} cm from the plate top"),
        (held, f"{what} still held by the fingers"),
    ], success or f"{what} in the {area} area of the plate", details)
