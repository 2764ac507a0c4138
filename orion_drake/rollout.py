"""One episode of a task in the simulated station: sample a layout, run a
policy in closed loop, judge the outcome from ground truth.

Policies: those of ``systems.policies`` (``orion``, the ORION policy
diagram fed by the robot camera, its plan from a demo video; the paper's
baselines ``hand-motion`` and ``dense-correspondence``), and ``scripted``
(reads the true object poses: the upper-bound baseline). The judge maps the
policy's own failures to the paper's failure modes. Every episode is also
checked for safety: the robot's lowest point against the table, joint limits,
and joint steps.

One episode: build the station, build the policy by name, connect them,
simulate until the policy's ``mode`` is ``done`` (and a settling time) or the
time limit, judge.
"""

from __future__ import annotations

import dataclasses as dc
import time
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U
from tqdm import tqdm

from orion_drake.errors import OrionError
from orion_drake.files import write_atomically
from orion_drake.oog import ManipulationPlan, check_plan_for_policy, load_plan
from orion_drake.policy.config import OrionPolicyConfig
from orion_drake.policy.failures import FailureKind
from orion_drake.policy.ik import CLEARANCE_POINTS
from orion_drake.scenario import load_scenario
from orion_drake.station import (
    ARM_JOINTS,
    MakeStation,
    StartMeshcat,
    apply_physics,
    body_render_labels,
    camera_intrinsics,
    camera_pose,
    station_plant,
)
from orion_drake.systems.orion_policy import connect_to_station
from orion_drake.systems.policies import POLICIES as POLICY_BUILDERS
from orion_drake.systems.policies import PolicyInputs, get_policy
from orion_drake.tasks import get_task
from orion_drake.tasks.base import (
    MISSED_GRASPING,
    MISSED_TRACKING,
    UNSATISFIED_CONTACTS,
    TaskOutcome,
    body_pose,
    set_layout,
)
from orion_drake.variation import apply_variation, footprint_in_view

POLICIES = tuple(POLICY_BUILDERS)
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
    perception system would, so that rendering cost shows up in timings; the
    number of frames rendered is its discrete state (``frames``)."""

    def __init__(self, fps: float, ports: list[str]):
        super().__init__()
        self._inputs = [self.DeclareAbstractInputPort(name, _image_value(name)) for name in ports]
        self._count = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / fps, 0.0, self._poll)

    def _poll(self, context, discrete_state):
        for port in self._inputs:
            port.Eval(context)
        discrete_state.get_mutable_vector(self._count).SetAtIndex(0, self.frames(context) + 1)

    def frames(self, context) -> int:
        """Frames rendered so far."""
        return int(context.get_discrete_state(self._count).GetAtIndex(0))


def _image_value(name: str):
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


EPISODE_STEP = 0.05
"""Simulated time (s) between the episode's checks and samples."""


