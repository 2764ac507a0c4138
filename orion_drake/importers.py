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
"""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path

import cv2
import numpy as np

from orion_drake.video import CameraInfo, DemoFormatError, DemoWriter, _count_mp4_frames

DEFAULT_HFOV_DEG = 60.0
R3D_DEPTH_SCALE = 0.001
_R3D_FRAME_RE = re.compile(r"^rgbd/(\d+)\.(jpg|depth)$")


def intrinsics_from_fov(width: int, height: int, hfov_deg: float) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) of a pinhole camera with square pixels and horizontal
    field of view ``hfov_deg``, principal point at the image centre."""
    if not 1.0 < hfov_deg < 179.0:
        raise DemoFormatError(f"--fov-deg must be between 1 and 179 degrees, got {hfov_deg}")
    f = 0.5 * width / np.tan(np.radians(hfov_deg) / 2)
    return f, f, (width - 1) / 2, (height - 1) / 2


def import_mp4(src: str | Path, out: str | Path, *, hfov_deg: float = DEFAULT_HFOV_DEG,
               intrinsics: tuple[float, float, float, float] | None = None,
               fps: float | None = None, overwrite: bool = False) -> Path:
    """An RGB-only demonstration folder from an ``.mp4`` file."""
    src = Path(src)
    if not src.is_file():
        raise DemoFormatError(f"{src}: no such file")
    _frames, width, height = _count_mp4_frames(src)
    if fps is None:
        capture = cv2.VideoCapture(str(src))
        fps = capture.get(cv2.CAP_PROP_FPS)
        capture.release()
        if not fps or not np.isfinite(fps) or fps <= 0:
            raise DemoFormatError(f"{src}: the video does not state its frame rate; pass --fps")
    fx, fy, cx, cy = intrinsics if intrinsics is not None else intrinsics_from_fov(width, height, hfov_deg)
    camera = CameraInfo(width=width, height=height, fx=fx, fy=fy, cx=cx, cy=cy, fps=float(fps))
    return DemoWriter(out, camera, with_depth=False, overwrite=overwrite, rgb_mp4=src).close()


def _lzfse_decompress(data: bytes) -> bytes:
    try:
        import liblzfse
    except ImportError:  # pragma: no cover - a declared dependency
        raise DemoFormatError("reading .r3d depth needs the 'pyliblzfse' package") from None
    return liblzfse.decompress(data)


def import_r3d(src: str | Path, out: str | Path, *, overwrite: bool = False) -> Path:
    """An RGB-D demonstration folder from a Record3D ``.r3d`` export."""
    src = Path(src)
    if not src.is_file():
        raise DemoFormatError(f"{src}: no such file")
    try:
        archive = zipfile.ZipFile(src)
    except zipfile.BadZipFile:
        raise DemoFormatError(f"{src}: not a Record3D .r3d export (not a zip archive)") from None
    with archive:
        names = set(archive.namelist())
        if "metadata" not in names:
            raise DemoFormatError(f"{src}: missing 'metadata' in the archive")
        try:
            meta = json.loads(archive.read("metadata"))
        except json.JSONDecodeError as e:
            raise DemoFormatError(f"{src}: metadata: invalid JSON ({e.msg})") from None
        for key in ("w", "h", "dw", "dh", "fps", "K"):
            if key not in meta:
                raise DemoFormatError(f"{src}: metadata: missing field '{key}'")
        width, height, dw, dh = (int(meta[k]) for k in ("w", "h", "dw", "dh"))
        K = np.asarray(meta["K"], float)
        if K.size != 9:
            raise DemoFormatError(f"{src}: metadata: field 'K' must hold 9 numbers")
        K = K.reshape(3, 3).T  # Stored column-major.
        frames = {}
        for name in names:
            m = _R3D_FRAME_RE.match(name)
            if m:
                frames.setdefault(int(m.group(1)), {})[m.group(2)] = name
        if not frames:
            raise DemoFormatError(f"{src}: no frames (rgbd/N.jpg) in the archive")
        indices = sorted(frames)
        if indices != list(range(len(indices))):
            missing = sorted(set(range(indices[-1] + 1)) - set(indices))
            raise DemoFormatError(f"{src}: frame rgbd/{missing[0]}.jpg is missing")
        camera = CameraInfo(width=width, height=height, fx=K[0, 0], fy=K[1, 1], cx=K[0, 2],
                            cy=K[1, 2], fps=float(meta["fps"]), depth_scale=R3D_DEPTH_SCALE)
        with DemoWriter(out, camera, with_depth=True, overwrite=overwrite) as writer:
            for i in indices:
                entry = frames[i]
                for kind in ("jpg", "depth"):
                    if kind not in entry:
                        raise DemoFormatError(f"{src}: frame {i}: missing rgbd/{i}.{kind}")
                bgr = cv2.imdecode(np.frombuffer(archive.read(entry["jpg"]), np.uint8), cv2.IMREAD_COLOR)
                if bgr is None:
                    raise DemoFormatError(f"{src}: rgbd/{i}.jpg: cannot decode")
                if bgr.shape[:2] != (height, width):
                    raise DemoFormatError(
                        f"{src}: rgbd/{i}.jpg: size {bgr.shape[1]}x{bgr.shape[0]} differs from "
                        f"metadata ({width}x{height})")
                raw = _lzfse_decompress(archive.read(entry["depth"]))
                if len(raw) != dw * dh * 4:
                    raise DemoFormatError(
                        f"{src}: rgbd/{i}.depth: {len(raw)} bytes, expected {dw}x{dh} float32")
                depth = np.frombuffer(raw, np.float32).reshape(dh, dw)
                depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
                depth = cv2.resize(depth, (width, height), interpolation=cv2.INTER_NEAREST)
                writer.add_frame(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth)
    return writer.path
