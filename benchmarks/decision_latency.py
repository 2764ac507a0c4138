"""Decision latency of the ORION policy, stage by stage, and eq. (1) solved by
Drake against the torch reference optimiser.

    python -m benchmarks.decision_latency [--seeds 0-9] [--demo-setting office] [--no-torch]

For each seeded robot layout, from the home configuration: render the robot
camera, then perception (self-filter, proposals, correspondence, OOG),
matching, registration + warping, eq. (1) optimisation, grasp + IK (the
pipeline the policy's systems run, one process, nothing else running).
Prints per stage the median and the worst time (s).

Then, on the same warped trajectories, eq. (1) by Drake's ``Solve`` and by the
paper's torch optimiser (random quaternions, 200 rotation-only + 200 joint Adam
steps): residual / residual of the closed-form per-step optimum, and time. The
policy's own trajectories (Algorithms 4 + 3) are rigid, so both residuals are
~0 there; the ratio is measured on translation-only warping (Algorithm 3
alone), which bends the keypoint set and leaves a real residual.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks.plan_accuracy import _seeds
from orion_drake.plan_cache import cached_demo, plan_for_demo
from orion_drake.policy.ik import PandaKinematics
from orion_drake.policy.matching import match_keyframe
from orion_drake.policy.scene import observed_oog, propose_objects, robot_pixels
from orion_drake.policy.config import OrionPolicyConfig
from orion_drake.policy.step_planning import plan_step, warp_step
from orion_drake.policy.trajectory_optimization import (
    closed_form_motion,
    eq1_residual,
    optimize_motion,
)
from orion_drake.scenario import load_scenario
from orion_drake.station import MakeStation, camera_intrinsics, station_plant
from orion_drake.tasks import get_task
from orion_drake.tasks.base import set_layout

STAGES = ("render", "perception", "matching", "registration+warping", "optimization",
          "grasp+ik", "total")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--demo-setting", default="office")
    parser.add_argument("--no-torch", action="store_true")
    args = parser.parse_args()
    plan, _ = plan_for_demo(cached_demo("mug_on_coaster", args.demo_setting, 0, progress=False),
                            progress=False)
    scenario = load_scenario("mug_on_coaster")
    station = MakeStation(scenario)
    plant = station_plant(station)
    K = camera_intrinsics(scenario)
    q = np.asarray(scenario.panda.q_home)
    kin = PandaKinematics()
    task = get_task("mug_on_coaster")
    times = {s: [] for s in STAGES}
    trajectories = []
    for seed in _seeds(args.seeds):
        context = station.CreateDefaultContext()
        set_layout(plant, plant.GetMyMutableContextFromRoot(context), task.sample_layout(seed))
        t0 = time.perf_counter()
        rgb = np.asarray(station.GetOutputPort("camera0.rgb_image").Eval(context).data)[..., :3]
        depth = np.asarray(station.GetOutputPort("camera0.depth_image").Eval(context).data)[..., 0]
        X_WC = station.GetOutputPort("camera0.X_WC").Eval(context)
        t1 = time.perf_counter()
        exclude = robot_pixels(np.nan_to_num(depth, posinf=0.0), K, X_WC, kin.link_origins(q))
        scene = observed_oog(plan, propose_objects(rgb, depth, K, X_WC, exclude))
        t2 = time.perf_counter()
        match = match_keyframe(plan, scene.oog)
        t3 = time.perf_counter()
        warped = warp_step(plan, match, scene)
        t4 = time.perf_counter()
        optimize_motion(warped.warped_W, warped.weights)
        t5 = time.perf_counter()
        plan_step(warped, kin, q, q)  # (repeats eq. 1: subtracted below)
        t6 = time.perf_counter()
        for stage, dt in zip(STAGES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4,
                                      (t6 - t5) - (t5 - t4), (t6 - t0) - (t5 - t4))):
            times[stage].append(dt)
        bent = warp_step(plan, match, scene, _translation_only())
        trajectories.append((warped.warped_W, warped.weights, "policy"))
        trajectories.append((bent.warped_W, bent.weights, "translation-only"))
    print(f"decision latency over {len(times['total'])} layouts (median / max, s):")
    for stage in STAGES:
        print(f"  {stage:20s} {np.median(times[stage]):.3f} / {np.max(times[stage]):.3f}")

    print("\neq. (1): residual / closed-form per-step optimum, and time (median over trajectories)")
    rows = {}
    for P, w, kind in trajectories:
        optimum = eq1_residual(P, closed_form_motion(P, w), w)
        drake = optimize_motion(P, w)
        entry = rows.setdefault(kind, {"optimum": [], "drake": [], "drake_t": [], "torch": [],
                                       "torch_t": [], "ratio_d": [], "ratio_t": []})
        entry["optimum"].append(optimum)
        entry["drake"].append(drake.residual)
        entry["drake_t"].append(drake.solve_time_s)
        entry["ratio_d"].append(drake.residual / optimum if optimum > 1e-12 else np.nan)
        if not args.no_torch:
            from orion_drake.policy.torch_reference import torch_optimize_motion

            ref = torch_optimize_motion(P, w)
            entry["torch"].append(ref.residual)
            entry["torch_t"].append(ref.solve_time_s)
            entry["ratio_t"].append(ref.residual / optimum if optimum > 1e-12 else np.nan)
    for kind, e in rows.items():
        print(f"  {kind} warping ({len(e['optimum'])} trajectories, {trajectories[0][0].shape[0]}+ "
              f"steps): optimum median {np.median(e['optimum']):.3g} m^2")
        ratio = np.nanmax(e["ratio_d"]) if not np.all(np.isnan(e["ratio_d"])) else float("nan")
        print(f"    Drake Solve   residual {np.median(e['drake']):.3g} m^2, worst ratio "
              f"{ratio:.4f}, time {np.median(e['drake_t']) * 1000:.1f} ms")
        if e["torch"]:
            ratio_t = np.nanmax(e["ratio_t"]) if not np.all(np.isnan(e["ratio_t"])) else float("nan")
            print(f"    torch 2x200   residual {np.median(e['torch']):.3g} m^2, worst ratio "
                  f"{ratio_t:.4f}, time {np.median(e['torch_t']) * 1000:.1f} ms")


def _translation_only() -> OrionPolicyConfig:
    """The policy's settings with Algorithm 4 off (translation warping only)."""
    config = OrionPolicyConfig()
    config.warping.rotation = False
    return config


if __name__ == "__main__":
    main()

