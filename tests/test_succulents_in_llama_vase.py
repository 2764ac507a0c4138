"""succulents_in_llama_vase: the predicate, the layouts, the vase model against
the task's constants, and the scripted upper bound in physics."""

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from orion_drake.rollout import run_episode
from orion_drake.tasks import get_task
from orion_drake.tasks.succulents_in_llama_vase import (
    FLOOR_HEIGHT,
    OPENING_CENTRE,
    OPENING_HALF_WIDTH,
    POT_HEIGHT,
    POT_RADIUS,
    MOUTH_HALF_WIDTH,
    RIM_HEIGHT,
    VASE_HALF_LENGTH,
    VASE_HALF_WIDTH,
    VASE_HEIGHT,
    CHAMFER_BOTTOM,
    succulents_in_llama_vase_outcome,
    vase_boxes,
)

MODELS = Path(__file__).resolve().parents[1] / "models"


def _sdf(path: Path) -> ET.Element:
    """The SDF's XML tree (Drake's unbound ``drake:`` prefix renamed)."""
    return ET.fromstring(path.read_text().replace("drake:", "drake_"))
FINGER_BELOW_TOOL = 0.009
"""The Panda's finger pads reach this far below panda_tool, m (panda.urdf)."""


@pytest.fixture(scope="module")
def task():
    return get_task("succulents_in_llama_vase")


def _in_vase(dx, dy, rpy=(0.0, 0.0, 0.0), dz=0.0, held=False):
    X_WV = RigidTransform(RotationMatrix.MakeZRotation(2.1), [0.45, -0.15, 0.0])
    X_VS = RigidTransform(RollPitchYaw(*rpy),
                          [OPENING_CENTRE[0] + dx, OPENING_CENTRE[1] + dy, FLOOR_HEIGHT + dz])
    return succulents_in_llama_vase_outcome(X_WV @ X_VS, X_WV, held=held)


def test_predicate():
    ok = _in_vase(0.004, -0.006)
    assert ok.success and "inserted" in ok.reason
    assert ok.details["p_opening_m"] == pytest.approx([0.004, -0.006])
    out = _in_vase(0.0, OPENING_HALF_WIDTH + 0.02)
    assert not out.success and "outside the vase" in out.reason
    # On the table in front of the vase; standing on the rim: not inserted.
    assert "outside the vase" in _in_vase(0.12, 0.0, dz=-FLOOR_HEIGHT).reason
    rim = _in_vase(0.0, 0.0, dz=RIM_HEIGHT - FLOOR_HEIGHT + 0.001)
    assert not rim.success and "not inserted" in rim.reason
    stuck = _in_vase(0.0, 0.0, dz=0.02)
    assert not stuck.success and "above the vase floor" in stuck.reason
    tilted = _in_vase(0.0, 0.0, rpy=(0.0, np.radians(25), 0.0))
    assert not tilted.success and "tilted" in tilted.reason
    assert _in_vase(0.0, 0.0, rpy=(0.0, np.radians(15), 0.0)).success
    held = _in_vase(0.0, 0.0, held=True)
    assert not held.success and "held" in held.reason


def test_layout_is_seeded_and_separated(task):
    for seed in range(30):
        a, b = task.sample_layout(seed), task.sample_layout(seed)
        for name in task.objects:
            np.testing.assert_array_equal(a[name].GetAsMatrix4(), b[name].GetAsMatrix4())
        gap = np.linalg.norm(a["succulent_pot"].translation()[:2] - a["llama_vase"].translation()[:2])
        assert gap >= task.footprint_radius("succulent_pot") + task.footprint_radius("llama_vase")
        assert gap >= task.min_separation


def test_geometry_leaves_room_for_the_fingers(task):
    """The pot fits the opening with about 1 cm each side, stands 3 cm and more
    above the rim when in, and the scripted grasp keeps the fingertips above
    the rim; every pot instance fits and is graspable."""
    assert 0.005 <= OPENING_HALF_WIDTH - POT_RADIUS <= 0.008   # the throat: seen touching
    assert OPENING_HALF_WIDTH + RIM_HEIGHT - CHAMFER_BOTTOM - POT_RADIUS >= 0.015  # the mouth
    assert FLOOR_HEIGHT + POT_HEIGHT - RIM_HEIGHT >= 0.03
    fingertips = FLOOR_HEIGHT + task.scripted_grasp_height() - FINGER_BELOW_TOOL
    assert fingertips > RIM_HEIGHT + 0.005
    rng = np.random.default_rng(5)
    for _ in range(20):
        v = task.instance_variants(rng)
        d = v.demo_object
        assert d.grasp_radius <= OPENING_HALF_WIDTH - 0.006
        assert 2 * d.footprint_radius <= 0.07
        assert d.top_height + FLOOR_HEIGHT - RIM_HEIGHT >= 0.03
    vase = task.demo_objects()["llama_vase"]
    assert vase.top_height == FLOOR_HEIGHT and vase.place_offset == OPENING_CENTRE


