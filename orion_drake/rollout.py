"""One episode of a task in the simulated station: sample a layout, run a
policy in closed loop, judge the outcome from ground truth.

Policies: ``orion`` (the ORION policy diagram, fed by the robot camera; its
plan comes from a demo video), ``scripted`` (reads the true object poses:
the upper-bound baseline), and the paper's baselines ``hand-motion`` and
``dense-correspondence`` (the same diagram, other action source or tracker). Every episode is also checked for safety: the
robot's lowest point against the table, joint limits, and joint steps.
"""

from __future__ import annotations

import dataclasses as dc
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import TrajectorySource
from tqdm import tqdm

from orion_drake.errors import OrionError
from orion_drake.files import write_atomically
from orion_drake.oog import ManipulationPlan, load_plan
from orion_drake.policy.ik import CLEARANCE_POINTS, PandaKinematics
from orion_drake.policy.scripted import plan_pick_and_place_steps
from orion_drake.scenario import load_scenario
from orion_drake.station import (
    ARM_JOINTS,
    MakeStation,
    StartMeshcat,
    body_render_labels,
    camera_intrinsics,
    station_plant,
)
from orion_drake.tasks import get_task
from orion_drake.tasks.base import (
    MISSED_GRASPING,
    MISSED_TRACKING,
    UNSATISFIED_CONTACTS,
    TaskOutcome,
    body_pose,
    set_layout,
)

POLICIES = ("orion", "scripted", "hand-motion", "dense-correspondence")
"""``orion``; ``scripted`` (true poses: the upper bound); the paper's baselines
``hand-motion`` (replays the warped demo hand path) and ``dense-correspondence``
(the plan's keypoints tracked by dense optical flow)."""
PERCEPTIONS = ("default", "oracle")
LIFT_THRESHOLD = 0.03
"""Height (m) the target must rise above its start for a grasp to count."""


@dc.dataclass
class EpisodeResult:
    task: str
    policy: str
    seed: int
    success: bool
    failure_mode: str | None
    sim_time_s: float
    wall_time_s: float
    reason: str = ""
    details: dict = dc.field(default_factory=dict)
    timings_s: dict = dc.field(default_factory=dict)
    max_joint_step_rad: float = 0.0
    max_table_penetration_m: float = 0.0
    joint_limit_violations: int = 0
    decisions: list = dc.field(default_factory=list)
    """The ORION sequencer's decision log (one dict per decision)."""

    def summary_line(self) -> str:
        verdict = "SUCCESS" if self.success else f"FAILURE ({self.failure_mode})"
        return (f"{self.task} policy={self.policy} seed={self.seed}: {verdict} - "
                f"{self.reason}; sim {self.sim_time_s:.1f} s in {self.wall_time_s:.1f} s wall")

    def to_json(self) -> dict:
        return {
            "task": self.task, "policy": self.policy, "seed": self.seed,
            "success": self.success, "failure_mode": self.failure_mode,
            "sim_time_s": round(self.sim_time_s, 4),
            "wall_time_s": round(self.wall_time_s, 4),
            "reason": self.reason, "details": self.details,
            "timings_s": {k: round(v, 4) for k, v in self.timings_s.items()},
            "max_joint_step_rad": round(self.max_joint_step_rad, 5),
            "max_table_penetration_m": round(self.max_table_penetration_m, 5),
            "joint_limit_violations": self.joint_limit_violations,
            "decisions": self.decisions,
        }


class CameraPoller(LeafSystem):
    """Renders the station's camera images periodically (at ``fps``), as a
    perception system would, so that rendering cost shows up in timings."""

    def __init__(self, fps: float, ports: list[str]):
        super().__init__()
        self._inputs = [self.DeclareAbstractInputPort(name, _image_value(name)) for name in ports]
        self.DeclarePeriodicPublishEvent(1.0 / fps, 0.0, self._poll)
        self.frames = 0

    def _poll(self, context):
        for port in self._inputs:
            port.Eval(context)
        self.frames += 1


def _image_value(name: str):
    from pydrake.common.value import AbstractValue
    from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U

    if name.endswith("rgb_image"):
        return AbstractValue.Make(ImageRgba8U())
    if name.endswith("depth_image"):
        return AbstractValue.Make(ImageDepth32F())
    return AbstractValue.Make(ImageLabel16I())


