"""Every plan input hardened (issue 21): plan folders (plan.json +
arrays.npz), boxes.json and the flags of ``python -m orion_drake.plan``.

A reader either loads its input or raises exactly one ``OrionError`` line
naming the file (and the field, array or box); the writer refuses what the
reader would reject; the command line answers bad input with exit status 2,
one ``error:`` line, no traceback, nothing left behind and its inputs
unchanged. The plans here are built in Python (two objects, two keyframes,
one step), never generated from a video."""

from __future__ import annotations

import copy
import dataclasses as dc
import json
import math
import os
import pickle
import shutil
import subprocess
import sys
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from fuzzing import examples
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from orion_drake.errors import OrionError
from orion_drake.oog import (
    GraspNode,
    ManipulationPlan,
    ObjectNode,
    Oog,
    PointNode,
    Step,
    check_plan_for_policy,
    is_plan_folder,
    load_plan,
    save_plan,
)
from orion_drake.plan import load_boxes

ROOT = Path(__file__).resolve().parents[1]
HYPOTHESIS = settings(**examples(30), deadline=None,
                      suppress_health_check=[HealthCheck.function_scoped_fixture,
                                             HealthCheck.too_slow])
"""Each property test draws 30 examples, the same ones on every run."""


# --- a small valid plan ---------------------------------------------------------

def _rotation_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _object(rng, object_id: str, centre, colour, n: int = 24, depth: bool = True) -> ObjectNode:
    points = np.asarray(centre) + rng.normal(scale=0.02, size=(n, 3)) if depth else np.zeros((0, 3))
    colors = np.clip(np.asarray(colour) + rng.normal(scale=0.02, size=(len(points), 3)), 0, 1)
    uv = None if depth else rng.uniform(100, 200, size=(30, 2)).astype(np.float32)
    name = {"o0": "mug", "o1": "coaster"}[object_id]
    return ObjectNode(object_id, points, colors, name, f"blue {name}", uv)


def _points(rng, object_id: str, frames: int, start, end, depth: bool = True) -> PointNode:
    s = np.linspace(0.0, 1.0, frames)[:, None, None]
    base = rng.normal(scale=0.02, size=(1, 4, 3))
    traj = base + np.asarray(start) + s * (np.asarray(end) - np.asarray(start))
    if not depth:
        traj = np.full_like(traj, np.nan)
    uv = rng.uniform(50, 400, size=(frames, 4, 2)).astype(np.float32)
    poses = None
    if depth:  # The translation of the straight motion.
        poses = np.repeat(np.eye(4)[None], frames, axis=0)
        poses[:, :3, 3] = s[:, 0] * (np.asarray(end) - np.asarray(start))
    return PointNode(object_id, traj[0].copy(), traj, np.ones((frames, 4), bool), uv, poses)


def small_plan(depth: bool = True) -> ManipulationPlan:
    """Two objects (o0 the mug moved onto o1 the coaster), keyframes at
    frames 10 and 30 of 40, one step; ``depth=False``: as an RGB-only video
    gives it (no 3D points, keypoint positions unknown)."""
    rng = np.random.default_rng(0)
    mug0, mug1, coaster = [0.1, 0.0, 0.05], [0.3, 0.1, 0.06], [0.3, 0.1, 0.005]
    oogs = []
    for frame, mug, frames, end in ((10, mug0, 21, mug1), (30, mug1, 1, mug1)):
        objects = [_object(rng, "o0", mug, [0.1, 0.2, 0.8], depth=depth),
                   _object(rng, "o1", coaster, [0.7, 0.5, 0.2], depth=depth)]
        points = [_points(rng, "o0", frames, mug, end, depth),
                  _points(rng, "o1", frames, coaster, coaster, depth)]
        contact = np.asarray(mug) + [0.0, 0.0, 0.04] if depth else None
        grasp = GraspNode(contact, True, "o0", np.array([210.0, 180.0]))
        contacts = [] if frame == 10 else [("o0", "o1")]
        oogs.append(Oog(frame, objects, grasp, points, contacts, ["o0"]))
    X_WC = np.eye(4)
    X_WC[:3, :3], X_WC[:3, 3] = _rotation_x(-2.2), [0.0, -0.6, 0.5]
    K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
    p_C = {"o0": [0.1, 0.0, 0.7], "o1": [0.3, 0.1, 0.8]} if depth else {"o0": None, "o1": None}
    return ManipulationPlan(oogs, [Step("o0", "o1", 10, 30, "closed")], 40, 30.0, X_WC, K,
                            depth, p_C, "demos/made_in_python", ["a note"])


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory) -> Path:
    """A valid RGB-D plan folder (never modified: tests copy it)."""
    return save_plan(small_plan(), tmp_path_factory.mktemp("valid") / "plan")


