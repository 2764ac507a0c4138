"""Importers: other recordings converted to the orion-demo/1 folder format.

- A plain ``.mp4`` (RGB only): copied as ``rgb.mp4``; intrinsics from the caller
  or, by default, a pinhole camera with a horizontal field of view of
  ``DEFAULT_HFOV_DEG`` (typical of phone and webcam main cameras) and the
  principal point at the image centre.
- A Record3D ``.r3d`` export: a zip with ``metadata`` (JSON: ``w``, ``h`` colour
  size, ``dw``, ``dh`` depth size, ``fps``, ``K`` the 3x3 intrinsic matrix of the
  colour image stored column-major), ``rgbd/N.jpg`` colour frames and
  ``rgbd/N.depth`` LZFSE-compressed float32 depth in metres at the depth size.
  Depth is aligned to the colour size by nearest-neighbour upsampling (no
  blending across object edges) and stored in millimetres.

Everything is checked before anything is written: the flags (a finite, positive
frame rate and focal lengths), the output (apart from the input; an existing
folder replaced only with ``overwrite`` and only if it is a demonstration
folder), and an archive's every member, read with a bounded read (at most
``MAX_R3D_MEMBER_BYTES`` each, ``MAX_R3D_TOTAL_BYTES`` in all, ``MAX_R3D_FRAMES``
frames), so a small archive cannot inflate without bound. Every failure is a
``DemoFormatError`` (or ``OrionError`` for a flag) naming the file.
"""

from __future__ import annotations

import lzma
import math
import re
import struct
import zipfile
import zlib
from pathlib import Path

import cv2
import numpy as np

from orion_drake.errors import OrionError
from orion_drake.files import check_apart, check_replaceable
from orion_drake.schemas.common import parse_json
from orion_drake.schemas.demo import MAX_FOCAL_PX, MAX_FPS, MAX_FRAMES, R3dMetadata
from orion_drake.video import (
    CameraInfo,
    DemoFormatError,
    DemoWriter,
    _count_mp4_frames,
    check_schema,
    is_demo_folder,
)

DEFAULT_HFOV_DEG = 60.0
"""Horizontal field of view assumed for an .mp4 without intrinsics, degrees."""
R3D_DEPTH_SCALE = 0.001
"""Depth scale of an imported .r3d, metres per unit (millimetres)."""
MAX_R3D_MEMBER_BYTES = 64 * 1024 * 1024
"""Largest uncompressed size of one member of a .r3d archive (the metadata, a
frame's JPEG, a frame's compressed depth) and of one frame's decompressed
depth, bytes."""
MAX_R3D_TOTAL_BYTES = 16 * 1024 ** 3
"""Largest uncompressed size of everything an import reads from a .r3d archive
(members and decompressed depth together), bytes."""
MAX_R3D_FRAMES = MAX_FRAMES
"""Most frames a .r3d archive may hold."""
_R3D_FRAME_RE = re.compile(r"^rgbd/([0-9]{1,9})\.(jpg|depth)$", re.ASCII)
_ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError,
               NotImplementedError, RuntimeError, zlib.error, lzma.LZMAError)
"""What reading a damaged, truncated or unsupported zip archive raises."""


def check_fps(fps, flag: str = "--fps") -> float:
    """``fps`` (frames per second) if finite and in (0, ``MAX_FPS``]; an
    ``OrionError`` naming ``flag`` otherwise."""
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) \
            or not 0 < fps <= MAX_FPS:
        raise OrionError(f"{flag}: the frame rate must be a finite number of frames per second "
                         f"above 0 and at most {MAX_FPS:g}, got {fps!r}")
    return float(fps)


def check_intrinsics(values, flag: str = "--intrinsics") -> tuple[float, float, float, float]:
    """``values`` (fx, fy, cx, cy in pixels) if all finite, fx and fy in
    (0, ``MAX_FOCAL_PX``] and |cx|, |cy| at most ``MAX_FOCAL_PX``; an
    ``OrionError`` naming ``flag`` otherwise."""
    values = tuple(values)
    if len(values) != 4 or any(isinstance(v, bool) or not isinstance(v, (int, float))
                               or not math.isfinite(v) for v in values):
        raise OrionError(f"{flag}: expected FX,FY,CX,CY (4 finite numbers, pixels), got {values!r}")
    fx, fy, cx, cy = (float(v) for v in values)
    if not (0 < fx <= MAX_FOCAL_PX and 0 < fy <= MAX_FOCAL_PX):
        raise OrionError(f"{flag}: the focal lengths FX, FY must be above 0 and at most "
                         f"{MAX_FOCAL_PX:g} pixels, got {fx:g}, {fy:g}")
    if max(abs(cx), abs(cy)) > MAX_FOCAL_PX:
        raise OrionError(f"{flag}: the principal point CX, CY must be within {MAX_FOCAL_PX:g} "
                         f"pixels, got {cx:g}, {cy:g}")
    return fx, fy, cx, cy


