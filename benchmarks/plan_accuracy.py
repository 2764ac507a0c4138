"""Plan extraction on synthesized demos, scored against gt.json.

    python -m benchmarks.plan_accuracy [--tasks mug_on_coaster|all|T1,T2] [--seeds 0-4]
                                       [--settings kitchen,office,outdoor]
                                       [--demos DIR] [--penalty P] [--tracker lk|dense]
                                       [--no-depth [--objects appearance]]

Demos are synthesized into --demos, by default the plan cache's demo folder
(kept, reused). Prints per demo: the
keyframes against the gt motion start/end, extra keyframes, whether target and
reference are right, the median 3D keypoint error, and per step whether the
hand lets go and how far from the truth the target's tracked centroid is
where the video ends (the goal the policy warps to); then the totals, the
throughput (frames/s) and the share of each stage.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
from pathlib import Path

import numpy as np

from orion_drake.errors import OrionError
from orion_drake.geometry import backproject
from orion_drake.plan_cache import cached_demo
from orion_drake.planning.build_plan import PlanConfig, build_plan
from orion_drake.planning.scoring import TOLERANCE_FRAMES, lift_errors, rest_errors, score_plan
from orion_drake.synth.demonstrator import DemoSpec, synthesize
from orion_drake.tasks import TASKS
from orion_drake.video import open_demo


def gt_boxes(demo, task) -> list[tuple[str, tuple[int, int, int, int]]]:
    """First-frame boxes of the task's objects from the simulator's truth
    (what a user would draw, for RGB-only planning): the pixels of the first
    frame's depth within each object's footprint radius of its true position
    and above the table, padded by 3 px. Scoring only: the boxes stand in
    for the user's."""
    X_WC = np.asarray(demo.camera.X_WC, float).reshape(4, 4)
    K = np.asarray(demo.camera.K, float)
    depth = demo.depth(0)
    vv, uu = np.nonzero(depth > 0)
    p_C = backproject(uu.astype(float), vv.astype(float), depth[vv, uu].astype(float), K)
    p_W = p_C @ X_WC[:3, :3].T + X_WC[:3, 3]
    boxes = []
    for name in task.objects:
        X_WO = np.asarray(demo.gt["objects"][name]["X_WO"][0], float).reshape(4, 4)
        near = (np.linalg.norm(p_W[:, :2] - X_WO[:2, 3], axis=1) < task.footprints[name]) \
            & (p_W[:, 2] > 0.002)
        if near.sum() < 20:
            continue
        u, v = uu[near], vv[near]
        boxes.append((name, (int(u.min()) - 3, int(v.min()) - 3, int(u.max()) + 3, int(v.max()) + 3)))
    return boxes


