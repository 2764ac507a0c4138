"""Open-world Object Graphs (OOGs) and the manipulation plan, with a versioned
file format (JSON + NPZ, no pickles).

The data model follows the ORION paper's appendix:

- ``ObjectNode``: one task-relevant object, as a coloured point cloud in the
  table frame W (table plane z = 0, z up), with an optional word description.
- ``GraspNode``: the hand's contact point (W, m) and whether the grip is closed.
- ``PointNode``: per object, the 3D keypoints at keyframe l and their
  trajectories (W, m) to keyframe l+1, with visibility.
- contact edges: object-object and object-hand, from a distance test.

A ``ManipulationPlan`` holds one OOG per keyframe and, per step l (keyframe l
to l+1), the target (the object in motion) and the reference (the object whose
contact with the target changes at the next keyframe).

On disk, ``PLAN_DIR/plan.json`` (format ``orion-plan/1``) holds everything but
the arrays, which are in ``PLAN_DIR/arrays.npz`` under the names plan.json
gives (``schemas.plan`` validates both). ``save_plan`` refuses a plan that
``load_plan`` would reject, and writes the folder whole (staged, then moved in);
``check_plan_for_policy`` refuses a plan the robot policy cannot execute (an
RGB-only plan: no 3D points).
"""

from __future__ import annotations

import dataclasses as dc
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from orion_drake.errors import OrionError
from orion_drake.schemas.common import read_json
from orion_drake.schemas.plan import (
    PLAN_FORMAT,
    PlanDoc,
    PlanFormatError,
    check_arrays,
    check_document,
    check_plan,
    read_npz,
)


@dc.dataclass
class ObjectNode:
    id: str
    """Object id in the plan, ``o0``, ``o1``, ..."""
    points_W: np.ndarray
    """(N, 3) points of the object's visible surface in the table frame, m."""
    colors: np.ndarray
    """(N, 3) RGB colours in [0, 1]."""
    name: str | None = None
    """The object's noun (``mug``) from its meta.json description, when given."""
    description: str | None = None
    """The full meta.json description (``blue mug``), when given."""
    uv: np.ndarray | None = None
    """(M, 2) pixels of the object at this keyframe (RGB-only plans: its mask)."""


@dc.dataclass
class GraspNode:
    contact_W: np.ndarray | None
    """(3,) the hand's contact point with the object it holds, m; None when the
    hand is not in view."""
    closed: bool
    """Whether the grip is closed (the hand holds an object)."""
    object_id: str | None = None
    """The object in the hand, if any."""
    contact_uv: np.ndarray | None = None
    """(2,) the contact point in the image, px."""


@dc.dataclass
class PointNode:
    object_id: str
    keypoints_W: np.ndarray
    """(K, 3) the object's keypoints at this keyframe, m."""
    trajectory_W: np.ndarray
    """(T, K, 3) keypoints from this keyframe to the next (T frames), m."""
    visible: np.ndarray
    """(T, K) whether each keypoint is seen in each of those frames."""
    uv: np.ndarray
    """(T, K, 2) the keypoints' pixels in those frames."""
    poses_W: np.ndarray | None = None
    """(T, 4, 4) the object's rigid motion from this keyframe to each of
    those frames, in the table frame W: X_t maps a point of the object at
    the keyframe to where it is at frame t (X_0 = I; translations in m). The
    paper's 6-DoF point node; None where the plan has no metric motion."""


@dc.dataclass
class Oog:
    """The Open-world Object Graph of one keyframe."""

    frame: int
    objects: list[ObjectNode]
    grasp: GraspNode
    points: list[PointNode]
    object_contacts: list[tuple[str, str]]
    """Pairs of object ids in contact (sorted pair, sorted list)."""
    hand_contacts: list[str]
    """Object ids in contact with the hand."""

    def object(self, object_id: str) -> ObjectNode:
        for node in self.objects:
            if node.id == object_id:
                return node
        raise KeyError(object_id)

    def point_node(self, object_id: str) -> PointNode:
        for node in self.points:
            if node.object_id == object_id:
                return node
        raise KeyError(object_id)


