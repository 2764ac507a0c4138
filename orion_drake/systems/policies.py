"""The policies a robot episode can run, by name: each builds a Drake
``Diagram`` with the ports of ``MakeOrionPolicy`` (camera0.*, panda.state,
hand.state in; panda.desired_state, hand.position_command, mode out).

``orion`` is ORION; ``pose-trajectory`` is ORION's RGB case (the
target's 6-DoF motion, the reference not registered: ``policy.pose_warping``);
``hand-motion`` and ``dense-correspondence`` are the paper's baselines (ORION's diagram with stages swapped, or from a plan whose
keypoints were tracked by dense optical flow); ``scripted`` is the upper
bound, built from the simulator's true poses (the only ``privileged`` policy:
the runner hands it ground truth, no other policy gets any).
``register_policy`` adds one.
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram

from orion_drake.errors import OrionError
from orion_drake.oog import ManipulationPlan
from orion_drake.policy.config import OrionPolicyConfig


@dc.dataclass
class PolicyInputs:
    """What a policy builder is given for one episode."""

    plan: ManipulationPlan | None
    """The plan from the demo video (None for a policy that needs none)."""
    plan_dir: Path | None
    """The plan's folder (None: a plan in memory)."""
    K: np.ndarray
    """The robot camera's intrinsics (3x3, px)."""
    q_home: np.ndarray
    """The arm's home configuration, rad."""
    X_WBase: RigidTransform
    """The robot base's pose in the world."""
    config: OrionPolicyConfig = dc.field(default_factory=OrionPolicyConfig)
    perception: str = "default"
    """``default`` (label-free) or ``oracle`` (the label image: an ablation)."""
    label_names: dict[int, str] | None = None
    """Render label -> object name (``oracle`` only)."""
    true_steps: list[tuple] | None = None
    """The task's pick-and-places from the true poses (``privileged`` policies
    only; ``policy.scripted.plan_pick_and_place_steps``)."""
    timings_s: dict[str, float] = dc.field(default_factory=dict)
    """Where a builder records how long its planning took, s."""
    meshcat: object = None
    """A Meshcat to draw the policy's decisions in (None: none)."""


@dc.dataclass(frozen=True)
class PolicySpec:
    """A named policy."""

    name: str
    build: Callable[[PolicyInputs], Diagram]
    tracker: str | None = "lk"
    """The keypoint tracker its plan is made with (``lk`` or ``dense``; None: it needs no plan)."""
    description: str = ""
    privileged: bool = False
    """It is given the simulator's true poses (an upper bound, not a method)."""


def _orion(inputs: PolicyInputs, **stages) -> Diagram:
    """ORION; from a plan of an RGB-only video (metric 3D estimated,
    ``plan.lift``), its RGB case: the target's 6-DoF motion replayed
    (``policy.pose_warping``), as the paper's appendix does."""
    from orion_drake.systems.orion_policy import MakeOrionPolicy

    if inputs.plan is not None and inputs.plan.lift is not None and "warp" not in stages:
        from orion_drake.policy.pose_warping import pose_trajectory_warp

        stages["warp"] = pose_trajectory_warp

    return MakeOrionPolicy(inputs.plan, inputs.K, inputs.q_home, inputs.X_WBase,
                           perception=inputs.perception, label_names=inputs.label_names,
                           config=inputs.config, meshcat=inputs.meshcat, **stages)


def _hand_motion(inputs: PolicyInputs) -> Diagram:
    from orion_drake.policy.hand_motion import HandPathWarp, hand_path_motion

    return _orion(inputs, warp=HandPathWarp(hand_paths_for(inputs.plan, inputs.plan_dir)),
                  motion_source=hand_path_motion)


def _pose_trajectory(inputs: PolicyInputs) -> Diagram:
    from orion_drake.policy.pose_warping import pose_trajectory_warp

    return _orion(inputs, warp=pose_trajectory_warp)


def hand_paths_for(plan: ManipulationPlan, plan_dir: Path | None) -> dict:
    """The demo hand's paths for the hand-motion baseline, measured once per
    plan folder and kept in the cache (``plan_cache.cache_dir``), keyed by the
    folder's digest: nothing is written into the user's plan folder."""
    from orion_drake.plan_cache import cache_dir, demo_key
    from orion_drake.policy.hand_motion import (
        HAND_PATHS_FILE,
        demo_hand_paths,
        load_hand_paths,
        save_hand_paths,
    )

    if plan_dir is None:
        return demo_hand_paths(plan)
    folder = cache_dir() / "hand_paths" / demo_key(Path(plan_dir), skip=(HAND_PATHS_FILE,))
    if (folder / HAND_PATHS_FILE).is_file():
        return load_hand_paths(folder)
    paths = demo_hand_paths(plan)
    save_hand_paths(paths, folder)
    return paths


def _scripted(inputs: PolicyInputs) -> Diagram:
    import time

    from orion_drake.systems.scripted_policy import MakeScriptedPolicy

    t0 = time.perf_counter()
    diagram = MakeScriptedPolicy(inputs.true_steps, inputs.q_home, inputs.X_WBase)
    inputs.timings_s["planning"] = time.perf_counter() - t0
    return diagram


POLICIES: dict[str, PolicySpec] = {}


def register_policy(spec: PolicySpec) -> None:
    """Adds (or replaces) a policy under ``spec.name``."""
    POLICIES[spec.name] = spec


def get_policy(name: str) -> PolicySpec:
    if name not in POLICIES:
        raise OrionError(f"unknown policy '{name}' (known: {', '.join(POLICIES)})")
    return POLICIES[name]


register_policy(PolicySpec("orion", _orion, "lk", "ORION: the demo's keypoints, warped"))
register_policy(PolicySpec("hand-motion", _hand_motion, "lk",
                           "the paper's baseline: the demo hand's warped path"))
register_policy(PolicySpec("pose-trajectory", _pose_trajectory, "lk",
                           "the paper's RGB case: the target's demo 6-DoF motion replayed "
                           "from its observed start to its end pose relative to the "
                           "observed reference (not registered)"))
register_policy(PolicySpec("dense-correspondence", _orion, "dense",
                           "the paper's baseline: keypoints tracked by dense optical flow"))
register_policy(PolicySpec("scripted", _scripted, None,
                           "the upper bound: planned from the simulator's true poses",
                           privileged=True))
