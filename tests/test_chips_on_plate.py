"""chips_on_plate: the predicate, the layouts, the model against the task's
constants, and the scripted upper bound in physics."""

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from orion_drake.rollout import run_episode
from orion_drake.tasks import get_task
from orion_drake.tasks.chips_on_plate import (
    BAG_SIZE,
    PLATE_RADIUS,
    PLATE_THICKNESS,
    chips_on_plate_outcome,
)

MODELS = Path(__file__).resolve().parents[1] / "models"


def _sdf(path: Path) -> ET.Element:
    """The SDF's XML tree (Drake's unbound ``drake:`` prefix renamed)."""
    return ET.fromstring(path.read_text().replace("drake:", "drake_"))


@pytest.fixture(scope="module")
def task():
    return get_task("chips_on_plate")


def _on_plate(x, y, rpy=(0.0, 0.0, 0.0), dz=0.0):
    X_WP = RigidTransform(RotationMatrix.MakeZRotation(-0.4), [0.5, 0.1, 0.0])
    X_PB = RigidTransform(RollPitchYaw(*rpy), [x, y, PLATE_THICKNESS + dz])
    return X_WP @ X_PB, X_WP


def _outcome(x=0.01, y=-0.02, rpy=(0.0, 0.0, 0.3), dz=0.0, table=False, plate=True, held=False):
    return chips_on_plate_outcome(*_on_plate(x, y, rpy, dz), touching_table=table,
                                  touching_plate=plate, held=held)


def test_predicate():
    ok = _outcome()
    assert ok.success and "not touching the table" in ok.reason
    assert ok.details["p_plate_m"] == pytest.approx([0.01, -0.02])
    # Resting on the plate by its height alone (contact results missed it).
    assert _outcome(dz=0.004, plate=False).success
    # Lying on its side on the plate still counts (it touches the plate).
    assert _outcome(rpy=(np.pi / 2, 0.0, 0.0), dz=0.03).success
    off = _outcome(x=PLATE_RADIUS + 0.01)
    assert not off.success and "off the plate" in off.reason
    table = _outcome(x=0.09, rpy=(0.0, 0.3, 0.0), table=True)
    assert not table.success and "touches the table" in table.reason
    above = _outcome(dz=0.05, plate=False)
    assert not above.success and "not resting on the plate" in above.reason
    held = _outcome(held=True)
    assert not held.success and "held" in held.reason


def test_layout_is_seeded_and_separated(task):
    for seed in range(30):
        a, b = task.sample_layout(seed), task.sample_layout(seed)
        for name in task.objects:
            np.testing.assert_array_equal(a[name].GetAsMatrix4(), b[name].GetAsMatrix4())
            assert a[name].translation()[2] == 0.0
        gap = np.linalg.norm(a["chips_bag"].translation()[:2] - a["round_plate"].translation()[:2])
        assert gap >= task.footprint_radius("chips_bag") + task.footprint_radius("round_plate")
        assert gap >= task.min_separation
    other = get_task("peas_on_plate").sample_layout(0)["plate"].translation()
    assert not np.allclose(task.sample_layout(0)["round_plate"].translation(), other)


def test_bag_fits_the_gripper_and_the_plate(task):
    rng = np.random.default_rng(3)
    for _ in range(20):
        v = task.instance_variants(rng)
        assert v.name == "chips_bag" and "bag of chips" in v.description
        assert 2 * v.demo_object.grasp_radius <= 0.07       # across the closing fingers
        assert v.demo_object.footprint_radius < PLATE_RADIUS  # lies on the plate entirely
        assert 0.02 < v.mass < 0.08
    nominal = task.demo_objects()["chips_bag"]
    novel = task.demo_objects(np.random.default_rng(0))["chips_bag"]
    assert nominal.description == "yellow bag of chips" and nominal.height == BAG_SIZE[2]
    assert novel.description != nominal.description


def test_model_matches_the_constants():
    root = _sdf(MODELS / "chips_bag" / "chips_bag.sdf")
    boxes = [[float(v) for v in c.find("geometry/box/size").text.split()]
             for c in root.iter("collision")]
    poses = [[float(v) for v in c.find("pose").text.split()] for c in root.iter("collision")]
    lo = np.min([np.array(p[:3]) - np.array(s) / 2 for s, p in zip(boxes, poses)], axis=0)
    hi = np.max([np.array(p[:3]) + np.array(s) / 2 for s, p in zip(boxes, poses)], axis=0)
    np.testing.assert_allclose(hi - lo, BAG_SIZE, atol=1e-9)
    np.testing.assert_allclose(lo[2], 0.0, atol=1e-9)   # frame at the bottom
    visual = sorted((tuple(float(v) for v in e.find("geometry/box/size").text.split()),
                     tuple(float(v) for v in e.find("pose").text.split()[:3]))
                    for e in root.iter("visual"))
    drawn = sorted((tuple(shape.size()), tuple(X.translation()))
                   for shape, X, _ in get_task("chips_on_plate").demo_objects()["chips_bag"].shapes)
    np.testing.assert_allclose(np.array([a + b for a, b in visual]),
                               np.array([a + b for a, b in drawn]), atol=1e-9)
    plate = _sdf(MODELS / "round_plate" / "round_plate.sdf")
    cyl = plate.find(".//collision/geometry/cylinder")
    assert float(cyl.find("radius").text) == PLATE_RADIUS
    assert float(cyl.find("length").text) == PLATE_THICKNESS


def test_scripted_policy_puts_the_bag_on_the_plate():
    r = run_episode("chips_on_plate", "scripted", 0, progress=False)
    assert r.success, r.reason
    assert r.details["max_lift_m"] > 0.05
    assert not r.details["touching_table"] and r.details["touching_plate"]
    assert np.hypot(*r.details["p_plate_m"]) < 0.03
