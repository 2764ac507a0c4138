"""Closed-loop success of a policy on seeded robot layouts, with safety figures.

    python -m benchmarks.policy [--policy orion|scripted] [--perception default|oracle]
                                [--seeds 0-49] [--demo-settings kitchen,office,outdoor]
                                [--workers 2] [--out results.jsonl]

ORION learns from one synthetic demo (seed 0) per demo setting; trial i uses
the setting i mod len(settings), so every demo comes from another setting than
the robot's lab scene and all settings are covered. Prints one line per trial,
then: the success rate, failure modes, the worst table penetration, joint-limit
violations and joint step over all trials, and the decision latency per stage.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from benchmarks.plan_accuracy import _seeds
from orion_drake.plan_cache import cached_demo, plan_for_demo
from orion_drake.rollout import run_episode

STAGES = ("render", "perception", "matching", "registration", "warping", "optimization", "ik")


def _trial(args):
    policy, perception, seed, plan_dir, setting = args
    r = run_episode(policy=policy, seed=seed, perception=perception,
                    plan=plan_dir if policy == "orion" else None, progress=False)
    out = r.to_json()
    out["demo_setting"] = setting if policy == "orion" else None
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="orion", choices=("orion", "scripted"))
    parser.add_argument("--perception", default="default", choices=("default", "oracle"))
    parser.add_argument("--seeds", default="0-49")
    parser.add_argument("--demo-settings", default="kitchen,office,outdoor")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, help="write one JSON line per trial here")
    args = parser.parse_args()
    settings = args.demo_settings.split(",")
    plans = {}
    if args.policy == "orion":
        for s in settings:
            _, plans[s] = plan_for_demo(cached_demo("mug_on_coaster", s, 0, progress=False),
                                        progress=False)
    jobs = []
    for i, seed in enumerate(_seeds(args.seeds)):
        s = settings[i % len(settings)]
        jobs.append((args.policy, args.perception, seed, str(plans.get(s, "")), s))
    results = []
    with ProcessPoolExecutor(args.workers) as pool:
        for r in pool.map(_trial, jobs):
            results.append(r)
            print(f"seed {r['seed']:3d} demo {r['demo_setting'] or '-':8s} "
                  f"{'SUCCESS' if r['success'] else 'FAILURE ' + str(r['failure_mode']):28s} "
                  f"{r['reason']}", flush=True)
    if args.out:
        args.out.write_text("".join(json.dumps(r) + "\n" for r in results))
    n = len(results)
    k = sum(r["success"] for r in results)
    print(f"\npolicy {args.policy}, perception {args.perception}: success {k}/{n} = {k / n:.1%}")
    modes = Counter(r["failure_mode"] for r in results if not r["success"])
    print("failure modes:", dict(modes) or "none")
    if args.policy == "orion":
        by_setting = Counter(r["demo_setting"] for r in results if r["success"])
        totals = Counter(r["demo_setting"] for r in results)
        print("by demo setting:", {s: f"{by_setting[s]}/{totals[s]}" for s in totals})
    print(f"safety: max table penetration {max(r['max_table_penetration_m'] for r in results) * 1000:.2f} mm, "
          f"joint-limit violations {sum(r['joint_limit_violations'] for r in results)}, "
          f"max joint step {max(r['max_joint_step_rad'] for r in results):.3f} rad")
    decisions = [d for r in results for d in r.get("decisions", []) if "eq1_residual_m2" in d]
    if decisions:
        print(f"decision latency over {len(decisions)} planning decisions (median / max, s; "
              f"{args.workers} worker(s) sharing the CPU):")
        for stage in STAGES:
            v = [d["timings_s"].get(stage, 0.0) for d in decisions]
            print(f"  {stage:13s} {np.median(v):.3f} / {np.max(v):.3f}")
        total = [d["decide_wall_s"] for d in decisions]
        print(f"  {'total':13s} {np.median(total):.3f} / {np.max(total):.3f}")


if __name__ == "__main__":
    main()
