"""The plan folder (format ``orion-plan/1``): ``plan.json`` and the arrays of
``arrays.npz`` it names, validated whole.

- ``PlanDoc``: the schema of plan.json (pydantic; unknown keys refused);
- ``check_consistency``: what plan.json says must agree with itself
  (keyframes in the video and in order, steps from keyframe to keyframe,
  every id one of the plan's objects);
- ``read_npz``: arrays.npz read without pickles, its sizes bounded;
- ``check_arrays``: every array plan.json names exists with the shape, type
  and values its field needs.

Each failure is one ``PlanFormatError`` line naming the file and the field or
array. ``oog.load_plan`` runs all of them, and ``oog.save_plan`` runs the same
on what it is about to write.
"""

from __future__ import annotations

import dataclasses as dc
import math
import zipfile
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import AfterValidator, ConfigDict, Field, StringConstraints

from orion_drake.errors import OrionError
from orion_drake.schemas.common import Finite, Strict, validated

PLAN_FORMAT = "orion-plan/1"
MAX_NPZ_BYTES = 1 << 30
"""Most bytes the arrays of an arrays.npz may hold, uncompressed."""
RIGID_TOLERANCE = 1e-6
"""How far X_WC's rotation may be from orthonormal (and its last row from
[0, 0, 0, 1])."""


class PlanFormatError(OrionError):
    """A plan folder that cannot be read (or a plan that cannot be written)."""


def _object_id(value: str) -> str:
    if not 1 <= len(value) <= 64 or any(c.isspace() or not c.isprintable() for c in value):
        raise ValueError("an object id is 1 to 64 characters, no spaces or control characters")
    return value


Id = Annotated[str, AfterValidator(_object_id)]
"""An object id: 1 to 64 characters, no spaces or control characters."""
ArrayName = Annotated[str, StringConstraints(min_length=1, max_length=256)]
"""The name of an array in arrays.npz."""
NonNegative = Annotated[int, Field(ge=0)]


class _Doc(Strict):
    model_config = ConfigDict(strict=True)


class ObjectDoc(_Doc):
    """An object node: its id, words and arrays (points (N, 3) m, colours (N, 3))."""

    id: Id
    name: str | None = None
    description: str | None = None
    points_W: ArrayName
    colors: ArrayName
    uv: ArrayName | None = None


class GraspDoc(_Doc):
    """The grasp node: the hand's contact point (3,) m and pixel (2,), its grip."""

    contact_W: ArrayName | None
    closed: bool
    object_id: Id | None
    contact_uv: ArrayName | None = None


class PointDoc(_Doc):
    """A point node: one object's keypoints and their trajectory to the next keyframe."""

    object_id: Id
    keypoints_W: ArrayName
    trajectory_W: ArrayName
    visible: ArrayName
    uv: ArrayName
    poses_W: ArrayName | None = None


class OogDoc(_Doc):
    """The OOG of one keyframe (``frame``: index into the video)."""

    frame: NonNegative
    objects: Annotated[list[ObjectDoc], Field(min_length=1)]
    grasp: GraspDoc
    points: list[PointDoc]
    object_contacts: list[Annotated[list[Id], Field(min_length=2, max_length=2)]]
    hand_contacts: list[Id]


class StepDoc(_Doc):
    """One step: the target moves from keyframe ``start_frame`` to ``end_frame``."""

    target: Id
    reference: Id | None
    start_frame: NonNegative
    end_frame: NonNegative
    grip: Literal["closed", "open"]
    release: bool = True


class LiftDoc(_Doc):
    """How an RGB-only plan's metric 3D was estimated (``oog.MetricLift``)."""

    normal_source: str
    normal_sigma_deg: Annotated[Finite, Field(ge=0)]
    scale_source: str
    scale_relative_sigma: Annotated[Finite, Field(ge=0)]
    camera_height: Annotated[Finite, Field(gt=0)]


