"""Time to synthesize a demonstration video of mug_on_coaster in each setting.

    python -m benchmarks.synth [--seed N] [--out DIR]

Prints frames, seconds of video, wall time and the rendering share, and writes a
contact sheet of each demo next to it.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from orion_drake.contact_sheet import contact_sheet
from orion_drake.files import write_png
from orion_drake.synth.demonstrator import DemoSpec, synthesize
from orion_drake.synth.settings import SETTINGS
from orion_drake.video import open_demo


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None,
                        help="keep the demos and sheets here (default: a temporary folder)")
    parser.add_argument("--no-depth", action="store_true")
    args = parser.parse_args()
    root = args.out or Path(tempfile.mkdtemp(prefix="orion_synth_bench_"))
    for setting in SETTINGS:
        out = root / f"mug_on_coaster_{setting}_seed{args.seed}"
        info = synthesize(DemoSpec(setting=setting, seed=args.seed, depth=not args.no_depth),
                          out, overwrite=True, progress=False)
        sheet = root / f"{out.name}.png"
        with open_demo(out) as demo:
            write_png(sheet, contact_sheet(demo))
        per5 = info["wall_time_s"] * 5.0 / info["seconds"]
        print(f"{setting:8s} {info['frames']} frames ({info['seconds']:.2f} s video): "
              f"{info['wall_time_s']:.1f} s wall, {per5:.1f} s per 5 s of video, "
              f"rendering {100 * info['render_time_s'] / info['wall_time_s']:.0f}%  sheet: {sheet}")


if __name__ == "__main__":
    main()
