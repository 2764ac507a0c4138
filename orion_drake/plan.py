"""Plan generation from one demonstration video.

    python -m orion_drake.plan DEMO_DIR --out PLAN_DIR [--json SUMMARY.json]
    python -m orion_drake.plan show PLAN_DIR

Writes PLAN_DIR/plan.json + arrays.npz (format orion-plan/1), and pictures:
PLAN_DIR/velocity.png (velocity signal and keyframes) and keyframe_NN.png.
Bad input prints one ``error:`` line and exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from orion_drake.errors import OrionError, run_cli


def load_boxes(path: Path) -> list[tuple[str | None, tuple[float, float, float, float]]]:
    """First-frame object boxes from JSON: ``{"objects": [{"name": "mug",
    "box": [x0, y0, x1, y1]}, ...]}`` (pixels; name optional)."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise OrionError(f"--boxes: {path}: no such file") from None
    except json.JSONDecodeError as e:
        raise OrionError(f"--boxes: {path}: invalid JSON ({e.msg})") from None
    items = data.get("objects") if isinstance(data, dict) else data
    if not isinstance(items, list) or not items:
        raise OrionError(f"--boxes: {path}: expected {{\"objects\": [{{\"box\": [x0, y0, x1, y1]}}, ...]}}")
    boxes = []
    for i, item in enumerate(items):
        box = item.get("box") if isinstance(item, dict) else None
        if not isinstance(box, list) or len(box) != 4 or not all(isinstance(v, (int, float)) for v in box):
            raise OrionError(f"--boxes: {path}: objects[{i}].box must be [x0, y0, x1, y1]")
        if box[2] <= box[0] or box[3] <= box[1]:
            raise OrionError(f"--boxes: {path}: objects[{i}].box has x1 <= x0 or y1 <= y0")
        boxes.append((item.get("name"), tuple(float(v) for v in box)))
    return boxes


def show(plan_dir: Path) -> str:
    from orion_drake.oog import load_plan

    plan = load_plan(plan_dir)
    lines = [f"plan {plan_dir} (from {plan.source or '?'}): {plan.num_frames} frames at "
             f"{plan.fps:g} fps, {'RGB-D' if plan.has_depth else 'RGB only'}",
             f"keyframes: {plan.keyframes}"]
    for node in plan.oogs[0].objects:
        lines.append(f"  {node.id}: {node.description or '(no description)'}, "
                     f"{len(node.points_W)} points")
    for l, step in enumerate(plan.steps):
        lines.append(f"step {l}: frames {step.start_frame}-{step.end_frame}: "
                     f"{step.target} -> {step.reference or '(none)'}, grip {step.grip}")
    for g in plan.oogs:
        contacts = ", ".join(f"{a}-{b}" for a, b in g.object_contacts) or "none"
        lines.append(f"  OOG @ frame {g.frame}: contacts {contacts}; hand "
                     f"{'holds ' + g.grasp.object_id if g.grasp.closed else 'open'}")
    for note in plan.notes:
        lines.append(f"note: {note}")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    from orion_drake.perception.tracking import TRACKERS
    from orion_drake.planning.keyframes import DEFAULT_MIN_SIZE, DEFAULT_PENALTY

    parser = argparse.ArgumentParser(
        prog="python -m orion_drake.plan",
        description="Extract a manipulation plan (Open-world Object Graphs) from one "
                    "demonstration video. 'python -m orion_drake.plan show PLAN_DIR' prints a plan.")
    parser.add_argument("demo", type=Path, metavar="DEMO_DIR", help="an orion-demo/1 folder")
    parser.add_argument("--out", type=Path, required=True, metavar="PLAN_DIR")
    parser.add_argument("--json", type=Path, metavar="SUMMARY.json",
                        help="also write the orion-plan-summary/1 record")
    parser.add_argument("--boxes", type=Path, metavar="BOXES.json",
                        help="first-frame object boxes (needed for RGB-only videos)")
    parser.add_argument("--tracker", default="lk", choices=sorted(TRACKERS),
                        help="keypoint tracker: lk (default) or dense (the Dense-Correspondence baseline)")
    parser.add_argument("--objects", default="default", choices=["default", "oracle"],
                        help="object back-end; 'oracle' reads gt.json (ablation only)")
    parser.add_argument("--rgb-only", action="store_true",
                        help="tracking-only mode: ignore depth even if the demo has it")
    parser.add_argument("--keypoints", type=int, default=40, help="keypoints per object")
    parser.add_argument("--penalty", type=float, default=DEFAULT_PENALTY,
                        help="KernelCPD penalty (default: %(default)s)")
    parser.add_argument("--min-size", type=int, default=DEFAULT_MIN_SIZE,
                        help="frames between changepoints at least (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-pictures", action="store_true")
    parser.add_argument("--overwrite", action="store_true")
    parser.add_argument("--no-progress", action="store_true")
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv

    def body():
        if argv[:1] == ["show"]:
            if len(argv) != 2 or argv[1].startswith("-"):
                print("usage: python -m orion_drake.plan show PLAN_DIR", file=sys.stderr)
                return 2
            print(show(Path(argv[1])))
            return 0
        args = build_parser().parse_args(argv)
        from orion_drake.oog import save_plan
        from orion_drake.planning.build_plan import PlanConfig, build_plan
        from orion_drake.planning.pictures import write_pictures
        from orion_drake.files import write_atomically

        if args.out.exists() and not args.overwrite:
            raise OrionError(f"--out: {args.out} already exists (pass --overwrite to replace it)")
        if args.json is not None and args.json.is_dir():
            raise OrionError(f"--json: {args.json} is a directory")
        if args.keypoints < 3:
            raise OrionError("--keypoints must be at least 3")
        config = PlanConfig(keypoints_per_object=args.keypoints, tracker=args.tracker,
                            objects=args.objects,
                            boxes=load_boxes(args.boxes) if args.boxes else None,
                            penalty=args.penalty, min_size=args.min_size,
                            use_depth=not args.rgb_only, seed=args.seed,
                            progress=not args.no_progress)
        plan, artifacts = build_plan(args.demo, config)
        save_plan(plan, args.out, overwrite=args.overwrite)
        if not args.no_pictures:
            write_pictures(plan, artifacts, args.out)
        if args.json is not None:
            write_atomically(args.json, json.dumps(plan.summary_json(), indent=1) + "\n")
        summary = plan.summary_json()
        steps = "; ".join(f"{s['target']} -> {s['reference']} ({s['start_frame']}-{s['end_frame']}, "
                          f"{s['grip']})" for s in summary["steps"])
        print(f"plan: {len(plan.keyframes)} keyframes {plan.keyframes}, {len(plan.object_ids)} "
              f"objects, steps: {steps} -> {args.out}")
        for note in plan.notes:
            print(f"note: {note}")

    return run_cli(body)


if __name__ == "__main__":
    sys.exit(main())