class PlanDoc(_Doc):
    """plan.json: everything of the plan but its arrays, which it names."""

    format: Literal["orion-plan/1"]
    source: str = ""
    num_frames: Annotated[int, Field(ge=1)]
    fps: Annotated[Finite, Field(gt=0)]
    has_depth: bool
    X_WC: ArrayName
    K: ArrayName
    object_p_C: dict[Id, Annotated[list[Finite], Field(min_length=3, max_length=3)] | None]
    steps: list[StepDoc]
    oogs: Annotated[list[OogDoc], Field(min_length=1)]
    notes: list[str] = Field(default_factory=list)
    lift: LiftDoc | None = None


# ----------------------------------------------------------------------------
# plan.json with itself
# ----------------------------------------------------------------------------

def _fail(source: Path | str, where: str, what: str):
    raise PlanFormatError(f"{source}: {where}: {what}")


def _check_id(source, where: str, value: str | None, ids: list[str]) -> None:
    if value is not None and value not in ids:
        _fail(source, where, f"'{value}' is not one of the plan's objects ({', '.join(ids)})")


def _check_oog(g: OogDoc, where: str, ids: list[str], source) -> None:
    """One keyframe's nodes name the plan's objects, each once."""
    own = [o.id for o in g.objects]
    if len(set(own)) != len(own):
        _fail(source, f"{where}.objects", f"an object id appears twice ({own})")
    if set(own) != set(ids):
        _fail(source, f"{where}.objects", f"objects {own} differ from those of keyframe 0 ({ids})")
    seen = [p.object_id for p in g.points]
    for j, p in enumerate(g.points):
        _check_id(source, f"{where}.points[{j}].object_id", p.object_id, ids)
        if seen.count(p.object_id) > 1:
            _fail(source, f"{where}.points[{j}].object_id", f"'{p.object_id}' has two point nodes")
    _check_id(source, f"{where}.grasp.object_id", g.grasp.object_id, ids)
    if g.grasp.closed and g.grasp.object_id is None:
        _fail(source, f"{where}.grasp", "a closed grasp must name the object it holds (object_id)")
    for j, (a, b) in enumerate(g.object_contacts):
        _check_id(source, f"{where}.object_contacts[{j}]", a, ids)
        _check_id(source, f"{where}.object_contacts[{j}]", b, ids)
        if a == b:
            _fail(source, f"{where}.object_contacts[{j}]", f"an object ('{a}') in contact with itself")
    for j, i in enumerate(g.hand_contacts):
        _check_id(source, f"{where}.hand_contacts[{j}]", i, ids)


def _check_step(s: StepDoc, where: str, ids: list[str], frames: list[int], source) -> None:
    """A step goes from one keyframe to a later one and names the plan's objects."""
    _check_id(source, f"{where}.target", s.target, ids)
    _check_id(source, f"{where}.reference", s.reference, ids)
    if s.reference == s.target:
        _fail(source, f"{where}.reference", f"the target '{s.target}' cannot be its own reference")
    for key in ("start_frame", "end_frame"):
        f = getattr(s, key)
        if f not in frames:
            _fail(source, f"{where}.{key}", f"{f} is not a keyframe (keyframes: {frames})")
    if s.end_frame <= s.start_frame:
        _fail(source, f"{where}.end_frame",
              f"{s.end_frame} is not after start_frame {s.start_frame}")


def drop_lost_object_pixels(doc: PlanDoc) -> None:
    """Plans written before the object pixels had their own array name their
    object's keypoint pixels (``oogK/ID/uv``) instead: those pixels were
    lost, and such an object's ``uv`` is read as absent (None)."""
    for g in doc.oogs:
        shared = {p.uv for p in g.points}
        for o in g.objects:
            if o.uv is not None and o.uv in shared:
                o.uv = None


