"""succulents_in_llama_vase: "a pot of succulents inserted into a llama-shaped
vase" (ORION appendix).

Objects (``models/succulent_pot``, ``models/llama_vase``; the numbers below
match the SDF):
  succulent_pot  a terracotta pot with a lip, succulents on top; frame at the
                 bottom centre, z along the axis.
  llama_vase     a hollow body shell (floor and four walls) with a chest, neck,
                 head and ears at its front (+x); frame V at the centre of its
                 footprint's bounding box on the bottom, z up. The opening is
                 centred at ``OPENING_CENTRE`` in V.

The pot is set into the opening, its bottom on the inner floor; it stands
5 cm above the rim, so the fingers (grasping near its top) stay above the rim.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform, RollPitchYaw

from orion_drake.tasks.base import DemoObject, PolarLayout, Task, TaskOutcome, TaskStep, Variants
from orion_drake.tasks.base import first_failure, pose_on

POT_RADIUS = 0.032
"""Radius of the pot's body, m."""
POT_HEIGHT = 0.088
"""Height of the pot (its lip's top), m."""
LIP_HEIGHT = 0.013
LIP_OVERHANG = 0.002
"""The lip is this much wider than the body (radius), m."""
SUCCULENT_HEIGHT = 0.018
"""The succulents rise this far above the pot's top, m."""
POT_MASS = 0.30
"""kg."""

OPENING_CENTRE = (-0.031, 0.0)
"""Centre of the vase's opening in V (x, y), m."""
OPENING_HALF_WIDTH = 0.038
"""Half the width of the (square) opening's throat: 6 mm around the pot's
body, so the camera sees the inserted pot touching the vase (the policy's
contact test is 1 cm between seen surfaces), m."""
MOUTH_HALF_WIDTH = 0.050
"""Half the outer width of the body shell; a 45 deg chamfer widens the
opening from the throat to this at the rim (18 mm around the pot), m."""
RIM_HEIGHT = 0.047
"""Height of the rim (the chamfer's top) above the vase's bottom, m."""
CHAMFER_BOTTOM = RIM_HEIGHT - (MOUTH_HALF_WIDTH - OPENING_HALF_WIDTH)
"""Height of the throat, where the chamfer meets the inner walls, m."""
RIM_ROLL = 0.009
"""Thickness of the chamfer's boxes (they roll over the rim outside), m."""
FLOOR_HEIGHT = 0.008
"""Height of the inner floor above the vase's bottom, m."""
VASE_HALF_LENGTH = 0.093
VASE_HALF_WIDTH = MOUTH_HALF_WIDTH + RIM_ROLL / np.sqrt(2)
"""Half extents of the vase's footprint about V (x: tail to snout), m."""
VASE_HEIGHT = 0.095
"""Height of the vase (its ears' tips), m."""

POT_COLOUR, VASE_COLOUR = (0.78, 0.42, 0.26), (0.93, 0.90, 0.82)
#: Other pots (name, rgb) for the novel-instance axis.
POT_VARIANT_COLOURS = (("blue glazed", (0.25, 0.40, 0.70)), ("white", (0.92, 0.92, 0.90)),
                       ("grey concrete", (0.55, 0.55, 0.56)), ("pink", (0.90, 0.60, 0.65)),
                       ("dark terracotta", (0.60, 0.30, 0.18)))