class _Monitor:
    """Samples the plant during a rollout: the targets' lifts, the robot's
    lowest point (fingertips and hand corners) against the table top z = 0,
    joint-limit violations, and the arm's joint positions (for determinism)."""

    def __init__(self, plant, targets: list[str]):
        self.plant = plant
        self.targets = list(dict.fromkeys(targets))
        panda = plant.GetModelInstanceByName("panda")
        self.joints = [plant.GetJointByName(n, panda) for n in ARM_JOINTS]
        self.lower = np.array([j.position_lower_limits()[0] for j in self.joints])
        self.upper = np.array([j.position_upper_limits()[0] for j in self.joints])
        self.bodies = [(plant.GetBodyByName(b, panda), np.asarray(pts, float).T)
                       for b, pts in CLEARANCE_POINTS.items()]
        self.z_start = None
        self.lifts = np.zeros(len(self.targets))
        self.min_z = np.inf
        self.violations = 0
        self.q = []

    @property
    def max_lift(self) -> float:
        """The least of the targets' highest lifts above their start, m (a
        target never lifted makes it small)."""
        return float(self.lifts.min())

    def sample(self, context) -> None:
        z = np.array([body_pose(self.plant, context, t).translation()[2] for t in self.targets])
        if self.z_start is None:
            self.z_start = z
        self.lifts = np.maximum(self.lifts, z - self.z_start)
        for body, pts in self.bodies:
            p_W = self.plant.EvalBodyPoseInWorld(context, body).multiply(pts)
            self.min_z = min(self.min_z, float(p_W[2].min()))
        q = np.array([j.get_angle(context) for j in self.joints])
        self.violations += int(np.count_nonzero((q < self.lower - 1e-3) | (q > self.upper + 1e-3)))
        self.q.append(q)

    @property
    def penetration(self) -> float:
        return max(0.0, -self.min_z) if np.isfinite(self.min_z) else 0.0

    def digest(self) -> str:
        import hashlib

        return hashlib.sha256(np.round(np.array(self.q), 6).tobytes()).hexdigest()[:16]


