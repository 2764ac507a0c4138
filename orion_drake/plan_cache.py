"""Demonstrations and plans the policy needs, made once and cached on disk.

``python -m orion_drake.run --task mug_on_coaster`` with no other flag needs a
demo video and its plan: ``cached_demo`` synthesizes the task's demo (kitchen
setting, seed 0 by default) the first time, ``plan_for_demo`` extracts the plan
of any demo folder and keeps it under a key made of the folder's content (so an
edited demo gets a new plan). The cache lives in ``$ORION_DRAKE_CACHE``, else
``$XDG_CACHE_HOME/orion_drake``, else ``~/.cache/orion_drake``. Everything is
written to a temporary name and renamed, so an interrupted run leaves nothing
half-made.
"""

from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path

from orion_drake import __version__
from orion_drake.oog import ManipulationPlan, load_plan, save_plan
from orion_drake.video import open_demo

PLANNER_REVISION = 7
"""Bumped whenever plan generation changes what it extracts from a video: part
of the cache key, so a plan cached by older code is made again."""

DEFAULT_DEMO_SETTING = "kitchen"
"""The robot's station is a plain lab scene: any demo setting differs from it."""


def cache_dir() -> Path:
    root = os.environ.get("ORION_DRAKE_CACHE")
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "orion_drake"


def cached_demo(task: str, setting: str = DEFAULT_DEMO_SETTING, seed: int = 0,
                progress: bool = True, timings: dict | None = None) -> Path:
    """The folder of the task's synthetic demo, synthesized if not cached."""
    path = cache_dir() / "demos" / f"{task}_{setting}_seed{seed}"
    if not (path / "camera.json").is_file():
        from orion_drake.synth.demonstrator import DemoSpec, synthesize

        t0 = time.perf_counter()
        if progress:
            print(f"synthesizing the {task} demo ({setting}, seed {seed}) into {path} ...",
                  flush=True)
        synthesize(DemoSpec(task=task, setting=setting, seed=seed), path, overwrite=True,
                   progress=progress)
        if timings is not None:
            timings["demo_synthesis"] = time.perf_counter() - t0
    return path


def demo_key(demo_dir: Path, skip: tuple[str, ...] = ()) -> str:
    """A digest of the folder's files (names and bytes; file names in ``skip``
    left out), of this version and of the planner's revision."""
    h = hashlib.sha256(f"{__version__}/{PLANNER_REVISION}".encode())
    for p in sorted(Path(demo_dir).rglob("*")):
        if p.is_file() and p.name not in skip:
            h.update(str(p.relative_to(demo_dir)).encode())
            with open(p, "rb") as f:
                for chunk in iter(lambda: f.read(1 << 20), b""):
                    h.update(chunk)
    return h.hexdigest()[:16]


def plan_for_demo(demo_dir: str | Path, progress: bool = True,
                  timings: dict | None = None, tracker: str = "lk") -> tuple[ManipulationPlan, Path]:
    """The plan of a demo folder (any orion-demo/1 folder), extracted if not
    cached. ``tracker``: ``lk`` (ORION) or ``dense`` (the Dense-Correspondence
    baseline)."""
    from orion_drake.planning.build_plan import PlanConfig, build_plan

    demo_dir = Path(demo_dir)
    demo = open_demo(demo_dir)  # Validates first: a bad demo fails here, named.
    suffix = "" if tracker == "lk" else f"-{tracker}"
    path = cache_dir() / "plans" / f"{demo_dir.name}-{demo_key(demo_dir)}{suffix}"
    if (path / "plan.json").is_file():
        return load_plan(path), path
    t0 = time.perf_counter()
    plan, _ = build_plan(demo, PlanConfig(progress=progress, tracker=tracker))
    save_plan(plan, path, overwrite=True)
    if timings is not None:
        timings["plan_extraction"] = time.perf_counter() - t0
    return plan, path
