"""Run one episode of a task: ``python -m orion_drake.run --task mug_on_coaster``.

With no other flag: the ORION policy learns from the task's synthetic demo
video (synthesized and planned once, then cached; see ``plan_cache``), a robot
scene is sampled (``--seed``), the closed loop runs, and the result (success or
failure mode, timings) is printed and a standalone Meshcat HTML recording is
written (``--record``, default ``orion_drake_<task>_<policy>_seed<N>.html``).
``--demo DIR`` learns from any orion-demo/1 folder, ``--plan DIR`` from a plan
folder. ``--json FILE`` writes the result, ``--meshcat`` serves the rollout
live on localhost. Bad input exits with status 2 and one message.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from orion_drake.errors import OrionError, run_cli
from orion_drake.files import check_apart, check_output_file, write_atomically
from orion_drake.rollout import PERCEPTIONS, POLICIES, run_episode
from orion_drake.tasks import TASKS


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m orion_drake.run",
        description="Run one episode of an orion_drake task in the simulated Panda station.",
    )
    parser.add_argument("--task", default="mug_on_coaster", choices=sorted(TASKS),
                        help="task to run (default: %(default)s)")
    parser.add_argument("--policy", default="orion", choices=POLICIES,
                        help="'orion' learns from one demo video and sees through the robot "
                             "camera; 'hand-motion' and 'dense-correspondence' are the paper's "
                             "baselines; 'scripted' reads the true object poses (the upper-bound "
                             "baseline) (default: %(default)s)")
    parser.add_argument("--demo", type=Path, metavar="DIR",
                        help="demo video folder (orion-demo/1) to learn from; default: the "
                             "task's synthetic kitchen demo, made once and cached")
    parser.add_argument("--plan", type=Path, metavar="DIR",
                        help="plan folder (from python -m orion_drake.plan) to use instead")
    parser.add_argument("--perception", default="default", choices=PERCEPTIONS,
                        help="'default': label-free; 'oracle': the simulator's label image "
                             "(an ablation) (default: %(default)s)")
    parser.add_argument("--policy-config", type=Path, metavar="FILE",
                        help="the policy's settings (YAML, OrionPolicyConfig; settings it does "
                             "not name keep their defaults, diagrams/orion_policy.yaml)")
    parser.add_argument("--scenario", metavar="FILE",
                        help="scenario YAML to use instead of the task's own "
                             "(a path, or a name in diagrams/)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the object layout (default: %(default)s)")
    parser.add_argument("--axes", default="layout",
                        help="what the seed varies: any of layout,camera,background,instance "
                             "('all'), depth_noise,calibration,physics,disturbance ('lab': "
                             "all eight) (default: %(default)s)")
    parser.add_argument("--severity", type=float, default=1.0,
                        help="severity of the lab axes (default: %(default)s)")
    parser.add_argument("--json", type=Path, metavar="FILE",
                        help="write the result as JSON to FILE")
    parser.add_argument("--record", type=Path, metavar="FILE.html",
                        help="where to write the standalone Meshcat recording of the rollout "
                             "(default: orion_drake_<task>_<policy>_seed<N>.html)")
    parser.add_argument("--no-record", action="store_true", help="write no recording")
    parser.add_argument("--meshcat", action="store_true",
                        help="serve the rollout live in Meshcat (localhost only); "
                             "keeps running until Ctrl-C")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body():
        if args.policy == "scripted" and (args.demo or args.plan or args.policy_config
                                          or args.perception != "default"):
            raise OrionError("--demo, --plan, --policy-config and --perception are not for "
                             "--policy scripted")
        from orion_drake.policy.config import load_policy_config

        policy_config = load_policy_config(args.policy_config)
        if args.demo is not None and args.plan is not None:
            raise OrionError("give --demo or --plan, not both")
        if args.no_record:
            args.record = None
        elif args.record is None:
            args.record = Path(f"orion_drake_{args.task}_{args.policy}_seed{args.seed}.html")
        if args.seed < 0:
            raise OrionError(f"--seed: seeds are >= 0, got {args.seed}")
        from orion_drake.variation import parse_axes, parse_severities

        axes = parse_axes(args.axes)
        (severity,) = parse_severities(repr(args.severity))
        for path, flag, suffix in ((args.json, "--json", None), (args.record, "--record", ".html")):
            if path is not None:
                check_output_file(path, flag, suffix)
                check_apart(path, {"plan folder": args.plan, "demo folder": args.demo}, flag)
        meshcat = None
        if args.meshcat:
            from orion_drake.station import StartMeshcat

            meshcat = StartMeshcat()
            print(f"Meshcat: {meshcat.web_url()}", flush=True)
        result = run_episode(args.task, args.policy, args.seed, plan=args.plan, demo=args.demo,
                             perception=args.perception, policy_config=policy_config,
                             meshcat=meshcat,
                             record=args.record, progress=not args.no_progress,
                             scenario=args.scenario, axes=axes, severity=severity)
        if args.json is not None:  # First: nothing after the rollout may lose it.
            write_atomically(args.json, json.dumps(result.to_json(), indent=2) + "\n")
        print(result.summary_line())
        print("timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in result.timings_s.items()))
        print(f"safety: table penetration {result.max_table_penetration_m * 1000:.1f} mm, "
              f"joint-limit violations {result.joint_limit_violations}, "
              f"largest joint step {result.max_joint_step_rad:.3f} rad")
        if args.record is not None:
            if "recording_error" in result.details:
                raise OrionError(f"--record: {args.record}: {result.details['recording_error']}"
                                 + (f" (the result is in {args.json})" if args.json else ""))
            print(f"recording: {args.record}")
        if args.meshcat:
            print("Serving Meshcat; press Ctrl-C to stop.", flush=True)
            try:
                while True:
                    time.sleep(1.0)
            except KeyboardInterrupt:
                pass

    return run_cli(body, "run")


if __name__ == "__main__":
    sys.exit(main())
