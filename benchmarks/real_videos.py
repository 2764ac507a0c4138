"""The ORION authors' real videos (RGB only) driving the simulated robot.

    python -m benchmarks.real_videos [--videos ../shared/real_videos] [--first-seed N]
                                     [--trials 5] [--only place_mug,llama,breakfast]
                                     [--out DIR] [--pictures DIR]

Each video is imported (its intrinsics from ``--fov-deg``, default the
importer's), planned from the first-frame boxes of
``tests/data/real_video_boxes.json`` (RGB-only: metric 3D by
``planning.monocular``), and its task run in simulation on ``--trials``
seeds from ``--first-seed`` (the paper's four generalisation axes off: the
scene's layout is the seed's). Prints each plan's steps and how its 3D was
obtained, then per task the successes; writes ``trials.jsonl`` and the plans'
keyframe pictures under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path

from orion_drake.files import write_atomically
from orion_drake.importers import import_mp4
from orion_drake.oog import save_plan
from orion_drake.planning.build_plan import PlanConfig, build_plan
from orion_drake.planning.pictures import write_pictures
from orion_drake.rollout import run_episode

VIDEOS = {"place_mug": "mug_on_coaster", "llama": "succulents_in_llama_vase",
          "breakfast": "prepare_breakfast"}
"""Video (stem) -> the task it demonstrates."""
BOXES = Path(__file__).resolve().parents[1] / "tests" / "data" / "real_video_boxes.json"


def plan_video(video: Path, workdir: Path, pictures: Path | None):
    """(the plan, its folder) of one real video, planned from its boxes."""
    boxes = json.loads(BOXES.read_text())[video.name]["objects"]
    demo = import_mp4(video, workdir / f"{video.stem}_demo")
    plan, art = build_plan(demo, PlanConfig(boxes=[(b.get("name"), tuple(b["box"])) for b in boxes]))
    folder = save_plan(plan, workdir / f"{video.stem}_plan")
    if pictures is not None:
        pictures.mkdir(parents=True, exist_ok=True)
        for path in write_pictures(plan, art, folder):
            shutil.copy(path, pictures / f"{video.stem}_{path.name}")
    return plan, folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--videos", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "real_videos")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--only", default=",".join(VIDEOS))
    parser.add_argument("--out", type=Path, default=None, help="results folder (trials.jsonl)")
    parser.add_argument("--pictures", type=Path, default=None, help="where to copy the plans' pictures")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for stem in args.only.split(","):
            plan, folder = plan_video(args.videos / f"{stem}.mp4", Path(tmp), args.pictures)
            names = {n.id: n.description for n in plan.oogs[0].objects}
            print(f"{stem}: keyframes {plan.keyframes}; steps: " + "; ".join(
                f"{names[s.target]} -> {names.get(s.reference)} ({s.start_frame}-{s.end_frame}, {s.grip})"
                for s in plan.steps), flush=True)
            print(f"  {plan.lift.describe()}", flush=True)
            task = VIDEOS[stem]
            for seed in range(args.first_seed, args.first_seed + args.trials):
                r = run_episode(task, "orion", seed, plan=folder, progress=False)
                rows.append({"video": stem, "task": task, "seed": seed, "success": r.success,
                             "failure_mode": r.failure_mode, "reason": r.reason,
                             "trajectory_digest": r.details.get("trajectory_digest")})
                print(f"  {task} seed {seed}: {'success' if r.success else 'FAILURE'} - {r.reason}", flush=True)
    print()
    for stem in args.only.split(","):
        done = [r for r in rows if r["video"] == stem]
        print(f"{stem} -> {VIDEOS[stem]}: {sum(r['success'] for r in done)}/{len(done)}")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        write_atomically(args.out / "trials.jsonl", "".join(json.dumps(r) + "\n" for r in rows))


if __name__ == "__main__":
    main()
