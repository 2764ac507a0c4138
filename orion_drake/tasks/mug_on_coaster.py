"""mug_on_coaster: "a mug is placed upright on the coaster" (ORION appendix).

Objects (``models/mug``, ``models/coaster``; the numbers below match the SDF):
  mug      frame M at the bottom centre, z along the axis, handle towards +x.
  coaster  frame K at the bottom centre, z up.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform

from orion_drake.tasks.base import DemoObject, PolarLayout, Task, TaskOutcome, TaskStep, Variants
from orion_drake.tasks.base import first_failure, pose_on

MUG_RADIUS, MUG_HEIGHT = 0.032, 0.09
"""Outer radius and height of the mug's body, m."""
MUG_HANDLE_REACH = 0.058
"""Distance from the mug's axis to the outside of its handle, m."""
COASTER_RADIUS, COASTER_THICKNESS = 0.055, 0.008
"""Radius and thickness of the cork coaster, m."""
MUG_COLOUR, COASTER_COLOUR = (0.15, 0.35, 0.80), (0.72, 0.52, 0.30)

#: Colours of other mug instances (name, rgb) for the novel-instance axis.
MUG_VARIANT_COLOURS = (("red", (0.75, 0.12, 0.10)), ("green", (0.15, 0.55, 0.25)),
                       ("yellow", (0.90, 0.75, 0.15)), ("white", (0.92, 0.92, 0.90)),
                       ("black", (0.12, 0.12, 0.13)))

MAX_TILT_RAD = np.radians(15.0)
"""Largest angle between the mug's axis and the vertical for "upright"."""


def _mug_variant(rng: np.random.Generator) -> tuple:
    """(colour name, rgb, radius, height) of another mug, m."""
    colour_name, colour = MUG_VARIANT_COLOURS[rng.integers(len(MUG_VARIANT_COLOURS))]
    return colour_name, colour, float(rng.uniform(0.028, 0.036)), float(rng.uniform(0.080, 0.100))


def _mug_mass(colour_name, colour, radius: float, height: float) -> float:
    """The mass of a mug of ``radius`` and ``height`` (the SDF's mug's density), kg."""
    return 0.30 * (radius / MUG_RADIUS) ** 2 * (height / MUG_HEIGHT)


def mug_on_coaster_outcome(X_WM: RigidTransform, X_WK: RigidTransform,
                           held: bool) -> TaskOutcome:
    """The predicate from poses: upright (axis within 15 deg of vertical), the
    mug's bottom resting on the coaster's top, its centre over the coaster, and
    not held by the fingers."""
    tilt, p_KM, gap = pose_on(X_WM, X_WK, COASTER_THICKNESS)
    offset = float(np.hypot(p_KM[0], p_KM[1]))
    details = {"tilt_deg": float(np.degrees(tilt)), "centre_offset_m": offset,
               "bottom_gap_m": gap, "held": bool(held)}
    return first_failure([
        (tilt > MAX_TILT_RAD, f"mug tilted by {np.degrees(tilt):.1f} deg"),
        (offset > COASTER_RADIUS, f"mug centre {offset * 100:.1f} cm off the coaster"),
        (abs(gap) > 0.01, f"mug bottom {gap * 100:.1f} cm from the coaster top"),
        (held, "mug still held by the fingers"),
    ], "mug upright on the coaster", details)


def coaster_demo_object() -> DemoObject:
    """The cork coaster drawn with primitives (as models/coaster/coaster.sdf)."""
    return DemoObject(
        name="coaster", description="cork coaster",
        shapes=[(Cylinder(COASTER_RADIUS, COASTER_THICKNESS),
                 RigidTransform([0, 0, COASTER_THICKNESS / 2]), (*COASTER_COLOUR, 1.0))],
        grasp_radius=0.0, height=COASTER_THICKNESS, top_height=COASTER_THICKNESS,
        footprint_radius=COASTER_RADIUS)


def mug_demo_object(colour_name: str, colour, radius: float, height: float) -> DemoObject:
    """A mug of the given size drawn with primitives (as models/mug/mug.sdf)."""
    rgba = (*colour, 1.0)
    inner = tuple(0.35 * c for c in colour) + (1.0,)
    reach = radius + 0.026
    shapes = [
        (Cylinder(radius, height), RigidTransform([0, 0, height / 2]), rgba),
        (Cylinder(radius - 0.005, 0.002), RigidTransform([0, 0, height + 0.0005]), inner),
        (Box(reach - radius + 0.004, 0.012, 0.010), RigidTransform([(reach + radius) / 2 - 0.002, 0, 0.78 * height]), rgba),
        (Box(0.010, 0.012, 0.6 * height), RigidTransform([reach - 0.005, 0, 0.53 * height]), rgba),
        (Box(reach - radius + 0.004, 0.012, 0.010), RigidTransform([(reach + radius) / 2 - 0.002, 0, 0.28 * height]), rgba),
    ]
    return DemoObject(name="mug", description=f"{colour_name} mug", shapes=shapes,
                      grasp_radius=radius, height=height, top_height=height,
                      footprint_radius=reach, handle_yaw=0.0)


class MugOnCoaster(PolarLayout, Task):
    name = "mug_on_coaster"
    objects = ("mug", "coaster")
    footprints = {"mug": MUG_HANDLE_REACH, "coaster": COASTER_RADIUS}
    variants = Variants("mug", mug_demo_object, ("blue", MUG_COLOUR, MUG_RADIUS, MUG_HEIGHT),
                        _mug_variant, _mug_mass, size_args=2)
    demo_builders = {"coaster": coaster_demo_object}
    outcome = staticmethod(mug_on_coaster_outcome)

    def layout_stream(self, seed: int) -> np.random.Generator:
        """The seed's own stream (this task's layouts predate ``layout_rng``)."""
        return np.random.default_rng(seed)

    def steps(self) -> list[TaskStep]:
        return [TaskStep("mug", "coaster", MUG_HEIGHT - 0.03, (0.0, 0.0), COASTER_THICKNESS)]