@pytest.fixture(scope="module")
def rgb_plan_dir(tmp_path_factory) -> Path:
    """A valid RGB-only plan folder."""
    return save_plan(small_plan(depth=False), tmp_path_factory.mktemp("valid_rgb") / "plan")


def _copy(src: Path, dst: Path) -> Path:
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst)
    return dst


def _arrays(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / "arrays.npz", allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def _write_arrays(folder: Path, arrays: dict) -> None:
    with open(folder / "arrays.npz", "wb") as f:
        np.savez(f, **arrays)


def _one_error(error: BaseException, *names: str) -> str:
    """The message of ``error``: an ``OrionError`` on one line naming one of ``names``."""
    assert isinstance(error, OrionError), repr(error)
    message = str(error)
    assert "\n" not in message and message.strip(), message
    assert any(n in message for n in names), message
    return message


def _loads_or_one_error(folder: Path, *names: str) -> ManipulationPlan | None:
    """The plan of ``folder``, or None after checking its one error line; a
    plan it loads is saved again (the writer accepts what the reader does)."""
    try:
        plan = load_plan(folder)
    except Exception as e:  # noqa: BLE001 -- any other kind fails the test
        event(f"refused: {_one_error(e, *names).split(': ')[1].split('[')[0][:30]}")
        return None
    event("loaded")
    again = save_plan(plan, folder.with_name(folder.name + "_again"), overwrite=True)
    assert load_plan(again).summary_json() == plan.summary_json()
    return plan


def _policy_reads(plan: ManipulationPlan) -> None:
    """What the robot policy reads of a plan it is given (``policy.scene.describe``
    of every object, the keyframes of each step, the target's trajectory)."""
    from orion_drake.policy.scene import describe

    for node in plan.oogs[0].objects:
        describe(node.points_W, node.colors)
    index = {g.frame: k for k, g in enumerate(plan.oogs)}
    for step in plan.steps:
        k0, k1 = index[step.start_frame], index[step.end_frame]
        P = plan.oogs[k0].point_node(step.target).trajectory_W
        assert np.isfinite(P[0]).all() and np.isfinite(P[-1]).all()
        plan.oogs[k0].object(step.target)
        if step.reference is not None:
            plan.oogs[k1].object(step.reference)


# --- valid plans ---------------------------------------------------------------------

def test_a_valid_plan_round_trips(plan_dir, rgb_plan_dir):
    plan = small_plan()
    again = load_plan(plan_dir)
    assert again.summary_json() == plan.summary_json() and again.steps == plan.steps
    np.testing.assert_array_equal(again.oogs[0].points[0].trajectory_W,
                                  plan.oogs[0].points[0].trajectory_W)
    assert json.loads((plan_dir / "plan.json").read_text())["format"] == "orion-plan/1"
    assert is_plan_folder(plan_dir) and not is_plan_folder(plan_dir / "plan.json")
    check_plan_for_policy(again, plan_dir)
    _policy_reads(again)
    rgb = load_plan(rgb_plan_dir)  # `plan show` reads an RGB-only plan
    assert not rgb.has_depth and rgb.oogs[0].objects[0].uv.shape == (30, 2)


def test_a_plan_lift_round_trips_and_lets_an_rgb_plan_reach_the_policy(tmp_path):
    """An RGB-only plan with metric 3D (``plan.lift``) keeps its lift through
    save and load, and the policy check accepts it where its objects have points."""
    from orion_drake.oog import MetricLift

    plan = dc.replace(small_plan(), has_depth=False, lift=MetricLift(**_LIFT))
    again = load_plan(save_plan(plan, tmp_path / "lifted"))
    assert again.lift == plan.lift and not again.has_depth
    check_plan_for_policy(again, tmp_path / "lifted")


def test_object_pixels_of_an_older_rgb_only_plan_are_read_as_lost(rgb_plan_dir, tmp_path):
    """Before the object pixels had their own array, plan.json named the
    keypoint pixels' array for them (the same name): they were lost."""
    folder = _copy(rgb_plan_dir, tmp_path / "old")
    doc = json.loads((folder / "plan.json").read_text())
    for g in doc["oogs"]:
        for o in g["objects"]:
            o["uv"] = next(p["uv"] for p in g["points"] if p["object_id"] == o["id"])
    (folder / "plan.json").write_text(json.dumps(doc))
    assert all(o.uv is None for g in load_plan(folder).oogs for o in g.objects)


# --- class 1: plan.json and arrays.npz validated whole ----------------------------------

def _edit(doc: dict, path: tuple, value) -> None:
    for key in path[:-1]:
        doc = doc[key]
    if value is _DELETE:
        del doc[path[-1]]
    else:
        doc[path[-1]] = value


_DELETE = object()
_O0 = ("oogs", 0, "objects", 0)
_P0 = ("oogs", 0, "points", 0)
_LIFT = {"normal_source": "the ellipse of coaster", "normal_sigma_deg": 1.5,
         "scale_source": "mug width", "scale_relative_sigma": 0.3, "camera_height": 0.44}

BAD_JSON_EDITS = {
    "lift sigma negative": (("lift",), {**_LIFT, "scale_relative_sigma": -0.1}),
    "lift camera height zero": (("lift",), {**_LIFT, "camera_height": 0.0}),
    "lift field missing": (("lift",), {k: v for k, v in _LIFT.items() if k != "scale_source"}),
    "lift unknown field": (("lift",), {**_LIFT, "focal": 500}),
    "format missing": (("format",), _DELETE),
    "another format": (("format",), "orion-plan-summary/1"),
    "unknown key": (("colour",), "blue"),
    "fps zero": (("fps",), 0),
    "fps a string": (("fps",), "30"),
    "num_frames a bool": (("num_frames",), True),
    "keyframe past the video": (("oogs", 1, "frame"), 40),
    "keyframes out of order": (("oogs", 1, "frame"), 5),
    "step ends before it starts": (("steps", 0, "end_frame"), 10),
    "step starts at no keyframe": (("steps", 0, "start_frame"), 11),
    "step target unknown": (("steps", 0, "target"), "o7"),
    "step reference is the target": (("steps", 0, "reference"), "o0"),
    "grip neither closed nor open": (("steps", 0, "grip"), "tight"),
    "grasp of an unknown object": (("oogs", 0, "grasp", "object_id"), "o9"),
    "closed grasp holding nothing": (("oogs", 0, "grasp", "object_id"), None),
    "contact with an unknown object": (("oogs", 1, "object_contacts"), [["o0", "o5"]]),
    "an object in contact with itself": (("oogs", 1, "object_contacts"), [["o1", "o1"]]),
    "object id with a space": (_O0 + ("id",), "o 0"),
    "objects differ between keyframes": (("oogs", 1, "objects", 1, "id"), "o2"),
    "array not in arrays.npz": (_O0 + ("points_W",), "nowhere"),
    "object_p_C of an unknown object": (("object_p_C", "o8"), [0.0, 0.0, 1.0]),
}
"""Hand-made bad plan.json files: (path of the edited field, its new value)."""


def _bad_arrays(name: str, arrays: dict) -> None:
    """Edits ``arrays`` (of the valid plan) as the bad case ``name`` says."""
    p, c, t = "oog0/o0/points_W", "oog0/o0/colors", "oog0/o0/trajectory_W"
    if name == "points (N, 2)":
        arrays[p] = arrays[p][:, :2]
    elif name == "points with infinity":
        arrays[p][3, 1] = np.inf
    elif name == "points with NaN":
        arrays[p][0, 0] = np.nan
    elif name == "colours out of [0, 1]":
        arrays[c] = arrays[c] * 255
    elif name == "fewer colours than points":
        arrays[c] = arrays[c][:-1]
    elif name == "visibility not bool":
        arrays["oog0/o0/visible"] = arrays["oog0/o0/visible"].astype(np.uint8)
    elif name == "trajectory of other keypoints":
        arrays[t] = arrays[t][:, :3]
    elif name == "trajectory without frames":
        arrays[t] = arrays[t][:0]
    elif name == "keypoint pixels (T, K, 3)":
        arrays["oog0/o0/uv"] = np.zeros(arrays["oog0/o0/uv"].shape[:2] + (3,))
    elif name == "X_WC scaled":
        arrays["X_WC"] = arrays["X_WC"] * 2
    elif name == "X_WC with NaN":
        arrays["X_WC"][0, 3] = np.nan
    elif name == "K (4, 4)":
        arrays["K"] = np.eye(4)
    elif name == "array missing":
        del arrays["oog1/o1/colors"]
    elif name == "strings instead of numbers":
        arrays[p] = np.array([["a", "b", "c"]] * 3)
    elif name == "poses not rigid":
        arrays["oog0/o0/poses_W"][2, :3, :3] *= 1.5
    elif name == "poses of other frames":
        arrays["oog0/o0/poses_W"] = arrays["oog0/o0/poses_W"][1:]
    elif name == "poses with NaN":
        arrays["oog0/o0/poses_W"][1, 0, 3] = np.nan


BAD_ARRAYS = ["points (N, 2)", "points with infinity", "points with NaN", "colours out of [0, 1]",
              "fewer colours than points", "visibility not bool", "trajectory of other keypoints",
              "trajectory without frames", "keypoint pixels (T, K, 3)", "X_WC scaled",
              "X_WC with NaN", "K (4, 4)", "array missing", "strings instead of numbers",
              "poses not rigid", "poses of other frames", "poses with NaN"]


def _bad_npz_file(name: str, folder: Path) -> None:
    """Replaces arrays.npz of ``folder`` by the bad file ``name``."""
    npz = folder / "arrays.npz"
    data = npz.read_bytes()
    if name == "npz truncated":
        npz.write_bytes(data[: len(data) // 2])
    elif name == "npz a pickle":
        npz.write_bytes(pickle.dumps({"X_WC": np.eye(4)}))
    elif name == "npz an object array":
        arrays = _arrays(folder)
        arrays["X_WC"] = np.array([{"x": 1}], dtype=object)
        np.savez(npz, **arrays)
    elif name == "npz a single .npy":
        with open(npz, "wb") as f:
            np.save(f, np.eye(4))
    elif name == "npz damaged data":
        npz.write_bytes(data[:200] + bytes(b ^ 0x5A for b in data[200:260]) + data[260:])
    elif name == "npz missing":
        npz.unlink()
    elif name == "npz a text file":
        with zipfile.ZipFile(npz, "w") as z:
            z.writestr("notes.txt", "hello")


BAD_NPZ_FILES = ["npz truncated", "npz a pickle", "npz an object array", "npz a single .npy",
                 "npz damaged data", "npz missing", "npz a text file"]


def _bad_json_file(name: str, folder: Path) -> None:
    doc = folder / "plan.json"
    if name == "plan.json not UTF-8":
        doc.write_bytes(doc.read_bytes().replace(b'"o0"', b'"\xff\xfe"', 1))
    elif name == "plan.json with NaN":
        doc.write_text(doc.read_text().replace('"fps": 30.0', '"fps": NaN'))
    elif name == "plan.json truncated":
        doc.write_bytes(doc.read_bytes()[:100])
    elif name == "plan.json missing":
        doc.unlink()
    elif name == "plan.json a folder":
        doc.unlink()
        doc.mkdir()


BAD_JSON_FILES = ["plan.json not UTF-8", "plan.json with NaN", "plan.json truncated",
                  "plan.json missing", "plan.json a folder"]


def make_bad_folder(name: str, valid: Path, folder: Path) -> str:
    """A copy of the plan folder ``valid`` made bad as ``name`` says; the
    file its error must name."""
    _copy(valid, folder)
    if name in BAD_JSON_EDITS:
        doc = json.loads((folder / "plan.json").read_text())
        _edit(doc, *BAD_JSON_EDITS[name])
        (folder / "plan.json").write_text(json.dumps(doc))
        return "plan.json"
    if name in BAD_ARRAYS:
        arrays = _arrays(folder)
        _bad_arrays(name, arrays)
        _write_arrays(folder, arrays)
        return "arrays.npz" if name != "array missing" else "plan.json"
    if name in BAD_NPZ_FILES:
        _bad_npz_file(name, folder)
        return "arrays.npz"
    _bad_json_file(name, folder)
    return "plan.json"


BAD_FOLDERS = list(BAD_JSON_EDITS) + BAD_ARRAYS + BAD_NPZ_FILES + BAD_JSON_FILES


@pytest.mark.parametrize("case", BAD_FOLDERS)
def test_a_bad_plan_folder_is_one_error_naming_the_file(plan_dir, tmp_path, case):
    named = make_bad_folder(case, plan_dir, tmp_path / "bad")
    with pytest.raises(OrionError) as info:
        load_plan(tmp_path / "bad")
    message = _one_error(info.value, named)
    if "arrays.npz" in message and named == "arrays.npz" and case not in BAD_NPZ_FILES:
        assert "plan.json" in message  # the array's field is named too


def _json_paths(value, prefix=()) -> list[tuple]:
    """Every path into a JSON value (keys and indices)."""
    out = [prefix] if prefix else []
    if isinstance(value, dict):
        for k, v in value.items():
            out += _json_paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out += _json_paths(v, prefix + (i,))
    return out


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 50) | st.floats(allow_nan=False, allow_infinity=False)
    | st.sampled_from(["o0", "o1", "X_WC", "K", "oog0/o0/points_W", "closed", "orion-plan/1", ""]),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.sampled_from(["id", "x"]), inner,
                                                                max_size=2),
    max_leaves=4)


