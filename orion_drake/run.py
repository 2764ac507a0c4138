"""Run one episode of a task: ``python -m orion_drake.run --task mug_on_coaster``.

Prints a one-line summary. ``--json FILE`` writes the result, ``--record
FILE.html`` a standalone Meshcat recording of the rollout, ``--meshcat`` serves
the rollout live on localhost. Bad input exits with status 2 and one message.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from orion_drake.errors import OrionError, run_cli
from orion_drake.files import write_atomically
from orion_drake.rollout import POLICIES, run_episode
from orion_drake.tasks import TASKS


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m orion_drake.run",
        description="Run one episode of an orion_drake task in the simulated Panda station.",
    )
    parser.add_argument("--task", default="mug_on_coaster", choices=sorted(TASKS),
                        help="task to run (default: %(default)s)")
    parser.add_argument("--policy", default="scripted", choices=POLICIES,
                        help="policy: 'scripted' reads the true object poses (the "
                             "upper-bound baseline) (default: %(default)s)")
    parser.add_argument("--scenario", metavar="FILE",
                        help="scenario YAML to use instead of the task's own "
                             "(a path, or a name in diagrams/)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the object layout (default: %(default)s)")
    parser.add_argument("--json", type=Path, metavar="FILE",
                        help="write the result as JSON to FILE")
    parser.add_argument("--record", type=Path, metavar="FILE.html",
                        help="write a standalone Meshcat recording of the rollout")
    parser.add_argument("--meshcat", action="store_true",
                        help="serve the rollout live in Meshcat (localhost only); "
                             "keeps running until Ctrl-C")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body():
        for path, flag, suffix in ((args.json, "--json", None), (args.record, "--record", ".html")):
            if path is None:
                continue
            if path.is_dir():
                raise OrionError(f"{flag}: {path} is a directory")
            if suffix and path.suffix.lower() != suffix:
                raise OrionError(f"{flag}: {path} must end with {suffix}")
        meshcat = None
        if args.meshcat:
            from orion_drake.station import StartMeshcat

            meshcat = StartMeshcat()
            print(f"Meshcat: {meshcat.web_url()}", flush=True)
        result = run_episode(args.task, args.policy, args.seed, meshcat=meshcat,
                             record=args.record, progress=not args.no_progress,
                             scenario=args.scenario)
        print(result.summary_line())
        if args.json is not None:
            write_atomically(args.json, json.dumps(result.to_json(), indent=2) + "\n")
        if args.record is not None:
            print(f"recording: {args.record}")
        if args.meshcat:
            print("Serving Meshcat; press Ctrl-C to stop.", flush=True)
            try:
                while True:
                    time.sleep(1.0)
            except KeyboardInterrupt:
                pass

    return run_cli(body)


if __name__ == "__main__":
    sys.exit(main())