def vase_boxes() -> list[tuple[str, tuple, tuple, tuple, tuple, bool]]:
    """The vase's boxes as models/llama_vase/llama_vase.sdf has them: (name,
    size (m), centre in V (m), roll-pitch-yaw (rad), rgb, collision)."""
    T, B, z0, t = OPENING_HALF_WIDTH, MOUTH_HALF_WIDTH, CHAMFER_BOTTOM, RIM_ROLL
    cream, dark, blanket = VASE_COLOUR, (0.08, 0.08, 0.08), (0.85, 0.35, 0.45)
    # In the opening's frame (V shifted to the opening centre); shifted below.
    boxes = [
        ("floor", (2 * T, 2 * T, FLOOR_HEIGHT), (0.0, 0.0, FLOOR_HEIGHT / 2), (0, 0, 0), cream, True),
        ("wall_front", (B - T, 2 * B, z0), ((T + B) / 2, 0.0, z0 / 2), (0, 0, 0), cream, True),
        ("wall_back", (B - T, 2 * B, z0), (-(T + B) / 2, 0.0, z0 / 2), (0, 0, 0), cream, True),
        ("wall_left", (2 * T, B - T, z0), (0.0, (T + B) / 2, z0 / 2), (0, 0, 0), cream, True),
        ("wall_right", (2 * T, B - T, z0), (0.0, -(T + B) / 2, z0 / 2), (0, 0, 0), cream, True),
    ]
    # The chamfer: on each side a box whose inner face runs at 45 deg from the
    # throat (T, z0) to the mouth (B, RIM_HEIGHT), its thickness outside.
    r = (T + B) / 2 + t / (2 * np.sqrt(2))
    z = (z0 + RIM_HEIGHT) / 2 - t / (2 * np.sqrt(2))
    size = (np.sqrt(2) * (B - T), 2 * (B + t / np.sqrt(2)), t)
    for name, yaw in (("front", 0.0), ("left", np.pi / 2), ("back", np.pi), ("right", -np.pi / 2)):
        boxes.append((f"chamfer_{name}", size, (r * np.cos(yaw), r * np.sin(yaw), z),
                      (0.0, -np.pi / 4, yaw), cream, True))
    boxes += [
        ("chest", (0.044, 0.036, RIM_HEIGHT), (0.072, 0.0, RIM_HEIGHT / 2), (0, 0, 0), cream, True),
        ("neck", (0.028, 0.030, 0.023), (0.080, 0.0, 0.0585), (0, 0, 0), cream, True),
        ("head", (0.040, 0.032, 0.020), (0.090, 0.0, 0.075), (0, 0, 0), cream, True),
        ("snout", (0.014, 0.022, 0.013), (0.117, 0.0, 0.0715), (0, 0, 0), cream, True),
        ("ear_left", (0.007, 0.006, 0.010), (0.077, 0.010, 0.090), (0, 0, 0), cream, True),
        ("ear_right", (0.007, 0.006, 0.010), (0.077, -0.010, 0.090), (0, 0, 0), cream, True),
        ("tail", (0.012, 0.016, 0.016), (-0.056, 0.0, 0.024), (0, 0, 0), cream, True),
        ("eye_left", (0.004, 0.001, 0.004), (0.100, 0.0165, 0.078), (0, 0, 0), dark, False),
        ("eye_right", (0.004, 0.001, 0.004), (0.100, -0.0165, 0.078), (0, 0, 0), dark, False),
        ("nose", (0.001, 0.010, 0.004), (0.1245, 0.0, 0.074), (0, 0, 0), (0.25, 0.20, 0.20), False),
        ("blanket_left", (0.05, 0.001, 0.02), (0.0, B + 0.0005, 0.018), (0, 0, 0), blanket, False),
        ("blanket_right", (0.05, 0.001, 0.02), (0.0, -B - 0.0005, 0.018), (0, 0, 0), blanket, False),
    ]
    cx, cy = OPENING_CENTRE
    return [(name, tuple(float(v) for v in size), (float(c[0] + cx), float(c[1] + cy), float(c[2])),
             tuple(float(v) for v in rpy), rgb, collision)
            for name, size, c, rpy, rgb, collision in boxes]


MAX_TILT_RAD = np.radians(20.0)
"""Largest angle between the pot's axis and the vertical for "upright"."""
FLOOR_TOLERANCE = 0.01
"""Largest height of the pot's bottom above the inner floor, m."""


def vase_footprint_radius() -> float:
    """Radius of a circle about V holding the vase's footprint, m."""
    return float(np.hypot(VASE_HALF_LENGTH, VASE_HALF_WIDTH))


def pot_demo_object(colour_name: str, colour, radius: float = POT_RADIUS,
                    height: float = POT_HEIGHT) -> DemoObject:
    """A pot of succulents with body ``radius`` and ``height`` (to the lip's
    top), m, drawn with primitives in its frame (as models/succulent_pot)."""
    rgba = (*colour, 1.0)
    lip = tuple(0.92 * c for c in colour) + (1.0,)
    body = height - LIP_HEIGHT
    green, light, teal = (0.35, 0.60, 0.35, 1.0), (0.50, 0.72, 0.45, 1.0), (0.30, 0.55, 0.50, 1.0)
    leaf = (0.25, 0.50, 0.25, 1.0)
    shapes = [
        (Cylinder(radius, body), RigidTransform([0, 0, body / 2]), rgba),
        (Cylinder(radius + LIP_OVERHANG, LIP_HEIGHT), RigidTransform([0, 0, body + LIP_HEIGHT / 2]), lip),
        (Cylinder(radius - 0.001, 0.002), RigidTransform([0, 0, height + 0.0005]), (0.30, 0.20, 0.12, 1.0)),
        (Cylinder(0.014, 0.010), RigidTransform([0.006, 0.005, height + 0.006]), green),
        (Cylinder(0.008, 0.006), RigidTransform([0.006, 0.005, height + 0.013]), light),
        (Cylinder(0.010, 0.008), RigidTransform([-0.013, -0.009, height + 0.005]), teal),
        (Box(0.005, 0.012, 0.018), RigidTransform([-0.010, 0.014, height + 0.009]), leaf),
        (Box(0.012, 0.005, 0.014), RigidTransform([0.016, -0.013, height + 0.007]), leaf),
    ]
    return DemoObject(
        name="succulent_pot", description=f"{colour_name} pot of succulents", shapes=shapes,
        grasp_radius=radius, height=height + SUCCULENT_HEIGHT, top_height=height,
        footprint_radius=radius + LIP_OVERHANG)