def check_consistency(doc: PlanDoc, source: Path | str) -> None:
    """What plan.json (``source``) says agrees with itself: keyframes are
    frames of the video in increasing order, each OOG holds the same objects,
    steps run from a keyframe to a later one, and every id names an object."""
    ids = [o.id for o in doc.oogs[0].objects]
    frames = [g.frame for g in doc.oogs]
    for k, g in enumerate(doc.oogs):
        if g.frame >= doc.num_frames:
            _fail(source, f"oogs[{k}].frame",
                  f"{g.frame} is not a frame of the video (num_frames {doc.num_frames})")
        if k and g.frame <= frames[k - 1]:
            _fail(source, f"oogs[{k}].frame",
                  f"keyframes must increase ({frames[k - 1]} then {g.frame})")
        _check_oog(g, f"oogs[{k}]", ids, source)
    for l, s in enumerate(doc.steps):
        _check_step(s, f"steps[{l}]", ids, frames, source)
    for key in doc.object_p_C:
        _check_id(source, f"object_p_C.{key}", key, ids)


# ----------------------------------------------------------------------------
# arrays.npz
# ----------------------------------------------------------------------------

def _member_header(z: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path) -> None:
    """Refuses a member of the archive that is no plain .npy array, holds
    Python objects, or declares more data than it has."""
    with z.open(info) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise PlanFormatError(f"{path}: array '{info.filename}': .npy version {version} "
                                  "is not supported")
    if dtype.hasobject:
        raise PlanFormatError(f"{path}: array '{info.filename[:-4]}' holds Python objects "
                              "(pickles are refused)")
    if math.prod(shape) * dtype.itemsize > info.file_size:
        raise PlanFormatError(f"{path}: array '{info.filename[:-4]}' declares shape {shape} "
                              "but holds less data")


def _read_members(path: Path) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {}
    with zipfile.ZipFile(path) as z:
        infos = z.infolist()
        total = sum(i.file_size for i in infos)
        if total > MAX_NPZ_BYTES:
            raise PlanFormatError(f"{path}: {total} bytes of arrays, more than the "
                                  f"{MAX_NPZ_BYTES} a plan may have")
        for info in infos:
            if not info.filename.endswith(".npy"):
                raise PlanFormatError(f"{path}: '{info.filename}' is not a .npy array")
            name = info.filename[:-4]
            if name in arrays:
                raise PlanFormatError(f"{path}: array '{name}' appears twice")
            _member_header(z, info, path)
            with z.open(info) as f:
                arrays[name] = np.lib.format.read_array(f, allow_pickle=False)
    return arrays


def read_npz(path: Path) -> dict[str, np.ndarray]:
    """The arrays of the .npz archive ``path`` by name, read without pickles
    (``allow_pickle=False``); one ``PlanFormatError`` naming the file when it
    is no valid .npz (truncated, a pickle, damaged data)."""
    path = Path(path)
    if not path.is_file():
        raise PlanFormatError(f"{path}: missing (not a plan folder)")
    try:
        return _read_members(path)
    except OrionError:
        raise
    except MemoryError:
        raise PlanFormatError(f"{path}: its arrays do not fit in memory") from None
    except Exception as e:  # noqa: BLE001 -- zipfile, zlib and numpy each raise their own kinds.
        why = " ".join(str(e).split()) or type(e).__name__
        raise PlanFormatError(f"{path}: not a valid .npz archive ({why})") from None


