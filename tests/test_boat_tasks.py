"""The boat task (simple_boat_assembly) and the boat models: predicate, layouts,
models against their constants, and the scripted upper bound in physics."""

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from orion_drake.rollout import run_episode
from orion_drake.tasks import get_task
from orion_drake.tasks.boat import (
    BACK_SLOT_CENTRE,
    COAMING_HEIGHT,
    DECK_TOP,
    FRONT_SLOT_CENTRE,
    SLOT_OPENING,
    block_demo_object,
    boat_demo_object,
    chimney_demo_object,
    part_in_slot_outcome,
)
from orion_drake.tasks.simple_boat_assembly import simple_boat_assembly_outcome

MODELS = Path(__file__).resolve().parents[1] / "models"


@pytest.fixture(scope="module")
def task():
    return get_task("simple_boat_assembly")


def _in_boat(x, y, rpy=(0.0, 0.0, 0.0), dz=0.0, yaw_boat=2.1):
    """(X_WT, X_WB): the block's bottom centre at (x, y) in the boat frame,
    ``dz`` (m) above the deck, turned by ``rpy``."""
    X_WB = RigidTransform(RotationMatrix.MakeZRotation(yaw_boat), [0.45, 0.12, 0.0])
    X_BT = RigidTransform(RollPitchYaw(*rpy), [x, y, DECK_TOP + dz])
    return X_WB @ X_BT, X_WB


def test_predicate(task):
    back_x, back_y = BACK_SLOT_CENTRE
    ok = simple_boat_assembly_outcome(*_in_boat(back_x + 0.008, back_y - 0.006, (0, 0, 0.7)),
                                      held=False)
    assert ok.success, ok.reason
    assert ok.details["slot"] == "back"
    front = simple_boat_assembly_outcome(*_in_boat(*FRONT_SLOT_CENTRE), held=False)
    assert not front.success and "in the front slot" in front.reason
    deck = simple_boat_assembly_outcome(*_in_boat(0.05, 0.045), held=False)
    assert not deck.success and "not in a slot" in deck.reason
    table = simple_boat_assembly_outcome(*_in_boat(0.0, 0.25, dz=-DECK_TOP), held=False)
    assert "not in a slot" in table.reason
    tilted = simple_boat_assembly_outcome(*_in_boat(back_x, back_y, (0.0, 0.5, 0.0)), held=False)
    assert not tilted.success and "tilted" in tilted.reason
    on_coaming = simple_boat_assembly_outcome(*_in_boat(back_x, back_y, dz=COAMING_HEIGHT),
                                              held=False)
    assert not on_coaming.success and "not inserted" in on_coaming.reason
    held = simple_boat_assembly_outcome(*_in_boat(back_x, back_y), held=True)
    assert not held.success and "held" in held.reason
    # Just outside the back slot's opening (towards the stern): not in a slot.
    outside = simple_boat_assembly_outcome(
        *_in_boat(back_x - SLOT_OPENING / 2 - 0.002, back_y), held=False)
    assert "not in a slot" in outside.reason


def test_part_in_front_slot_for_the_chimney():
    X_WC, X_WB = _in_boat(*FRONT_SLOT_CENTRE)
    assert part_in_slot_outcome("chimney", X_WC, X_WB, "front", held=False).success
    back = part_in_slot_outcome("chimney", *_in_boat(*BACK_SLOT_CENTRE), "front", held=False)
    assert not back.success and back.reason == "chimney in the back slot"


def test_layout_is_seeded_and_separated(task):
    others = get_task("peas_on_plate").sample_layout(0)["plate"].translation()
    assert not np.allclose(task.sample_layout(0)["boat"].translation(), others)
    for seed in range(30):
        a, b = task.sample_layout(seed), task.sample_layout(seed)
        for name in task.objects:
            np.testing.assert_array_equal(a[name].GetAsMatrix4(), b[name].GetAsMatrix4())
            assert a[name].translation()[2] == 0.0
        gap = np.linalg.norm(a["toy_block"].translation()[:2] - a["boat"].translation()[:2])
        assert gap >= task.min_separation
        assert gap >= task.footprint_radius("toy_block") + task.footprint_radius("boat")


def _sdf_boxes(path: Path, kind: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """(size, translation) of the box ``kind`` elements (visual, collision) of an SDF."""
    out = []
    root = ET.fromstring(path.read_text().replace("drake:", "drake_"))  # (no xmlns)
    for el in root.iter(kind):
        size = el.find("geometry/box/size")
        if size is not None:
            pose = np.array(el.find("pose").text.split(), float)
            out.append((np.array(size.text.split(), float), pose[:3]))
    return out


def test_boat_demo_object_matches_the_sdf():
    sdf = _sdf_boxes(MODELS / "boat" / "boat.sdf", "visual")
    shapes = boat_demo_object().shapes
    assert len(sdf) == len(shapes)
    for (size, p), (shape, X_OG, _rgba) in zip(sdf, shapes):
        assert isinstance(shape, Box)
        np.testing.assert_allclose([shape.width(), shape.depth(), shape.height()], size, atol=2e-4)
        np.testing.assert_allclose(X_OG.translation(), p, atol=1e-6)
    boat = boat_demo_object()
    assert boat.place_offset == BACK_SLOT_CENTRE and boat.top_height == DECK_TOP
    # The walls stand on the deck, round an opening that holds a turned block.
    walls = [(s, p) for s, p in sdf if np.isclose(s[2], COAMING_HEIGHT)]
    assert len(walls) == 8 and all(np.isclose(p[2], DECK_TOP + COAMING_HEIGHT / 2) for _, p in walls)
    block = block_demo_object()
    assert 2 * block.footprint_radius < SLOT_OPENING - 0.005


def test_parts_stand_above_the_coaming():
    for part in (block_demo_object(), chimney_demo_object()):
        assert part.height - COAMING_HEIGHT >= 0.03
    chimney = chimney_demo_object()
    assert isinstance(chimney.shapes[0][0], Cylinder) and chimney.grasp_radius == 0.015


def test_instance_variants_fit_the_slot(task):
    rng = np.random.default_rng(3)
    for _ in range(20):
        v = task.instance_variants(rng)
        assert v.name == "toy_block" and v.mass > 0
        assert 2 * v.demo_object.footprint_radius < SLOT_OPENING
        assert v.demo_object.height - COAMING_HEIGHT >= 0.04


def test_scripted_policy_puts_the_block_in_the_back_slot():
    r = run_episode("simple_boat_assembly", "scripted", 0, progress=False)
    assert r.success, r.reason
    assert r.details["max_lift_m"] > 0.05
    assert r.details["slot"] == "back"
