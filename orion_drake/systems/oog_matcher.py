"""``OogMatcher``: plan + observed OOG -> the matched keyframe pair.

Input  ``observed_oog``   ``policy.scene.SceneObservation``.
Output ``keyframe_match`` ``MatchResult``: the ``policy.matching.KeyframeMatch``
                          (complete / step / target / reference), the plan
                          objects not seen, where the seen ones are, their
                          image masks, and ``timings_s["matching"]``.
"""

from __future__ import annotations

import dataclasses as dc
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from orion_drake.oog import ManipulationPlan
from orion_drake.policy.config import PerceptionConfig
from orion_drake.policy.matching import KeyframeMatch, match_keyframe
from orion_drake.policy.scene import SceneObservation


@dc.dataclass
class MatchResult:
    match: KeyframeMatch
    unmatched: list[str]
    """Plan objects not seen in the scene (the step cannot be done)."""
    timings_s: dict[str, float]
    positions_W: dict[str, np.ndarray] = dc.field(default_factory=dict)
    """Plan object id -> the centroid (W, m) of its observed cloud."""
    measured: dict = dc.field(default_factory=dict)
    """What perception made of the measured camera (``SceneObservation.measured``)."""
    masks: dict[str, np.ndarray] = dc.field(default_factory=dict)
    """Plan object id -> its (H, W) bool mask in the robot camera's image."""

    @staticmethod
    def empty() -> MatchResult:
        """No match (the model value of a port)."""
        return MatchResult(KeyframeMatch(False, None, None, None, None, False, "not evaluated"),
                           [], {})


class OogMatcher(LeafSystem):
    def __init__(self, plan: ManipulationPlan, config: PerceptionConfig | None = None):
        """``config``: what resting on an object means (``match_keyframe``)."""
        super().__init__()
        self._plan = plan
        self._config = config or PerceptionConfig()
        self._scene = self.DeclareAbstractInputPort(
            "observed_oog", AbstractValue.Make(SceneObservation.empty()))
        self.DeclareAbstractOutputPort("keyframe_match",
                                       lambda: AbstractValue.Make(MatchResult.empty()), self._calc)

    def _calc(self, context, output):
        scene = self._scene.Eval(context)
        t0 = time.perf_counter()
        match = match_keyframe(self._plan, scene.oog, self._config)
        timings = dict(scene.timings_s, matching=time.perf_counter() - t0)
        positions = {pid: scene.cloud(pid).mean(axis=0) for pid in scene.correspondence}
        masks = {pid: scene.objects[i].mask for pid, i in scene.correspondence.items()}
        output.set_value(MatchResult(match, list(scene.unmatched), timings, positions,
                                     dict(scene.measured), masks))
