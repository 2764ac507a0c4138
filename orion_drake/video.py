"""Demonstration video folders in the ``orion-demo/1`` format.

The format (``shared/demo-format.md``)::

    DEMO/
      camera.json          required: intrinsics (px), fps, depth_scale (m per unit)
      rgb/000000.png ...   required (or rgb.mp4 instead): 8-bit RGB frames
      depth/000000.png ... optional: 16-bit depth, metres = value * depth_scale, 0 = none
      meta.json            optional: word descriptions of the objects and the task
      gt.json              optional: simulator ground truth (for scoring only)

``open_demo(path)`` returns a ``Demo`` that reads frames lazily; ``DemoWriter``
writes a folder through a temporary directory renamed at the end, so a failed
write leaves nothing behind. Every problem is a ``DemoFormatError`` whose message
names the file.
"""

from __future__ import annotations

import dataclasses as dc
import json
import os
import re
import shutil
import struct
import tempfile
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from orion_drake.errors import OrionError

FORMAT = "orion-demo/1"
_FRAME_RE = re.compile(r"^(\d{6})\.png$")
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# PNG colour types: 0 grey, 2 RGB, 3 palette, 4 grey+alpha, 6 RGBA.
_RGB_COLOUR_TYPES = {2: "RGB", 6: "RGBA"}


class DemoFormatError(OrionError):
    """A demonstration folder that does not follow the orion-demo/1 format."""


@dc.dataclass(frozen=True)
class CameraInfo:
    """Pinhole intrinsics (px), frame rate (1/s) and depth scale (m per unit)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    fps: float
    depth_scale: float | None = None
    X_WC: np.ndarray | None = None
    """Simulator only: 4x4 camera pose in the demo world, for scoring."""

    @property
    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_json(self) -> dict:
        out = {"format": FORMAT, "width": self.width, "height": self.height,
               "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "fps": self.fps}
        if self.depth_scale is not None:
            out["depth_scale"] = self.depth_scale
        if self.X_WC is not None:
            out["X_WC"] = np.asarray(self.X_WC, float).reshape(4, 4).tolist()
        return out

    @staticmethod
    def from_json(data: dict, source: str, need_depth_scale: bool) -> "CameraInfo":
        if not isinstance(data, dict):
            raise DemoFormatError(f"{source}: expected a JSON object")
        fmt = data.get("format")
        if fmt != FORMAT:
            raise DemoFormatError(f"{source}: field 'format' must be \"{FORMAT}\", got {fmt!r}")
        values = {}
        for key, kind in (("width", int), ("height", int), ("fx", float), ("fy", float),
                          ("cx", float), ("cy", float), ("fps", float)):
            if key not in data:
                raise DemoFormatError(f"{source}: missing field '{key}'")
            value = data[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise DemoFormatError(f"{source}: field '{key}' must be a number, got {value!r}")
            if kind is int and int(value) != value:
                raise DemoFormatError(f"{source}: field '{key}' must be an integer, got {value!r}")
            if value <= 0 and key not in ("cx", "cy"):
                raise DemoFormatError(f"{source}: field '{key}' must be positive, got {value!r}")
            values[key] = kind(value)
        depth_scale = data.get("depth_scale")
        if need_depth_scale and depth_scale is None:
            raise DemoFormatError(f"{source}: missing field 'depth_scale' (required with depth/)")
        if depth_scale is not None:
            if isinstance(depth_scale, bool) or not isinstance(depth_scale, (int, float)) \
                    or depth_scale <= 0:
                raise DemoFormatError(
                    f"{source}: field 'depth_scale' must be a positive number, got {depth_scale!r}")
            depth_scale = float(depth_scale)
        X_WC = data.get("X_WC")
        if X_WC is not None:
            try:
                X_WC = np.asarray(X_WC, float).reshape(4, 4)
            except (ValueError, TypeError):
                raise DemoFormatError(f"{source}: field 'X_WC' must be a 4x4 list") from None
        return CameraInfo(depth_scale=depth_scale, X_WC=X_WC, **values)


def png_header(path: Path) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) from a PNG's IHDR chunk, without
    decoding the image."""
    try:
        with open(path, "rb") as f:
            head = f.read(33)
    except OSError as e:
        raise DemoFormatError(f"{path}: cannot read ({e.strerror})") from None
    if len(head) < 33 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise DemoFormatError(f"{path}: not a PNG file")
    width, height, bit_depth, colour_type = struct.unpack(">IIBB", head[16:26])
    return width, height, bit_depth, colour_type