@dc.dataclass
class _Arrays:
    """The arrays of arrays.npz, and the two files' names for the errors."""

    arrays: dict[str, np.ndarray]
    doc: Path | str
    npz: Path | str

    def get(self, name: str, field: str, dims: tuple, kind: str = "real",
            sizes: dict[str, int] | None = None) -> np.ndarray:
        """The array ``name`` (plan.json's ``field``) checked to have ``dims``
        (ints, or letters that must agree with ``sizes``, which learns them)
        and to be of ``kind`` (``real``: integer or float; ``bool``)."""
        if name not in self.arrays:
            _fail(self.doc, field, f"array '{name}' is not in {Path(self.npz).name}")
        a = self.arrays[name]
        label = f"array '{name}' ({Path(self.doc).name} {field})"
        if kind == "bool" and a.dtype.kind != "b":
            _fail(self.npz, label, f"dtype {a.dtype}, expected bool")
        if kind == "real" and a.dtype.kind not in "iuf":
            _fail(self.npz, label, f"dtype {a.dtype}, expected numbers (integer or float)")
        sizes = {} if sizes is None else sizes
        want = tuple(sizes.get(d, d) if isinstance(d, str) else d for d in dims)
        if a.ndim != len(dims) or any(isinstance(w, int) and w != n for w, n in zip(want, a.shape)):
            shown = ", ".join(str(w) for w in want) + ("," if len(want) == 1 else "")
            _fail(self.npz, label, f"shape {a.shape}, expected ({shown})")
        for d, n in zip(dims, a.shape):
            if isinstance(d, str):
                sizes.setdefault(d, n)
        return a

    def values(self, a: np.ndarray, name: str, field: str, nan: bool = False,
               low: float | None = None, high: float | None = None) -> None:
        """Refuses infinite values (and NaN unless ``nan``), and values outside [low, high]."""
        label = f"array '{name}' ({Path(self.doc).name} {field})"
        x = a.astype(float, copy=False)
        if np.isinf(x).any() or (not nan and np.isnan(x).any()):
            _fail(self.npz, label, "holds infinite values" if np.isinf(x).any() else "holds NaN")
        known = x[~np.isnan(x)]
        if (low is not None and (known < low).any()) or (high is not None and (known > high).any()):
            _fail(self.npz, label, f"values must lie in [{low:g}, {high:g}]")


def _check_camera(ar: _Arrays, doc: PlanDoc) -> None:
    """X_WC: a finite 4x4 rigid transform; K: finite 3x3 intrinsics (px)."""
    X = ar.get(doc.X_WC, "X_WC", (4, 4))
    ar.values(X, doc.X_WC, "X_WC")
    R = X[:3, :3].astype(float)
    if not (np.allclose(R.T @ R, np.eye(3), atol=RIGID_TOLERANCE) and np.linalg.det(R) > 0
            and np.allclose(X[3], [0, 0, 0, 1], atol=RIGID_TOLERANCE)):
        _fail(ar.npz, f"array '{doc.X_WC}' ({Path(ar.doc).name} X_WC)",
              "not a rigid transform (rotation and translation, last row [0, 0, 0, 1])")
    K = ar.get(doc.K, "K", (3, 3))
    ar.values(K, doc.K, "K")
    if not (K[0, 0] > 0 and K[1, 1] > 0 and np.allclose(K[2], [0, 0, 1])):
        _fail(ar.npz, f"array '{doc.K}' ({Path(ar.doc).name} K)",
              "not camera intrinsics (fx > 0, fy > 0, last row [0, 0, 1])")


