"""Real-time factor of a scripted mug_on_coaster rollout, with and without
rendering the RGB-D camera (colour, depth, label at 640x480, 30 fps).

    python -m benchmarks.rtf [--seed N] [--repeats K]

RTF = simulated seconds / wall seconds of the simulation loop (planning and
diagram building excluded; they are printed separately).
"""

from __future__ import annotations

import argparse
import platform

import numpy as np

from orion_drake.rollout import run_episode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    for render in (False, True):
        rtfs, plans = [], []
        for _ in range(args.repeats):
            r = run_episode(policy="scripted", seed=args.seed, progress=False, render_cameras=render)
            rtfs.append(r.sim_time_s / r.timings_s["simulation"])
            plans.append(r.timings_s["planning"])
            frames = r.details.get("camera_frames", 0)
        label = "with camera rendering (30 fps)" if render else "without camera rendering"
        print(f"{label:34s} RTF {np.median(rtfs):.2f}  (sim {r.sim_time_s:.1f} s, "
              f"success={r.success}, frames rendered {frames}, planning {np.median(plans):.2f} s)")


if __name__ == "__main__":
    main()
