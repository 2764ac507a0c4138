"""The lab's difficulties, measured: each lab axis alone, all of ``lab``,
and the paper's four axes, on the same seeds; disturbance recovery; success
against severity for depth noise and calibration error.

    python -m benchmarks.lab --out DIR --first-seed N [--trials 20] [--workers 2]
        [--tasks all] [--parts ideal,paper,depth_noise,calibration,physics,disturbance,lab]
        [--sweep depth_noise,calibration] [--sweep-trials 5] [--severities 0,0.5,1,2,3]

Runs (or resumes) one ``orion_drake.evaluate`` results folder per part under
DIR: ``ideal`` (layout only: the ideal world), ``paper`` (the paper's four
axes), each lab axis with the layout, ``lab`` (all eight); and, per swept
axis, ``sweep-<axis>`` (``--sweep-trials`` seeds at each severity, with its
``severity.png``). Prints the table: per part, the average success and its
cost in points against ``ideal`` (goal: no lab axis costs more than 10),
``lab``'s average (goal: at least 80 %), how many pushed trials succeeded
(goal: at least 80 %), and per swept axis the success at each severity and
where it first falls below 50 %. Hours of CPU: a benchmark, not a test.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from orion_drake.errors import OrionError
from orion_drake.evaluate import _task_names, evaluate
from orion_drake.variation import AXES, KNOWN_AXES, LAB_AXES, parse_severities

MAX_AXIS_COST = 0.10
MIN_LAB_RATE = 0.80
MIN_PUSH_RECOVERY = 0.80
PARTS = ("ideal", "paper") + LAB_AXES + ("lab",)


def part_axes(part: str) -> tuple[str, ...]:
    """The axes a part varies."""
    return {"ideal": ("layout",), "paper": AXES, "lab": KNOWN_AXES}.get(part, ("layout", part))


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def first_below_half(by_severity: dict) -> str:
    """The lowest severity whose average success is under 50 % ("none" if none is)."""
    for level, s in by_severity.items():
        if s["average_rate"] < 0.5:
            return level
    return "none"


def report(results: dict, sweeps: dict) -> list[str]:
    """The benchmark's table (markdown lines)."""
    lines = ["| part | average success | cost vs ideal (points) | goal | |", "|---|---|---|---|---|"]
    ideal = results.get("ideal", {}).get("average_rate")
    for part, summary in results.items():
        rate = summary["average_rate"]
        cost = "" if ideal is None or part == "ideal" else f"{100 * (ideal - rate):+.1f}"
        goal, ok = "", None
        if part in LAB_AXES and ideal is not None:
            goal, ok = f"<= {100 * MAX_AXIS_COST:.0f}", ideal - rate <= MAX_AXIS_COST
        if part == "lab":
            goal, ok = f"average >= {MIN_LAB_RATE:.0%}", rate >= MIN_LAB_RATE
        lines.append(f"| {part} | {rate:.1%} | {cost} | {goal} | {'' if ok is None else _verdict(ok)} |")
    for part, summary in results.items():
        push = summary.get("disturbances", {}).get("push")
        if push:
            rate = push["successes"] / push["applied"]
            lines.append(f"| {part}: pushed trials successful | {push['successes']}/{push['applied']} "
                         f"= {rate:.1%} (after a retry: {push['recovered']}) | | "
                         f">= {MIN_PUSH_RECOVERY:.0%} | {_verdict(rate >= MIN_PUSH_RECOVERY)} |")
        knock = summary.get("disturbances", {}).get("knock")
        if knock:
            lines.append(f"| {part}: knocked trials successful | {knock['successes']}/"
                         f"{knock['applied']} (after a retry: {knock['recovered']}) | | | |")
    for axis, summary in sweeps.items():
        levels = summary["by_severity"]
        cells = ", ".join(f"{k}: {v['average_rate']:.0%}" for k, v in levels.items())
        lines.append(f"| severity sweep, {axis} | {cells} | below 50 % from: "
                     f"{first_below_half(levels)} | | |")
    return lines


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m benchmarks.lab", description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--first-seed", type=int, required=True,
                   help="first seed of the block (a fresh block for an acceptance figure)")
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--tasks", default="all")
    p.add_argument("--parts", default=",".join(PARTS))
    p.add_argument("--sweep", default="depth_noise,calibration",
                   help="lab axes swept over --severities ('' for none)")
    p.add_argument("--sweep-trials", type=int, default=5)
    p.add_argument("--severities", default="0,0.5,1,2,3")
    args = p.parse_args(argv)
    tasks = _task_names(args.tasks)
    parts = [x.strip() for x in args.parts.split(",") if x.strip()]
    sweep = [x.strip() for x in args.sweep.split(",") if x.strip()]
    for name in parts + sweep:
        if name not in PARTS or (name in sweep and name not in LAB_AXES):
            raise OrionError(f"unknown part or sweep axis {name!r} (parts: {', '.join(PARTS)}; "
                             f"sweeps: {', '.join(LAB_AXES)})")
    severities = parse_severities(args.severities)
    run = dict(workers=args.workers, first_seed=args.first_seed, progress=True)
    results = {part: evaluate(tasks, args.trials, args.out / part, axes=part_axes(part), **run)
               for part in parts}
    sweeps = {axis: evaluate(tasks, args.sweep_trials, args.out / f"sweep-{axis}",
                             axes=("layout", axis), severities=severities, **run)
              for axis in sweep}
    print("\n".join(report(results, sweeps)))


if __name__ == "__main__":
    try:
        main()
    except OrionError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