def _check_nodes(ar: _Arrays, g: OogDoc, where: str) -> None:
    """One keyframe's object, grasp and point node arrays."""
    for j, o in enumerate(g.objects):
        at, n = f"{where}.objects[{j}]", {}
        ar.values(ar.get(o.points_W, f"{at}.points_W", ("N", 3), sizes=n), o.points_W, f"{at}.points_W")
        colors = ar.get(o.colors, f"{at}.colors", ("N", 3), sizes=n)
        ar.values(colors, o.colors, f"{at}.colors", low=0.0, high=1.0)
        if o.uv is not None:
            ar.values(ar.get(o.uv, f"{at}.uv", ("M", 2)), o.uv, f"{at}.uv")
    if g.grasp.contact_W is not None:
        name = g.grasp.contact_W
        ar.values(ar.get(name, f"{where}.grasp.contact_W", (3,)), name, f"{where}.grasp.contact_W")
    if g.grasp.contact_uv is not None:
        name = g.grasp.contact_uv
        ar.values(ar.get(name, f"{where}.grasp.contact_uv", (2,)), name,
                  f"{where}.grasp.contact_uv", nan=True)
    for j, p in enumerate(g.points):
        at, n = f"{where}.points[{j}]", {}
        ar.values(ar.get(p.keypoints_W, f"{at}.keypoints_W", ("K", 3), sizes=n), p.keypoints_W,
                  f"{at}.keypoints_W", nan=True)
        traj = ar.get(p.trajectory_W, f"{at}.trajectory_W", ("T", "K", 3), sizes=n)
        if traj.shape[0] < 1:
            _fail(ar.npz, f"array '{p.trajectory_W}' ({Path(ar.doc).name} {at}.trajectory_W)",
                  "has no frames (shape (0, K, 3))")
        ar.values(traj, p.trajectory_W, f"{at}.trajectory_W", nan=True)
        ar.get(p.visible, f"{at}.visible", ("T", "K"), kind="bool", sizes=n)
        ar.values(ar.get(p.uv, f"{at}.uv", ("T", "K", 2), sizes=n), p.uv, f"{at}.uv", nan=True)
        if p.poses_W is not None:
            poses = ar.get(p.poses_W, f"{at}.poses_W", ("T", 4, 4), sizes=n)
            ar.values(poses, p.poses_W, f"{at}.poses_W")
            _check_rigid_motions(ar, poses, p.poses_W, f"{at}.poses_W")


def _check_rigid_motions(ar: _Arrays, poses: np.ndarray, name: str, field: str,
                         tolerance: float = 1e-4) -> None:
    """Refuses a stack of 4x4 matrices that are not rigid transforms (a
    rotation within ``tolerance``, last row [0, 0, 0, 1])."""
    R = poses[:, :3, :3].astype(float)
    eye = np.broadcast_to(np.eye(3), R.shape)
    rigid = (np.abs(R @ np.swapaxes(R, 1, 2) - eye).max(initial=0.0) < tolerance
             and (np.linalg.det(R) > 0).all()
             and np.allclose(poses[:, 3], [0.0, 0.0, 0.0, 1.0], atol=tolerance))
    if not rigid:
        _fail(ar.npz, f"array '{name}' ({Path(ar.doc).name} {field})",
              "not rigid transforms (a rotation and last row [0, 0, 0, 1] each)")


def check_arrays(doc: PlanDoc, arrays: dict[str, np.ndarray], doc_source: Path | str,
                 npz_source: Path | str) -> None:
    """Every array plan.json (``doc_source``) names is in ``arrays`` (from
    ``npz_source``) with the shape, type and values its field needs: points
    (N, 3) finite, m; colours (N, 3) in [0, 1]; pixels (M, 2) finite;
    keypoints (K, 3), trajectories (T >= 1, K, 3), visibility (T, K) bool and
    keypoint pixels (T, K, 2) agreeing, NaN where unknown (RGB-only plans)
    and never infinite; pose trajectories (T, 4, 4), when given, finite
    rigid transforms; X_WC rigid; K intrinsics."""
    ar = _Arrays(arrays, doc_source, npz_source)
    _check_camera(ar, doc)
    for k, g in enumerate(doc.oogs):
        _check_nodes(ar, g, f"oogs[{k}]")


def check_document(value, source: Path | str) -> PlanDoc:
    """The JSON value of plan.json (``source``) validated (``PlanDoc``) and
    consistent (``check_consistency``); one ``PlanFormatError`` otherwise."""
    try:
        doc = validated(PlanDoc, value, source)
    except PlanFormatError:
        raise
    except OrionError as e:
        raise PlanFormatError(str(e)) from None
    drop_lost_object_pixels(doc)
    check_consistency(doc, source)
    return doc


def check_plan(value, arrays: dict[str, np.ndarray], doc_source: Path | str,
               npz_source: Path | str) -> PlanDoc:
    """``check_document`` and ``check_arrays``: the whole plan folder."""
    doc = check_document(value, doc_source)
    check_arrays(doc, arrays, doc_source, npz_source)
    return doc