@dc.dataclass
class Step:
    """What happens from keyframe ``index`` to ``index + 1``."""

    target: str
    reference: str | None
    start_frame: int
    end_frame: int
    grip: str
    """``closed`` or ``open``: the grip while the target moves."""
    release: bool = True
    """Whether the hand lets go of the target after the step (False: the video
    ends with the target still in the hand, e.g. pouring)."""


@dc.dataclass(frozen=True)
class MetricLift:
    """How an RGB-only plan got its metric 3D (saved with the plan)."""

    normal_source: str
    """Where the table's normal came from (the discs' names, or the assumed pitch)."""
    normal_sigma_deg: float
    """Its estimated uncertainty, deg."""
    scale_source: str
    """Where the scale came from (size priors, hand landmarks, or the assumed height)."""
    scale_relative_sigma: float
    """Its estimated relative uncertainty (0.1: 10 %)."""
    camera_height: float
    """The camera's height above the table, m, as estimated."""

    def describe(self) -> str:
        return (f"table normal from {self.normal_source} (+-{self.normal_sigma_deg:.1f} deg); "
                f"scale from {self.scale_source} (+-{100 * self.scale_relative_sigma:.0f} %), "
                f"camera {self.camera_height:.2f} m above the table")


@dc.dataclass
class ManipulationPlan:
    oogs: list[Oog]
    steps: list[Step]
    num_frames: int
    fps: float
    X_WC: np.ndarray
    """(4, 4) the demo camera's pose in the table frame W."""
    K: np.ndarray
    """(3, 3) the demo camera's intrinsics, px."""
    has_depth: bool
    object_p_C: dict[str, list[float] | None]
    """Each object's centroid at frame 0 in the camera frame, m (None RGB-only)."""
    source: str = ""
    """The demonstration folder the plan came from."""
    notes: list[str] = dc.field(default_factory=list)
    """Documented degradations (an object left the view, depth filled, ...)."""
    lift: MetricLift | None = None
    """RGB-only plans with metric 3D: how the plane and scale were estimated."""

    @property
    def keyframes(self) -> list[int]:
        return [g.frame for g in self.oogs]

    @property
    def object_ids(self) -> list[str]:
        return [o.id for o in self.oogs[0].objects] if self.oogs else []

    def summary_json(self) -> dict:
        """The ``orion-plan-summary/1`` record that any tool can score."""
        names = {o.id: o.name for o in self.oogs[0].objects} if self.oogs else {}
        return {
            "format": "orion-plan-summary/1",
            "frames": self.num_frames,
            "keyframes": self.keyframes,
            "objects": [{"id": i, "name": names.get(i),
                         "p_C": None if self.object_p_C.get(i) is None
                         else [round(float(v), 5) for v in self.object_p_C[i]]}
                        for i in self.object_ids],
            "steps": [{"target": s.target, "reference": s.reference,
                       "start_frame": s.start_frame, "end_frame": s.end_frame, "grip": s.grip}
                      for s in self.steps],
        }


# ----------------------------------------------------------------------------
# Save / load
# ----------------------------------------------------------------------------

