"""``TrajectoryWarper``: registration of the demo objects to the scene (FPFH +
RANSAC, ICP) and warping of the demo trajectory (Algorithms 3 and 4).

Inputs  ``observed_oog`` (SceneObservation), ``keyframe_match`` (MatchResult),
        ``registration_memory`` (optional: plan object id -> the policy's
        earlier registration of it, X_WD; see PolicyConfig.registration_memory).
Output  ``warped_step``  ``policy.step_planning.WarpedStep``, or a
        ``StepFailure`` (with the paper's failure mode) when it cannot warp.
"""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from orion_drake.oog import ManipulationPlan
from orion_drake.policy.step_planning import PolicyConfig, StepFailure, warp_step
from orion_drake.tasks.base import MISSED_TRACKING


class TrajectoryWarper(LeafSystem):
    def __init__(self, plan: ManipulationPlan, config: PolicyConfig | None = None):
        super().__init__()
        self._plan = plan
        self._config = config or PolicyConfig()
        self._scene = self.DeclareAbstractInputPort("observed_oog", AbstractValue.Make(object()))
        self._match = self.DeclareAbstractInputPort("keyframe_match", AbstractValue.Make(object()))
        self._registrations = self.DeclareAbstractInputPort("registration_memory",
                                                            AbstractValue.Make({}))
        self.DeclareAbstractOutputPort("warped_step", lambda: AbstractValue.Make(object()),
                                       self._calc)

    def _calc(self, context, output):
        result = self._match.Eval(context)
        step = result.match.step
        missing = [] if step is None else [
            o for o in (self._plan.steps[step].target, self._plan.steps[step].reference)
            if o is not None and o in result.unmatched]
        if missing:
            output.set_value(StepFailure(f"plan object(s) {missing} not found in the scene",
                                         MISSED_TRACKING))
            return
        registrations = self._registrations.Eval(context) \
            if self._registrations.HasValue(context) else None
        try:
            output.set_value(warp_step(self._plan, result.match, self._scene.Eval(context),
                                       self._config, registrations))
        except StepFailure as e:
            output.set_value(e)