def run_episode(
    task_name: str = "mug_on_coaster",
    policy: str = "orion",
    seed: int = 0,
    *,
    plan: ManipulationPlan | str | Path | None = None,
    demo: str | Path | None = None,
    perception: str = "default",
    policy_config: OrionPolicyConfig | None = None,
    meshcat=None,
    record: Path | None = None,
    render_cameras: bool = False,
    progress: bool = True,
    settle_time: float = 1.0,
    time_limit: float | None = None,
    scenario: str | Path | None = None,
    axes: tuple[str, ...] = (),
    severity: float = 1.0,
) -> EpisodeResult:
    """Runs one episode and judges it with the task's success predicate.

    ``policy``: ``scripted`` or a name in ``systems.policies.POLICIES``. For
    all but ``scripted``: ``plan`` (a plan or plan folder) or ``demo`` (a demo
    folder, planned and cached); by default the task's cached synthetic
    kitchen demo. ``perception``: ``default`` (label-free) or ``oracle``
    (label image: an ablation). ``policy_config``: the policy's settings
    (default: the shipped ones). ``meshcat``: a Meshcat to draw in
    (``record`` makes one if not given); ``record``: write the rollout as a
    standalone Meshcat HTML file; ``render_cameras``: render the cameras at
    their fps during the rollout; ``time_limit``: simulated seconds before the
    episode is cut; ``scenario``: a scenario file to use instead of the task's
    own; ``axes``: generalisation axes varied in this trial
    (``variation.KNOWN_AXES``; ``layout`` is always the seed's);
    ``severity``: how hard the lab's axes are (1: default).
    """
    spec = get_policy(policy)
    if perception not in PERCEPTIONS:
        raise OrionError(f"unknown perception '{perception}' (known: {', '.join(PERCEPTIONS)})")
    wall_start = time.perf_counter()
    timings: dict[str, float] = {}
    task = get_task(task_name)
    scenario = _task_scenario(task, scenario)
    plan, plan_dir = (None, None) if spec.tracker is None else \
        _resolve_plan(task_name, plan, demo, progress, timings, spec.tracker)
    if record is not None and meshcat is None:
        meshcat = StartMeshcat()
    layout, variation, scenario = _trial_scenario(task, seed, axes, scenario, severity)
    station = MakeStation(scenario, meshcat=meshcat)
    plant = station_plant(station)
    plant_context = plant.GetMyMutableContextFromRoot(station.CreateDefaultContext())
    set_layout(plant, plant_context, layout)
    X_WBase = plant.EvalBodyPoseInWorld(plant_context, plant.GetBodyByName("panda_link0"))
    inputs = PolicyInputs(
        plan, plan_dir, camera_intrinsics(scenario), np.asarray(scenario.panda.q_home), X_WBase,
        policy_config or OrionPolicyConfig(), perception,
        body_render_labels(station, task.objects) if perception == "oracle" else None,
        _true_steps(task, plant, plant_context) if spec.privileged else None, timings, meshcat)

    builder = DiagramBuilder()
    builder.AddSystem(station)
    policy_system = builder.AddNamedSystem("policy", spec.build(inputs))
    connect_to_station(builder, policy_system, station)
    poller = _add_camera_poller(builder, station, scenario) if render_cameras else None
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    _set_trial_state(station, context, layout, scenario)
    disturber = _disturber(variation, task, plant, layout, scenario, meshcat)
    simulator.Initialize()
    if meshcat is not None and record is not None:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    steps = len(plan.steps) if plan is not None else len(task.steps())
    rollout = _simulate(simulator, plant, policy_system, task,
                        time_limit if time_limit is not None else 30.0 * (steps + 1),
                        settle_time, progress and f"{task_name} {policy} seed {seed}", disturber)
    result = _judge(task, station, plant, context, rollout, policy_system, timings)
    _add_trial_details(result, variation, disturber, poller, context)
    if meshcat is not None and record is not None:
        _write_recording(meshcat, Path(record), result)
    return dc.replace(result, task=task_name, policy=policy, seed=seed,
                      wall_time_s=time.perf_counter() - wall_start)


def _set_trial_state(station, context, layout, scenario) -> None:
    """The trial's layout and the objects' physics in the root ``context``."""
    plant = station_plant(station)
    set_layout(plant, plant.GetMyMutableContextFromRoot(context), layout)
    apply_physics(station, context, scenario)


def _add_trial_details(result: EpisodeResult, variation, disturber, poller, context) -> None:
    """The trial's variation, disturbance and recoveries, and frames rendered, in its details."""
    if variation is not None:
        result.details["variation"] = variation.to_json()
    if disturber is not None:
        result.details["disturbance"] = disturber.record
        result.details["recoveries"] = _recoveries(result.decisions, disturber.record)
    if poller is not None:
        result.details["camera_frames"] = poller.frames(poller.GetMyContextFromRoot(context))


def _write_recording(meshcat, path: Path, result: EpisodeResult) -> None:
    """The rollout's Meshcat recording as a standalone HTML file; when it
    cannot be written, ``result.details["recording_error"]`` says why (the
    result itself is kept for the caller to write)."""
    meshcat.StopRecording()
    meshcat.PublishRecording()
    try:
        write_atomically(path, meshcat.StaticHtml())
    except OSError as e:
        result.details["recording_error"] = f"cannot be written ({e.strerror or e})"


def _task_scenario(task, scenario):
    """The scenario of the episode (the task's own by default), checked to hold the task's objects."""
    scenario = load_scenario(task.scenario if scenario is None else scenario)
    missing = [name for name in task.objects if name not in scenario.objects]
    if missing:
        raise OrionError(f"scenario: objects: task '{task.name}' needs {missing}, "
                         f"the scenario has {scenario.objects}")
    return scenario


def _trial_scenario(task, seed: int, axes: tuple[str, ...], scenario, severity: float = 1.0):
    """(layout, variation or None, the scenario edited by the variation) of the trial."""
    layout, variation = _trial_layout(task, seed, axes, severity)
    return layout, variation, apply_variation(scenario, variation)


def _trial_layout(task, seed: int, axes: tuple[str, ...], severity: float = 1.0):
    """(layout: object name -> X_WO, the variation or None) of the trial."""
    layout = task.sample_layout(seed)
    variation = None
    if set(axes) - {"layout"}:
        from orion_drake.variation import sample_variation

        variation = sample_variation(task, seed, tuple(axes), layout, severity)
        layout = dict(layout, **{d.name: d.X_WO for d in variation.distractors})
    return layout, variation


