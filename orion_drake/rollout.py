"""One episode of a task in the simulated station: sample a layout, plan, run the
closed loop, judge the outcome from ground truth."""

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
from orion_drake.policy.ik import PandaKinematics
from orion_drake.policy.scripted import plan_pick_and_place
from orion_drake.scenario import load_scenario
from orion_drake.station import MakeStation, StartMeshcat, station_plant
from orion_drake.tasks import get_task
from orion_drake.tasks.base import (
    MISSED_GRASPING,
    UNSATISFIED_CONTACTS,
    body_pose,
    set_layout,
)

POLICIES = ("scripted",)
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


def run_episode(
    task_name: str = "mug_on_coaster",
    policy: str = "scripted",
    seed: int = 0,
    *,
    meshcat=None,
    record: Path | None = None,
    render_cameras: bool = False,
    progress: bool = True,
    settle_time: float = 1.0,
    scenario: str | Path | None = None,
) -> EpisodeResult:
    """Runs one episode and judges it with the task's success predicate.

    ``meshcat``: a Meshcat to draw in (``record`` makes one if not given);
    ``record``: write the rollout as a standalone Meshcat HTML file;
    ``render_cameras``: render the cameras at their fps during the rollout;
    ``scenario``: a scenario file to use instead of the task's own.
    """
    if policy not in POLICIES:
        raise OrionError(f"unknown policy '{policy}' (known: {', '.join(POLICIES)})")
    wall_start = time.perf_counter()
    timings = {}
    task = get_task(task_name)
    scenario = load_scenario(task.scenario if scenario is None else scenario)
    missing = [name for name in task.objects if name not in scenario.objects]
    if missing:
        raise OrionError(f"scenario: objects: task '{task_name}' needs {missing}, "
                         f"the scenario has {scenario.objects}")
    if record is not None and meshcat is None:
        meshcat = StartMeshcat()
    station = MakeStation(scenario, meshcat=meshcat)
    plant = station_plant(station)
    layout = task.sample_layout(seed)

    # Plan from the simulator's true poses (the scripted policy's privilege).
    t0 = time.perf_counter()
    station_context = station.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(station_context)
    set_layout(plant, plant_context, layout)
    X_WBase = plant.EvalBodyPoseInWorld(plant_context, plant.GetBodyByName("panda_link0"))
    kinematics = PandaKinematics(X_WBase)
    q_start = np.asarray(scenario.panda.q_home)
    plan = plan_pick_and_place(
        kinematics, q_start, body_pose(plant, plant_context, task.target),
        body_pose(plant, plant_context, task.reference),
    )
    timings["planning"] = time.perf_counter() - t0

    builder = DiagramBuilder()
    builder.AddSystem(station)
    q_source = builder.AddNamedSystem(
        "arm_trajectory", TrajectorySource(plan.q_trajectory(), output_derivative_order=1)
    )
    w_source = builder.AddNamedSystem("hand_trajectory", TrajectorySource(plan.width_trajectory()))
    builder.Connect(q_source.get_output_port(), station.GetInputPort("panda.desired_state"))
    builder.Connect(w_source.get_output_port(), station.GetInputPort("hand.position_command"))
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
    z_start = body_pose(plant, plant_context, task.target).translation()[2]
    max_lift = 0.0
    end_time = plan.duration + settle_time
    step = 0.05
    times = np.arange(step, end_time + 1e-9, step)
    for t in tqdm(times, desc=f"{task_name} seed {seed}", unit="step", disable=not progress,
                  leave=False):
        simulator.AdvanceTo(float(t))
        z = body_pose(plant, plant_context, task.target).translation()[2]
        max_lift = max(max_lift, z - z_start)
    timings["simulation"] = time.perf_counter() - t0
    sim_time = context.get_time()

    outcome = task.evaluate(
        plant, plant_context,
        station.GetOutputPort("query_object").Eval(station_context),
        station.GetOutputPort("contact_results").Eval(station_context),
    )
    failure = None
    if not outcome.success:
        failure = MISSED_GRASPING if max_lift < LIFT_THRESHOLD else UNSATISFIED_CONTACTS
    details = dict(outcome.details, max_lift_m=float(max_lift))
    if poller is not None:
        details["camera_frames"] = poller.frames

    if meshcat is not None and record is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        write_atomically(Path(record), meshcat.StaticHtml())

    return EpisodeResult(
        task=task_name, policy=policy, seed=seed, success=outcome.success,
        failure_mode=failure, sim_time_s=sim_time,
        wall_time_s=time.perf_counter() - wall_start, reason=outcome.reason,
        details=details, timings_s=timings, max_joint_step_rad=plan.max_joint_step(),
    )
