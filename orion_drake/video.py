"""Demonstration video folders in the ``orion-demo/1`` format.

The format (``shared/demo-format.md``)::

    DEMO/
      camera.json          required: intrinsics (px), fps, depth_scale (m per unit)
      rgb/000000.png ...   required (or rgb.mp4 instead): 8-bit RGB frames
      depth/000000.png ... optional: 16-bit depth, metres = value * depth_scale, 0 = none
      meta.json            optional: word descriptions of the objects and the task
      gt.json              optional: simulator ground truth (for scoring only)

``open_demo(path)`` checks the whole folder (every JSON file against its schema
in ``orion_drake.schemas.demo``, every frame's PNG header, the counts and sizes
against camera.json) and returns a ``Demo`` that decodes frames lazily.
``DemoWriter`` refuses what the reader would refuse and writes a folder through
a temporary directory renamed at the end, so a failed write leaves nothing
behind. Every problem is a ``DemoFormatError`` whose message names the file.
"""

from __future__ import annotations

import dataclasses as dc
import functools
import json
import re
import shutil
import struct
import tempfile
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from orion_drake.errors import OrionError
from orion_drake.files import check_apart, check_replaceable, replace_folder
from orion_drake.schemas.common import read_json, validated
from orion_drake.schemas.demo import (
    FORMAT,
    MAX_FRAMES,
    MAX_IMAGE_SIDE,
    CameraJson,
    GtJson,
    MetaJson,
    gt_problem,
)

_FRAME_RE = re.compile(r"^([0-9]{6})\.png$", re.ASCII)
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# PNG colour types: 0 grey, 2 RGB, 3 palette, 4 grey+alpha, 6 RGBA.
_RGB_COLOUR_TYPES = {2: "RGB", 6: "RGBA"}


class DemoFormatError(OrionError):
    """A demonstration folder that does not follow the orion-demo/1 format."""


def check_schema(schema, value, source):
    """``value`` validated as ``schema`` (a ``DemoFormatError`` naming ``source``
    and the field otherwise)."""
    try:
        return validated(schema, value, source)
    except DemoFormatError:
        raise
    except OrionError as e:
        raise DemoFormatError(str(e)) from None


def _load(schema, path: Path):
    """(raw JSON value, validated model) of the JSON file ``path``."""
    try:
        value = read_json(path)
    except DemoFormatError:
        raise
    except OrionError as e:
        raise DemoFormatError(str(e)) from None
    return value, check_schema(schema, value, path)


def _plain(x):
    """A numpy scalar as the Python number JSON writes; anything else as is."""
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    return x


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
        """camera.json's content (not checked: see ``check``)."""
        out = {"format": FORMAT, **{k: _plain(getattr(self, k)) for k in
                                    ("width", "height", "fx", "fy", "cx", "cy", "fps")}}
        if self.depth_scale is not None:
            out["depth_scale"] = _plain(self.depth_scale)
        if self.X_WC is not None:
            try:
                out["X_WC"] = np.asarray(self.X_WC, float).reshape(4, 4).tolist()
            except (ValueError, TypeError):
                out["X_WC"] = repr(self.X_WC)[:40]  # Refused by the schema.
        return out

    def check(self, source: str, need_depth_scale: bool = False) -> None:
        """Refuses (``DemoFormatError`` naming ``source``) a camera that
        camera.json could not hold."""
        CameraInfo.from_json(self.to_json(), source, need_depth_scale)

    @staticmethod
    def from_json(data, source: str, need_depth_scale: bool) -> CameraInfo:
        """The camera of camera.json's content ``data`` (``DemoFormatError``
        naming ``source`` and the field when it breaks the format)."""
        cam = check_schema(CameraJson, data, source)
        if need_depth_scale and cam.depth_scale is None:
            raise DemoFormatError(f"{source}: depth_scale: required when depth/ exists")
        return CameraInfo(width=cam.width, height=cam.height, fx=cam.fx, fy=cam.fy, cx=cam.cx,
                          cy=cam.cy, fps=cam.fps, depth_scale=cam.depth_scale,
                          X_WC=None if cam.X_WC is None else np.asarray(cam.X_WC, float))