def _frame_files(folder: Path) -> list[Path]:
    """The frame files 000000.png ... of ``folder``, checked for gaps."""
    files = sorted(p for p in folder.iterdir() if _FRAME_RE.match(p.name))
    others = sorted(p.name for p in folder.iterdir()
                    if not _FRAME_RE.match(p.name) and not p.name.startswith("."))
    if others:
        raise DemoFormatError(
            f"{folder}: unexpected files {others[:3]} (frames are named 000000.png, 000001.png, ...)")
    for i, path in enumerate(files):
        if int(_FRAME_RE.match(path.name).group(1)) != i:
            raise DemoFormatError(f"{folder}: frame {i:06d}.png is missing (frames must have no gaps)")
    return files


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise DemoFormatError(f"{path}: invalid JSON ({e.msg} at line {e.lineno})") from None
    except OSError as e:
        raise DemoFormatError(f"{path}: cannot read ({e.strerror})") from None


class Demo:
    """A demonstration folder opened for reading. Frames are decoded on demand.

    ``camera``: intrinsics; ``num_frames``; ``has_depth``; ``meta`` and ``gt``
    (dicts or None). ``rgb(i)`` is (H, W, 3) uint8, ``depth(i)`` (H, W) float32
    metres with 0 where there is no reading.
    """

    def __init__(self, path: Path, camera: CameraInfo, rgb_files: list[Path] | None,
                 mp4: Path | None, num_frames: int, depth_files: list[Path] | None,
                 meta: dict | None, gt: dict | None):
        self.path = path
        self.camera = camera
        self._rgb_files = rgb_files
        self._mp4 = mp4
        self.num_frames = num_frames
        self._depth_files = depth_files
        self.meta = meta
        self.gt = gt
        self._capture = None
        self._next_index = None

    @property
    def has_depth(self) -> bool:
        return self._depth_files is not None

    @property
    def fps(self) -> float:
        return self.camera.fps

    def __len__(self) -> int:
        return self.num_frames

    def _check_index(self, i: int) -> int:
        if not -self.num_frames <= i < self.num_frames:
            raise IndexError(f"{self.path}: frame {i} out of range (0..{self.num_frames - 1})")
        return i % self.num_frames

    def rgb(self, i: int) -> np.ndarray:
        i = self._check_index(i)
        if self._rgb_files is not None:
            path = self._rgb_files[i]
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if image is None or image.dtype != np.uint8 or image.ndim != 3:
                raise DemoFormatError(f"{path}: not an 8-bit RGB PNG")
            image = cv2.cvtColor(image, cv2.COLOR_BGRA2RGB if image.shape[2] == 4 else cv2.COLOR_BGR2RGB)
        else:
            image = self._read_mp4_frame(i)
        if image.shape[:2] != (self.camera.height, self.camera.width):
            raise DemoFormatError(
                f"{self._frame_name(i)}: size {image.shape[1]}x{image.shape[0]} differs from "
                f"camera.json ({self.camera.width}x{self.camera.height})")
        return image

    def _frame_name(self, i: int) -> str:
        return str(self._rgb_files[i]) if self._rgb_files is not None else f"{self._mp4} frame {i}"

    def _read_mp4_frame(self, i: int) -> np.ndarray:
        if self._capture is None or self._next_index != i:
            if self._capture is None:
                self._capture = cv2.VideoCapture(str(self._mp4))
            self._capture.set(cv2.CAP_PROP_POS_FRAMES, i)
        ok, frame = self._capture.read()
        if not ok:
            raise DemoFormatError(f"{self._mp4}: cannot decode frame {i}")
        self._next_index = i + 1
        return cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)

    def depth(self, i: int) -> np.ndarray:
        if not self.has_depth:
            raise DemoFormatError(f"{self.path}: RGB-only demonstration (no depth/ folder)")
        i = self._check_index(i)
        path = self._depth_files[i]
        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
            raise DemoFormatError(f"{path}: not a 16-bit single-channel PNG")
        if raw.shape != (self.camera.height, self.camera.width):
            raise DemoFormatError(
                f"{path}: size {raw.shape[1]}x{raw.shape[0]} differs from camera.json "
                f"({self.camera.width}x{self.camera.height})")
        return raw.astype(np.float32) * np.float32(self.camera.depth_scale)

    def frames(self, start: int = 0, stop: int | None = None) -> Iterator[tuple[int, np.ndarray, np.ndarray | None]]:
        """Yields (index, rgb, depth or None) in order, decoding one frame at a time."""
        stop = self.num_frames if stop is None else min(stop, self.num_frames)
        for i in range(start, stop):
            yield i, self.rgb(i), self.depth(i) if self.has_depth else None

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _count_mp4_frames(path: Path) -> tuple[int, int, int]:
    """(frames, width, height) of an mp4, counted by decoding (container counts
    are unreliable)."""
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise DemoFormatError(f"{path}: cannot open the video (unreadable or not a video)")
    count, size = 0, None
    try:
        while True:
            ok = capture.grab()
            if not ok:
                break
            if size is None:
                ok, frame = capture.retrieve()
                if not ok:
                    break
                size = frame.shape[1], frame.shape[0]
            count += 1
    finally:
        capture.release()
    if count == 0 or size is None:
        raise DemoFormatError(f"{path}: the video has no decodable frames")
    return count, size[0], size[1]