def run_episode(
    task_name: str = "mug_on_coaster",
    policy: str = "orion",
    seed: int = 0,
    *,
    plan: ManipulationPlan | str | Path | None = None,
    demo: str | Path | None = None,
    perception: str = "default",
    policy_config=None,
    meshcat=None,
    record: Path | None = None,
    render_cameras: bool = False,
    progress: bool = True,
    settle_time: float = 1.0,
    time_limit: float | None = None,
    scenario: str | Path | None = None,
    axes: tuple[str, ...] = (),
) -> EpisodeResult:
    """Runs one episode and judges it with the task's success predicate.

    ``policy``: one of ``POLICIES``. For all but ``scripted``: ``plan`` (a plan
    or plan folder) or ``demo`` (a demo folder, planned and cached); by default
    the task's cached synthetic kitchen demo. ``perception``: ``default``
    (label-free) or ``oracle`` (label image: an ablation).
    ``meshcat``: a Meshcat to draw in (``record`` makes one if not given);
    ``record``: write the rollout as a standalone Meshcat HTML file;
    ``render_cameras``: render the cameras at their fps during the rollout;
    ``time_limit``: simulated seconds before the episode is cut (orion);
    ``scenario``: a scenario file to use instead of the task's own;
    ``axes``: generalisation axes varied in this trial (``variation.AXES``;
    ``layout`` is always the seed's).
    """
    if policy not in POLICIES:
        raise OrionError(f"unknown policy '{policy}' (known: {', '.join(POLICIES)})")
    if perception not in PERCEPTIONS:
        raise OrionError(f"unknown perception '{perception}' (known: {', '.join(PERCEPTIONS)})")
    wall_start = time.perf_counter()
    timings: dict[str, float] = {}
    task = get_task(task_name)
    scenario = load_scenario(task.scenario if scenario is None else scenario)
    missing = [name for name in task.objects if name not in scenario.objects]
    if missing:
        raise OrionError(f"scenario: objects: task '{task_name}' needs {missing}, "
                         f"the scenario has {scenario.objects}")
    if policy != "scripted":
        plan, plan_dir = _resolve_plan(task_name, plan, demo, progress, timings,
                                       tracker="dense" if policy == "dense-correspondence" else "lk")
        if policy == "hand-motion":
            from orion_drake.policy.step_planning import PolicyConfig

            policy_config = dc.replace(policy_config or PolicyConfig(), action_source="hand",
                                       hand_paths=_hand_paths(plan, plan_dir))
    if record is not None and meshcat is None:
        meshcat = StartMeshcat()
    layout = task.sample_layout(seed)
    variation = None
    if set(axes) - {"layout"}:
        from orion_drake.variation import sample_variation

        variation = sample_variation(task, seed, tuple(axes), layout)
        layout = dict(layout, **{d.name: d.X_WO for d in variation.distractors})
    station = MakeStation(scenario, meshcat=meshcat, variation=variation)
    plant = station_plant(station)
    station_context = station.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(station_context)
    set_layout(plant, plant_context, layout)
    X_WBase = plant.EvalBodyPoseInWorld(plant_context, plant.GetBodyByName("panda_link0"))
    q_home = np.asarray(scenario.panda.q_home)

    builder = DiagramBuilder()
    builder.AddSystem(station)
    sequencer = None
    if policy == "scripted":
        # Plan from the simulator's true poses (the scripted policy's privilege).
        t0 = time.perf_counter()
        kinematics = PandaKinematics(X_WBase)
        joint_plan = plan_pick_and_place_steps(kinematics, q_home, [
            (body_pose(plant, plant_context, st.target),
             body_pose(plant, plant_context, st.reference), st.grasp_height,
             np.asarray(st.place_offset), st.place_height, st.tilt, st.release,
             st.target_point) for st in task.steps()])
        timings["planning"] = time.perf_counter() - t0
        q_source = builder.AddNamedSystem(
            "arm_trajectory", TrajectorySource(joint_plan.q_trajectory(), output_derivative_order=1)
        )
        w_source = builder.AddNamedSystem("hand_trajectory",
                                          TrajectorySource(joint_plan.width_trajectory()))
        builder.Connect(q_source.get_output_port(), station.GetInputPort("panda.desired_state"))
        builder.Connect(w_source.get_output_port(), station.GetInputPort("hand.position_command"))
        end_time = joint_plan.duration + settle_time
    else:
        from orion_drake.systems.orion_policy import MakeOrionPolicy, connect_to_station

        orion = builder.AddNamedSystem("orion_policy", MakeOrionPolicy(
            plan, camera_intrinsics(scenario), q_home, X_WBase, perception=perception,
            label_names=body_render_labels(station, task.objects) if perception == "oracle" else None,
            config=policy_config))
        connect_to_station(builder, orion, station)
        sequencer = orion.GetSubsystemByName("sequencer")
        end_time = time_limit if time_limit is not None else 30.0 * (len(plan.steps) + 1)
    poller = None
    if render_cameras:
        ports = [station.get_output_port(i).get_name() for i in range(station.num_output_ports())]
        image_ports = [p for p in ports if p.endswith(("rgb_image", "depth_image", "label_image"))]
        fps = min(c.fps for c in scenario.cameras.values())
        poller = builder.AddNamedSystem("camera_poller", CameraPoller(fps, image_ports))
        for name in image_ports:
            builder.Connect(station.GetOutputPort(name), poller.GetInputPort(name))
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    station_context = station.GetMyMutableContextFromRoot(context)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    set_layout(plant, plant_context, layout)
    simulator.Initialize()
    if meshcat is not None and record is not None:
        meshcat.StartRecording(set_visualizations_while_recording=False)

    t0 = time.perf_counter()
    monitor = _Monitor(plant, [st.target for st in task.steps()])
    monitor.sample(plant_context)
    step = 0.05
    done_at = None
    bar = tqdm(total=end_time, desc=f"{task_name} {policy} seed {seed}", unit="sim s",
               disable=not progress, leave=False, bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} s")
    t = 0.0
    diverged = None
    while t < end_time - 1e-9:
        t = min(end_time, t + step)
        try:
            simulator.AdvanceTo(t)
        except RuntimeError as e:
            # Contact forces blew up (NaN poses): the rollout fails there; the
            # state is garbage, so the task is not judged from it.
            if "non-finite" not in str(e) and "NaN" not in str(e):
                raise
            diverged = f"the simulation diverged at t = {context.get_time():.2f} s ({e})"
            break
        monitor.sample(plant_context)
        bar.update(step)
        if sequencer is not None and done_at is None:
            s = sequencer.GetOutputPort("mode").Eval(sequencer.GetMyContextFromRoot(context))
            if s.mode == "done":
                done_at = t
                end_time = min(end_time, t + settle_time)
    bar.close()
    elapsed = time.perf_counter() - t0
    sim_time = context.get_time()

    if diverged is None:
        outcome = task.evaluate(
            plant, plant_context,
            station.GetOutputPort("query_object").Eval(station_context),
            station.GetOutputPort("contact_results").Eval(station_context),
        )
    else:
        outcome = TaskOutcome(False, diverged, {"simulation_diverged": True})
    failure = None
    details = dict(outcome.details, max_lift_m=float(monitor.max_lift),
                   trajectory_digest=monitor.digest())
    if variation is not None:
        details["variation"] = variation.to_json()
    decisions: list = []
    max_step = 0.0
    if sequencer is not None:
        s = sequencer.GetOutputPort("mode").Eval(sequencer.GetMyContextFromRoot(context))
        decisions = [dict(d) for d in s.decisions]
        max_step = s.max_joint_step
        details.update(sequencer_status=s.status or "time_limit", sequencer_reason=s.reason,
                       steps_done=s.steps_done)
        stages = ("render", "perception", "matching", "registration", "warping",
                  "optimization", "ik")
        for d in decisions:
            for k in stages:
                if k in d["timings_s"]:
                    timings[k] = timings.get(k, 0.0) + d["timings_s"][k]
        timings["simulation"] = elapsed - sum(d["decide_wall_s"] for d in decisions)
        if not outcome.success and s.status in (MISSED_TRACKING, MISSED_GRASPING,
                                                 UNSATISFIED_CONTACTS):
            failure = s.status
    else:
        timings["simulation"] = elapsed
        max_step = joint_plan.max_joint_step()
    if not outcome.success and failure is None:
        failure = MISSED_GRASPING if monitor.max_lift < LIFT_THRESHOLD else UNSATISFIED_CONTACTS
    if poller is not None:
        details["camera_frames"] = poller.frames

    if meshcat is not None and record is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        write_atomically(Path(record), meshcat.StaticHtml())

    reason = outcome.reason
    if failure is not None and sequencer is not None and details.get("sequencer_reason") \
            and details["sequencer_status"] not in ("complete",):
        reason = f"{outcome.reason} ({details['sequencer_status']}: {details['sequencer_reason']})"
    return EpisodeResult(
        task=task_name, policy=policy, seed=seed, success=outcome.success,
        failure_mode=failure, sim_time_s=sim_time,
        wall_time_s=time.perf_counter() - wall_start, reason=reason,
        details=details, timings_s=timings, max_joint_step_rad=max_step,
        max_table_penetration_m=monitor.penetration,
        joint_limit_violations=monitor.violations, decisions=decisions,
    )