def _plan_document(plan: ManipulationPlan) -> tuple[dict, dict[str, np.ndarray]]:
    """plan.json's value and arrays.npz's arrays (by name) of ``plan``."""
    arrays: dict[str, np.ndarray] = {}

    def put(name: str, value) -> str:
        base, n = name, 1
        while name in arrays:  # Two objects of one id: the check names them, not this.
            n += 1
            name = f"{base}~{n}"
        arrays[name] = np.asarray(value)
        return name

    def opt(name: str, value) -> str | None:
        return None if value is None else put(name, value)

    oogs = []
    for k, g in enumerate(plan.oogs):
        oogs.append({
            "frame": g.frame,
            "objects": [{"id": o.id, "name": o.name, "description": o.description,
                         "points_W": put(f"oog{k}/{o.id}/points_W", o.points_W),
                         "colors": put(f"oog{k}/{o.id}/colors", o.colors),
                         "uv": opt(f"oog{k}/{o.id}/object_uv", o.uv)}
                        for o in g.objects],
            "grasp": {"contact_W": opt(f"oog{k}/grasp/contact_W", g.grasp.contact_W),
                      "contact_uv": opt(f"oog{k}/grasp/contact_uv", g.grasp.contact_uv),
                      "closed": bool(g.grasp.closed), "object_id": g.grasp.object_id},
            "points": [{"object_id": p.object_id,
                        "keypoints_W": put(f"oog{k}/{p.object_id}/keypoints_W", p.keypoints_W),
                        "trajectory_W": put(f"oog{k}/{p.object_id}/trajectory_W", p.trajectory_W),
                        "visible": put(f"oog{k}/{p.object_id}/visible", p.visible),
                        "uv": put(f"oog{k}/{p.object_id}/uv", p.uv),
                        "poses_W": opt(f"oog{k}/{p.object_id}/poses_W", p.poses_W)}
                       for p in g.points],
            "object_contacts": [list(c) for c in g.object_contacts],
            "hand_contacts": list(g.hand_contacts),
        })
    doc = {
        "format": PLAN_FORMAT,
        "source": plan.source,
        "num_frames": plan.num_frames,
        "fps": plan.fps,
        "has_depth": plan.has_depth,
        "X_WC": put("X_WC", plan.X_WC),
        "K": put("K", plan.K),
        "object_p_C": plan.object_p_C,
        "steps": [dc.asdict(s) for s in plan.steps],
        "oogs": oogs,
        "notes": plan.notes,
        **({"lift": dc.asdict(plan.lift)} if plan.lift is not None else {}),
    }
    return doc, arrays


def _plain(value):
    """A numpy scalar or array as the Python value JSON can hold."""
    if isinstance(value, (np.generic, np.ndarray)):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not a JSON value")


def _checked_document(plan: ManipulationPlan, path: Path | str,
                      refusal: str) -> tuple[str, dict[str, np.ndarray]]:
    """plan.json's text and the arrays of ``plan`` as they would be written to
    the folder ``path``, checked as ``load_plan`` checks them; a
    ``PlanFormatError`` starting with ``refusal`` otherwise."""
    doc, arrays = _plan_document(plan)
    try:
        text = json.dumps(doc, indent=1, default=_plain) + "\n"
        check_plan(json.loads(text), arrays, Path(path) / "plan.json", Path(path) / "arrays.npz")
    except (OrionError, TypeError, ValueError) as e:
        raise PlanFormatError(f"{refusal}: {e}") from None
    return text, arrays


def is_plan_folder(path: str | Path) -> bool:
    """Whether ``path`` is a plan folder this project wrote: a plan.json whose
    ``format`` is ``orion-plan/...``."""
    path = Path(path)
    if not path.is_dir() or path.is_symlink():
        return False
    try:
        value = read_json(path / "plan.json")
    except OrionError:
        return False
    return isinstance(value, dict) and str(value.get("format", "")).startswith("orion-plan/")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def save_plan(plan: ManipulationPlan, path: str | Path, overwrite: bool = False,
              extra: Callable[[Path], object] | None = None, flag: str = "--out") -> Path:
    """Writes ``plan`` to the folder ``path`` (plan.json + arrays.npz, and
    what ``extra(folder)`` adds: pictures). A plan ``load_plan`` would reject
    is refused before anything is written; the folder is staged beside
    ``path`` and moved in whole (``files.replace_folder``). ``overwrite``
    replaces only a plan folder (``is_plan_folder``); ``flag`` names the
    option in the errors."""
    from orion_drake.files import check_replaceable, replace_folder

    path = Path(path)
    text, arrays = _checked_document(plan, path, f"cannot save the plan to {path}")
    check_replaceable(path, is_plan_folder, "plan folder", overwrite, flag)
    path.parent.mkdir(parents=True, exist_ok=True)
    staged = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.tmp-"))
    try:
        os.chmod(staged, 0o777 & ~_umask())
        (staged / "plan.json").write_text(text, encoding="utf-8")
        np.savez_compressed(staged / "arrays.npz", **arrays)
        if extra is not None:
            extra(staged)
        replace_folder(staged, path)
    except BaseException:
        shutil.rmtree(staged, ignore_errors=True)
        raise
    return path


