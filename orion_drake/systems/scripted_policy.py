"""``MakeScriptedPolicy``: the scripted upper bound as a policy diagram with
the ports of ``MakeOrionPolicy``.

It is given the simulator's true poses when it is built (its privilege: the
runner reads them from the plant), plans the whole task's pick-and-places at
once (``policy.scripted``) and plays the joint plan. Its camera and state
inputs are there so that it wires like ORION; it reads none of them.

Outputs: ``panda.desired_state`` [q_d, v_d] (rad, rad/s), ``hand.position_command``
[w] (m), ``mode`` (a ``SequencerState``: ``execute`` while the plan runs, then
``done`` with status ``complete``).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import TrajectorySource
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from orion_drake.policy.ik import PandaKinematics
from orion_drake.policy.joint_plan import JointPlan
from orion_drake.policy.scripted import plan_pick_and_place_steps
from orion_drake.systems.sequencer import SequencerState


class ScriptedMode(LeafSystem):
    """The scripted policy's ``mode``: done once its plan's ``duration`` (s) has run."""

    def __init__(self, plan: JointPlan, camera: str = "camera0"):
        super().__init__()
        self._plan = plan
        self.DeclareAbstractInputPort(f"{camera}.rgb_image", AbstractValue.Make(ImageRgba8U()))
        self.DeclareAbstractInputPort(f"{camera}.depth_image", AbstractValue.Make(ImageDepth32F()))
        self.DeclareAbstractInputPort(f"{camera}.X_WC", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorInputPort("panda.state", 14)
        self.DeclareVectorInputPort("hand.state", 2)
        self.DeclareAbstractOutputPort("mode", lambda: AbstractValue.Make(SequencerState()),
                                       self._calc_mode, {self.time_ticket()})

    def _calc_mode(self, context, output):
        done = context.get_time() >= self._plan.duration
        output.set_value(SequencerState(
            mode="done" if done else "execute", plan=self._plan, steps_done=0,
            status="complete" if done else None,
            reason="the scripted plan has run" if done else "",
            max_joint_step=self._plan.max_joint_step()))


def MakeScriptedPolicy(steps: list[tuple], q_home: np.ndarray,
                       X_WBase: RigidTransform = RigidTransform(),
                       camera: str = "camera0") -> Diagram:
    """The scripted policy for ``steps`` (one tuple per pick-and-place, from
    the true poses, as ``policy.scripted.plan_pick_and_place_steps`` takes
    them), starting and ending at ``q_home``."""
    joint_plan = plan_pick_and_place_steps(PandaKinematics(X_WBase), np.asarray(q_home), steps)
    builder = DiagramBuilder()
    q_source = builder.AddNamedSystem(
        "arm_trajectory", TrajectorySource(joint_plan.q_trajectory(), output_derivative_order=1))
    w_source = builder.AddNamedSystem("hand_trajectory",
                                      TrajectorySource(joint_plan.width_trajectory()))
    mode = builder.AddNamedSystem("mode", ScriptedMode(joint_plan, camera))
    for i in range(mode.num_input_ports()):
        builder.ExportInput(mode.get_input_port(i), mode.get_input_port(i).get_name())
    builder.ExportOutput(q_source.get_output_port(), "panda.desired_state")
    builder.ExportOutput(w_source.get_output_port(), "hand.position_command")
    builder.ExportOutput(mode.GetOutputPort("mode"), "mode")
    diagram = builder.Build()
    diagram.set_name("scripted_policy")
    return diagram
