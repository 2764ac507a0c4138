"""mug_on_coaster: "a mug is placed upright on the coaster" (ORION appendix).

Objects (``models/mug``, ``models/coaster``; the numbers below match the SDF):
  mug      frame M at the bottom centre, z along the axis, handle towards +x.
  coaster  frame K at the bottom centre, z up.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from orion_drake.tasks.base import Task, TaskOutcome, bodies_in_contact, body_pose

MUG_RADIUS = 0.032
"""Outer radius of the mug's body, m."""
MUG_HEIGHT = 0.09
"""Height of the mug, m."""
MUG_HANDLE_REACH = 0.058
"""Distance from the mug's axis to the outside of its handle, m."""
COASTER_RADIUS = 0.055
COASTER_THICKNESS = 0.008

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
        rng = np.random.default_rng(seed)
        for _ in range(1000):
            centres = []
            for _obj in self.objects:
                r = rng.uniform(*self.radius_range)
                bearing = rng.uniform(*self.bearing_range)
                centres.append(np.array([r * np.cos(bearing), r * np.sin(bearing)]))
            if np.linalg.norm(centres[0] - centres[1]) >= self.min_separation:
                break
        else:  # pragma: no cover - the region is large enough
            raise RuntimeError("could not sample a non-overlapping layout")
        yaws = rng.uniform(-np.pi, np.pi, size=len(self.objects))
        return {
            name: RigidTransform(RotationMatrix.MakeZRotation(yaw), [c[0], c[1], 0.0])
            for name, c, yaw in zip(self.objects, centres, yaws)
        }

    def evaluate(self, plant, plant_context, query_object, contact_results) -> TaskOutcome:
        X_WM = body_pose(plant, plant_context, "mug")
        X_WK = body_pose(plant, plant_context, "coaster")
        return mug_on_coaster_outcome(
            X_WM,
            X_WK,
            held=bodies_in_contact(
                plant, query_object, contact_results,
                [plant.GetBodyByName("mug")],
                [plant.GetBodyByName("panda_leftfinger"),
                 plant.GetBodyByName("panda_rightfinger")],
            ),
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