def _disturber(variation, task, plant, layout, scenario, meshcat=None):
    """The trial's ``Disturber`` (None without a disturbance): every free
    object may be moved, kept in the robot camera's view; drawn in
    ``meshcat`` when one is given."""
    if variation is None or variation.disturbance is None:
        return None
    from orion_drake.disturbances import Disturber

    radii = {name: task.footprint_radius(name) for name in task.objects}
    radii.update({d.name: d.footprint_radius for d in variation.distractors})
    camera = next(iter(scenario.cameras))
    X_WC, K = camera_pose(scenario, camera), camera_intrinsics(scenario, camera)

    def in_view(name, X_WO):
        return footprint_in_view(X_WC, K, X_WO, radii[name])

    return Disturber(variation.disturbance, plant, radii,
                     {name: float(X.translation()[2]) for name, X in layout.items()}, in_view,
                     meshcat)


def _recoveries(decisions: list, record: dict) -> int:
    """Decisions after an applied disturbance that planned a step again (the
    sequencer's ``retry``)."""
    if not record.get("applied"):
        return 0
    return sum(1 for d in decisions if d.get("retry") and d["time_s"] >= record["time_s"])


def _true_steps(task, plant, plant_context) -> list[tuple]:
    """The task's pick-and-places from the simulator's true poses (for the
    privileged scripted policy only)."""
    return [(body_pose(plant, plant_context, st.target),
             body_pose(plant, plant_context, st.reference), st.grasp_height,
             np.asarray(st.place_offset), st.place_height, st.tilt, st.release,
             st.target_point) for st in task.steps()]


def _add_camera_poller(builder, station, scenario) -> CameraPoller:
    ports = [station.get_output_port(i).get_name() for i in range(station.num_output_ports())]
    image_ports = [p for p in ports if p.endswith(("rgb_image", "depth_image", "label_image"))]
    fps = min(c.fps for c in scenario.cameras.values())
    poller = builder.AddNamedSystem("camera_poller", CameraPoller(fps, image_ports))
    for name in image_ports:
        builder.Connect(station.GetOutputPort(name), poller.GetInputPort(name))
    return poller


@dc.dataclass
class _Rollout:
    monitor: _Monitor
    elapsed_s: float
    """Wall time of the simulation, s."""
    diverged: str | None
    """Why the simulation stopped early (contact forces blew up), or None."""


def _policy_mode(policy_system, context):
    """The policy's ``mode`` output (a SequencerState)."""
    return policy_system.GetOutputPort("mode").Eval(policy_system.GetMyContextFromRoot(context))


class _EpisodeEnd:
    """The simulator's monitor: the episode ends ``settle_time`` (s) after the
    policy's mode is first seen ``done`` at one of the episode's checks (the
    whole ``EPISODE_STEP`` times the runner advances to, ``check_time``), or
    at ``time_limit`` (s)."""

    def __init__(self, policy_system, time_limit: float, settle_time: float):
        self.policy_system = policy_system
        self.end_time = time_limit
        self.settle_time = settle_time
        self.check_time: float | None = None
        self.done_at: float | None = None

    def __call__(self, root_context) -> EventStatus:
        t = root_context.get_time()
        if self.done_at is None and t == self.check_time \
                and _policy_mode(self.policy_system, root_context).mode == "done":
            self.done_at = t
            self.end_time = min(self.end_time, t + self.settle_time)
        if t >= self.end_time:  # The runner's last step ends exactly there.
            return EventStatus.ReachedTermination(self.policy_system, "episode over")
        return EventStatus.DidNothing()


def _simulate(simulator, plant, policy_system, task, time_limit: float, settle_time: float,
              progress_label: str | bool, disturber=None) -> _Rollout:
    """Simulates the episode (``_EpisodeEnd`` says when it is over), sampling
    the plant every ``EPISODE_STEP`` s (and giving the ``disturber`` its
    chance then)."""
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    end = _EpisodeEnd(policy_system, time_limit, settle_time)
    simulator.set_monitor(end)
    t0 = time.perf_counter()
    monitor = _Monitor(plant, [st.target for st in task.steps()])
    monitor.sample(plant_context)
    bar = tqdm(total=time_limit, desc=progress_label or "", unit="sim s",
               disable=not progress_label, leave=False,
               bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} s")
    t, diverged = 0.0, None
    while t < end.end_time - 1e-9:
        t = end.check_time = min(end.end_time, t + EPISODE_STEP)
        try:
            simulator.AdvanceTo(t)
        except RuntimeError as e:
            # Contact forces blew up (NaN poses): the rollout fails there; the
            # state is garbage, so the task is not judged from it.
            if "non-finite" not in str(e) and "NaN" not in str(e):
                raise
            diverged = f"the simulation diverged at t = {context.get_time():.2f} s ({e})"
            break
        if disturber is not None:
            disturber.check(context, _policy_mode(policy_system, context))
        monitor.sample(plant_context)
        bar.update(EPISODE_STEP)
    bar.close()
    simulator.clear_monitor()
    return _Rollout(monitor, time.perf_counter() - t0, diverged)


