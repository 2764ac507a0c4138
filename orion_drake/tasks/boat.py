"""The toy boat and its parts, shared by the boat tasks (simple_boat_assembly,
complex_boat_assembly): constants matching the SDF models, the demonstrator's
``DemoObject`` builders and the slot predicate.

Objects (``models/boat``, ``models/toy_block``, ``models/chimney``):
  boat       frame B at the bottom centre, z up, the bow (front) towards +x,
             the stern (back) at -x. Two open-top square slots on the deck
             (four coaming walls each): the back one at x = -0.072, the front
             one at x = 0.022; white portholes along the hull's sides.
  toy_block  frame at the bottom centre, z up (its long side).
  chimney    frame at the bottom centre, z along its axis.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform, RotationMatrix

from orion_drake.tasks.base import DemoObject, TaskOutcome

# -- Boat (models/boat/boat.sdf) ------------------------------------------------
HULL_X = (-0.12, 0.06)
"""x range of the hull's box in B, m (the bow adds a point to x = 0.12)."""
BOW_TIP_X = 0.12
"""x of the bow's tip in B, m."""
BOAT_WIDTH = 0.12
HULL_HEIGHT = 0.03
DECK_THICKNESS = 0.005
DECK_TOP = HULL_HEIGHT + DECK_THICKNESS
"""Height of the deck top above the boat's bottom: the slots' floor, m."""
SLOT_OPENING = 0.064
"""Inner side of a slot's square opening, m."""
COAMING_THICKNESS = 0.006
COAMING_HEIGHT = 0.015
"""Height of a slot's walls above the deck, m."""
BACK_SLOT_CENTRE = (-0.072, 0.0)
"""Centre of the slot closest to the stern (back) in B, m."""
FRONT_SLOT_CENTRE = (0.022, 0.0)
"""Centre of the slot closest to the bow (front) in B, m."""
SLOTS = {"back": BACK_SLOT_CENTRE, "front": FRONT_SLOT_CENTRE}
BOAT_HEIGHT = DECK_TOP + COAMING_HEIGHT
BOAT_FOOTPRINT_RADIUS = float(np.hypot(HULL_X[0], BOAT_WIDTH / 2))
"""The stern's corners are the farthest from B's origin, m."""
BOAT_MASS = 0.4

PORTHOLE_X = (-0.095, -0.06, -0.025, 0.01, 0.045)
"""x of the square portholes on each side of the hull in B, m."""
PORTHOLE_SIZE = (0.012, 0.001, 0.01)
"""Length (x), thickness (y) and height of a porthole, centred 0.015 m up, m."""
HULL_COLOUR = (0.15, 0.30, 0.70)
DECK_COLOUR = (0.93, 0.93, 0.90)
COAMING_COLOUR = (0.95, 0.78, 0.15)

# -- Red toy block (models/toy_block/toy_block.sdf) -----------------------------
BLOCK_SIZE = (0.04, 0.04, 0.065)
"""Width (x), depth (y) and height of the block, m."""
BLOCK_MASS = 0.07
BLOCK_COLOUR = (0.80, 0.12, 0.10)
BLOCK_LABEL = 0.024
"""Side of the white square label on the block's top (texture to track), m."""
BLOCK_LABEL_COLOUR = (0.95, 0.95, 0.92)
#: Colours of other block instances (name, rgb) for the novel-instance axis.
BLOCK_VARIANT_COLOURS = (("green", (0.15, 0.55, 0.25)), ("purple", (0.45, 0.20, 0.60)),
                         ("orange", (0.92, 0.45, 0.10)), ("pink", (0.90, 0.45, 0.60)))
BLOCK_WIDTH_RANGE = (0.036, 0.042)
BLOCK_HEIGHT_RANGE = (0.06, 0.07)
"""Sizes of other block instances, m: the diagonal stays below the slot's
opening (any yaw fits) and the fingers above the coaming."""

# -- Chimney part (models/chimney/chimney.sdf) ----------------------------------
CHIMNEY_RADIUS, CHIMNEY_HEIGHT = 0.015, 0.065
"""Radius and height of the chimney, m."""
CHIMNEY_BAND_HEIGHT = 0.012
"""Height of the black band round the chimney's top, m."""
CHIMNEY_MASS = 0.04
CHIMNEY_COLOUR, CHIMNEY_BAND_COLOUR = (0.92, 0.50, 0.12), (0.10, 0.10, 0.11)

# -- Predicate ------------------------------------------------------------------
MAX_TILT_RAD = np.radians(15.0)
"""Largest angle between a part's axis and the vertical for "upright"."""
MAX_INSERT_GAP = 0.006
"""Largest height of a part's bottom above the deck for "inserted" (well below
the coaming's top, 0.015 m), m."""


def _walls(centre) -> list[tuple[Box, RigidTransform]]:
    """The four coaming walls of the slot at ``centre`` (x, y in B, m)."""
    cx, cy = centre
    a, t, h = SLOT_OPENING, COAMING_THICKNESS, COAMING_HEIGHT
    z = DECK_TOP + h / 2
    d = a / 2 + t / 2
    return [(Box(t, a + 2 * t, h), RigidTransform([cx - d, cy, z])),
            (Box(t, a + 2 * t, h), RigidTransform([cx + d, cy, z])),
            (Box(a, t, h), RigidTransform([cx, cy + d, z])),
            (Box(a, t, h), RigidTransform([cx, cy - d, z]))]


