"""The RGB-only object proposer (``perception.objects.AppearanceProposer``,
``plan --objects appearance``) against the truth.

    python -m benchmarks.rgb_proposer [--tasks all|mug_on_coaster,...] [--seeds 0]
                                      [--settings kitchen,office,outdoor]
                                      [--videos ../shared/real_videos]

On each synthetic demo's first frame: the task objects found (a proposal
whose box overlaps the truth's box, ``plan_accuracy.gt_boxes``, by an IoU of
at least 0.5), the demos with every task object found, and the proposals
that are no task object (distractors are objects too; the plan leaves out
what does not move). On the authors' real videos: the same against the boxes
of ``tests/data/real_video_boxes.json``, or the proposer's refusal.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from benchmarks.plan_accuracy import _seeds, gt_boxes
from benchmarks.real_videos import BOXES
from orion_drake.errors import OrionError
from orion_drake.perception.objects import AppearanceProposer, FirstFrame
from orion_drake.plan_cache import cached_demo
from orion_drake.tasks import TASKS
from orion_drake.video import open_demo

MIN_IOU = 0.5


def box_iou(a, b) -> float:
    """Intersection over union of two boxes (x0, y0, x1, y1), px."""
    w = max(0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0, min(a[3], b[3]) - max(a[1], b[1]))
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - w * h
    return w * h / union if union > 0 else 0.0


def mask_box(mask: np.ndarray) -> tuple[int, int, int, int]:
    vv, uu = np.nonzero(mask)
    return int(uu.min()), int(vv.min()), int(uu.max()), int(vv.max())


def score(rgb: np.ndarray, truth: list[tuple[str, tuple]]) -> tuple[list[str], int] | str:
    """(the names of the task objects not found, the other proposals), or
    the proposer's refusal."""
    try:
        proposals = AppearanceProposer().propose(FirstFrame(rgb, None, np.eye(3), None))
    except OrionError as e:
        return str(e)
    boxes = [mask_box(p.mask) for p in proposals]
    missed = [name for name, t in truth if max((box_iou(t, b) for b in boxes), default=0.0) < MIN_IOU]
    found = len(truth) - len(missed)
    return missed, max(0, len(boxes) - found)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="all")
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--settings", default="kitchen,office,outdoor")
    parser.add_argument("--videos", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "real_videos")
    args = parser.parse_args()
    tasks = list(TASKS) if args.tasks == "all" else args.tasks.split(",")
    unknown = [t for t in tasks if t not in TASKS]
    if unknown:
        parser.error(f"--tasks: unknown task {', '.join(unknown)} (one of: {', '.join(TASKS)}, or all)")
    found = total = whole = demos = extra = 0
    for task in tasks:
        for setting in args.settings.split(","):
            for seed in _seeds(args.seeds):
                demo = open_demo(cached_demo(task, setting, seed, progress=False))
                truth = gt_boxes(demo, TASKS[task]())
                result = score(demo.rgb(0), truth)
                demos += 1
                total += len(truth)
                if isinstance(result, str):
                    print(f"{task} {setting} seed {seed}: refused: {result}", flush=True)
                    continue
                missed, others = result
                found += len(truth) - len(missed)
                whole += not missed
                extra += others
                print(f"{task} {setting} seed {seed}: {len(truth) - len(missed)}/{len(truth)} found"
                      + (f" (missed {', '.join(missed)})" if missed else "") + f", {others} other", flush=True)
    print(f"\nsynthetic: task objects found {found}/{total}; demos with every task object "
          f"{whole}/{demos}; other proposals {extra}")
    boxes = json.loads(BOXES.read_text())
    for name, entry in boxes.items():
        video = args.videos / name
        if not video.exists():
            continue
        capture = cv2.VideoCapture(str(video))
        ok, bgr = capture.read()
        capture.release()
        if not ok:
            continue
        truth = [(b["name"], tuple(b["box"])) for b in entry["objects"]]
        result = score(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), truth)
        if isinstance(result, str):
            print(f"{name}: refused: {result}")
        else:
            missed, others = result
            print(f"{name}: {len(truth) - len(missed)}/{len(truth)} found"
                  + (f" (missed {', '.join(missed)})" if missed else "") + f", {others} other")


if __name__ == "__main__":
    main()
