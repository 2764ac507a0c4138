"""Schemas of the demonstration folder format ``orion-demo/1``
(``shared/demo-format.md``): camera.json, meta.json, gt.json, and the
``metadata`` of a Record3D ``.r3d`` export.

The format allows extensions (a simulator adds ``X_WC`` to camera.json and its
own keys to gt.json), so unknown keys are kept, not refused. Every value is
checked strictly: a number is a JSON number (not a string, not a boolean),
finite and in range; a count is a JSON integer. What a field holds and its
unit are said where it is declared.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import ConfigDict, Field, field_validator

from orion_drake.schemas.common import Finite, Open

FORMAT = "orion-demo/1"
"""The format marker camera.json holds in its ``format`` field."""
MAX_IMAGE_SIDE = 8192
"""Largest width or height of a demonstration's frames, pixels."""
MAX_FPS = 1000.0
"""Largest frame rate a demonstration may state, frames per second."""
MAX_FRAMES = 100_000
"""Most frames a demonstration may have (55 minutes at 30 frames per second)."""
MAX_FOCAL_PX = 1.0e7
"""Largest focal length (fx, fy) and principal point offset (|cx|, |cy|), pixels."""
MAX_DEPTH_SCALE = 1.0
"""Largest depth scale, metres per depth unit."""


class _Demo(Open):
    """A demonstration schema: unknown keys kept, every value checked strictly
    (no string for a number, no number for a boolean)."""

    model_config = ConfigDict(strict=True)


Side = Annotated[int, Field(ge=1, le=MAX_IMAGE_SIDE)]
"""A frame's width or height, pixels."""
Focal = Annotated[Finite, Field(gt=0.0, le=MAX_FOCAL_PX)]
"""A focal length, pixels."""
Principal = Annotated[Finite, Field(ge=-MAX_FOCAL_PX, le=MAX_FOCAL_PX)]
"""A principal point coordinate, pixels."""
Fps = Annotated[Finite, Field(gt=0.0, le=MAX_FPS)]
"""A frame rate, frames per second."""
DepthScale = Annotated[Finite, Field(gt=0.0, le=MAX_DEPTH_SCALE)]
"""Metres per depth unit."""
FrameCount = Annotated[int, Field(ge=1, le=MAX_FRAMES)]
"""A number of frames."""
FrameIndex = Annotated[int, Field(ge=0, le=MAX_FRAMES)]
"""A frame number (0 is the first frame); an event may be at the video's length."""
Pose16 = Annotated[list[Finite], Field(min_length=16, max_length=16)]
"""A 4x4 pose, row-major, as 16 numbers (translation in metres)."""


def pose_4x4(value: Any) -> list[list[float]]:
    """``value`` as a 4x4 row-major pose (a list of 4 rows of 4 finite numbers,
    or 16 numbers); ValueError otherwise."""
    rows = value
    if isinstance(value, list) and len(value) == 16 and not any(isinstance(v, list) for v in value):
        rows = [value[4 * r:4 * r + 4] for r in range(4)]
    ok = (isinstance(rows, list) and len(rows) == 4
          and all(isinstance(r, list) and len(r) == 4 for r in rows)
          and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                  for r in rows for x in r))
    if not ok:
        raise ValueError("must be a 4x4 row-major list of finite numbers")
    return [[float(x) for x in r] for r in rows]


class CameraJson(_Demo):
    """camera.json: pinhole intrinsics (pixels), frame rate (1/s), depth scale
    (metres per unit, required when depth/ exists) and, from a simulator, the
    camera's pose ``X_WC`` (4x4 row-major, metres)."""

    format: Literal["orion-demo/1"]
    width: Side
    height: Side
    fx: Focal
    fy: Focal
    cx: Principal
    cy: Principal
    fps: Fps
    depth_scale: DepthScale | None = None
    X_WC: Any = None

    @field_validator("X_WC")
    @classmethod
    def _pose(cls, value: Any) -> Any:
        return None if value is None else pose_4x4(value)


class MetaJson(_Demo):
    """meta.json: word descriptions given with the video."""

    objects: list[str] = Field(default_factory=list)
    """One description per object, e.g. "blue mug"."""
    description: str = ""
    """What the person does, in words."""


class GtObject(_Demo):
    """One object's ground truth: its pose in each frame."""

    X_WO: list[Pose16]


class GtStep(_Demo):
    """One manipulation step's ground truth: the target, the object it ends on
    or in (None: none), and the frames of its events."""

    target: str
    reference: str | None
    motion_start_frame: FrameIndex
    motion_end_frame: FrameIndex
    grasp_frame: FrameIndex
    release_frame: FrameIndex


class GtHand(_Demo):
    """The hand's ground truth: whether it is closed, per frame."""

    grip_closed: list[bool]


class GtJson(_Demo):
    """gt.json (simulator only): object poses and hand state per frame, and the
    steps' events."""

    frames: FrameCount
    objects: dict[str, GtObject]
    steps: list[GtStep]
    hand: GtHand


def gt_problem(gt: GtJson, num_frames: int) -> str | None:
    """What makes ``gt`` inconsistent with itself or with a video of
    ``num_frames`` frames (a field and the problem), or None."""
    if gt.frames != num_frames:
        return f"frames: {gt.frames} but the video has {num_frames} frames"
    for name, obj in gt.objects.items():
        if len(obj.X_WO) != num_frames:
            return f"objects.{name}.X_WO: {len(obj.X_WO)} poses but the video has {num_frames} frames"
    if len(gt.hand.grip_closed) != num_frames:
        return (f"hand.grip_closed: {len(gt.hand.grip_closed)} values but the video has "
                f"{num_frames} frames")
    for k, step in enumerate(gt.steps):
        if step.target not in gt.objects:
            return f"steps[{k}].target: '{step.target}' is not in objects"
        if step.reference is not None and step.reference not in gt.objects:
            return f"steps[{k}].reference: '{step.reference}' is not in objects"
        for key in ("motion_start_frame", "motion_end_frame", "grasp_frame", "release_frame"):
            if getattr(step, key) > num_frames:
                return f"steps[{k}].{key}: {getattr(step, key)} is past the video's {num_frames} frames"
        if step.motion_start_frame > step.motion_end_frame:
            return f"steps[{k}]: motion_start_frame is after motion_end_frame"
    return None


class R3dMetadata(_Demo):
    """The ``metadata`` member of a Record3D ``.r3d`` export: colour size
    ``w`` x ``h`` and depth size ``dw`` x ``dh`` (pixels), frame rate ``fps``
    (1/s) and ``K``, the colour image's 3x3 intrinsic matrix stored
    column-major (pixels)."""

    w: Side
    h: Side
    dw: Side
    dh: Side
    fps: Fps
    K: Annotated[list[Finite], Field(min_length=9, max_length=9)]
