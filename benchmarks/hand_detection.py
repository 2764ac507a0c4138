"""The learned hand detector (``perception.hand_landmarks``) on real and
synthetic demonstration videos.

    python -m benchmarks.hand_detection [--videos ../shared/real_videos]
                                        [--synthetic mug_on_coaster,pour_juice|all|none]
                                        [--settings kitchen,office,outdoor] [--every N]

Prints per video: the frames with a hand found, the detector's frames/s,
the median palm length (wrist to middle knuckle, m, from the metric
landmarks) and the median distance of the PnP hand from the camera (m, with
the video's intrinsics: an .mp4 at ``--fov-deg``); for synthetic demos also
the median distance (m, in 3D, on frames with depth under the contact) of
the contact point between thumb and index tips from the truth's (gt.json's
thumb and index fingertips).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from orion_drake.geometry import backproject
from orion_drake.importers import intrinsics_from_fov
from orion_drake.perception.hand_landmarks import make_hand_detector
from orion_drake.tasks import TASKS

THUMB, INDEX = 0, 1
"""Indices of the thumb and index fingertips in gt.json's ``fingertips_W``."""


def _mp4_frames(path: Path, every: int):
    import cv2

    capture = cv2.VideoCapture(str(path))
    i = 0
    while True:
        ok, bgr = capture.read()
        if not ok:
            break
        if i % every == 0:
            yield i, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        i += 1
    capture.release()


def _intrinsics(width: int, height: int, fov_deg: float) -> np.ndarray:
    fx, fy, cx, cy = intrinsics_from_fov(width, height, fov_deg)
    return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]])


def _measure(frames, K_of, truth=None) -> dict:
    """Detection figures over ``frames`` ((index, rgb) pairs); ``truth``:
    frame -> (contact_W, X_WC, depth, K) for the contact error."""
    detector = make_hand_detector("mediapipe")
    n = found = 0
    palms, ranges, errors, seconds = [], [], [], 0.0
    for i, rgb in frames:
        t0 = time.perf_counter()
        hands = detector.detect(rgb)
        seconds += time.perf_counter() - t0
        n += 1
        if not hands:
            continue
        found += 1
        hand = hands[0]
        palms.append(hand.palm_length())
        pose = hand.pose_in_camera(K_of(rgb))
        if pose is not None:
            ranges.append(float(np.linalg.norm(pose[1])))
        if truth is not None:
            errors += _contact_error(hand, *truth(i))
    detector.close()
    return {"frames": n, "found": found, "fps": n / max(seconds, 1e-9),
            "palm_m": float(np.median(palms)) if palms else None,
            "range_m": float(np.median(ranges)) if ranges else None,
            "contact_error_m": float(np.median(errors)) if errors else None}


def _contact_error(hand, contact_W, X_WC, depth, K) -> list[float]:
    u, v = np.round(hand.contact_uv()).astype(int)
    if not (0 <= v < depth.shape[0] and 0 <= u < depth.shape[1]) or depth[v, u] <= 0:
        return []
    p_C = backproject(np.array([u], float), np.array([v], float), np.array([depth[v, u]]), K)[0]
    p_W = X_WC[:3, :3] @ p_C + X_WC[:3, 3]
    return [float(np.linalg.norm(p_W - contact_W))]


def _synthetic(task: str, setting: str, every: int) -> dict:
    from orion_drake.plan_cache import cached_demo
    from orion_drake.video import open_demo

    demo = open_demo(cached_demo(task, setting, 0, progress=False))
    K = np.asarray(demo.camera.K, float)
    X_WC = np.asarray(demo.camera.X_WC, float).reshape(4, 4)
    tips = np.asarray(demo.gt["hand"]["fingertips_W"], float)

    def truth(i):
        return 0.5 * (tips[i, THUMB] + tips[i, INDEX]), X_WC, demo.depth(i), K

    frames = ((i, demo.rgb(i)) for i in range(0, demo.num_frames, every))
    return _measure(frames, lambda rgb: K, truth)


def _print(name: str, r: dict) -> None:
    share = r["found"] / max(r["frames"], 1)
    text = (f"{name}: hand in {r['found']}/{r['frames']} frames ({100 * share:.0f} %), "
            f"{r['fps']:.1f} frames/s")
    for key, label in (("palm_m", "palm"), ("range_m", "PnP range"),
                       ("contact_error_m", "contact error")):
        if r[key] is not None:
            text += f", {label} {100 * r[key]:.1f} cm"
    print(text, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--videos", default=str(Path(__file__).resolve().parents[2] / "shared"
                                                / "real_videos"))
    parser.add_argument("--fov-deg", type=float, default=60.0,
                        help="horizontal field of view of the .mp4 videos (deg)")
    parser.add_argument("--synthetic", default="mug_on_coaster,pour_juice")
    parser.add_argument("--settings", default="kitchen,office,outdoor")
    parser.add_argument("--every", type=int, default=1, help="every N-th frame")
    args = parser.parse_args()
    for path in sorted(Path(args.videos).glob("*.mp4")):
        r = _measure(_mp4_frames(path, args.every),
                     lambda rgb: _intrinsics(rgb.shape[1], rgb.shape[0], args.fov_deg))
        _print(path.name, r)
    tasks = [] if args.synthetic == "none" else \
        (list(TASKS) if args.synthetic == "all" else args.synthetic.split(","))
    for task in tasks:
        for setting in args.settings.split(","):
            _print(f"{task} {setting} (synthetic)", _synthetic(task, setting, args.every))


if __name__ == "__main__":
    main()