def _leaves(value) -> list:
    """The numbers, strings, booleans and nulls of a JSON value."""
    if isinstance(value, dict):
        return [x for v in value.values() for x in _leaves(v)]
    if isinstance(value, list):
        return [x for v in value for x in _leaves(v)]
    return [value]


def _nearby(value, doc, data):
    """A value like ``value``: a number moved a little, a boolean flipped,
    another string or number of ``doc`` (an id, an array name, a frame)."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, (int, float)) and data.draw(st.booleans()):
        return value + data.draw(st.sampled_from([-20, -1, 1, 2, 0.5]))
    same = [x for x in _leaves(doc) if type(x) is type(value) and x != value]
    return data.draw(st.sampled_from(same)) if same else value


def _mutate_json(doc, data) -> None:
    """``doc`` with one field replaced (by a value like it, or any JSON
    value), deleted or added."""
    path = data.draw(st.sampled_from(_json_paths(doc)))
    how = data.draw(st.sampled_from(["nearby", "nearby", "replace", "delete", "add"]))
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    if how == "delete":
        parent.pop(path[-1])
    elif how == "add" and isinstance(parent, dict):
        parent[data.draw(st.sampled_from(["extra", "id", "uv", "release", "name"]))] = \
            data.draw(JSON_VALUES)
    elif how == "nearby":
        parent[path[-1]] = _nearby(parent[path[-1]], doc, data)
    else:
        parent[path[-1]] = data.draw(JSON_VALUES)


def _refused_or_read_by_the_policy(plan, folder):
    """A loaded plan is refused to the policy with one error, or the policy reads it."""
    try:
        check_plan_for_policy(plan, folder)
    except OrionError as e:
        _one_error(e, str(folder))
        event("refused to the policy")
    else:
        _policy_reads(plan)


@HYPOTHESIS
@given(data=st.data())
def test_a_mutated_plan_json_loads_or_is_one_error(plan_dir, tmp_path, data):
    """Property: a plan.json with one field replaced, deleted or added loads
    (and saves again), or is one error naming plan.json or arrays.npz."""
    folder = _copy(plan_dir, tmp_path / "mutated")
    doc = json.loads((folder / "plan.json").read_text())
    _mutate_json(doc, data)
    (folder / "plan.json").write_text(json.dumps(doc))
    plan = _loads_or_one_error(folder, "plan.json", "arrays.npz")
    if plan is not None:
        _refused_or_read_by_the_policy(plan, folder)


ARRAY_EDITS = ["nan", "inf", "scale", "drop_row", "drop_column", "transpose", "bool", "int",
               "complex", "empty", "scalar", "extra"]


def _mutate_array(a: np.ndarray, how: str, data) -> np.ndarray | None:
    """``a`` edited as ``how`` says (None: the array removed)."""
    a = np.array(a)
    if how in ("nan", "inf") and a.size and a.dtype.kind == "f":
        a.flat[data.draw(st.integers(0, a.size - 1))] = np.nan if how == "nan" else -np.inf
    elif how == "scale":
        return a * data.draw(st.sampled_from([-1.0, 0.0, 2.0, 300.0]))
    elif how == "drop_row" and a.ndim:
        return a[:-1]
    elif how == "drop_column" and a.ndim:
        return a[..., :-1]
    elif how == "transpose":
        return a.T
    elif how in ("bool", "int", "complex"):
        return a.astype({"bool": bool, "int": np.int64, "complex": complex}[how])
    elif how == "empty":
        return a.reshape(-1)[:0]
    elif how == "scalar":
        return np.float64(1.0)
    elif how == "extra":
        return None
    return a


@HYPOTHESIS
@given(data=st.data())
def test_mutated_arrays_load_or_are_one_error(plan_dir, tmp_path, data):
    """Property: arrays.npz with one array edited (values, shape, dtype) or
    removed loads (and saves again), or is one error naming the file."""
    folder = _copy(plan_dir, tmp_path / "mutated")
    arrays = _arrays(folder)
    name = data.draw(st.sampled_from(sorted(arrays)))
    edited = _mutate_array(arrays[name], data.draw(st.sampled_from(ARRAY_EDITS)), data)
    if edited is None:
        del arrays[name]
        arrays["unused/extra"] = np.zeros(3)
    else:
        arrays[name] = edited
    _write_arrays(folder, arrays)
    plan = _loads_or_one_error(folder, "arrays.npz", "plan.json")
    if plan is not None:
        _refused_or_read_by_the_policy(plan, folder)


@HYPOTHESIS
@given(data=st.data())
def test_damaged_plan_files_load_or_are_one_error(plan_dir, tmp_path, data):
    """Property: plan.json or arrays.npz cut short or with bytes changed loads
    or is one error naming the damaged file."""
    folder = _copy(plan_dir, tmp_path / "damaged")
    which = data.draw(st.sampled_from(["plan.json", "arrays.npz"]))
    raw = bytearray((folder / which).read_bytes())
    if data.draw(st.booleans()):
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    else:
        for _ in range(data.draw(st.integers(1, 4))):
            raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    (folder / which).write_bytes(bytes(raw))
    _loads_or_one_error(folder, which)


# --- class 2: a plan the robot policy cannot execute -----------------------------------

def test_an_rgb_only_plan_is_refused_to_the_policy(rgb_plan_dir):
    """Regression: `run --plan` on an RGB-only plan ended in an IndexError in
    policy/scene.py:describe; the plan loads (plan show) but the policy check
    refuses it, naming the folder."""
    plan = load_plan(rgb_plan_dir)
    with pytest.raises(OrionError, match="RGB-only") as info:
        check_plan_for_policy(plan, rgb_plan_dir)
    _one_error(info.value, str(rgb_plan_dir))


@pytest.mark.parametrize("case", ["no points", "no steps", "trajectory NaN", "step at no keyframe"])
def test_a_plan_without_what_the_policy_needs_is_refused(case):
    plan = small_plan()
    if case == "no points":
        node = plan.oogs[1].objects[1]
        node.points_W, node.colors = np.zeros((0, 3)), np.zeros((0, 3))
    elif case == "no steps":
        plan.steps = []
    elif case == "trajectory NaN":
        plan.oogs[0].points[0].trajectory_W[5, 2] = np.nan
    else:  # A plan built in memory is checked as save_plan checks it.
        plan.steps[0].start_frame = 12
    with pytest.raises(OrionError) as info:
        check_plan_for_policy(plan, "the plan given")
    _one_error(info.value, "the plan given")


# --- class 3: save_plan refuses what load_plan rejects, and writes whole ----------------

@pytest.mark.parametrize("case", ["NaN fps", "unknown step target", "colours out of range",
                                  "infinite points", "object array"])
def test_save_plan_refuses_a_plan_the_reader_would_reject(tmp_path, case):
    plan = small_plan()
    if case == "NaN fps":
        plan.fps = float("nan")
    elif case == "unknown step target":
        plan.steps[0].target = "o5"
    elif case == "colours out of range":
        plan.oogs[0].objects[0].colors = plan.oogs[0].objects[0].colors * 255
    elif case == "infinite points":
        plan.oogs[1].objects[0].points_W[0, 0] = np.inf
    else:
        plan.X_WC = np.array([None] * 16, dtype=object).reshape(4, 4)
    with pytest.raises(OrionError) as info:
        save_plan(plan, tmp_path / "plan")
    _one_error(info.value, "plan.json", "arrays.npz")
    assert list(tmp_path.iterdir()) == []


def test_save_plan_overwrites_only_a_plan_folder(plan_dir, tmp_path):
    other = tmp_path / "photos"
    other.mkdir()
    (other / "cat.jpg").write_bytes(b"\xff\xd8")
    with pytest.raises(OrionError, match="already exists"):
        save_plan(small_plan(), other)
    with pytest.raises(OrionError, match="not a plan folder"):
        save_plan(small_plan(), other, overwrite=True)
    assert [p.name for p in other.iterdir()] == ["cat.jpg"]
    old = _copy(plan_dir, tmp_path / "old")
    (old / "stale.png").write_bytes(b"x")
    save_plan(small_plan(), old, overwrite=True, extra=lambda f: (f / "velocity.png").write_bytes(b"p"))
    assert sorted(p.name for p in old.iterdir()) == ["arrays.npz", "plan.json", "velocity.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old", "photos"]


def test_an_interrupted_save_leaves_the_old_plan_and_nothing_else(plan_dir, tmp_path):
    old = _copy(plan_dir, tmp_path / "plan")
    before = {p.name: p.read_bytes() for p in old.iterdir()}

    def interrupted(folder):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        save_plan(small_plan(depth=True), old, overwrite=True, extra=interrupted)
    assert {p.name: p.read_bytes() for p in old.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir()] == ["plan"]


# --- class 4: boxes.json ------------------------------------------------------------------

VALID_BOXES = {"objects": [{"name": "mug", "box": [158, 222, 228, 300]},
                           {"name": "coaster", "box": [122.5, 318, 268, 410]}]}
BAD_BOXES = {
    "not UTF-8": b'{"objects": [{"name": "\xff", "box": [1, 2, 3, 4]}]}',
    "NaN": b'{"objects": [{"box": [NaN, 2, 30, 40]}]}',
    "x1 <= x0": b'{"objects": [{"box": [1, 2, 30, 40]}, {"box": [50, 2, 50, 40]}]}',
    "y1 <= y0": b'{"objects": [{"box": [1, 40, 30, 4]}]}',
    "three numbers": b'{"objects": [{"box": [10, 10, 5]}]}',
    "a string coordinate": b'{"objects": [{"box": [1, 2, "30", 40]}]}',
    "a bool coordinate": b'{"objects": [{"box": [1, 2, true, 40]}]}',
    "unknown key": b'{"objects": [{"nmae": "mug", "box": [1, 2, 30, 40]}]}',
    "unknown top-level key": b'{"objects": [{"box": [1, 2, 30, 40]}], "boxes": []}',
    "no objects": b'{"objects": []}',
    "blank name": b'{"objects": [{"name": "  ", "box": [1, 2, 30, 40]}]}',
    "name with a newline": b'{"objects": [{"name": "a\\nb", "box": [1, 2, 30, 40]}]}',
    "not JSON": b'{"objects": [',
    "a number": b"3",
}


@pytest.mark.parametrize("case", list(BAD_BOXES))
def test_a_bad_boxes_file_is_one_error_naming_the_file_and_box(tmp_path, case):
    path = tmp_path / "boxes.json"
    path.write_bytes(BAD_BOXES[case])
    with pytest.raises(OrionError) as info:
        load_boxes(path)
    message = _one_error(info.value, "boxes.json")
    if case in ("x1 <= x0",):
        assert "objects[1].box" in message
    if case in ("y1 <= y0", "three numbers", "a string coordinate", "unknown key"):
        assert "objects[0]" in message


def test_valid_boxes_load(tmp_path):
    path = tmp_path / "boxes.json"
    path.write_text(json.dumps(VALID_BOXES))
    assert load_boxes(path) == [("mug", (158.0, 222.0, 228.0, 300.0)),
                                ("coaster", (122.5, 318.0, 268.0, 410.0))]
    path.write_text(json.dumps(VALID_BOXES["objects"]))  # a bare list is read too
    assert len(load_boxes(path)) == 2


@HYPOTHESIS
@given(data=st.data())
def test_a_mutated_boxes_file_loads_or_is_one_error(tmp_path, data):
    """Property: boxes.json with one value replaced, deleted or added, or its
    bytes changed, loads as boxes with x1 > x0 and y1 > y0, or is one error
    naming the file."""
    doc = copy.deepcopy(VALID_BOXES)
    path = tmp_path / "boxes.json"
    if data.draw(st.integers(0, 3)):
        _mutate_json(doc, data)
        path.write_text(json.dumps(doc))
    else:
        raw = bytearray(json.dumps(doc).encode())
        for _ in range(data.draw(st.integers(1, 3))):
            raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
        path.write_bytes(bytes(raw))
    try:
        boxes = load_boxes(path)
    except Exception as e:  # noqa: BLE001 -- any other kind fails the test
        _one_error(e, "boxes.json")
        event("refused")
        return
    event("loaded")
    assert boxes and all(x1 > x0 and y1 > y0 and all(map(math.isfinite, (x0, y0, x1, y1)))
                         for _, (x0, y0, x1, y1) in boxes)


# --- the command line: exit 2, one error line, nothing written or changed ----------------

def _tree(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its bytes (None: a folder)."""
    return {str(p.relative_to(root)): (None if p.is_dir() else p.read_bytes())
            for p in sorted(root.rglob("*"))}


