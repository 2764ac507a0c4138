"""The input fuzz suite, longer: the property-based tests of every reader
(demo folders, plans and boxes files, scenario files) with K times the
examples of the default suite, new ones each run.

    python -m benchmarks.fuzz [--scale 20]

Prints, per test file, the examples generated (hypothesis's statistics) and
the pytest summary (the hand-made cases run too): every example must hold (a
reader accepts a valid input or gives one error line).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FILES = ("tests/test_demo_inputs.py", "tests/test_plan_inputs.py",
         "tests/test_scenario_inputs.py")


def _examples_drawn(report: str) -> int:
    """Examples drawn, summed over hypothesis's statistics report."""
    return sum(int(n) for n in re.findall(r"(\d+) passing, \d+ failing", report))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.fuzz", description=__doc__)
    parser.add_argument("--scale", type=int, default=20, help="examples x this (default: 20)")
    args = parser.parse_args(argv)
    failed = 0
    for name in FILES:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "--hypothesis-show-statistics",
                               name], cwd=ROOT, capture_output=True, text=True, check=False,
                              env={**os.environ, "ORION_FUZZ_SCALE": str(args.scale)})
        last = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else proc.stderr
        drawn = _examples_drawn(proc.stdout)
        print(f"{name}: {drawn} generated examples, {time.perf_counter() - t0:.0f} s: {last}",
              flush=True)
        failed += proc.returncode != 0
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