def open_demo(path: str | Path, check_all_frames: bool = True) -> Demo:
    """Opens and checks a demonstration folder.

    Checks camera.json, that frames exist with no gaps, that rgb and depth have
    the same count, and (``check_all_frames``, from the PNG headers only, fast)
    that every frame has the camera's size and depth frames are 16-bit.
    """
    path = Path(path)
    if not path.is_dir():
        raise DemoFormatError(f"{path}: not a demonstration folder (no such directory)")
    camera_path = path / "camera.json"
    if not camera_path.is_file():
        raise DemoFormatError(f"{camera_path}: missing (every demonstration needs camera.json)")
    depth_dir = path / "depth"
    has_depth = depth_dir.is_dir()
    camera = CameraInfo.from_json(_read_json(camera_path), str(camera_path), has_depth)

    rgb_dir, mp4 = path / "rgb", path / "rgb.mp4"
    rgb_files = None
    if rgb_dir.is_dir():
        if mp4.exists():
            raise DemoFormatError(f"{path}: has both rgb/ and rgb.mp4 (use one)")
        rgb_files = _frame_files(rgb_dir)
        num_frames = len(rgb_files)
        if num_frames == 0:
            raise DemoFormatError(f"{rgb_dir}: no frames (the video is empty)")
        for i, f in enumerate(rgb_files if check_all_frames else rgb_files[:1]):
            w, h, bits, colour = png_header(f)
            if bits != 8 or colour not in _RGB_COLOUR_TYPES:
                raise DemoFormatError(f"{f}: must be an 8-bit RGB PNG (bit depth {bits}, colour type {colour})")
            if (w, h) != (camera.width, camera.height):
                raise DemoFormatError(
                    f"{f}: size {w}x{h} differs from camera.json ({camera.width}x{camera.height})")
    elif mp4.is_file():
        num_frames, w, h = _count_mp4_frames(mp4)
        if (w, h) != (camera.width, camera.height):
            raise DemoFormatError(
                f"{mp4}: size {w}x{h} differs from camera.json ({camera.width}x{camera.height})")
    else:
        raise DemoFormatError(f"{path}: missing rgb/ (or rgb.mp4): a demonstration needs its colour frames")

    depth_files = None
    if has_depth:
        depth_files = _frame_files(depth_dir)
        if len(depth_files) != num_frames:
            raise DemoFormatError(
                f"{depth_dir}: {len(depth_files)} depth frames but {num_frames} rgb frames "
                "(counts must match)")
        for f in depth_files if check_all_frames else depth_files[:1]:
            w, h, bits, colour = png_header(f)
            if bits != 16 or colour != 0:
                raise DemoFormatError(
                    f"{f}: depth must be a 16-bit single-channel PNG (bit depth {bits}, colour type {colour})")
            if (w, h) != (camera.width, camera.height):
                raise DemoFormatError(
                    f"{f}: size {w}x{h} differs from the rgb frames ({camera.width}x{camera.height})")

    meta = _read_json(path / "meta.json") if (path / "meta.json").is_file() else None
    if meta is not None:
        _check_meta(meta, path / "meta.json")
    gt = _read_json(path / "gt.json") if (path / "gt.json").is_file() else None
    if gt is not None:
        _check_gt(gt, path / "gt.json", num_frames)
    return Demo(path, camera, rgb_files, mp4 if rgb_files is None else None, num_frames,
                depth_files, meta, gt)


