"""Demonstration videos: ``python -m orion_drake.demo {synth,import,show,validate}``.

  synth     render a synthetic human demonstration of a task
  import    convert an .mp4 (RGB) or a Record3D .r3d (RGB-D) into a demo folder
  show      write a contact sheet PNG of a demo folder
  validate  check a demo folder against the orion-demo/1 format

Bad input (a flag argparse refuses included) prints one ``error:`` line and
exits with status 2, before anything is written; nothing is left half-written,
an output never replaces an input, and ``--overwrite`` replaces only a
demonstration folder.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from orion_drake.errors import EXIT_BAD_INPUT, OrionError, run_cli

_MP4_SUFFIXES = (".mp4", ".mov", ".m4v", ".avi")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose refusals are one ``error:`` line (status 2)."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"error: {self.prog}: {' '.join(message.split())} "
                                  f"(see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from orion_drake.importers import DEFAULT_HFOV_DEG
    from orion_drake.synth.settings import SETTINGS

    parser = _Parser(prog="python -m orion_drake.demo",
                     description="Demonstration videos in the orion-demo/1 format.")
    sub = parser.add_subparsers(dest="command", required=True)

    synth = sub.add_parser("synth", help="render a synthetic human demonstration")
    synth.add_argument("--task", default="mug_on_coaster",
                       help="a task of orion_drake.tasks (default: %(default)s)")
    synth.add_argument("--out", type=Path, required=True, metavar="DEMO_DIR")
    synth.add_argument("--seed", type=int, default=0, help="random seed, 0 or more")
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
    imp.add_argument("--fov-deg", type=float, default=None,
                     help=f"mp4 only: horizontal field of view for the intrinsics (default: {DEFAULT_HFOV_DEG})")
    imp.add_argument("--intrinsics", metavar="FX,FY,CX,CY",
                     help="mp4 only: pinhole intrinsics in pixels (overrides --fov-deg)")
    imp.add_argument("--fps", type=float, help="mp4 only: frame rate (frames per second) when the "
                     "file does not say")
    imp.add_argument("--overwrite", action="store_true")

    show = sub.add_parser("show", help="write a contact sheet PNG of a demo")
    show.add_argument("demo", type=Path, metavar="DEMO_DIR")
    show.add_argument("--out", type=Path, required=True, metavar="SHEET.png")
    show.add_argument("--columns", type=int, default=4, help="1 to 16 (default: %(default)s)")
    show.add_argument("--rows", type=int, default=4, help="1 to 16 (default: %(default)s)")

    val = sub.add_parser("validate", help="check a demo folder against the format")
    val.add_argument("demo", type=Path, metavar="DEMO_DIR")
    return parser


def _intrinsics(text: str | None):
    """--intrinsics FX,FY,CX,CY (pixels) as 4 numbers, checked; None when not given."""
    if text is None:
        return None
    from orion_drake.importers import check_intrinsics

    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4:
        raise OrionError(f"--intrinsics: expected FX,FY,CX,CY (4 numbers), got '{text}'")
    return check_intrinsics(values)


def _joined_values(argv: list[str]) -> list[str]:
    """``argv`` with ``--intrinsics -1,...`` written ``--intrinsics=-1,...``, so
    that a value starting with '-' reaches the checks rather than argparse."""
    out = []
    for arg in argv:
        if out and out[-1] == "--intrinsics" and re.match(r"^-[0-9.]", arg):
            out[-1] = f"--intrinsics={arg}"
        else:
            out.append(arg)
    return out


def _synth(args) -> None:
    from orion_drake.files import check_replaceable
    from orion_drake.tasks import (
        TASKS,  # Here: it loads Drake, which other commands skip.
    )
    from orion_drake.video import is_demo_folder

    if args.task not in TASKS:
        raise OrionError(f"--task: unknown task '{args.task}' (one of {', '.join(sorted(TASKS))})")
    if args.seed < 0:
        raise OrionError(f"--seed: must be 0 or more, got {args.seed}")
    check_replaceable(args.out, is_demo_folder, "demo folder", args.overwrite)
    from orion_drake.synth.demonstrator import DemoSpec, synthesize

    spec = DemoSpec(task=args.task, seed=args.seed, setting=args.setting,
                    depth=not args.no_depth, depth_noise=args.depth_noise,
                    novel_instance=args.novel_instance)
    info = synthesize(spec, args.out, overwrite=args.overwrite, progress=not args.no_progress)
    print(f"wrote {info['frames']} frames ({info['seconds']:.1f} s of video) to {args.out} "
          f"in {info['wall_time_s']:.1f} s")


def _import(args) -> None:
    from orion_drake.importers import (
        DEFAULT_HFOV_DEG,
        check_fps,
        import_mp4,
        import_r3d,
    )

    suffix = args.input.suffix.lower()
    if suffix not in (".r3d", *_MP4_SUFFIXES):
        raise OrionError(f"{args.input}: unknown input type '{suffix}' (.mp4 or .r3d)")
    intrinsics = _intrinsics(args.intrinsics)
    fps = None if args.fps is None else check_fps(args.fps)
    if suffix == ".r3d":
        given = [f for f, v in (("--intrinsics", intrinsics), ("--fps", fps),
                                ("--fov-deg", args.fov_deg)) if v is not None]
        if given:
            raise OrionError(f"{given[0]}: for .mp4 inputs only (a .r3d states its camera)")
        path = import_r3d(args.input, args.out, overwrite=args.overwrite)
    else:
        fov = DEFAULT_HFOV_DEG if args.fov_deg is None else args.fov_deg
        path = import_mp4(args.input, args.out, hfov_deg=fov, intrinsics=intrinsics, fps=fps,
                          overwrite=args.overwrite)
    print(f"imported {args.input} to {path}")


def _show(args) -> None:
    from orion_drake.contact_sheet import check_grid, contact_sheet, write_sheet
    from orion_drake.files import check_apart
    from orion_drake.video import open_demo

    if args.out.suffix.lower() != ".png":
        raise OrionError(f"--out: {args.out} must end with .png")
    if args.out.is_dir():
        raise OrionError(f"--out: {args.out} is a folder; name the .png file to write")
    check_grid(args.columns, args.rows)
    check_apart(args.out, {"demo folder": args.demo})
    with open_demo(args.demo) as demo:
        write_sheet(args.out, contact_sheet(demo, args.columns, args.rows))
    print(f"contact sheet: {args.out}")


def main(argv: list[str] | None = None) -> int:
    argv = _joined_values(sys.argv[1:] if argv is None else list(argv))
    args = build_parser().parse_args(argv)

    def body():
        if args.command == "synth":
            _synth(args)
        elif args.command == "import":
            _import(args)
        elif args.command == "show":
            _show(args)
        elif args.command == "validate":
            from orion_drake.video import validate_demo

            print(json.dumps(validate_demo(args.demo)))

    return run_cli(body)


if __name__ == "__main__":
    sys.exit(main())
