"""Demonstration videos: ``python -m orion_drake.demo {synth,import,show,validate}``.

  synth     render a synthetic human demonstration of a task
  import    convert an .mp4 (RGB) or a Record3D .r3d (RGB-D) into a demo folder
  show      write a contact sheet PNG of a demo folder
  validate  check a demo folder against the orion-demo/1 format

Bad input prints one ``error:`` line and exits with status 2; nothing is left
half-written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from orion_drake.errors import OrionError, run_cli


def build_parser() -> argparse.ArgumentParser:
    from orion_drake.importers import DEFAULT_HFOV_DEG
    from orion_drake.synth.settings import SETTINGS
    from orion_drake.tasks import TASKS

    parser = argparse.ArgumentParser(prog="python -m orion_drake.demo",
                                     description="Demonstration videos in the orion-demo/1 format.")
    sub = parser.add_subparsers(dest="command", required=True)

    synth = sub.add_parser("synth", help="render a synthetic human demonstration")
    synth.add_argument("--task", default="mug_on_coaster", choices=sorted(TASKS))
    synth.add_argument("--out", type=Path, required=True, metavar="DEMO_DIR")
    synth.add_argument("--seed", type=int, default=0)
    synth.add_argument("--setting", default="kitchen", choices=list(SETTINGS),
                       help="visual setting (table, background, light, camera) (default: %(default)s)")
    synth.add_argument("--no-depth", action="store_true", help="write an RGB-only demonstration")
    synth.add_argument("--depth-noise", action="store_true",
                       help="add RealSense-like depth noise and holes")
    synth.add_argument("--novel-instance", action="store_true",
                       help="use another instance of the target object (colour, size)")
    synth.add_argument("--overwrite", action="store_true", help="replace DEMO_DIR if it exists")
    synth.add_argument("--no-progress", action="store_true")

    imp = sub.add_parser("import", help="convert an .mp4 or a Record3D .r3d into a demo folder")
    imp.add_argument("input", type=Path, metavar="IN")
    imp.add_argument("--out", type=Path, required=True, metavar="DEMO_DIR")
    imp.add_argument("--fov-deg", type=float, default=DEFAULT_HFOV_DEG,
                     help="mp4 only: horizontal field of view for the intrinsics (default: %(default)s)")
    imp.add_argument("--intrinsics", metavar="FX,FY,CX,CY",
                     help="mp4 only: pinhole intrinsics in pixels (overrides --fov-deg)")
    imp.add_argument("--fps", type=float, help="mp4 only: frame rate when the file does not say")
    imp.add_argument("--overwrite", action="store_true")

    show = sub.add_parser("show", help="write a contact sheet PNG of a demo")
    show.add_argument("demo", type=Path, metavar="DEMO_DIR")
    show.add_argument("--out", type=Path, required=True, metavar="SHEET.png")
    show.add_argument("--columns", type=int, default=4)
    show.add_argument("--rows", type=int, default=4)

    val = sub.add_parser("validate", help="check a demo folder against the format")
    val.add_argument("demo", type=Path, metavar="DEMO_DIR")
    return parser


def _intrinsics(text: str | None):
    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4:
        raise OrionError(f"--intrinsics: expected FX,FY,CX,CY (4 numbers), got '{text}'")
    return values


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body():
        if args.command == "synth":
            from orion_drake.synth.demonstrator import DemoSpec, synthesize

            if args.out.exists() and not args.overwrite:
                raise OrionError(f"--out: {args.out} already exists (pass --overwrite to replace it)")
            spec = DemoSpec(task=args.task, seed=args.seed, setting=args.setting,
                            depth=not args.no_depth, depth_noise=args.depth_noise,
                            novel_instance=args.novel_instance)
            info = synthesize(spec, args.out, overwrite=args.overwrite, progress=not args.no_progress)
            print(f"wrote {info['frames']} frames ({info['seconds']:.1f} s of video) to {args.out} "
                  f"in {info['wall_time_s']:.1f} s")
        elif args.command == "import":
            from orion_drake.importers import import_mp4, import_r3d

            suffix = args.input.suffix.lower()
            if suffix == ".r3d":
                path = import_r3d(args.input, args.out, overwrite=args.overwrite)
            elif suffix in (".mp4", ".mov", ".m4v", ".avi"):
                path = import_mp4(args.input, args.out, hfov_deg=args.fov_deg,
                                  intrinsics=_intrinsics(args.intrinsics), fps=args.fps,
                                  overwrite=args.overwrite)
            else:
                raise OrionError(f"{args.input}: unknown input type '{suffix}' (.mp4 or .r3d)")
            print(f"imported {args.input} to {path}")
        elif args.command == "show":
            from orion_drake.contact_sheet import contact_sheet
            from orion_drake.files import write_png
            from orion_drake.video import open_demo

            if args.out.suffix.lower() != ".png":
                raise OrionError(f"--out: {args.out} must end with .png")
            if args.columns < 1 or args.rows < 1:
                raise OrionError("--columns and --rows must be at least 1")
            with open_demo(args.demo) as demo:
                write_png(args.out, contact_sheet(demo, args.columns, args.rows))
            print(f"contact sheet: {args.out}")
        elif args.command == "validate":
            from orion_drake.video import validate_demo

            report = validate_demo(args.demo)
            print(json.dumps(report))

    return run_cli(body)


if __name__ == "__main__":
    sys.exit(main())