def _seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def ensure_demo(root: Path, setting: str, seed: int, noise: bool = False,
                task: str = "mug_on_coaster") -> Path:
    prefix = "" if task == "mug_on_coaster" else f"{task}_"
    path = root / f"{prefix}{setting}_{seed}{'_noisy' if noise else ''}"
    if not (path / "camera.json").is_file():
        synthesize(DemoSpec(task=task, setting=setting, seed=seed, depth_noise=noise), path,
                   overwrite=True, progress=False)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="mug_on_coaster",
                        help="comma-separated task names, or all")
    parser.add_argument("--seeds", default="0-4")
    parser.add_argument("--settings", default="kitchen,office,outdoor")
    parser.add_argument("--demos", type=Path, default=None,
                        help="where to synthesize demos (default: the plan cache's demos)")
    parser.add_argument("--no-own-colours", action="store_true",
                        help="re-localisation takes skin-test pixels of an object's own colour "
                             "for the hand (PlanConfig.object_colours_not_hand off)")
    parser.add_argument("--penalty", type=float, default=None)
    parser.add_argument("--tracker", default="lk")
    parser.add_argument("--depth-noise", action="store_true", help="demos with depth noise")
    parser.add_argument("--no-depth", action="store_true",
                        help="plan from the RGB frames alone (the demos' depth ignored), with "
                             "first-frame boxes from the truth standing in for the user's")
    parser.add_argument("--objects", default="boxes", choices=["boxes", "appearance"],
                        help="with --no-depth: the objects from the truth's boxes (default) or "
                             "from the RGB-only proposer, without boxes")
    args = parser.parse_args()
    config = PlanConfig(tracker=args.tracker, object_colours_not_hand=not args.no_own_colours,
                        use_depth=not args.no_depth)
    if args.penalty is not None:
        config.penalty = args.penalty
    tasks = list(TASKS) if args.tasks == "all" else args.tasks.split(",")
    unknown = [t for t in tasks if t not in TASKS]
    if unknown:
        parser.error(f"--tasks: unknown task {', '.join(unknown)} (one of: {', '.join(TASKS)}, or all)")
    rows, totals, rests, turns, lifts = [], {"frames": 0}, [], [], []
    for task, setting, seed in ((t, s, n) for t in tasks for s in args.settings.split(",")
                                for n in _seeds(args.seeds)):
        if args.demos is None and not args.depth_noise:
            path = cached_demo(task, setting, seed, progress=False)
        else:
            path = ensure_demo(args.demos or Path("/tmp/orion_demos"), setting, seed,
                               args.depth_noise, task)
        demo = open_demo(path)
        gt = demo.gt["steps"][0]
        try:
            plan, art = build_plan(demo, config if not args.no_depth else
                                   dc.replace(config, objects="appearance")
                                   if args.objects == "appearance" else
                                   dc.replace(config, boxes=gt_boxes(demo, TASKS[task]())))
        except OrionError as e:
            print(f"{task} {setting:8s} seed {seed}: FAILED: {e}", flush=True)
            rows.append(None)
            continue
        score = score_plan(plan, art)
        rows.append(score)
        totals["frames"] += demo.num_frames
        for k, v in art.timings_s.items():
            totals[k] = totals.get(k, 0.0) + v
        err = "n/a" if score.median_keypoint_error_m is None else f"{1000 * score.median_keypoint_error_m:.1f} mm"
        rest = rest_errors(plan, art) if plan.has_depth else []
        lift = lift_errors(plan, art)
        lifts += [lift] if lift is not None else []
        lift_text = "" if lift is None else (
            f"  lift: normal {lift['normal_deg']:.1f} deg, scale {100 * lift['scale']:+.0f} %, "
            f"target-reference offset " + ", ".join(f"{100 * e:.1f} cm" for e in lift["relative_m"]))
        rests += [e for _, _, e, _ in rest]
        turns += [a for _, _, _, a in rest]
        rest_text = ", ".join(f"{name} {'let go' if release else 'held'} {100 * e:.1f} cm "
                              f"{a:.1f} deg" for name, release, e, a in rest)
        print(f"{task} {setting:8s} seed {seed}: keyframes {plan.keyframes} vs gt "
              f"[{gt['motion_start_frame']}, {gt['motion_end_frame']}]  event errors "
              f"{score.event_errors} extra {score.extra_keyframes}  target/reference "
              f"{'ok' if score.steps_correct else 'WRONG'} {score.object_map}  keypoint error {err}"
              f"  at rest: {rest_text}{lift_text}", flush=True)
    n = len(rows)
    failed = sum(r is None for r in rows)
    rows = [r for r in rows if r is not None]
    if failed:
        print(f"{failed} demos without a plan")
    ok_kf = sum(r.keyframes_ok for r in rows)
    ok_steps = sum(r.steps_correct for r in rows)
    medians = [r.median_keypoint_error_m for r in rows if r.median_keypoint_error_m is not None]
    print(f"\n{n} demos: keyframes within +-{TOLERANCE_FRAMES} frames with <= 1 extra: {ok_kf}/{n}; "
          f"target and reference right: {ok_steps}/{n}" + (
              f"; median 3D keypoint error: {1000 * np.median(medians):.1f} mm "
              f"(worst demo {1000 * max(medians):.1f} mm)" if medians else ""))
    if rests:
        print(f"targets at the video's end: {len(rests)} steps, mean {100 * np.mean(rests):.1f} cm "
              f"from the truth, {sum(e > 0.01 for e in rests)} over 1 cm, worst {100 * max(rests):.1f} cm; "
              f"turned {np.mean(turns):.1f} deg from the truth on average, "
              f"{sum(a > 10 for a in turns)} over 10 deg, worst {max(turns):.1f} deg")
    if lifts:
        normals = [x["normal_deg"] for x in lifts]
        scales = [abs(x["scale"]) for x in lifts]
        offsets = [e for x in lifts for e in x["relative_m"]]
        print(f"RGB-only metric 3D: table normal median {np.median(normals):.1f} deg, "
              f"{sum(n <= 3 for n in normals)}/{len(normals)} within 3 deg; scale median error "
              f"{100 * np.median(scales):.0f} %, {sum(s <= 0.1 for s in scales)}/{len(scales)} within "
              f"10 %" + (f"; target-reference offset at the step's end median {100 * np.median(offsets):.1f} "
                         f"cm, {sum(e <= 0.015 for e in offsets)}/{len(offsets)} within 1.5 cm" if offsets else ""))
    work = sum(v for k, v in totals.items() if k != "frames")
    if work == 0:
        return
    print(f"throughput: {totals['frames'] / work:.1f} frames/s over {totals['frames']} frames of "
          f"640x480 {'RGB' if args.no_depth else 'RGB-D'}; stage shares: " + ", ".join(
              f"{k} {100 * v / work:.0f}%" for k, v in totals.items() if k != "frames"))


if __name__ == "__main__":
    main()