def vase_demo_object() -> DemoObject:
    """The llama vase (as models/llama_vase/llama_vase.sdf); another object is
    set on its inner floor, in the opening."""
    return DemoObject(
        name="llama_vase", description="white llama vase",
        shapes=[(Box(*size), RigidTransform(RollPitchYaw(*rpy), list(centre)), (*rgb, 1.0))
                for _, size, centre, rpy, rgb, _ in vase_boxes()],
        grasp_radius=0.0, height=VASE_HEIGHT, top_height=FLOOR_HEIGHT,
        footprint_radius=vase_footprint_radius(), place_offset=OPENING_CENTRE)


def _pot_variant(rng: np.random.Generator) -> tuple:
    """(colour name, rgb, body radius, height) of another pot (its lip fits
    the opening), m."""
    colour_name, colour = POT_VARIANT_COLOURS[rng.integers(len(POT_VARIANT_COLOURS))]
    return colour_name, colour, float(rng.uniform(0.028, 0.032)), float(rng.uniform(0.080, 0.092))


def _pot_mass(colour_name, colour, radius: float, height: float) -> float:
    """The mass of a pot of ``radius`` and ``height`` (the SDF's pot's density), kg."""
    return float(POT_MASS * (radius / POT_RADIUS) ** 2 * (height / POT_HEIGHT))


def succulents_in_llama_vase_outcome(X_WS: RigidTransform, X_WV: RigidTransform,
                                     held: bool) -> TaskOutcome:
    """The pot's centre inside the vase's opening (in V), its bottom below the
    rim (inserted) and within 1 cm of the inner floor, its axis within 20 deg
    of vertical, not held by the fingers. ``X_WS``, ``X_WV``: the pot's and
    the vase's poses."""
    tilt, p_VS, above_floor = pose_on(X_WS, X_WV, FLOOR_HEIGHT)
    offset = p_VS[:2] - np.asarray(OPENING_CENTRE)
    height = float(p_VS[2])
    details = {"tilt_deg": float(np.degrees(tilt)),
               "p_opening_m": [float(offset[0]), float(offset[1])],
               "bottom_above_floor_m": above_floor, "held": bool(held)}
    return first_failure([
        (np.max(np.abs(offset)) > OPENING_HALF_WIDTH,
         f"pot centre {np.linalg.norm(offset) * 100:.1f} cm from the opening centre, "
         "outside the vase"),
        (height >= RIM_HEIGHT,
         f"pot bottom {(height - RIM_HEIGHT) * 100:.1f} cm above the rim, not inserted"),
        (above_floor > FLOOR_TOLERANCE,
         f"pot bottom {above_floor * 100:.1f} cm above the vase floor"),
        (tilt > MAX_TILT_RAD, f"pot tilted by {np.degrees(tilt):.1f} deg"),
        (held, "pot still held by the fingers"),
    ], "pot of succulents inserted into the llama vase", details)


class SucculentsInLlamaVase(PolarLayout, Task):
    name = "succulents_in_llama_vase"
    objects = ("succulent_pot", "llama_vase")
    footprints = {"succulent_pot": POT_RADIUS + LIP_OVERHANG, "llama_vase": vase_footprint_radius()}
    variants = Variants("succulent_pot", pot_demo_object,
                        ("terracotta", POT_COLOUR, POT_RADIUS, POT_HEIGHT), _pot_variant, _pot_mass, size_args=2)
    demo_builders = {"llama_vase": vase_demo_object}
    outcome = staticmethod(succulents_in_llama_vase_outcome)

    def steps(self) -> list[TaskStep]:
        return [TaskStep("succulent_pot", "llama_vase", POT_HEIGHT - 0.03, OPENING_CENTRE,
                         FLOOR_HEIGHT)]