def _cli_cases(root: Path) -> dict[str, tuple[list, str]]:
    """Bad command lines in the folder ``root`` (``cli_root``): name ->
    (argv, text the error line has)."""
    demo, out = root / "demo", ["--out", str(root / "out")]
    return {
        "seed -1": ([demo, *out, "--seed", "-1"], "--seed"),
        "seed past a C int": ([demo, *out, "--seed", str(2 ** 31)], "--seed"),
        "penalty nan": ([demo, *out, "--penalty", "nan"], "--penalty"),
        "penalty inf": ([demo, *out, "--penalty", "inf"], "--penalty"),
        "penalty negative": ([demo, *out, "--penalty", "-1"], "--penalty"),
        "min-size 0": ([demo, *out, "--min-size", "0"], "--min-size"),
        "keypoints 2": ([demo, *out, "--keypoints", "2"], "--keypoints"),
        "seed not a number": ([demo, *out, "--seed", "x"], "--seed"),
        "out missing": ([demo], "--out"),
        "out is the demo": ([demo, "--out", demo, "--overwrite"], "is the demo"),
        "out inside the demo": ([demo, "--out", demo / "plan", "--overwrite"], "inside the demo"),
        "out contains the demo": ([demo, "--out", root, "--overwrite"], "contains the demo"),
        "out is the boxes file": ([demo, "--out", root / "good_boxes.json", "--boxes",
                                   root / "good_boxes.json", "--overwrite"], "boxes file"),
        "out under a file": ([demo, "--out", root / "afile" / "x"], "is a file"),
        "out not a plan folder": ([demo, "--out", root / "afile", "--overwrite"],
                                  "not a plan folder"),
        "out exists": ([demo, "--out", root / "old_plan"], "already exists"),
        "json inside the demo": ([demo, *out, "--json", demo / "s.json"], "inside the demo"),
        "json under a file": ([demo, *out, "--json", root / "afile" / "s.json"], "is a file"),
        "json inside the plan folder": ([demo, *out, "--json", root / "out" / "plan.json"],
                                        "plan folder"),
        "boxes x1 <= x0": ([demo, *out, "--boxes", root / "boxes.json"], "objects[0].box"),
        "boxes missing": ([demo, *out, "--boxes", root / "nowhere.json"], "nowhere.json"),
        "show a bad plan": (["show", root / "bad_plan"], "arrays.npz"),
        "show a folder that is no plan": (["show", demo], "plan.json"),
        "show without a folder": (["show"], "usage"),
    }