def _check_meta(meta, source: Path) -> None:
    if not isinstance(meta, dict):
        raise DemoFormatError(f"{source}: expected a JSON object")
    objects = meta.get("objects", [])
    if not isinstance(objects, list) or not all(isinstance(o, str) for o in objects):
        raise DemoFormatError(f"{source}: field 'objects' must be a list of strings")
    if "description" in meta and not isinstance(meta["description"], str):
        raise DemoFormatError(f"{source}: field 'description' must be a string")


def _check_gt(gt, source: Path, num_frames: int) -> None:
    if not isinstance(gt, dict):
        raise DemoFormatError(f"{source}: expected a JSON object")
    for key in ("frames", "objects", "steps", "hand"):
        if key not in gt:
            raise DemoFormatError(f"{source}: missing field '{key}'")
    if gt["frames"] != num_frames:
        raise DemoFormatError(f"{source}: field 'frames' is {gt['frames']} but the video has {num_frames}")
    for name, obj in gt["objects"].items():
        poses = obj.get("X_WO") if isinstance(obj, dict) else None
        if not isinstance(poses, list) or len(poses) != num_frames \
                or any(not isinstance(p, list) or len(p) != 16 for p in poses):
            raise DemoFormatError(
                f"{source}: objects.{name}.X_WO must hold {num_frames} lists of 16 numbers")
    for k, step in enumerate(gt["steps"]):
        for key in ("target", "reference", "motion_start_frame", "motion_end_frame",
                    "grasp_frame", "release_frame"):
            if key not in step:
                raise DemoFormatError(f"{source}: steps[{k}] misses field '{key}'")
        if step["target"] not in gt["objects"]:
            raise DemoFormatError(f"{source}: steps[{k}].target '{step['target']}' is not in objects")
    grip = gt["hand"].get("grip_closed") if isinstance(gt["hand"], dict) else None
    if not isinstance(grip, list) or len(grip) != num_frames:
        raise DemoFormatError(f"{source}: hand.grip_closed must hold {num_frames} booleans")