def intrinsics_from_fov(width: int, height: int, hfov_deg: float) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) of a pinhole camera with square pixels and horizontal
    field of view ``hfov_deg``, principal point at the image centre."""
    if not 1.0 < hfov_deg < 179.0:
        raise OrionError(f"--fov-deg must be between 1 and 179 degrees, got {hfov_deg}")
    f = 0.5 * width / np.tan(np.radians(hfov_deg) / 2)
    return float(f), float(f), (width - 1) / 2, (height - 1) / 2


def _check_output(src: Path, out: Path, what: str, overwrite: bool) -> None:
    """Refuses an input that is not a file and an output that overlaps it or
    may not be replaced."""
    if not src.is_file():
        raise DemoFormatError(f"{src}: no such file")
    check_apart(out, {what: src})
    check_replaceable(out, is_demo_folder, "demo folder", overwrite)


def import_mp4(src: str | Path, out: str | Path, *, hfov_deg: float = DEFAULT_HFOV_DEG,
               intrinsics: tuple[float, float, float, float] | None = None,
               fps: float | None = None, overwrite: bool = False) -> Path:
    """An RGB-only demonstration folder from an ``.mp4`` file."""
    src, out = Path(src), Path(out)
    fps = None if fps is None else check_fps(fps)
    if intrinsics is not None:
        intrinsics = check_intrinsics(intrinsics)
    elif not 1.0 < hfov_deg < 179.0:
        raise OrionError(f"--fov-deg must be between 1 and 179 degrees, got {hfov_deg}")
    _check_output(src, out, "input video", overwrite)
    _frames, width, height = _count_mp4_frames(src)
    if fps is None:
        capture = cv2.VideoCapture(str(src))
        stated = capture.get(cv2.CAP_PROP_FPS)
        capture.release()
        if not stated or not math.isfinite(stated) or not 0 < stated <= MAX_FPS:
            raise DemoFormatError(f"{src}: the video does not state a usable frame rate "
                                  f"({stated!r}); pass --fps")
        fps = float(stated)
    fx, fy, cx, cy = intrinsics if intrinsics is not None else intrinsics_from_fov(width, height, hfov_deg)
    camera = CameraInfo(width=width, height=height, fx=fx, fy=fy, cx=cx, cy=cy, fps=fps)
    return DemoWriter(out, camera, with_depth=False, overwrite=overwrite, rgb_mp4=src).close()


# --- Record3D .r3d ------------------------------------------------------------

class _Budget:
    """The uncompressed bytes an import may still read from an archive."""

    def __init__(self, src: Path):
        self.src = src
        self.left = MAX_R3D_TOTAL_BYTES

    def take(self, n: int, name: str) -> None:
        self.left -= n
        if self.left < 0:
            raise DemoFormatError(f"{self.src}: {name}: the archive holds more than the "
                                  f"{MAX_R3D_TOTAL_BYTES} uncompressed bytes an import reads")


def _read_member(archive: zipfile.ZipFile, name: str, budget: _Budget) -> bytes:
    """The member ``name``, read with a bounded read (``MAX_R3D_MEMBER_BYTES``)."""
    src, limit = budget.src, MAX_R3D_MEMBER_BYTES
    info = archive.getinfo(name)
    if info.file_size > limit:
        raise DemoFormatError(f"{src}: {name}: {info.file_size} bytes uncompressed, more than "
                              f"the {limit} a member may have")
    try:
        with archive.open(info) as f:
            data = f.read(limit + 1)
    except _ZIP_ERRORS as e:
        raise DemoFormatError(f"{src}: {name}: cannot be read, the archive is damaged or "
                              f"truncated ({type(e).__name__}: {e})") from None
    if len(data) > limit:
        raise DemoFormatError(f"{src}: {name}: more than the {limit} bytes a member may have")
    if len(data) != info.file_size:
        raise DemoFormatError(f"{src}: {name}: {len(data)} bytes, the archive says "
                              f"{info.file_size} (truncated)")
    budget.take(len(data), name)
    return data


def _r3d_metadata(archive: zipfile.ZipFile, budget: _Budget) -> R3dMetadata:
    """The archive's ``metadata``: UTF-8 strict JSON, checked as ``R3dMetadata``."""
    src = budget.src
    if "metadata" not in archive.namelist():
        raise DemoFormatError(f"{src}: missing 'metadata' in the archive")
    raw = _read_member(archive, "metadata", budget)
    value = parse_json(raw, f"{src}: metadata", DemoFormatError)
    meta = check_schema(R3dMetadata, value, f"{src}: metadata")
    if meta.dw * meta.dh * 4 > MAX_R3D_MEMBER_BYTES:
        raise DemoFormatError(f"{src}: metadata: a {meta.dw}x{meta.dh} depth frame is more than "
                              f"the {MAX_R3D_MEMBER_BYTES} bytes a member may have")
    return meta


