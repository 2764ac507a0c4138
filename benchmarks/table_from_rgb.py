"""The table's normal from the first RGB frame alone (``perception.circles``:
the flat round objects' outlines), against the truth.

    python -m benchmarks.table_from_rgb [--tasks all|T1,T2] [--seeds 0]
                                        [--settings kitchen,office,outdoor]

The objects' masks come as in an RGB-only plan: GrabCut in first-frame
boxes, the boxes from the truth standing in for the user's
(``benchmarks.plan_accuracy.gt_boxes``). Prints per demo the masks taken
for discs, the normal's error (deg) against the table's true normal in the
camera frame and the discs' spread; then the share of demos with a disc and
the median and worst error.
"""

from __future__ import annotations

import argparse

import numpy as np

from benchmarks.plan_accuracy import _seeds, gt_boxes
from orion_drake.perception.circles import table_normal_from_discs
from orion_drake.plan_cache import cached_demo
from orion_drake.planning.build_plan import PlanConfig, PlanContext, detect_objects
from orion_drake.tasks import TASKS
from orion_drake.video import open_demo


def normal_error(task: str, setting: str, seed: int):
    """(names of the discs, error deg or None, spread deg or None) of one demo."""
    demo = open_demo(cached_demo(task, setting, seed, progress=False))
    boxes = gt_boxes(demo, TASKS[task]())
    ctx = PlanContext(demo, PlanConfig(use_depth=False, boxes=boxes), False, [], {})
    objects = detect_objects(ctx)
    result = table_normal_from_discs(list(objects.masks0), np.asarray(demo.camera.K, float))
    if result is None:
        return [], None, None
    X_WC = np.asarray(demo.camera.X_WC, float).reshape(4, 4)
    up_C = X_WC[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    error = float(np.degrees(np.arccos(np.clip(result.normal_C @ up_C, -1.0, 1.0))))
    return [boxes[i][0] for i in result.discs], error, result.spread_deg


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", default="all")
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--settings", default="kitchen,office,outdoor")
    args = parser.parse_args()
    tasks = list(TASKS) if args.tasks == "all" else args.tasks.split(",")
    errors, demos = [], 0
    for task in tasks:
        for setting in args.settings.split(","):
            for seed in _seeds(args.seeds):
                demos += 1
                discs, error, spread = normal_error(task, setting, seed)
                text = "no disc" if error is None else \
                    f"discs {', '.join(discs)}: normal {error:.1f} deg off, spread {spread:.1f} deg"
                print(f"{task} {setting:8s} seed {seed}: {text}", flush=True)
                if error is not None:
                    errors.append(error)
    if errors:
        print(f"\n{len(errors)}/{demos} demos with a disc; normal error median "
              f"{np.median(errors):.1f} deg, worst {max(errors):.1f} deg, "
              f"{sum(e <= 3.0 for e in errors)} within 3 deg")
    else:
        print(f"\n0/{demos} demos with a disc")


if __name__ == "__main__":
    main()
