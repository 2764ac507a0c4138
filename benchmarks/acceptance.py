"""The evaluation protocol's acceptance figures, measured and checked.

    python -m benchmarks.acceptance --out DIR [--trials 50] [--workers 2]
        [--tasks all] [--orion-layout] [--no-scaling] [--scaling-trials 6]

Runs (or resumes: each part is an ``orion_drake.evaluate`` results folder
under DIR, whose finished trials are read back, not redone)

  DIR/orion-all-axes      ORION, the tasks x ``--trials`` seeds, all four axes;
  DIR/hand-motion-layout  the hand-motion baseline, the same seeds, layout only;
  DIR/orion-layout        (``--orion-layout``) ORION, layout only. Without it
                          the baseline is compared with ORION on all four axes,
                          which vary the layout and three axes more;
  DIR/scaling-w1, -w2     ``--scaling-trials`` trials of mug_on_coaster with one
                          worker, then two, timed (their plans made first).

and prints, with PASS or FAIL against the targets: every task's success with
its Wilson 95 % interval (each >= 70 %), the average (>= 85 %), ORION over the
hand-motion baseline on layout (>= 2x), the chi-squared test of success
against the demo video's setting (no significant difference: p >= 0.05), and
the wall time of two workers over one (<= 0.6). Hours of CPU at 50 trials a
task: a benchmark, not a test.
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

from orion_drake.evaluate import _prepare_plans, _task_names, evaluate, summary_table
from orion_drake.variation import AXES

MIN_TASK_RATE = 0.70
MIN_AVERAGE_RATE = 0.85
MIN_BASELINE_RATIO = 2.0
SIGNIFICANCE = 0.05
MAX_SCALING_RATIO = 0.6
SCALING_TASK = "mug_on_coaster"
DEMO_SETTINGS = ("kitchen", "office", "outdoor")  # evaluate's default


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def scaling_ratio(out: Path, trials: int) -> tuple[float, float]:
    """Wall time (s) of ``trials`` fresh trials with one worker, then two."""
    _prepare_plans([SCALING_TASK], DEMO_SETTINGS, "orion", progress=False)  # outside the timing
    walls = []
    for workers in (1, 2):
        folder = out / f"scaling-w{workers}"
        shutil.rmtree(folder, ignore_errors=True)
        start = time.perf_counter()
        evaluate([SCALING_TASK], trials, folder, axes=("layout",), workers=workers,
                 first_seed=1000, progress=False, figures=False)
        walls.append(time.perf_counter() - start)
    return walls[0], walls[1]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--trials", type=int, default=50)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--tasks", default="all")
    parser.add_argument("--orion-layout", action="store_true",
                        help="also run ORION on layout alone for the baseline comparison")
    parser.add_argument("--no-scaling", action="store_true")
    parser.add_argument("--scaling-trials", type=int, default=6)
    args = parser.parse_args(argv)
    tasks = _task_names(args.tasks)
    run = dict(workers=args.workers, progress=True, figures=True)

    orion = evaluate(tasks, args.trials, args.out / "orion-all-axes", axes=AXES, **run)
    baseline = evaluate(tasks, args.trials, args.out / "hand-motion-layout",
                        policy="hand-motion", axes=("layout",), **run)
    if args.orion_layout:
        layout = evaluate(tasks, args.trials, args.out / "orion-layout", axes=("layout",), **run)
        layout_name = "ORION, layout"
    else:
        layout, layout_name = orion, "ORION, all four axes"

    print(summary_table(orion), end="")
    print()
    print("| check | measured | target | |")
    print("|---|---|---|---|")
    for task, t in orion["tasks"].items():
        print(f"| {task} | {t['successes']}/{t['trials']} = {t['rate']:.1%} "
              f"({t['ci95'][0]:.1%}-{t['ci95'][1]:.1%}) | >= {MIN_TASK_RATE:.0%} | "
              f"{_verdict(t['rate'] >= MIN_TASK_RATE)} |")
    average = orion["average_rate"]
    print(f"| average over {len(orion['tasks'])} tasks | {average:.1%} | >= {MIN_AVERAGE_RATE:.0%} | "
          f"{_verdict(average >= MIN_AVERAGE_RATE)} |")
    hand = baseline["average_rate"]
    ratio = layout["average_rate"] / hand if hand > 0 else float("inf")
    print(f"| {layout_name} / hand-motion, layout | {layout['average_rate']:.1%} / {hand:.1%} = "
          f"{ratio:.2f}x | >= {MIN_BASELINE_RATIO:.0f}x | {_verdict(ratio >= MIN_BASELINE_RATIO)} |")
    comparison = orion.get("demo_settings")
    if comparison is not None:
        cells = ", ".join(f"{s} {c['successes']}/{c['trials']}" for s, c in comparison["settings"].items())
        p = comparison["p_value"]
        print(f"| demo settings ({cells}) | chi2 = {comparison['chi2']:.2f}, dof {comparison['dof']}, "
              f"p = {p:.3f} | p >= {SIGNIFICANCE} | {_verdict(p >= SIGNIFICANCE)} |")
    if not args.no_scaling:
        one, two = scaling_ratio(args.out, args.scaling_trials)
        print(f"| --workers 2 / --workers 1, {args.scaling_trials} trials | {two:.0f} s / {one:.0f} s = "
              f"{two / one:.2f} | <= {MAX_SCALING_RATIO} | {_verdict(two / one <= MAX_SCALING_RATIO)} |")


if __name__ == "__main__":
    main()