def boat_demo_object(place_slot: str = "back") -> DemoObject:
    """The toy boat as in ``models/boat/boat.sdf``; a part is set in the slot
    ``place_slot`` ("back" or "front") when the boat is the reference."""
    hull, deck, coaming = (*HULL_COLOUR, 1.0), (*DECK_COLOUR, 1.0), (*COAMING_COLOUR, 1.0)
    length = HULL_X[1] - HULL_X[0]
    x_mid = 0.5 * (HULL_X[0] + HULL_X[1])
    bow_side = (BOW_TIP_X - HULL_X[1]) * np.sqrt(2.0)
    shapes = [
        (Box(length, BOAT_WIDTH, HULL_HEIGHT), RigidTransform([x_mid, 0, HULL_HEIGHT / 2]), hull),
        (Box(bow_side, bow_side, DECK_TOP - 0.0005),
         RigidTransform(RotationMatrix.MakeZRotation(np.pi / 4),
                        [HULL_X[1], 0, (DECK_TOP - 0.0005) / 2]), hull),
        (Box(length, BOAT_WIDTH, DECK_THICKNESS),
         RigidTransform([x_mid, 0, HULL_HEIGHT + DECK_THICKNESS / 2]), deck),
    ]
    for centre in (BACK_SLOT_CENTRE, FRONT_SLOT_CENTRE):
        shapes += [(box, X, coaming) for box, X in _walls(centre)]
    y = BOAT_WIDTH / 2 + PORTHOLE_SIZE[1] / 2
    shapes += [(Box(*PORTHOLE_SIZE), RigidTransform([x, side * y, HULL_HEIGHT / 2]), deck)
               for side in (1, -1) for x in PORTHOLE_X]
    return DemoObject(
        name="boat", description="toy boat", shapes=shapes, grasp_radius=0.0,
        height=BOAT_HEIGHT, top_height=DECK_TOP, footprint_radius=BOAT_FOOTPRINT_RADIUS,
        place_offset=SLOTS[place_slot])


def block_demo_object(colour_name: str = "red", colour=BLOCK_COLOUR,
                      size=BLOCK_SIZE) -> DemoObject:
    """An upright toy block of ``size`` (width x, depth y, height; m) with a
    white label on its top; the hand closes across its width."""
    width, depth, height = size
    label = BLOCK_LABEL * min(width, depth) / BLOCK_SIZE[0]
    return DemoObject(
        name="toy_block", description=f"{colour_name} toy block",
        shapes=[(Box(width, depth, height), RigidTransform([0, 0, height / 2]), (*colour, 1.0)),
                (Box(label, label, 0.001), RigidTransform([0, 0, height + 0.0005]),
                 (*BLOCK_LABEL_COLOUR, 1.0))],
        grasp_radius=min(width, depth) / 2, height=height, top_height=height,
        footprint_radius=float(np.hypot(width, depth) / 2))


def chimney_demo_object(colour_name: str = "orange", colour=CHIMNEY_COLOUR,
                        radius: float = CHIMNEY_RADIUS, height: float = CHIMNEY_HEIGHT) -> DemoObject:
    """The chimney part as in ``models/chimney/chimney.sdf``: a cylinder with a
    black band round its top."""
    body = height - CHIMNEY_BAND_HEIGHT
    return DemoObject(
        name="chimney", description=f"{colour_name} chimney part",
        shapes=[(Cylinder(radius, body), RigidTransform([0, 0, body / 2]), (*colour, 1.0)),
                (Cylinder(radius, CHIMNEY_BAND_HEIGHT),
                 RigidTransform([0, 0, body + CHIMNEY_BAND_HEIGHT / 2]), (*CHIMNEY_BAND_COLOUR, 1.0))],
        grasp_radius=radius, height=height, top_height=height, footprint_radius=radius)


def slot_of(p_BP: np.ndarray) -> str | None:
    """The slot ("back", "front") whose opening holds the point p_BP (x, y in
    the boat frame B, m), or None."""
    for name, centre in SLOTS.items():
        if np.max(np.abs(np.asarray(p_BP[:2], float) - centre)) < SLOT_OPENING / 2:
            return name
    return None


def part_in_slot_outcome(part: str, X_WP: RigidTransform, X_WB: RigidTransform, slot: str,
                         held: bool) -> TaskOutcome:
    """Whether the part (its frame P at the bottom centre) stands upright in the
    boat's slot ``slot``: P's origin inside the slot's opening (in B), its axis
    within 15 deg of vertical, its bottom within 6 mm of the deck (inserted,
    below the coaming's top), and not held. ``part`` names it in the reason."""
    tilt = float(np.arccos(np.clip(X_WP.rotation().col(2)[2], -1.0, 1.0)))
    p_BP = X_WB.inverse() @ X_WP.translation()
    gap = float(p_BP[2] - DECK_TOP)
    found = slot_of(p_BP)
    offset = float(np.linalg.norm(p_BP[:2] - SLOTS[slot]))
    details = {"tilt_deg": float(np.degrees(tilt)), "p_boat_m": [float(p_BP[0]), float(p_BP[1])],
               "bottom_gap_m": gap, "slot": found, "slot_offset_m": offset, "held": bool(held)}
    if found is None:
        return TaskOutcome(False, f"{part} not in a slot ({offset * 100:.1f} cm from the "
                                  f"{slot} slot's centre)", details)
    if found != slot:
        return TaskOutcome(False, f"{part} in the {found} slot", details)
    if tilt > MAX_TILT_RAD:
        return TaskOutcome(False, f"{part} tilted by {np.degrees(tilt):.1f} deg", details)
    if abs(gap) > MAX_INSERT_GAP:
        return TaskOutcome(False, f"{part} not inserted: its bottom {gap * 100:.1f} cm from the "
                                  "deck", details)
    if held:
        return TaskOutcome(False, f"{part} still held by the fingers", details)
    return TaskOutcome(True, f"{part} upright in the {slot} slot", details)
