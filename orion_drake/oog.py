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
gives. ``save_plan`` writes to a temporary folder and renames it.
"""

from __future__ import annotations

import dataclasses as dc
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from orion_drake.errors import OrionError

PLAN_FORMAT = "orion-plan/1"


class PlanFormatError(OrionError):
    """A plan folder that cannot be read."""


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

def save_plan(plan: ManipulationPlan, path: str | Path, overwrite: bool = False) -> Path:
    """Writes ``plan`` to the folder ``path`` (plan.json + arrays.npz)."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise OrionError(f"{path}: already exists (pass overwrite to replace it)")
    arrays: dict[str, np.ndarray] = {}

    def put(name: str, value) -> str:
        arrays[name] = np.asarray(value)
        return name

    oogs = []
    for k, g in enumerate(plan.oogs):
        oogs.append({
            "frame": g.frame,
            "objects": [{"id": o.id, "name": o.name, "description": o.description,
                         "points_W": put(f"oog{k}/{o.id}/points_W", o.points_W),
                         "colors": put(f"oog{k}/{o.id}/colors", o.colors),
                         "uv": None if o.uv is None else put(f"oog{k}/{o.id}/uv", o.uv)}
                        for o in g.objects],
            "grasp": {"contact_W": None if g.grasp.contact_W is None
                      else put(f"oog{k}/grasp/contact_W", g.grasp.contact_W),
                      "contact_uv": None if g.grasp.contact_uv is None
                      else put(f"oog{k}/grasp/contact_uv", g.grasp.contact_uv),
                      "closed": bool(g.grasp.closed), "object_id": g.grasp.object_id},
            "points": [{"object_id": p.object_id,
                        "keypoints_W": put(f"oog{k}/{p.object_id}/keypoints_W", p.keypoints_W),
                        "trajectory_W": put(f"oog{k}/{p.object_id}/trajectory_W", p.trajectory_W),
                        "visible": put(f"oog{k}/{p.object_id}/visible", p.visible),
                        "uv": put(f"oog{k}/{p.object_id}/uv", p.uv)}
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
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.tmp-"))
    try:
        (tmp / "plan.json").write_text(json.dumps(doc, indent=1) + "\n")
        np.savez_compressed(tmp / "arrays.npz", **arrays)
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return path


def load_plan(path: str | Path) -> ManipulationPlan:
    """Reads a plan folder written by ``save_plan``."""
    path = Path(path)
    doc_path, npz_path = path / "plan.json", path / "arrays.npz"
    for p in (doc_path, npz_path):
        if not p.is_file():
            raise PlanFormatError(f"{p}: missing (not a plan folder)")
    try:
        doc = json.loads(doc_path.read_text())
    except json.JSONDecodeError as e:
        raise PlanFormatError(f"{doc_path}: invalid JSON ({e.msg})") from None
    if doc.get("format") != PLAN_FORMAT:
        raise PlanFormatError(f"{doc_path}: field 'format' must be \"{PLAN_FORMAT}\", "
                              f"got {doc.get('format')!r}")
    try:
        with np.load(npz_path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except Exception as e:
        raise PlanFormatError(f"{npz_path}: cannot read ({e})") from None

    def get(name):
        if name not in arrays:
            raise PlanFormatError(f"{npz_path}: missing array '{name}'")
        return arrays[name]

    try:
        oogs = []
        for g in doc["oogs"]:
            grasp = g["grasp"]
            oogs.append(Oog(
                frame=int(g["frame"]),
                objects=[ObjectNode(o["id"], get(o["points_W"]), get(o["colors"]), o["name"],
                                    o.get("description"),
                                    None if o.get("uv") is None else get(o["uv"]))
                         for o in g["objects"]],
                grasp=GraspNode(None if grasp["contact_W"] is None else get(grasp["contact_W"]),
                                bool(grasp["closed"]), grasp["object_id"],
                                None if grasp.get("contact_uv") is None else get(grasp["contact_uv"])),
                points=[PointNode(p["object_id"], get(p["keypoints_W"]), get(p["trajectory_W"]),
                                  get(p["visible"]), get(p["uv"])) for p in g["points"]],
                object_contacts=[tuple(c) for c in g["object_contacts"]],
                hand_contacts=list(g["hand_contacts"]),
            ))
        return ManipulationPlan(
            oogs=oogs, steps=[Step(**s) for s in doc["steps"]],
            num_frames=int(doc["num_frames"]), fps=float(doc["fps"]),
            X_WC=get(doc["X_WC"]), K=get(doc["K"]), has_depth=bool(doc["has_depth"]),
            object_p_C=doc["object_p_C"], source=doc.get("source", ""),
            notes=list(doc.get("notes", [])))
    except (KeyError, TypeError) as e:
        raise PlanFormatError(f"{doc_path}: missing or malformed field {e}") from None