def is_demo_folder(path: Path) -> bool:
    """Whether ``path`` is a folder whose camera.json holds the orion-demo
    format marker (a demonstration folder, which ``--overwrite`` may replace)."""
    try:
        data = read_json(Path(path) / "camera.json")
    except OrionError:
        return False
    return isinstance(data, dict) and data.get("format") == FORMAT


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


def check_png(path: Path, camera: CameraInfo, depth: bool) -> None:
    """Refuses a frame file whose PNG header breaks the format: colour 8-bit
    RGB(A), depth 16-bit single channel, both of camera.json's size."""
    w, h, bits, colour = png_header(path)
    if depth and (bits != 16 or colour != 0):
        raise DemoFormatError(
            f"{path}: depth must be a 16-bit single-channel PNG (bit depth {bits}, colour type {colour})")
    if not depth and (bits != 8 or colour not in _RGB_COLOUR_TYPES):
        raise DemoFormatError(f"{path}: must be an 8-bit RGB PNG (bit depth {bits}, colour type {colour})")
    if (w, h) != (camera.width, camera.height):
        raise DemoFormatError(
            f"{path}: size {w}x{h} differs from camera.json ({camera.width}x{camera.height})")


def _frame_files(folder: Path) -> list[Path]:
    """The frame files 000000.png ... of ``folder``, checked for gaps."""
    if not folder.is_dir():
        raise DemoFormatError(f"{folder}: not a folder (frames go in {folder.name}/000000.png, ...)")
    try:
        entries = [p for p in folder.iterdir() if not p.name.startswith(".")]
    except OSError as e:
        raise DemoFormatError(f"{folder}: cannot list ({e.strerror})") from None
    files = sorted(p for p in entries if _FRAME_RE.match(p.name))
    others = sorted(p.name for p in entries if not _FRAME_RE.match(p.name))
    if others:
        raise DemoFormatError(
            f"{folder}: unexpected files {others[:3]} (frames are named 000000.png, 000001.png, ...)")
    if len(files) > MAX_FRAMES:
        raise DemoFormatError(f"{folder}: {len(files)} frames, more than the {MAX_FRAMES} allowed")
    for i, path in enumerate(files):
        if int(_FRAME_RE.match(path.name).group(1)) != i:
            raise DemoFormatError(f"{folder}: frame {i:06d}.png is missing (frames must have no gaps)")
    if not files:
        raise DemoFormatError(f"{folder}: no frames (the video is empty)")
    return files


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
            check_png(path, self.camera, depth=False)  # Before decoding: a bounded size.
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
                if not self._capture.isOpened():
                    raise DemoFormatError(f"{self._mp4}: cannot open the video")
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
        check_png(path, self.camera, depth=True)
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


@functools.lru_cache(maxsize=8)
def _count_mp4_cached(path: str, size: int, mtime_ns: int) -> tuple[int, int, int]:
    capture = cv2.VideoCapture(path)
    if not capture.isOpened():
        raise DemoFormatError(f"{path}: cannot open the video (unreadable or not a video)")
    count, size_wh = 0, None
    try:
        stated = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        if max(stated) > MAX_IMAGE_SIDE:
            raise DemoFormatError(f"{path}: frames of {stated[0]}x{stated[1]} pixels, more than the "
                                  f"{MAX_IMAGE_SIDE} a side may have")
        while capture.grab():
            if size_wh is None:
                ok, frame = capture.retrieve()
                if not ok:
                    break
                size_wh = frame.shape[1], frame.shape[0]
            count += 1
            if count > MAX_FRAMES:
                raise DemoFormatError(f"{path}: more than the {MAX_FRAMES} frames a video may have")
    finally:
        capture.release()
    if count == 0 or size_wh is None:
        raise DemoFormatError(f"{path}: the video has no decodable frames")
    if max(size_wh) > MAX_IMAGE_SIDE:
        raise DemoFormatError(f"{path}: frames of {size_wh[0]}x{size_wh[1]} pixels, more than the "
                              f"{MAX_IMAGE_SIDE} a side may have")
    return count, size_wh[0], size_wh[1]