def _r3d_frames(archive: zipfile.ZipFile, src: Path) -> list[dict[str, str]]:
    """The frames' member names ({"jpg": ..., "depth": ...} per frame, in
    order), checked: no duplicates, no gaps, both parts of every frame."""
    names = archive.namelist()
    if len(names) != len(set(names)):
        dup = next(n for n in names if names.count(n) > 1)
        raise DemoFormatError(f"{src}: the archive holds '{dup}' twice (inconsistent archive)")
    frames: dict[int, dict[str, str]] = {}
    for name in names:
        m = _R3D_FRAME_RE.match(name)
        if m:
            entry = frames.setdefault(int(m.group(1)), {})
            if m.group(2) in entry:
                raise DemoFormatError(f"{src}: '{entry[m.group(2)]}' and '{name}' are the same frame")
            entry[m.group(2)] = name
    if not frames:
        raise DemoFormatError(f"{src}: no frames (rgbd/N.jpg) in the archive")
    if len(frames) > MAX_R3D_FRAMES:
        raise DemoFormatError(f"{src}: {len(frames)} frames, more than the {MAX_R3D_FRAMES} allowed")
    indices = sorted(frames)
    gap = next((i for i, k in enumerate(indices) if k != i), None)
    if gap is not None:
        raise DemoFormatError(f"{src}: frame rgbd/{gap}.jpg is missing")
    for i in indices:
        for kind in ("jpg", "depth"):
            if kind not in frames[i]:
                raise DemoFormatError(f"{src}: frame {i}: missing rgbd/{i}.{kind}")
    return [frames[i] for i in indices]