def _resolve_plan(task_name, plan, demo, progress, timings,
                  tracker: str = "lk") -> tuple[ManipulationPlan, Path | None]:
    """The plan (and its folder, when it has one) from a plan, a plan folder,
    a demo folder, or the task's cached demo."""
    from orion_drake.plan_cache import cached_demo, plan_for_demo

    if plan is not None and demo is not None:
        raise OrionError("give a plan or a demo, not both")
    if isinstance(plan, ManipulationPlan):
        return plan, None
    if plan is not None:
        return load_plan(plan), Path(plan)
    demo_dir = Path(demo) if demo is not None else cached_demo(task_name, progress=progress,
                                                               timings=timings)
    t0 = time.perf_counter()
    result, path = plan_for_demo(demo_dir, progress=progress, timings=timings, tracker=tracker)
    timings.setdefault("plan_loading", time.perf_counter() - t0)
    return result, path


def _hand_paths(plan: ManipulationPlan, plan_dir: Path | None) -> dict:
    """The demo hand's paths for the hand-motion baseline, kept next to the plan."""
    from orion_drake.policy.hand_motion import (
        HAND_PATHS_FILE,
        demo_hand_paths,
        load_hand_paths,
        save_hand_paths,
    )

    if plan_dir is not None and (plan_dir / HAND_PATHS_FILE).is_file():
        return load_hand_paths(plan_dir)
    paths = demo_hand_paths(plan)
    if plan_dir is not None:
        save_hand_paths(paths, plan_dir)
    return paths