def _count_mp4_frames(path: Path) -> tuple[int, int, int]:
    """(frames, width px, height px) of an mp4, counted by decoding (container
    counts are unreliable); remembered for a file not changed since."""
    try:
        st = Path(path).stat()
    except OSError as e:
        raise DemoFormatError(f"{path}: cannot read ({e.strerror})") from None
    return _count_mp4_cached(str(path), st.st_size, st.st_mtime_ns)


def _open_colour(path: Path, camera: CameraInfo, check_all_frames: bool):
    """(rgb frame files or None, rgb.mp4 or None, number of frames) of the folder."""
    rgb_dir, mp4 = path / "rgb", path / "rgb.mp4"
    if rgb_dir.exists() and mp4.exists():
        raise DemoFormatError(f"{path}: has both rgb/ and rgb.mp4 (use one)")
    if rgb_dir.exists():
        rgb_files = _frame_files(rgb_dir)
        for f in rgb_files if check_all_frames else rgb_files[:1]:
            check_png(f, camera, depth=False)
        return rgb_files, None, len(rgb_files)
    if mp4.exists():
        if not mp4.is_file():
            raise DemoFormatError(f"{mp4}: not a file")
        num_frames, w, h = _count_mp4_frames(mp4)
        if (w, h) != (camera.width, camera.height):
            raise DemoFormatError(
                f"{mp4}: size {w}x{h} differs from camera.json ({camera.width}x{camera.height})")
        return None, mp4, num_frames
    raise DemoFormatError(f"{path}: missing rgb/ (or rgb.mp4): a demonstration needs its colour frames")


def _open_depth(path: Path, camera: CameraInfo, num_frames: int, check_all_frames: bool):
    """The depth frame files of the folder, or None for an RGB-only one."""
    depth_dir = path / "depth"
    if not depth_dir.exists():
        return None
    depth_files = _frame_files(depth_dir)
    if len(depth_files) != num_frames:
        raise DemoFormatError(
            f"{depth_dir}: {len(depth_files)} depth frames but {num_frames} rgb frames "
            "(counts must match)")
    for f in depth_files if check_all_frames else depth_files[:1]:
        check_png(f, camera, depth=True)
    return depth_files


def _open_json(path: Path, num_frames: int) -> tuple[dict | None, dict | None]:
    """(meta.json, gt.json) of the folder, checked; None where absent."""
    meta = gt = None
    if (path / "meta.json").exists():
        meta, _ = _load(MetaJson, path / "meta.json")
    if (path / "gt.json").exists():
        gt, model = _load(GtJson, path / "gt.json")
        problem = gt_problem(model, num_frames)
        if problem:
            raise DemoFormatError(f"{path / 'gt.json'}: {problem}")
    return meta, gt


def open_demo(path: str | Path, check_all_frames: bool = True) -> Demo:
    """Opens and checks a demonstration folder.

    Checks camera.json, meta.json and gt.json against their schemas, that
    frames exist with no gaps, that rgb and depth have the same count, that
    gt.json agrees with the video, and (``check_all_frames``, from the PNG
    headers only, fast) that every frame has the camera's size and depth frames
    are 16-bit. Frames are decoded later, one at a time.
    """
    path = Path(path)
    if not path.is_dir():
        what = "not a folder" if path.exists() else "no such directory"
        raise DemoFormatError(f"{path}: not a demonstration folder ({what})")
    camera_path = path / "camera.json"
    if not camera_path.exists():
        raise DemoFormatError(f"{camera_path}: missing (every demonstration needs camera.json)")
    data, _ = _load(CameraJson, camera_path)
    camera = CameraInfo.from_json(data, str(camera_path), (path / "depth").exists())
    rgb_files, mp4, num_frames = _open_colour(path, camera, check_all_frames)
    depth_files = _open_depth(path, camera, num_frames, check_all_frames)
    meta, gt = _open_json(path, num_frames)
    return Demo(path, camera, rgb_files, mp4, num_frames, depth_files, meta, gt)