def test_vase_model_matches_the_constants():
    root = _sdf(MODELS / "llama_vase" / "llama_vase.sdf")

    def boxes(tag):
        return {e.get("name"): ([float(v) for v in e.find("geometry/box/size").text.split()],
                                [float(v) for v in e.find("pose").text.split()])
                for e in root.iter(tag)}

    expected = vase_boxes()
    assert set(boxes("visual")) == {b[0] for b in expected}
    assert set(boxes("collision")) == {b[0] for b in expected if b[5]}
    for name, size, centre, rpy, _, _ in expected:
        got_size, got_pose = boxes("visual")[name]
        np.testing.assert_allclose(got_size, size, atol=1e-6)
        np.testing.assert_allclose(got_pose, [*centre, *rpy], atol=1e-6)
    # The boxes' corners span the footprint and the height the task uses.
    corners = []
    for _, size, centre, rpy, _, collision in expected:
        if collision:
            X = RigidTransform(RollPitchYaw(*rpy), centre)
            signs = np.array(list(np.ndindex(2, 2, 2))) * 2 - 1
            corners += [X @ (s * np.asarray(size) / 2) for s in signs]
    corners = np.array(corners)
    np.testing.assert_allclose(corners.min(axis=0), [-VASE_HALF_LENGTH, -VASE_HALF_WIDTH, 0.0], atol=1e-6)
    np.testing.assert_allclose(corners.max(axis=0), [VASE_HALF_LENGTH, VASE_HALF_WIDTH, VASE_HEIGHT],
                               atol=1e-6)


def test_opening_is_clear_down_to_the_floor():
    """Query points in the opening (throat, then the chamfer widening at 45 deg
    to the rim) lie in no collision box but the floor below the floor height."""
    expected = [(RigidTransform(RollPitchYaw(*rpy), centre), np.array(size))
                for _, size, centre, rpy, _, collision in vase_boxes() if collision]

    def inside(p):
        return any(np.all(np.abs(X.inverse() @ p) < size / 2 - 1e-9) for X, size in expected)

    cx, cy = OPENING_CENTRE
    for z in np.linspace(FLOOR_HEIGHT + 0.001, RIM_HEIGHT + 0.01, 12):
        half = OPENING_HALF_WIDTH + max(0.0, z - CHAMFER_BOTTOM)
        for u in np.linspace(-1, 1, 9):
            for p in ([cx + u * (half - 0.001), cy + half - 0.001, z],
                      [cx + half - 0.001, cy + u * (half - 0.001), z]):
                assert not inside(np.array(p)), p
        assert inside(np.array([cx + half + 0.002, cy, min(z, RIM_HEIGHT - 0.002)]))
    assert inside(np.array([cx, cy, FLOOR_HEIGHT - 0.001]))


def test_scripted_policy_inserts_the_pot():
    r = run_episode("succulents_in_llama_vase", "scripted", 0, progress=False)
    assert r.success, r.reason
    assert r.details["max_lift_m"] > 0.05
    assert abs(r.details["bottom_above_floor_m"]) < 0.005
    assert r.details["tilt_deg"] < 5.0


def _rest_on_bottom(reference_W, goal_dz):
    """The goal bottom height that ``_rest_on`` sets for a pot standing on the
    table now, registered to stand ``goal_dz`` (m) above it at (0.3, 0.2)."""
    from orion_drake.policy.placement import rest_on as _rest_on

    rng = np.random.default_rng(0)
    a, h = rng.uniform(0, 2 * np.pi, 400), rng.uniform(0.0, POT_HEIGHT, 400)
    target_W = np.column_stack([0.5 + POT_RADIUS * np.cos(a), POT_RADIUS * np.sin(a), h])
    S = target_W[:20]
    G = S + [-0.2, 0.2, goal_dz]
    return float((_rest_on(S, G, target_W, reference_W, 40.0) - S).mean(axis=0)[2])


def test_rest_on_takes_the_floor_in_an_opening_not_the_rim():
    g = np.stack(np.meshgrid(np.linspace(-0.06, 0.06, 31), np.linspace(-0.06, 0.06, 31)), -1).reshape(-1, 2)
    half = np.abs(g).max(axis=1)
    floor = g[half < OPENING_HALF_WIDTH]
    rim = g[(half >= OPENING_HALF_WIDTH) & (half < MOUTH_HALF_WIDTH)]
    vase = np.vstack([np.column_stack([floor + [0.3, 0.2], np.full(len(floor), FLOOR_HEIGHT)]),
                      np.column_stack([rim + [0.3, 0.2], np.full(len(rim), RIM_HEIGHT)])])
    # The rim rises above the registered goal: the pot goes onto the floor.
    assert _rest_on_bottom(vase, FLOOR_HEIGHT - 0.002) == pytest.approx(FLOOR_HEIGHT, abs=1e-9)
    # A flat support (a plate, a coaster) still lifts or lowers the goal onto its top.
    plate = np.column_stack([g + [0.3, 0.2], np.full(len(g), 0.012)])
    assert _rest_on_bottom(plate, 0.004) == pytest.approx(0.012, abs=1e-9)
    assert _rest_on_bottom(plate, 0.025) == pytest.approx(0.012, abs=1e-9)