def jpeg_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) in pixels from a JPEG's frame header (SOFn), without
    decoding; None when ``data`` has none before its scan."""
    if data[:2] != b"\xff\xd8":
        return None
    i = 2
    while i + 4 <= len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # Fill byte.
            i += 1
            continue
        if marker == 0x01 or 0xD0 <= marker <= 0xD8:  # Markers without a length.
            i += 2
            continue
        if marker in (0xD9, 0xDA):  # End of image or start of scan before a frame header.
            return None
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if i + 9 > len(data):
                return None
            height, width = struct.unpack(">HH", data[i + 5:i + 9])
            return width, height
        i += 2 + int.from_bytes(data[i + 2:i + 4], "big")
    return None


_LZFSE_V1_HEADER_BYTES = 772
_LZFSE_V2_FIXED_BYTES = 32


def lzfse_raw_size(data: bytes) -> int | None:
    """The number of bytes the LZFSE stream ``data`` decompresses to, summed
    from its block headers without decompressing; None when ``data`` is not a
    whole LZFSE stream (truncated, no end marker, or an unknown block)."""
    total, i, n = 0, 0, len(data)
    while i + 4 <= n:
        magic = data[i:i + 4]
        if magic == b"bvx$":
            return total
        if i + 12 > n:
            return None
        n_raw, word = struct.unpack_from("<II", data, i + 4)
        if magic == b"bvx-":
            size = 8 + n_raw
        elif magic == b"bvxn":
            size = 12 + word
        elif magic == b"bvx1":
            size = _LZFSE_V1_HEADER_BYTES + word
        elif magic == b"bvx2" and i + _LZFSE_V2_FIXED_BYTES <= n:
            p0, p1, p2 = struct.unpack_from("<QQQ", data, i + 8)
            header = p2 & 0xFFFFFFFF
            if header < _LZFSE_V2_FIXED_BYTES:
                return None
            size = header + ((p0 >> 20) & 0xFFFFF) + ((p1 >> 40) & 0xFFFFF)
        else:
            return None
        if i + size > n:
            return None
        total += n_raw
        i += size
    return None


def _lzfse_decompress(data: bytes, expected: int, what: str) -> bytes:
    """``data`` decompressed, refused unless its block headers say exactly
    ``expected`` bytes (checked before decompressing, so memory stays bounded)."""
    declared = lzfse_raw_size(data)
    if declared is None:
        raise DemoFormatError(f"{what}: not a whole LZFSE stream (truncated or corrupt)")
    if declared != expected:
        raise DemoFormatError(f"{what}: decompresses to {declared} bytes, expected {expected}")
    try:
        import liblzfse
    except ImportError:  # pragma: no cover - a declared dependency
        raise DemoFormatError("reading .r3d depth needs the 'pyliblzfse' package") from None
    try:
        raw = liblzfse.decompress(data)
    except liblzfse.error:
        raise DemoFormatError(f"{what}: corrupt LZFSE data") from None
    if len(raw) != expected:
        raise DemoFormatError(f"{what}: {len(raw)} bytes decompressed, expected {expected}")
    return raw


def _r3d_frame(archive: zipfile.ZipFile, entry: dict[str, str], meta: R3dMetadata,
               budget: _Budget) -> tuple[np.ndarray, np.ndarray]:
    """One frame: (rgb (h, w, 3) uint8, depth (h, w) float32 metres, 0 = none)."""
    src, width, height = budget.src, meta.w, meta.h
    jpg = _read_member(archive, entry["jpg"], budget)
    size = jpeg_size(jpg)
    if size is None:
        raise DemoFormatError(f"{src}: {entry['jpg']}: not a JPEG image")
    if size != (width, height):
        raise DemoFormatError(f"{src}: {entry['jpg']}: size {size[0]}x{size[1]} differs from "
                              f"metadata ({width}x{height})")
    bgr = cv2.imdecode(np.frombuffer(jpg, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None or bgr.shape[:2] != (height, width):
        raise DemoFormatError(f"{src}: {entry['jpg']}: cannot decode a {width}x{height} image")
    expected = meta.dw * meta.dh * 4
    budget.take(expected, entry["depth"])
    raw = _lzfse_decompress(_read_member(archive, entry["depth"], budget), expected,
                            f"{src}: {entry['depth']}")
    depth = np.frombuffer(raw, np.float32).reshape(meta.dh, meta.dw)
    depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    depth = cv2.resize(depth, (width, height), interpolation=cv2.INTER_NEAREST)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth


def import_r3d(src: str | Path, out: str | Path, *, overwrite: bool = False) -> Path:
    """An RGB-D demonstration folder from a Record3D ``.r3d`` export."""
    src, out = Path(src), Path(out)
    _check_output(src, out, "input recording", overwrite)
    try:
        archive = zipfile.ZipFile(src)
    except _ZIP_ERRORS as e:
        raise DemoFormatError(f"{src}: not a Record3D .r3d export (not a readable zip archive: "
                              f"{type(e).__name__})") from None
    with archive:
        budget = _Budget(src)
        meta = _r3d_metadata(archive, budget)
        frames = _r3d_frames(archive, src)
        K = np.asarray(meta.K, float).reshape(3, 3).T  # Stored column-major.
        camera = CameraInfo(width=meta.w, height=meta.h, fx=float(K[0, 0]), fy=float(K[1, 1]),
                            cx=float(K[0, 2]), cy=float(K[1, 2]), fps=meta.fps,
                            depth_scale=R3D_DEPTH_SCALE)
        camera.check(f"{src}: metadata (intrinsics from K)", need_depth_scale=True)
        with DemoWriter(out, camera, with_depth=True, overwrite=overwrite) as writer:
            for entry in frames:
                writer.add_frame(*_r3d_frame(archive, entry, meta, budget))
    return writer.path