class DemoWriter:
    """Writes a demonstration folder; nothing appears at ``path`` until
    ``close()`` renames the finished temporary folder into place.

    Use as a context manager: an exception inside the block removes the
    temporary folder and leaves ``path`` untouched.
    """

    def __init__(self, path: str | Path, camera: CameraInfo, with_depth: bool,
                 overwrite: bool = False, rgb_mp4: Path | None = None):
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise OrionError(f"{self.path}: already exists (pass overwrite to replace it)")
        if with_depth and camera.depth_scale is None:
            raise OrionError("DemoWriter: depth needs camera.depth_scale")
        self.camera = camera
        self.with_depth = with_depth
        self.overwrite = overwrite
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = Path(tempfile.mkdtemp(dir=self.path.parent, prefix=f".{self.path.name}.tmp-"))
        self._count = 0
        self._mp4 = rgb_mp4
        if rgb_mp4 is not None:
            shutil.copyfile(rgb_mp4, self._tmp / "rgb.mp4")
        else:
            (self._tmp / "rgb").mkdir()
        if with_depth:
            (self._tmp / "depth").mkdir()

    @property
    def num_frames(self) -> int:
        return self._count

    def add_frame(self, rgb: np.ndarray, depth_m: np.ndarray | None = None) -> None:
        """Appends one frame: ``rgb`` (H, W, 3) uint8; ``depth_m`` (H, W) metres,
        0 / NaN / inf / out of range meaning no reading."""
        if self._mp4 is not None:
            raise OrionError("DemoWriter: frames come from rgb.mp4; add depth with add_depth")
        c = self.camera
        if rgb.shape != (c.height, c.width, 3) or rgb.dtype != np.uint8:
            raise OrionError(f"DemoWriter: rgb frame must be ({c.height}, {c.width}, 3) uint8, "
                             f"got {rgb.shape} {rgb.dtype}")
        name = f"{self._count:06d}.png"
        if not cv2.imwrite(str(self._tmp / "rgb" / name), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
            raise OrionError(f"DemoWriter: cannot write {self._tmp / 'rgb' / name}")
        if self.with_depth:
            if depth_m is None:
                raise OrionError("DemoWriter: this demonstration has depth; pass depth_m")
            self._write_depth(name, depth_m)
        elif depth_m is not None:
            raise OrionError("DemoWriter: RGB-only demonstration; depth_m must be None")
        self._count += 1

    def add_depth(self, depth_m: np.ndarray) -> None:
        """Appends one depth frame to a demonstration whose colour is rgb.mp4."""
        if self._mp4 is None or not self.with_depth:
            raise OrionError("DemoWriter: add_depth is for rgb.mp4 demonstrations with depth")
        self._write_depth(f"{self._count:06d}.png", depth_m)
        self._count += 1

    def _write_depth(self, name: str, depth_m: np.ndarray) -> None:
        c = self.camera
        if depth_m.shape != (c.height, c.width):
            raise OrionError(f"DemoWriter: depth frame must be ({c.height}, {c.width}), got {depth_m.shape}")
        depth_units = encode_depth(depth_m, c.depth_scale)
        if not cv2.imwrite(str(self._tmp / "depth" / name), depth_units):
            raise OrionError(f"DemoWriter: cannot write depth frame {name}")

    def write_json(self, name: str, data: dict) -> None:
        """Writes meta.json or gt.json."""
        if name not in ("meta.json", "gt.json"):
            raise OrionError(f"DemoWriter: unknown file {name} (meta.json or gt.json)")
        (self._tmp / name).write_text(json.dumps(data, separators=(",", ":")) + "\n")

    def close(self) -> Path:
        """Writes camera.json and moves the folder into place."""
        (self._tmp / "camera.json").write_text(json.dumps(self.camera.to_json(), indent=1) + "\n")
        if self.path.exists():
            backup = self.path.with_name(f".{self.path.name}.old-{os.getpid()}")
            os.replace(self.path, backup)
            os.replace(self._tmp, self.path)
            shutil.rmtree(backup, ignore_errors=True)
        else:
            os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False


def encode_depth(depth_m: np.ndarray, depth_scale: float) -> np.ndarray:
    """Metres to the format's uint16 units; invalid or out-of-range readings -> 0."""
    depth = np.asarray(depth_m, np.float64)
    units = np.where(np.isfinite(depth) & (depth > 0), np.round(depth / depth_scale), 0)
    units[units > np.iinfo(np.uint16).max] = 0
    return units.astype(np.uint16)


def validate_demo(path: str | Path) -> dict:
    """Checks a folder completely: structure and headers, then every frame
    decoded once. Returns a short report; raises ``DemoFormatError``."""
    with open_demo(path) as demo:
        for i in range(demo.num_frames):
            demo.rgb(i)
            if demo.has_depth:
                demo.depth(i)
        return {"path": str(demo.path), "frames": demo.num_frames, "fps": demo.fps,
                "width": demo.camera.width, "height": demo.camera.height,
                "depth": demo.has_depth, "meta": demo.meta is not None, "gt": demo.gt is not None}