@pytest.fixture(scope="module")
def cli_root(tmp_path_factory, plan_dir) -> Path:
    """The inputs of the bad command lines: a demo folder, a file, boxes
    files, a plan folder and a bad one."""
    root = tmp_path_factory.mktemp("cli") / "work"
    demo = root / "demo"
    demo.mkdir(parents=True)
    (demo / "meta.json").write_text('{"format": "orion-demo/1"}')
    (root / "afile").write_text("x")
    (root / "boxes.json").write_text('{"objects": [{"box": [1, 2, 0, 40]}]}')
    (root / "good_boxes.json").write_text(json.dumps(VALID_BOXES))
    _copy(plan_dir, root / "old_plan")
    make_bad_folder("npz truncated", plan_dir, root / "bad_plan")
    return root


def _check_answer(name: str, code: int, stdout: str, stderr: str, needle: str) -> None:
    lines = stderr.strip().splitlines()
    assert code == 2, (name, code, stderr)
    assert len(lines) == 1 and lines[0].startswith("error: "), (name, stderr)
    assert "Traceback" not in stderr and stdout == "", (name, stdout)
    assert needle in lines[0], (name, lines[0])


CLI_CASES = list(_cli_cases(Path("root")))


@pytest.mark.parametrize("case", CLI_CASES)
def test_a_bad_command_line_is_one_error_line(cli_root, case, capsys, monkeypatch, tmp_path):
    """The corpus in this process (``plan.main``): exit status 2, one
    ``error:`` line, nothing written, the inputs byte for byte as they were."""
    from orion_drake.plan import main

    monkeypatch.setenv("ORION_DRAKE_LOGS", str(tmp_path / "logs"))
    argv, needle = _cli_cases(cli_root)[case]
    before = _tree(cli_root)
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    _check_answer(case, code, out.out, out.err, needle)
    assert _tree(cli_root) == before
    assert not (tmp_path / "logs").exists()


