"""mug_on_coaster: "a mug is placed upright on the coaster" (ORION appendix).

Objects (``models/mug``, ``models/coaster``; the numbers below match the SDF):
  mug      frame M at the bottom centre, z along the axis, handle towards +x.
  coaster  frame K at the bottom centre, z up.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform

from pydrake.geometry import Box, Cylinder

from orion_drake.tasks.base import (
    DemoObject,
    ObjectInstance,
    Task,
    TaskOutcome,
    body_pose,
    fingers_hold,
    sample_polar_layout,
)

MUG_RADIUS = 0.032
"""Outer radius of the mug's body, m."""
MUG_HEIGHT = 0.09
"""Height of the mug, m."""
MUG_HANDLE_REACH = 0.058
"""Distance from the mug's axis to the outside of its handle, m."""
COASTER_RADIUS = 0.055
COASTER_THICKNESS = 0.008

MUG_COLOUR = (0.15, 0.35, 0.80)
COASTER_COLOUR = (0.72, 0.52, 0.30)

#: Colours of other mug instances (name, rgb) for the novel-instance axis.
MUG_VARIANT_COLOURS = (("red", (0.75, 0.12, 0.10)), ("green", (0.15, 0.55, 0.25)),
                       ("yellow", (0.90, 0.75, 0.15)), ("white", (0.92, 0.92, 0.90)),
                       ("black", (0.12, 0.12, 0.13)))

MAX_TILT_RAD = np.radians(15.0)
"""Largest angle between the mug's axis and the vertical for "upright"."""


class MugOnCoaster(Task):
    name = "mug_on_coaster"
    scenario = "mug_on_coaster"
    objects = ("mug", "coaster")
    target = "mug"
    reference = "coaster"

    # Workspace in front of the robot base: polar ranges of object centres.
    radius_range = (0.42, 0.62)
    """Distance of an object's centre from the robot base axis, m."""
    bearing_range = (np.radians(-40.0), np.radians(40.0))
    """Bearing of an object's centre from the robot's +x axis, rad."""
    min_separation = MUG_HANDLE_REACH + COASTER_RADIUS + 0.05
    """Smallest distance between the mug's and the coaster's centres, m."""

    def sample_layout(self, seed: int) -> dict[str, RigidTransform]:
        return sample_polar_layout(np.random.default_rng(seed), self.objects, self.radius_range,
                                   self.bearing_range, self.min_separation)

    def footprint_radius(self, name: str) -> float:
        """Radius (m) of a circle about the object's origin holding its footprint."""
        return {"mug": MUG_HANDLE_REACH, "coaster": COASTER_RADIUS}[name]

    def instance_variants(self, rng: np.random.Generator) -> ObjectInstance:
        """Another mug for the robot scene (the instance axis)."""
        name, rgb = MUG_VARIANT_COLOURS[rng.integers(len(MUG_VARIANT_COLOURS))]
        radius, height = float(rng.uniform(0.028, 0.036)), float(rng.uniform(0.080, 0.100))
        mass = 0.30 * (radius / MUG_RADIUS) ** 2 * (height / MUG_HEIGHT)
        return ObjectInstance("mug", f"{name} mug", mug_demo_object(name, rgb, radius, height), mass)

    def scripted_grasp_height(self) -> float:
        return MUG_HEIGHT - 0.03

    def scripted_place(self) -> tuple[np.ndarray, float]:
        return np.zeros(2), COASTER_THICKNESS

    def demo_objects(self, rng: np.random.Generator | None = None) -> dict[str, DemoObject]:
        """The objects as the synthetic demonstrator draws them: the robot's
        instances, or with ``rng`` another mug instance (colour and size)."""
        colour_name, colour, radius, height = "blue", MUG_COLOUR, MUG_RADIUS, MUG_HEIGHT
        if rng is not None:
            colour_name, colour = MUG_VARIANT_COLOURS[rng.integers(len(MUG_VARIANT_COLOURS))]
            radius = float(rng.uniform(0.028, 0.036))
            height = float(rng.uniform(0.080, 0.100))
        return {"mug": mug_demo_object(colour_name, colour, radius, height),
                "coaster": coaster_demo_object()}

    def demo_steps(self) -> list[tuple[str, str]]:
        """(target, reference) of each step the person does, in order."""
        return [("mug", "coaster")]

    def evaluate(self, plant, plant_context, query_object, contact_results) -> TaskOutcome:
        X_WM = body_pose(plant, plant_context, "mug")
        X_WK = body_pose(plant, plant_context, "coaster")
        return mug_on_coaster_outcome(
            X_WM,
            X_WK,
            held=fingers_hold(plant, query_object, contact_results, "mug"),
        )


def mug_on_coaster_outcome(X_WM: RigidTransform, X_WK: RigidTransform,
                           held: bool) -> TaskOutcome:
    """The predicate from poses: upright (axis within 15 deg of vertical), the
    mug's bottom resting on the coaster's top, its centre over the coaster, and
    not held by the fingers."""
    axis = X_WM.rotation().col(2)
    tilt = float(np.arccos(np.clip(axis[2], -1.0, 1.0)))
    p_KM = X_WK.inverse() @ X_WM.translation()
    offset = float(np.hypot(p_KM[0], p_KM[1]))
    gap = float(p_KM[2] - COASTER_THICKNESS)
    details = {"tilt_deg": float(np.degrees(tilt)), "centre_offset_m": offset,
               "bottom_gap_m": gap, "held": bool(held)}
    if tilt > MAX_TILT_RAD:
        return TaskOutcome(False, f"mug tilted by {np.degrees(tilt):.1f} deg", details)
    if offset > COASTER_RADIUS:
        return TaskOutcome(False, f"mug centre {offset * 100:.1f} cm off the coaster", details)
    if abs(gap) > 0.01:
        return TaskOutcome(False, f"mug bottom {gap * 100:.1f} cm from the coaster top", details)
    if held:
        return TaskOutcome(False, "mug still held by the fingers", details)
    return TaskOutcome(True, "mug upright on the coaster", details)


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
