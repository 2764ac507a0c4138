"""``TrajectoryOptimizer``: eq. (1) with Drake's ``MathematicalProgram``, the
grasp, end-effector poses, IK and the joint plan of one step.

Inputs  ``warped_step`` (WarpedStep or StepFailure), ``panda.state`` [q, v].
Output  ``step_plan``   ``policy.step_planning.StepPlan`` (joint knots that
        never move a joint more than ``max_joint_step`` between knots, and the
        gripper schedule), or a ``StepFailure``.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from orion_drake.policy.ik import PandaKinematics
from orion_drake.policy.step_planning import PolicyConfig, StepFailure, plan_step


class TrajectoryOptimizer(LeafSystem):
    def __init__(self, kinematics: PandaKinematics, q_home: np.ndarray,
                 config: PolicyConfig | None = None):
        super().__init__()
        self._kin = kinematics
        self._q_home = np.asarray(q_home, float)
        self._config = config or PolicyConfig()
        self._warped = self.DeclareAbstractInputPort("warped_step", AbstractValue.Make(object()))
        self._robot = self.DeclareVectorInputPort("panda.state", 14)
        self.DeclareAbstractOutputPort("step_plan", lambda: AbstractValue.Make(object()),
                                       self._calc)

    def _calc(self, context, output):
        warped = self._warped.Eval(context)
        if isinstance(warped, StepFailure):
            output.set_value(warped)
            return
        q = np.asarray(self._robot.Eval(context)[:7])
        try:
            output.set_value(plan_step(warped, self._kin, q, self._q_home, self._config))
        except StepFailure as e:
            output.set_value(e)
