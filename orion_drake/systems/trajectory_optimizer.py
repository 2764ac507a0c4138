"""``TrajectoryOptimizer``: eq. (1) with Drake's ``MathematicalProgram``, the
grasp, end-effector poses, IK and the joint plan of one step.

Inputs  ``warped_step`` (WarpResult), ``panda.state`` [q, v].
Output  ``step_plan``   ``policy.step_planning.StepPlanResult``: the StepPlan
        (joint knots that never move a joint more than ``max_joint_step``
        between knots, and the gripper schedule), or the ``Failure``.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from orion_drake.policy.config import OrionPolicyConfig
from orion_drake.policy.failures import StepFailure
from orion_drake.policy.ik import PandaKinematics
from orion_drake.policy.step_planning import (
    MotionSource,
    StepPlanResult,
    WarpResult,
    keypoint_motion,
    plan_step,
)


class TrajectoryOptimizer(LeafSystem):
    def __init__(self, kinematics: PandaKinematics, q_home: np.ndarray,
                 config: OrionPolicyConfig | None = None,
                 motion_source: MotionSource = keypoint_motion):
        """``motion_source``: the target's motion from the warped step
        (``keypoint_motion``: eq. (1) on the warped keypoints)."""
        super().__init__()
        self._kin = kinematics
        self._q_home = np.asarray(q_home, float)
        self._config = config or OrionPolicyConfig()
        self._motion_source = motion_source
        self._warped = self.DeclareAbstractInputPort("warped_step",
                                                     AbstractValue.Make(WarpResult()))
        self._robot = self.DeclareVectorInputPort("panda.state", 14)
        self.DeclareAbstractOutputPort("step_plan", lambda: AbstractValue.Make(StepPlanResult()),
                                       self._calc)

    def _calc(self, context, output):
        warped = self._warped.Eval(context)
        if warped.failure is not None:
            output.set_value(StepPlanResult(failure=warped.failure))
            return
        q = np.asarray(self._robot.Eval(context)[:7])
        try:
            output.set_value(StepPlanResult(plan_step(warped.warped, self._kin, q, self._q_home,
                                                      self._config, self._motion_source)))
        except StepFailure as e:
            output.set_value(StepPlanResult(failure=e.failure))
