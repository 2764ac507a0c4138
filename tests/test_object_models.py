"""The SDF models agree with the Python description of each task object (the
one source the success predicates, the scripted steps and the demonstrator's
objects read): the main geometry's size and place, and the mass."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from orion_drake.resources import models_dir
from orion_drake.tasks import boat, chips_on_plate as chips, pour_juice as juice
from orion_drake.tasks import cheese_on_plate as cheese, mug_on_coaster as mug
from orion_drake.tasks import peas_on_plate as peas, prepare_breakfast as breakfast
from orion_drake.tasks import succulents_in_llama_vase as succulents
from orion_drake.tasks.plates import BREAKFAST_PLATE, PLATE


def _sdf(model: str) -> ET.Element:
    """The model's SDF (``models/<model>/<model>.sdf``), ``drake:`` tags renamed ``drake_``."""
    text = (models_dir() / model / f"{model}.sdf").read_text()
    return ET.fromstring(re.sub(r"<(/?)drake:", r"<\1drake_", text))


def _geometry(model: str, name: str, kind: str = "visual"):
    """(shape, size, pose [x y z r p y]) of the model's geometry ``name``."""
    element = next(e for e in _sdf(model).iter(kind) if e.get("name") == name)
    pose = [float(v) for v in (element.findtext("pose") or "0 0 0 0 0 0").split()]
    box = element.find("geometry/box")
    if box is not None:
        return "box", [float(v) for v in box.findtext("size").split()], pose
    cylinder = element.find("geometry/cylinder")
    radius, length = float(cylinder.findtext("radius")), float(cylinder.findtext("length"))
    return "cylinder", [radius, length], pose


def _cylinder(radius, height, z0=0.0, x=0.0):
    """A cylinder standing at height z0 (its bottom), axis at x."""
    return "cylinder", [radius, height], [x, 0.0, z0 + height / 2, 0.0, 0.0, 0.0]


def _box(size, z0=0.0, x=0.0):
    """A box of ``size`` standing at height z0 (its bottom), centred at x."""
    return "box", list(size), [x, 0.0, z0 + size[2] / 2, 0.0, 0.0, 0.0]


def _plate(plate):
    return [(plate.name, "disc", _cylinder(plate.radius, plate.thickness)),
            (plate.name, "rib", _box(plate.rib_size, plate.thickness, plate.rib_x))]


_bag_core = (chips.BAG_SIZE[0] - 4 * chips.END_LENGTH, chips.BAG_SIZE[1],
             chips.BAG_SIZE[2] - chips.PUFF_HEIGHT)
_pot_body = succulents.POT_HEIGHT - succulents.LIP_HEIGHT
_chimney_body = boat.CHIMNEY_HEIGHT - boat.CHIMNEY_BAND_HEIGHT

GEOMETRY = [
    ("mug", "body", _cylinder(mug.MUG_RADIUS, mug.MUG_HEIGHT)),
    ("coaster", "disc", _cylinder(mug.COASTER_RADIUS, mug.COASTER_THICKNESS)),
    ("can", "body", _cylinder(peas.CAN_RADIUS, peas.CAN_HEIGHT)),
    *_plate(PLATE), *_plate(BREAKFAST_PLATE),
    ("cheese", "box", _box(cheese.BOX_SIZE)),
    ("chips_bag", "core", _box(_bag_core)),
    ("round_plate", "disc", _cylinder(chips.PLATE_RADIUS, chips.PLATE_THICKNESS)),
    ("juice_box", "box", _box(juice.BOX_SIZE)),
    ("juice_box", "spout", _cylinder(juice.SPOUT_RADIUS, juice.SPOUT_HEIGHT, juice.BOX_SIZE[2],
                                     juice.SPOUT_X)),
    ("bowl", "body", _cylinder(juice.BOWL_RADIUS, juice.BOWL_HEIGHT)),
    ("succulent_pot", "body", _cylinder(succulents.POT_RADIUS, _pot_body)),
    ("succulent_pot", "lip", _cylinder(succulents.POT_RADIUS + succulents.LIP_OVERHANG,
                                       succulents.LIP_HEIGHT, _pot_body)),
    ("toy_block", "block", _box(boat.BLOCK_SIZE)),
    ("chimney", "body", _cylinder(boat.CHIMNEY_RADIUS, _chimney_body)),
    ("chimney", "band", _cylinder(boat.CHIMNEY_RADIUS, boat.CHIMNEY_BAND_HEIGHT, _chimney_body)),
    ("boat", "deck", _box((boat.HULL_X[1] - boat.HULL_X[0], boat.BOAT_WIDTH, boat.DECK_THICKNESS),
                          boat.HULL_HEIGHT, 0.5 * (boat.HULL_X[0] + boat.HULL_X[1]))),
    ("food_can", "body", _cylinder(breakfast.CAN_RADIUS, breakfast.CAN_HEIGHT)),
] + [("llama_vase", name, ("box", list(size), [*centre, *rpy]))
     for name, size, centre, rpy, _, _ in succulents.vase_boxes()]


@pytest.mark.parametrize("model, name, expected", GEOMETRY,
                         ids=[f"{m}.{n}" for m, n, _ in GEOMETRY])
def test_sdf_geometry_matches_the_description(model, name, expected):
    shape, size, pose = _geometry(model, name)
    assert shape == expected[0]
    np.testing.assert_allclose(size, expected[1], atol=1e-9)
    np.testing.assert_allclose(pose, expected[2], atol=1e-9)


def test_slot_walls_stand_where_the_description_has_them():
    walls = [_geometry("boat", f"{slot}_{side}")
             for slot in ("back", "front") for side in ("aft", "fore", "port", "starboard")]
    expected = [(box, X) for centre in (boat.BACK_SLOT_CENTRE, boat.FRONT_SLOT_CENTRE)
                for box, X in boat._walls(centre)]
    for (_, size, pose), (box, X) in zip(walls, expected):
        np.testing.assert_allclose(size, [box.width(), box.depth(), box.height()], atol=1e-9)
        np.testing.assert_allclose(pose[:3], X.translation(), atol=1e-9)


@pytest.mark.parametrize("model, mass", [
    ("mug", 0.30), ("can", 0.35), ("cheese", 0.12), ("chips_bag", chips.BAG_MASS),
    ("juice_box", 0.2), ("succulent_pot", succulents.POT_MASS), ("toy_block", boat.BLOCK_MASS),
    ("chimney", boat.CHIMNEY_MASS), ("boat", boat.BOAT_MASS)])
def test_sdf_mass_matches_the_description(model, mass):
    assert float(_sdf(model).findtext(".//inertial/mass")) == pytest.approx(mass)
