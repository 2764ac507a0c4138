"""The evaluation protocol's acceptance figures, measured and checked.

    python -m benchmarks.acceptance --out DIR [--trials 50] [--workers 2]
        [--tasks all] [--orion-layout] [--no-scaling] [--scaling-trials 6]
        [--baseline-trials N] [--check-finished K]

Runs (or resumes: each part is an ``orion_drake.evaluate`` results folder
under DIR, whose finished trials are read back, not redone)

  DIR/orion-all-axes      ORION, the tasks x ``--trials`` seeds, all four axes;
  DIR/hand-motion-layout  the hand-motion baseline, layout only, the first
                          ``--baseline-trials`` of the same seeds (default:
                          ``--trials``; the paper ran 15 a task);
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

A run that spans sessions (and commits) resumes only if the code still
behaves as the code that made its finished trials: ``--check-finished K``
first runs K of each results folder's finished trials again (the highest
seeds, taken from each task in turn) and stops, exit status 2, naming them,
if a trial's success or trajectory digest differs.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from orion_drake.errors import OrionError
from orion_drake.evaluate import (
    _prepare_plans,
    _execute,
    _read_finished,
    _task_names,
    evaluate,
    summary_table,
)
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


def check_finished(folder: Path, count: int, workers: int = 1) -> list[str]:
    """Runs ``count`` of the results folder's finished trials again (its
    tasks in turn, highest seed first; on ``workers`` processes) and returns
    one line for each whose success or trajectory digest differs from the one
    recorded."""
    rows = _read_finished(folder / "trials.jsonl")
    if count < 1 or not rows:
        return []
    config = json.loads((folder / "config.json").read_text())
    by_task: dict[str, list[dict]] = {}
    for r in sorted(rows, key=lambda r: -r["seed"]):
        by_task.setdefault(r["task"], []).append(r)
    chosen = []
    while len(chosen) < count and any(by_task.values()):
        for task in sorted(by_task):
            if by_task[task] and len(chosen) < count:
                chosen.append(by_task[task].pop(0))
    plans = _prepare_plans(sorted({r["task"] for r in chosen}), config["demo_settings"],
                           config["policy"], progress=False)
    jobs = [{"task": r["task"], "seed": r["seed"], "policy": config["policy"],
             "perception": config["perception"], "axes": config["axes"],
             "demo_setting": r.get("demo_setting"),
             "plan": plans.get((r["task"], r.get("demo_setting")))} for r in chosen]
    differ = []
    for r, again in zip(chosen, _execute(jobs, workers, None)):
        for key in ("success", "trajectory_digest"):
            if again[key] != r.get(key):
                differ.append(f"{folder.name}: {r['task']} seed {r['seed']}: {key} "
                              f"{r.get(key)!r} recorded, {again[key]!r} now")
                break
    return differ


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
    parser.add_argument("--baseline-trials", type=int, default=None, metavar="N",
                        help="trials per task of the hand-motion baseline (default: --trials)")
    parser.add_argument("--check-finished", type=int, default=0, metavar="K",
                        help="first run K finished trials of each results folder again; "
                             "stop if any differs (the code changed)")
    parser.add_argument("--check-only", action="store_true",
                        help="with --check-finished: stop after the check")
    args = parser.parse_args(argv)
    for name in ("trials", "workers", "scaling_trials", "baseline_trials"):
        value = getattr(args, name)
        if value is not None and value < 1:
            parser.error(f"--{name.replace('_', '-')} must be at least 1")
    if args.check_finished < 0:
        parser.error("--check-finished must not be negative")
    tasks = _task_names(args.tasks)
    for name in ("orion-all-axes", "hand-motion-layout", "orion-layout"):
        folder = args.out / name
        if args.check_finished and (folder / "config.json").is_file():
            differ = check_finished(folder, args.check_finished, args.workers)
            if differ:
                print("\n".join(differ), file=sys.stderr)
                print(f"{folder}: its finished trials were made by code that behaves "
                      "differently; use another --out", file=sys.stderr)
                raise SystemExit(2)
            print(f"{folder}: {args.check_finished} finished trial(s) run again: identical")
    if args.check_only:
        return
    run = dict(workers=args.workers, progress=True, figures=True)

    orion = evaluate(tasks, args.trials, args.out / "orion-all-axes", axes=AXES, **run)
    baseline = evaluate(tasks, args.baseline_trials or args.trials, args.out / "hand-motion-layout",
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
    hand_trials = sum(t["trials"] for t in baseline["tasks"].values())
    print(f"| {layout_name} / hand-motion, layout ({hand_trials} trials) | "
          f"{layout['average_rate']:.1%} / {hand:.1%} = "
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
    try:
        main()
    except OrionError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
