"""A contact sheet of a demonstration: a grid of frames with their numbers and,
when gt.json exists, the ground-truth events marked."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from orion_drake.errors import OrionError
from orion_drake.files import write_atomically_bytes
from orion_drake.video import Demo

MAX_COLUMNS = 16
"""Most columns of frames a contact sheet may have."""
MAX_ROWS = 16
"""Most rows of frames a contact sheet may have (a row of depth maps may come below)."""
MIN_THUMB_WIDTH, MAX_THUMB_WIDTH = 32, 1280
"""Narrowest and widest a frame may be drawn on the sheet, pixels."""


def check_grid(columns: int, rows: int, thumb_width: int = 320) -> None:
    """Refuses (``OrionError`` naming the flag) a grid outside the caps, so a
    sheet's size stays bounded (at most 16 x 1280 pixels wide)."""
    for flag, value, most in (("--columns", columns, MAX_COLUMNS), ("--rows", rows, MAX_ROWS)):
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= most:
            raise OrionError(f"{flag}: must be a whole number from 1 to {most}, got {value!r}")
    if not MIN_THUMB_WIDTH <= thumb_width <= MAX_THUMB_WIDTH:
        raise OrionError(f"thumb_width: must be {MIN_THUMB_WIDTH} to {MAX_THUMB_WIDTH} pixels, "
                         f"got {thumb_width!r}")


def write_sheet(path: Path, sheet: np.ndarray, flag: str = "--out") -> Path:
    """Writes the RGB image ``sheet`` as the PNG file ``path``, whole (a
    temporary file renamed; nothing is left behind when it fails, an
    ``OrionError`` naming ``flag`` and the path)."""
    path = Path(path)
    if path.is_dir():
        raise OrionError(f"{flag}: {path} is a folder; name the .png file to write")
    ok, png = cv2.imencode(".png", cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    if not ok:
        raise OrionError(f"{flag}: {path}: the sheet cannot be encoded as PNG")
    try:
        return write_atomically_bytes(path, png.tobytes())
    except OSError as e:
        raise OrionError(f"{flag}: {path}: cannot be written ({e.strerror or e})") from None


def _event_frames(demo: Demo) -> dict[int, str]:
    events = {}
    if demo.gt:
        for k, step in enumerate(demo.gt.get("steps", [])):
            for key, word in (("grasp_frame", "grasp"), ("motion_start_frame", "lift"),
                              ("motion_end_frame", "placed"), ("release_frame", "release")):
                if key in step and 0 <= step[key] < demo.num_frames:
                    events[int(step[key])] = f"{word}" if k == 0 else f"{word} {k}"
    return events


def contact_sheet(demo: Demo, columns: int = 4, rows: int = 4, thumb_width: int = 320,
                  with_depth: bool = True) -> np.ndarray:
    """An RGB image (uint8) of ``columns x rows`` frames spread over the video
    (event frames included); with depth, the last row shows depth maps.
    ``thumb_width``: pixels per frame; the grid is capped (``check_grid``)."""
    check_grid(columns, rows, thumb_width)
    n = columns * rows
    events = _event_frames(demo)
    picks = set(np.linspace(0, demo.num_frames - 1, n).round().astype(int).tolist())
    picks |= set(events)
    picks = sorted(picks)
    while len(picks) > n:  # Drop the plain frame closest to another pick.
        plain = [i for i in picks if i not in events]
        if not plain:
            break
        gaps = [min(abs(i - j) for j in picks if j != i) for i in plain]
        picks.remove(plain[int(np.argmin(gaps))])
    # A frame fills its cell's width, unless so tall that the cell would be
    # over twice as tall as wide (a bounded sheet for any aspect ratio).
    scale = min(thumb_width / demo.camera.width, 2 * thumb_width / demo.camera.height)
    tw = max(1, round(demo.camera.width * scale))
    th = max(1, round(demo.camera.height * scale))
    depth_row = with_depth and demo.has_depth
    sheet_rows = rows + (1 if depth_row else 0)
    sheet = np.full((sheet_rows * (th + 24), columns * thumb_width, 3), 255, np.uint8)
    for k, i in enumerate(picks[:n]):
        r, c = divmod(k, columns)
        thumb = cv2.resize(demo.rgb(i), (tw, th), interpolation=cv2.INTER_AREA)
        y0 = r * (th + 24)
        sheet[y0 + 24:y0 + 24 + th, c * thumb_width:c * thumb_width + tw] = thumb
        label = f"frame {i}  t={i / demo.fps:.2f}s" + (f"  [{events[i]}]" if i in events else "")
        cv2.putText(sheet, label, (c * thumb_width + 4, y0 + 17), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (200, 30, 30) if i in events else (20, 20, 20), 1, cv2.LINE_AA)
    if depth_row:
        y0 = rows * (th + 24)
        for c, i in enumerate(np.linspace(0, demo.num_frames - 1, columns).round().astype(int)):
            d = demo.depth(int(i))
            valid = d > 0
            norm = np.zeros(d.shape, np.uint8)
            if valid.any():
                lo, hi = np.percentile(d[valid], [1, 99])
                norm[valid] = np.clip(255 * (1 - (d[valid] - lo) / max(hi - lo, 1e-6)), 1, 255)
            colour = cv2.applyColorMap(norm, cv2.COLORMAP_TURBO)
            colour[~valid] = 0
            colour = cv2.cvtColor(cv2.resize(colour, (tw, th), interpolation=cv2.INTER_NEAREST),
                                  cv2.COLOR_BGR2RGB)
            sheet[y0 + 24:y0 + 24 + th, c * thumb_width:c * thumb_width + tw] = colour
            cv2.putText(sheet, f"depth, frame {i}", (c * thumb_width + 4, y0 + 17),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.45, (20, 20, 20), 1, cv2.LINE_AA)
    return sheet