def _plan_from(doc: PlanDoc, arrays: dict[str, np.ndarray]) -> ManipulationPlan:
    """The plan of a validated plan.json and its arrays."""
    def opt(name: str | None) -> np.ndarray | None:
        return None if name is None else arrays[name]

    oogs = []
    for g in doc.oogs:
        grasp = g.grasp
        oogs.append(Oog(
            frame=g.frame,
            objects=[ObjectNode(o.id, arrays[o.points_W], arrays[o.colors], o.name,
                                o.description, opt(o.uv)) for o in g.objects],
            grasp=GraspNode(opt(grasp.contact_W), grasp.closed, grasp.object_id,
                            opt(grasp.contact_uv)),
            points=[PointNode(p.object_id, arrays[p.keypoints_W], arrays[p.trajectory_W],
                              arrays[p.visible], arrays[p.uv], opt(p.poses_W)) for p in g.points],
            object_contacts=[tuple(c) for c in g.object_contacts],
            hand_contacts=list(g.hand_contacts),
        ))
    return ManipulationPlan(
        oogs=oogs, steps=[Step(**s.model_dump()) for s in doc.steps],
        num_frames=doc.num_frames, fps=doc.fps, X_WC=arrays[doc.X_WC], K=arrays[doc.K],
        has_depth=doc.has_depth, object_p_C=dict(doc.object_p_C), source=doc.source,
        notes=list(doc.notes),
        lift=None if doc.lift is None else MetricLift(**doc.lift.model_dump()))


def _read_json_plan(path: Path):
    """The JSON value of the plan.json ``path`` (``schemas.common.read_json``)."""
    try:
        return read_json(path)
    except OrionError as e:
        raise PlanFormatError(str(e)) from None


def load_plan(path: str | Path) -> ManipulationPlan:
    """Reads a plan folder written by ``save_plan``, validated whole
    (``schemas.plan``): one ``PlanFormatError`` naming plan.json or
    arrays.npz and the field or array otherwise. An RGB-only plan loads (for
    ``plan show``); ``check_plan_for_policy`` refuses it to the robot."""
    path = Path(path)
    if not path.is_dir():
        raise PlanFormatError(f"{path}: {'not a folder' if path.exists() else 'no such plan folder'}")
    doc_path, npz_path = path / "plan.json", path / "arrays.npz"
    if not doc_path.exists():
        raise PlanFormatError(f"{doc_path}: missing (not a plan folder)")
    doc = check_document(_read_json_plan(doc_path), doc_path)
    arrays = read_npz(npz_path)
    check_arrays(doc, arrays, doc_path, npz_path)
    return _plan_from(doc, arrays)


def check_plan_for_policy(plan: ManipulationPlan, source: str | Path) -> None:
    """Refuses (one ``OrionError`` naming ``source``, the plan's folder or
    origin) a plan the robot policy cannot execute: one ``load_plan`` would
    reject (a plan built in memory is checked as ``save_plan`` checks it),
    one without depth (RGB-only: no 3D points), an object without points at
    some keyframe, no steps, or a step whose target has no 3D keypoint
    trajectory at its start keyframe."""
    _checked_document(plan, source, f"{source}: not a valid plan")
    need = "the robot policy needs a plan with metric 3D (from an RGB-D demonstration, or " \
        "lifted from an RGB-only one)"
    if not plan.has_depth and plan.lift is None:
        raise OrionError(f"{source}: an RGB-only plan without metric 3D (its objects have "
                         f"no 3D points); {need}")
    for k, g in enumerate(plan.oogs):
        for node in g.objects:
            if len(node.points_W) == 0:
                raise OrionError(f"{source}: object {node.id} has no 3D points at keyframe {k} "
                                 f"(frame {g.frame}); {need}")
    if not plan.steps:
        raise OrionError(f"{source}: the plan has no steps: nothing for the robot to do")
    index = {g.frame: k for k, g in enumerate(plan.oogs)}
    for l, step in enumerate(plan.steps):
        g = plan.oogs[index[step.start_frame]]
        nodes = [p for p in g.points if p.object_id == step.target]
        P = nodes[0].trajectory_W if nodes else np.zeros((0, 0, 3))
        if P.size == 0 or np.isnan(P).any():
            raise OrionError(f"{source}: step {l}: its target {step.target} has no 3D keypoint "
                             f"trajectory at frame {g.frame}; {need}")
