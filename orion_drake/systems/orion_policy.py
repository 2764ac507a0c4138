"""``MakeOrionPolicy``: the ORION policy as one Drake ``Diagram``, to add to any
``DiagramBuilder`` next to a station.

Exported inputs
  ``camera0.rgb_image``, ``camera0.depth_image``, ``camera0.X_WC``
                          the robot camera (colour, depth in m, calibrated pose);
  ``camera0.label_image`` only with ``perception="oracle"`` (an ablation);
  ``panda.state``         [q (7), v (7)] of the arm, rad, rad/s;
  ``hand.state``          [w, dw/dt] finger opening, m, m/s.
Exported outputs
  ``panda.desired_state`` [q_d (7), v_d (7)] for a joint impedance controller;
  ``hand.position_command`` [w] finger opening, m;
  ``mode``                the sequencer's ``SequencerState`` (mode, status, decisions);
  ``observed_oog``, ``keyframe_match``, ``step_plan``: the intermediate results,
                          for inspection (evaluating them runs the pipeline).

Inside: OrionPerception -> OogMatcher -> TrajectoryWarper -> TrajectoryOptimizer
-> OrionSequencer (-> PolicyVisualizer, when a Meshcat is given).
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram, DiagramBuilder

from orion_drake.oog import ManipulationPlan
from orion_drake.policy.config import OrionPolicyConfig
from orion_drake.policy.ik import PandaKinematics
from orion_drake.policy.step_planning import MotionSource, keypoint_motion, warp_step
from orion_drake.systems.oog_matcher import OogMatcher
from orion_drake.systems.perception import OrionPerception
from orion_drake.systems.sequencer import OrionSequencer
from orion_drake.systems.trajectory_optimizer import TrajectoryOptimizer
from orion_drake.systems.trajectory_warper import TrajectoryWarper, WarpFunction


def MakeOrionPolicy(plan: ManipulationPlan, K: np.ndarray, q_home: np.ndarray,
                    X_WBase: RigidTransform = RigidTransform(), *,
                    perception: str = "default", label_names: dict[int, str] | None = None,
                    config: OrionPolicyConfig | None = None, max_steps: int | None = None,
                    camera: str = "camera0", warp: WarpFunction = warp_step,
                    motion_source: MotionSource = keypoint_motion, meshcat=None) -> Diagram:
    """The policy diagram for ``plan``. ``K``: the camera intrinsics (3x3, px);
    ``q_home``: the arm's home (perception) configuration; ``X_WBase``: the
    robot base pose; ``config``: the settings (default: the shipped ones);
    ``max_steps``: the sequencer's step limit (default: the plan's steps + 2
    retries); ``warp`` and ``motion_source``: the trajectory warper's and the
    optimiser's stage functions (a baseline swaps them); ``meshcat``: draw
    each decision there (``PolicyVisualizer``)."""
    config = config or OrionPolicyConfig()
    kinematics = PandaKinematics(X_WBase)
    builder = DiagramBuilder()
    perceive = builder.AddNamedSystem("perception", OrionPerception(
        plan, K, kinematics, perception, label_names, camera, config))
    matcher = builder.AddNamedSystem("oog_matcher", OogMatcher(plan, config.perception))
    warper = builder.AddNamedSystem("trajectory_warper", TrajectoryWarper(plan, config, warp))
    optimizer = builder.AddNamedSystem("trajectory_optimizer", TrajectoryOptimizer(
        kinematics, q_home, config, motion_source))
    steps = len(plan.steps) + 2 if max_steps is None else max_steps
    sequencer = builder.AddNamedSystem("sequencer", OrionSequencer(
        q_home, max_steps=steps, watch=config.motion.watch))

    names = [f"{camera}.rgb_image", f"{camera}.depth_image", f"{camera}.X_WC"]
    if perception == "oracle":
        names.append(f"{camera}.label_image")
    for name in names:
        builder.ExportInput(perceive.GetInputPort(name), name)
    builder.ExportInput(perceive.GetInputPort("panda.state"), "panda.state")
    builder.ConnectInput("panda.state", optimizer.GetInputPort("panda.state"))
    builder.ConnectInput("panda.state", sequencer.GetInputPort("panda.state"))
    builder.ConnectInput(f"{camera}.depth_image", sequencer.GetInputPort("depth_image"))
    builder.ExportInput(perceive.GetInputPort("hand.state"), "hand.state")
    builder.ConnectInput("hand.state", sequencer.GetInputPort("hand.state"))

    builder.Connect(perceive.GetOutputPort("observed_oog"), matcher.GetInputPort("observed_oog"))
    builder.Connect(perceive.GetOutputPort("observed_oog"), warper.GetInputPort("observed_oog"))
    builder.Connect(matcher.GetOutputPort("keyframe_match"), warper.GetInputPort("keyframe_match"))
    builder.Connect(matcher.GetOutputPort("keyframe_match"),
                    sequencer.GetInputPort("keyframe_match"))
    builder.Connect(warper.GetOutputPort("warped_step"), optimizer.GetInputPort("warped_step"))
    builder.Connect(optimizer.GetOutputPort("step_plan"), sequencer.GetInputPort("step_plan"))
    builder.Connect(sequencer.GetOutputPort("object_memory"), perceive.GetInputPort("object_memory"))
    builder.Connect(sequencer.GetOutputPort("registration_memory"),
                    warper.GetInputPort("registration_memory"))

    if meshcat is not None:
        from orion_drake.systems.policy_visualizer import PolicyVisualizer

        visualizer = builder.AddNamedSystem("visualizer", PolicyVisualizer(
            meshcat, [o.id for o in plan.oogs[0].objects]))
        builder.Connect(sequencer.GetOutputPort("mode"), visualizer.GetInputPort("mode"))
    for name in ("panda.desired_state", "hand.position_command", "mode"):
        builder.ExportOutput(sequencer.GetOutputPort(name), name)
    builder.ExportOutput(perceive.GetOutputPort("observed_oog"), "observed_oog")
    builder.ExportOutput(matcher.GetOutputPort("keyframe_match"), "keyframe_match")
    builder.ExportOutput(optimizer.GetOutputPort("step_plan"), "step_plan")
    diagram = builder.Build()
    diagram.set_name("orion_policy")
    return diagram


def connect_to_station(builder: DiagramBuilder, policy: Diagram, station: Diagram,
                       camera: str = "camera0") -> None:
    """Wires a policy from ``MakeOrionPolicy`` to a ``MakeStation`` station."""
    for i in range(policy.num_input_ports()):
        name = policy.get_input_port(i).get_name()
        if name.startswith(f"{camera}."):
            builder.Connect(station.GetOutputPort(name), policy.get_input_port(i))
    builder.Connect(station.GetOutputPort("panda.state_estimated"), policy.GetInputPort("panda.state"))
    builder.Connect(station.GetOutputPort("hand.state_measured"), policy.GetInputPort("hand.state"))
    builder.Connect(policy.GetOutputPort("panda.desired_state"),
                    station.GetInputPort("panda.desired_state"))
    builder.Connect(policy.GetOutputPort("hand.position_command"),
                    station.GetInputPort("hand.position_command"))