class DemoWriter:
    """Writes a demonstration folder; nothing appears at ``path`` until
    ``close()`` renames the finished temporary folder into place.

    Refuses, before writing anything, what the reader would refuse: a camera
    camera.json cannot hold, an ``rgb_mp4`` of another size, a ``path`` that is
    not free (or, with ``overwrite``, not a demonstration folder), or is the
    input video. Use as a context manager: an exception inside the block
    removes the temporary folder and leaves ``path`` untouched.
    """

    def __init__(self, path: str | Path, camera: CameraInfo, with_depth: bool,
                 overwrite: bool = False, rgb_mp4: Path | None = None, flag: str = "--out"):
        self.path = Path(path)
        camera.check("DemoWriter: camera", need_depth_scale=with_depth)
        self._mp4_frames = self._check_mp4(rgb_mp4, camera, flag) if rgb_mp4 is not None else None
        check_replaceable(self.path, is_demo_folder, "demo folder", overwrite, flag)
        self.camera = camera
        self.with_depth = with_depth
        self.overwrite = overwrite
        self._count = 0
        self._mp4 = rgb_mp4
        self._gt: GtJson | None = None
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._tmp = Path(tempfile.mkdtemp(dir=self.path.parent, prefix=f".{self.path.name}.tmp-"))
        except OSError as e:
            raise OrionError(f"{flag}: {self.path}: cannot be written ({e.strerror})") from None
        try:
            if rgb_mp4 is not None:
                shutil.copyfile(rgb_mp4, self._tmp / "rgb.mp4")
            else:
                (self._tmp / "rgb").mkdir()
            if with_depth:
                (self._tmp / "depth").mkdir()
        except OSError as e:
            self.abort()
            raise OrionError(f"{flag}: {self.path}: cannot be written ({e.strerror})") from None

    def _check_mp4(self, rgb_mp4: Path, camera: CameraInfo, flag: str) -> int:
        """The number of frames of ``rgb_mp4``, checked against ``camera``."""
        if not Path(rgb_mp4).is_file():
            raise DemoFormatError(f"{rgb_mp4}: no such file")
        check_apart(self.path, {"input video": Path(rgb_mp4)}, flag)
        frames, w, h = _count_mp4_frames(Path(rgb_mp4))
        if (w, h) != (camera.width, camera.height):
            raise DemoFormatError(f"{rgb_mp4}: size {w}x{h} differs from the camera "
                                  f"({camera.width}x{camera.height})")
        return frames

    @property
    def num_frames(self) -> int:
        return self._count

    def _next_name(self) -> str:
        if self._count >= MAX_FRAMES:
            raise DemoFormatError(f"DemoWriter: more than the {MAX_FRAMES} frames a demonstration may have")
        return f"{self._count:06d}.png"

    def add_frame(self, rgb: np.ndarray, depth_m: np.ndarray | None = None) -> None:
        """Appends one frame: ``rgb`` (H, W, 3) uint8; ``depth_m`` (H, W) metres,
        0 / NaN / inf / out of range meaning no reading."""
        if self._mp4 is not None:
            raise OrionError("DemoWriter: frames come from rgb.mp4; add depth with add_depth")
        c = self.camera
        if rgb.shape != (c.height, c.width, 3) or rgb.dtype != np.uint8:
            raise OrionError(f"DemoWriter: rgb frame must be ({c.height}, {c.width}, 3) uint8, "
                             f"got {rgb.shape} {rgb.dtype}")
        if self.with_depth and depth_m is None:
            raise OrionError("DemoWriter: this demonstration has depth; pass depth_m")
        if not self.with_depth and depth_m is not None:
            raise OrionError("DemoWriter: RGB-only demonstration; depth_m must be None")
        if depth_m is not None and np.shape(depth_m) != (c.height, c.width):
            raise OrionError(f"DemoWriter: depth frame must be ({c.height}, {c.width}), "
                             f"got {np.shape(depth_m)}")
        name = self._next_name()
        if not cv2.imwrite(str(self._tmp / "rgb" / name), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
            raise OrionError(f"DemoWriter: cannot write {self._tmp / 'rgb' / name}")
        if self.with_depth:
            self._write_depth(name, depth_m)
        self._count += 1

    def add_depth(self, depth_m: np.ndarray) -> None:
        """Appends one depth frame to a demonstration whose colour is rgb.mp4."""
        if self._mp4 is None or not self.with_depth:
            raise OrionError("DemoWriter: add_depth is for rgb.mp4 demonstrations with depth")
        self._write_depth(self._next_name(), depth_m)
        self._count += 1

    def _write_depth(self, name: str, depth_m: np.ndarray) -> None:
        c = self.camera
        if depth_m.shape != (c.height, c.width):
            raise OrionError(f"DemoWriter: depth frame must be ({c.height}, {c.width}), got {depth_m.shape}")
        depth_units = encode_depth(depth_m, c.depth_scale)
        if not cv2.imwrite(str(self._tmp / "depth" / name), depth_units):
            raise OrionError(f"DemoWriter: cannot write depth frame {name}")

    def write_json(self, name: str, data: dict) -> None:
        """Writes meta.json or gt.json, refusing content the reader would refuse
        (checked against its schema first, read back after)."""
        schemas = {"meta.json": MetaJson, "gt.json": GtJson}
        if name not in schemas:
            raise OrionError(f"DemoWriter: unknown file {name} (meta.json or gt.json)")
        model = check_schema(schemas[name], data, f"DemoWriter: {name}")
        try:
            text = json.dumps(data, separators=(",", ":"), allow_nan=False) + "\n"
        except (TypeError, ValueError) as e:
            raise DemoFormatError(f"DemoWriter: {name}: cannot be written as JSON ({e})") from None
        target = self._tmp / name
        target.write_text(text, encoding="utf-8")
        try:
            _load(schemas[name], target)
        except DemoFormatError as e:
            target.unlink(missing_ok=True)
            raise DemoFormatError(f"DemoWriter: {e}") from None
        if name == "gt.json":
            self._gt = model

    def _check_complete(self) -> None:
        """Refuses a folder the reader would refuse: no frames, a depth count
        that is not rgb.mp4's, or gt.json disagreeing with the video."""
        frames = self._mp4_frames if self._mp4 is not None else self._count
        if self._mp4 is None and self._count == 0:
            raise DemoFormatError(f"DemoWriter: {self.path}: no frames were added")
        if self._mp4 is not None and self.with_depth and self._count != frames:
            raise DemoFormatError(f"DemoWriter: {self._count} depth frames but rgb.mp4 has {frames}")
        problem = gt_problem(self._gt, frames) if self._gt is not None else None
        if problem:
            raise DemoFormatError(f"DemoWriter: gt.json: {problem}")

    def close(self) -> Path:
        """Writes camera.json and moves the folder into place (replacing the
        demonstration folder there, if any, with nothing left aside)."""
        try:
            self._check_complete()
            (self._tmp / "camera.json").write_text(
                json.dumps(self.camera.to_json(), indent=1, allow_nan=False) + "\n", encoding="utf-8")
            return replace_folder(self._tmp, self.path)
        except BaseException:
            self.abort()
            raise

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