SUBPROCESS_CASES = ["seed -1", "penalty nan", "seed not a number", "out is the demo",
                    "out under a file", "out not a plan folder", "boxes x1 <= x0",
                    "show a bad plan"]
"""One of each kind of the corpus, through ``python -m orion_drake.plan``."""


def test_bad_command_lines_exit_2_with_one_error_line(cli_root, tmp_path):
    """Some of the corpus through ``python -m orion_drake.plan`` (side by
    side): exit status 2, one ``error:`` line, no traceback, nothing written,
    the inputs byte for byte as they were."""
    cases = _cli_cases(cli_root)
    before = _tree(cli_root)
    env = {**os.environ, "ORION_DRAKE_LOGS": str(tmp_path / "logs")}

    def run(name):
        return subprocess.run([sys.executable, "-m", "orion_drake.plan", *map(str, cases[name][0])],
                              capture_output=True, text=True, cwd=ROOT, env=env, timeout=120,
                              check=False)

    with ThreadPoolExecutor(max_workers=3) as pool:
        results = dict(zip(SUBPROCESS_CASES, pool.map(run, SUBPROCESS_CASES)))
    for name, proc in results.items():
        _check_answer(name, proc.returncode, proc.stdout, proc.stderr, cases[name][1])
    assert _tree(cli_root) == before
    assert not (tmp_path / "logs").exists()
