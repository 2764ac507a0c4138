"""Closed loop from RGB-only synthetic demos: the task's demo planned with
its depth ignored (first-frame boxes from the truth standing in for the
user's, as ``benchmarks.plan_accuracy --no-depth``), then ORION run on it.

    python -m benchmarks.rgb_closed_loop [--tasks pour_juice,peas_on_plate,...|all]
                                         [--setting kitchen] [--demo-seed 0]
                                         [--first-seed N] [--trials 3] [--axes all]

Prints per task the plan's steps and each trial's outcome, then the
successes per task. A plan that cannot be made (or that the policy refuses)
counts as failed trials.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from benchmarks.plan_accuracy import gt_boxes
from orion_drake.errors import OrionError
from orion_drake.oog import save_plan
from orion_drake.plan_cache import cached_demo
from orion_drake.planning.build_plan import PlanConfig, build_plan
from orion_drake.rollout import run_episode
from orion_drake.tasks import TASKS
from orion_drake.variation import AXES
from orion_drake.video import open_demo

RGB_TASKS = ("pour_juice", "peas_on_plate", "mug_on_coaster", "succulents_in_llama_vase",
             "cheese_on_plate")
"""The five tasks of the paper's RGB table."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default=",".join(RGB_TASKS))
    parser.add_argument("--setting", default="kitchen")
    parser.add_argument("--demo-seed", type=int, default=0)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--axes", default="all", help="all, none, or a comma list of " + ", ".join(AXES))
    args = parser.parse_args()
    tasks = list(TASKS) if args.tasks == "all" else args.tasks.split(",")
    axes = tuple(AXES) if args.axes == "all" else () if args.axes == "none" else tuple(args.axes.split(","))
    totals = {}
    with tempfile.TemporaryDirectory() as tmp:
        for task in tasks:
            demo = open_demo(cached_demo(task, args.setting, args.demo_seed, progress=False))
            config = PlanConfig(use_depth=False, boxes=gt_boxes(demo, TASKS[task]()))
            try:
                plan, _ = build_plan(demo, config)
                folder = save_plan(plan, Path(tmp) / task)
            except OrionError as e:
                print(f"{task}: no plan: {e}", flush=True)
                totals[task] = (0, args.trials)
                continue
            names = {n.id: n.name for n in plan.oogs[0].objects}
            print(f"{task}: steps " + "; ".join(f"{names[s.target]} -> {names.get(s.reference)}"
                                              for s in plan.steps), flush=True)
            wins = 0
            for seed in range(args.first_seed, args.first_seed + args.trials):
                try:
                    r = run_episode(task, "orion", seed, plan=folder, progress=False, axes=axes)
                    ok, reason = r.success, r.reason
                except OrionError as e:
                    ok, reason = False, str(e)
                wins += ok
                print(f"  seed {seed}: {'success' if ok else 'FAILURE'} - {reason}", flush=True)
            totals[task] = (wins, args.trials)
    print()
    for task, (wins, n) in totals.items():
        print(f"{task}: {wins}/{n}")
    print(f"all: {sum(w for w, _ in totals.values())}/{sum(n for _, n in totals.values())}")


if __name__ == "__main__":
    main()