PAPER_FAILURE_MODES = {
    FailureKind.NO_STEP: MISSED_TRACKING,
    FailureKind.OBJECT_NOT_SEEN: MISSED_TRACKING,
    FailureKind.NOT_REGISTERED: MISSED_TRACKING,
    FailureKind.PLAN_WITHOUT_3D: MISSED_TRACKING,
    FailureKind.NO_GRASP: MISSED_GRASPING,
    FailureKind.GRASP_UNREACHABLE: MISSED_GRASPING,
    FailureKind.MOTION_UNSOLVED: UNSATISFIED_CONTACTS,
    FailureKind.CARRY_UNREACHABLE: UNSATISFIED_CONTACTS,
}
"""The judge's map of the policy's failures to the ORION paper's failure modes."""


def _judge(task, station, plant, context, rollout: _Rollout, policy_system,
           timings: dict) -> EpisodeResult:
    """The episode's outcome from ground truth, with the policy's decision
    log; a failure the policy reported is classified by ``PAPER_FAILURE_MODES``,
    any other by whether the targets were lifted."""
    station_context = station.GetMyContextFromRoot(context)
    if rollout.diverged is None:
        outcome = task.evaluate(
            plant, plant.GetMyContextFromRoot(context),
            station.GetOutputPort("query_object").Eval(station_context),
            station.GetOutputPort("contact_results").Eval(station_context))
    else:
        outcome = TaskOutcome(False, rollout.diverged, {"simulation_diverged": True})
    monitor = rollout.monitor
    details = dict(outcome.details, max_lift_m=float(monitor.max_lift),
                   trajectory_digest=monitor.digest())
    failure, reason, decisions, max_step = None, outcome.reason, [], 0.0
    timings["simulation"] = rollout.elapsed_s
    if policy_system is not None:
        s = _policy_mode(policy_system, context)
        decisions, max_step = [dict(d) for d in s.decisions], s.max_joint_step
        details.update(sequencer_status=s.status or "time_limit", sequencer_reason=s.reason,
                       steps_done=s.steps_done)
        _add_decision_timings(timings, decisions, rollout.elapsed_s)
        if not outcome.success and s.status in {k.value for k in PAPER_FAILURE_MODES}:
            failure = PAPER_FAILURE_MODES[FailureKind(s.status)]
        if not outcome.success and s.reason and details["sequencer_status"] != "complete":
            reason = f"{outcome.reason} ({details['sequencer_status']}: {s.reason})"
    if not outcome.success and failure is None:
        failure = MISSED_GRASPING if monitor.max_lift < LIFT_THRESHOLD else UNSATISFIED_CONTACTS
    return EpisodeResult(
        task=task.name, policy="", seed=0, success=outcome.success, failure_mode=failure,
        sim_time_s=context.get_time(), wall_time_s=0.0, reason=reason, details=details,
        timings_s=timings, max_joint_step_rad=max_step,
        max_table_penetration_m=monitor.penetration,
        joint_limit_violations=monitor.violations, decisions=decisions)


def _add_decision_timings(timings: dict, decisions: list, elapsed_s: float) -> None:
    """Sums the decisions' stage timings into ``timings``; the simulation's
    share is the wall time less the time spent deciding."""
    for d in decisions:
        for k in ("render", "perception", "matching", "registration", "warping",
                  "optimization", "ik"):
            if k in d["timings_s"]:
                timings[k] = timings.get(k, 0.0) + d["timings_s"][k]
    timings["simulation"] = elapsed_s - sum(d["decide_wall_s"] for d in decisions)


def _resolve_plan(task_name, plan, demo, progress, timings,
                  tracker: str = "lk") -> tuple[ManipulationPlan, Path | None]:
    """The plan (and its folder, when it has one) from a plan, a plan folder,
    a demo folder, or the task's cached demo, refused with one error when it
    lacks what the policy needs (``oog.check_plan_for_policy``)."""
    result, path = _find_plan(task_name, plan, demo, progress, timings, tracker)
    check_plan_for_policy(result, path if path is not None else "the plan given")
    return result, path


def _find_plan(task_name, plan, demo, progress, timings, tracker):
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
