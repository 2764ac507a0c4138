"""Plan generation from one demonstration video.

    python -m orion_drake.plan DEMO_DIR --out PLAN_DIR [--json SUMMARY.json]
    python -m orion_drake.plan show PLAN_DIR

Writes PLAN_DIR/plan.json + arrays.npz (format orion-plan/1), and pictures:
PLAN_DIR/velocity.png (velocity signal and keyframes) and keyframe_NN.png,
the folder whole (staged, then moved in). ``--out`` is kept apart from the
demo and the boxes file, and ``--overwrite`` replaces only a plan folder.
Bad input (a flag, the demo, boxes.json) prints one ``error:`` line and exits
with status 2, before anything is written.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from orion_drake.errors import OrionError, run_cli

MAX_KEYPOINTS = 10_000
"""Most keypoints per object ``--keypoints`` may ask for."""
MAX_SEED = 2 ** 31 - 1
"""Largest ``--seed`` (OpenCV's random generator takes a C int)."""


def _planner_defaults() -> dict[str, float | int]:
    """The changepoint flags' defaults (``planning.keyframes``, which imports
    ruptures: only read for the help text and for a run)."""
    from orion_drake.planning.keyframes import DEFAULT_MIN_SIZE, DEFAULT_PENALTY

    return {"penalty": DEFAULT_PENALTY, "min_size": DEFAULT_MIN_SIZE}


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one ``OrionError`` line (exit 2),
    and whose planner defaults are read only when needed (a bad flag is
    answered at once)."""

    def error(self, message: str):
        raise OrionError(message)

    def format_help(self) -> str:
        defaults = _planner_defaults()
        for action in self._actions:
            if action.dest in defaults:
                action.default = defaults[action.dest]
        return super().format_help()

    def parse_args(self, args=None, namespace=None):
        parsed = super().parse_args(args, namespace)
        check_numbers(parsed)
        return parsed


def load_boxes(path: Path) -> list[tuple[str | None, tuple[float, float, float, float]]]:
    """First-frame object boxes from JSON: ``{"objects": [{"name": "mug",
    "box": [x0, y0, x1, y1]}, ...]}`` (pixels; name optional), validated
    whole (``schemas.boxes``): one ``OrionError`` naming the file and the box."""
    from orion_drake.schemas.boxes import load_boxes_file

    try:
        boxes = load_boxes_file(Path(path))
    except OrionError as e:
        raise OrionError(f"--boxes: {e}") from None
    return [(b.name, tuple(b.box)) for b in boxes.objects]


def show(plan_dir: Path) -> str:
    from orion_drake.oog import load_plan

    plan = load_plan(plan_dir)
    lines = [f"plan {plan_dir} (from {plan.source or '?'}): {plan.num_frames} frames at "
             f"{plan.fps:g} fps, {'RGB-D' if plan.has_depth else 'RGB only'}",
             f"keyframes: {plan.keyframes}"]
    if plan.lift is not None:
        lift = plan.lift
        lines.append(f"metric 3D without depth: table normal from {lift.normal_source} "
                     f"(+-{lift.normal_sigma_deg:.1f} deg); scale from {lift.scale_source} "
                     f"(+-{100 * lift.scale_relative_sigma:.0f} %): the camera "
                     f"{lift.camera_height:.3f} m above the table")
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

    parser = _Parser(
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
    parser.add_argument("--objects", default="default", choices=["default", "appearance", "oracle"],
                        help="object back-end: default (geometric, needs depth); appearance (an "
                             "RGB-only video without --boxes: objects by their contrast with the "
                             "table); oracle reads gt.json (ablation only)")
    parser.add_argument("--depth-estimator", metavar="NAME", default=None,
                        help="an RGB-only video: depth from this monocular depth network (a "
                             "package's entry point in the group orion_drake.depth_estimators); "
                             "default: the metric lift of planning.monocular")
    parser.add_argument("--rgb-only", action="store_true",
                        help="tracking-only mode: ignore depth even if the demo has it")
    parser.add_argument("--keypoints", type=int, default=40, help="keypoints per object")
    parser.add_argument("--penalty", type=float, default=None,
                        help="KernelCPD penalty (default: %(default)s)")
    parser.add_argument("--min-size", type=int, default=None,
                        help="frames between changepoints at least (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-pictures", action="store_true")
    parser.add_argument("--overwrite", action="store_true")
    parser.add_argument("--no-progress", action="store_true")
    return parser


def check_numbers(args: argparse.Namespace) -> None:
    """Refuses numeric flags out of their range (NaN, infinite, negative);
    ``--penalty`` and ``--min-size`` not given are left None (the planner's
    defaults, ``_planner_defaults``)."""
    if not 3 <= args.keypoints <= MAX_KEYPOINTS:
        raise OrionError(f"--keypoints: must be from 3 to {MAX_KEYPOINTS}, got {args.keypoints}")
    if args.penalty is not None and not (math.isfinite(args.penalty) and args.penalty > 0):
        raise OrionError(f"--penalty: must be a finite number > 0, got {args.penalty}")
    if args.min_size is not None and args.min_size < 1:
        raise OrionError(f"--min-size: must be at least 1 frame, got {args.min_size}")
    if not 0 <= args.seed <= MAX_SEED:
        raise OrionError(f"--seed: must be from 0 to {MAX_SEED}, got {args.seed}")


def check_paths(args: argparse.Namespace) -> None:
    """Before anything is read or written: the plan folder (``--out``) and the
    summary (``--json``) are kept apart from the inputs, and ``--out``
    replaces only a plan folder, with ``--overwrite``."""
    from orion_drake.files import check_apart, check_output_file, check_replaceable
    from orion_drake.oog import is_plan_folder

    check_apart(args.out, {"demo": args.demo, "boxes file": args.boxes})
    check_replaceable(args.out, is_plan_folder, "plan folder", args.overwrite)
    if args.json is not None:
        check_output_file(args.json, "--json")
        check_apart(args.json, {"demo": args.demo, "boxes file": args.boxes,
                                "plan folder": args.out}, flag="--json")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv

    def body():
        if argv[:1] == ["show"]:
            if len(argv) != 2 or argv[1].startswith("-"):
                raise OrionError("usage: python -m orion_drake.plan show PLAN_DIR")
            print(show(Path(argv[1])))
            return 0
        args = build_parser().parse_args(argv)
        check_paths(args)
        boxes = load_boxes(args.boxes) if args.boxes else None
        for key, value in _planner_defaults().items():
            if getattr(args, key) is None:
                setattr(args, key, value)
        from orion_drake.files import write_atomically
        from orion_drake.oog import save_plan
        from orion_drake.planning.build_plan import PlanConfig, build_plan
        from orion_drake.planning.pictures import write_pictures

        config = PlanConfig(keypoints_per_object=args.keypoints, tracker=args.tracker,
                            objects=args.objects, boxes=boxes,
                            penalty=args.penalty, min_size=args.min_size,
                            use_depth=not args.rgb_only, seed=args.seed,
                            depth_estimator=args.depth_estimator,
                            progress=not args.no_progress)
        plan, artifacts = build_plan(args.demo, config)
        save_plan(plan, args.out, overwrite=args.overwrite,
                  extra=None if args.no_pictures else lambda f: write_pictures(plan, artifacts, f))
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
