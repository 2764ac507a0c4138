"""``TrajectoryWarper``: registration of the demo objects to the scene (FPFH +
RANSAC, ICP) and warping of the demo trajectory (Algorithms 3 and 4).

Inputs  ``observed_oog`` (SceneObservation), ``keyframe_match`` (MatchResult),
        ``registration_memory`` (optional: plan object id -> the policy's
        earlier registration of it, X_WD; see WarpingConfig.registration_memory).
Output  ``warped_step``  ``policy.step_planning.WarpResult``: the WarpedStep,
        or the ``Failure`` that kept it from warping.
"""

from __future__ import annotations

from collections.abc import Callable

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from orion_drake.oog import ManipulationPlan
from orion_drake.policy.config import OrionPolicyConfig
from orion_drake.policy.failures import Failure, FailureKind, StepFailure
from orion_drake.policy.scene import SceneObservation
from orion_drake.policy.step_planning import WarpResult, warp_step
from orion_drake.systems.oog_matcher import MatchResult

WarpFunction = Callable[..., object]
"""``warp_step``'s signature: (plan, match, scene, config, registrations) -> WarpedStep."""


class TrajectoryWarper(LeafSystem):
    def __init__(self, plan: ManipulationPlan, config: OrionPolicyConfig | None = None,
                 warp: WarpFunction = warp_step):
        """``warp``: how a matched step is warped (``warp_step``: ORION's keypoints)."""
        super().__init__()
        self._plan = plan
        self._config = config or OrionPolicyConfig()
        self._warp = warp
        self._scene = self.DeclareAbstractInputPort(
            "observed_oog", AbstractValue.Make(SceneObservation.empty()))
        self._match = self.DeclareAbstractInputPort("keyframe_match",
                                                    AbstractValue.Make(MatchResult.empty()))
        self._registrations = self.DeclareAbstractInputPort("registration_memory",
                                                            AbstractValue.Make({}))
        self.DeclareAbstractOutputPort("warped_step", lambda: AbstractValue.Make(WarpResult()),
                                       self._calc)

    def _calc(self, context, output):
        result = self._match.Eval(context)
        step = result.match.step
        missing = [] if step is None else [
            o for o in (self._plan.steps[step].target, self._plan.steps[step].reference)
            if o is not None and o in result.unmatched]
        if missing:
            output.set_value(WarpResult(failure=Failure(
                FailureKind.OBJECT_NOT_SEEN, f"plan object(s) {missing} not found in the scene")))
            return
        registrations = self._registrations.Eval(context) \
            if self._registrations.HasValue(context) else None
        try:
            output.set_value(WarpResult(self._warp(self._plan, result.match,
                                                   self._scene.Eval(context), self._config,
                                                   registrations)))
        except StepFailure as e:
            output.set_value(WarpResult(failure=e.failure))
