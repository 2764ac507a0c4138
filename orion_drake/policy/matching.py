"""The OOG matcher (ORION Algorithm 2, "retrieve the keyframe"): which plan
step the scene is at, judged by contact relations.

The scene's object-object contacts are compared with those of each plan
keyframe. The scene is at step l when its contacts equal those of keyframe l
(the step's start); the task is complete when they equal those of the final
keyframe. When no keyframe agrees exactly (an object knocked over, a failed
step), the nearest keyframe by the Jaccard distance of the contact sets is
taken, and the match says so.

A contact says that two objects touch, not how: a target the final keyframe
shows resting on its reference (on it, its footprint's middle over it) must be seen
resting on it for the task to be complete. One that only stands against it
(pushed beside a vase it was to go into) has its step done again.
"""

from __future__ import annotations

import dataclasses as dc

from orion_drake.oog import ManipulationPlan, Oog
from orion_drake.policy.config import PerceptionConfig
from orion_drake.policy.scene import centre_over, rests_on_object


@dc.dataclass
class KeyframeMatch:
    """The matched keyframe pair (G_l, G_l+1) and what to do."""

    complete: bool
    """The final keyframe's relations hold: nothing left to do."""
    step: int | None
    """Index into ``plan.steps`` of the step to execute (None when complete or lost)."""
    keyframe: int | None
    """Index into ``plan.oogs`` of G_l (the step's start)."""
    target: str | None
    reference: str | None
    exact: bool
    """Whether the scene's contacts equal the keyframe's."""
    reason: str


def _relations(oog: Oog, ids: set[str]) -> set[tuple[str, str]]:
    return {tuple(sorted(c)) for c in oog.object_contacts if c[0] in ids and c[1] in ids}


def _jaccard(a: set, b: set) -> float:
    if not a and not b:
        return 0.0
    return 1.0 - len(a & b) / len(a | b)


def _resting(oog: Oog, top: str, below: str, config: PerceptionConfig) -> bool:
    """Whether object ``top`` rests on object ``below`` in ``oog``: on it
    (``rests_on_object``) with its footprint's middle over it (``centre_over``)."""
    P, Q = oog.object(top).points_W, oog.object(below).points_W
    return rests_on_object(P, Q, oog.grasp.closed, config) and centre_over(P, Q)


def _standing_beside(plan: ManipulationPlan, scene: Oog, config: PerceptionConfig) -> int | None:
    """The first plan step whose target rests on its reference in the final
    keyframe but is seen touching it without resting on it (None: none)."""
    final = plan.oogs[-1]
    seen = {o.id for o in scene.objects}
    for s, step in enumerate(plan.steps):
        if step.reference is None or step.reference == step.target or \
                not {step.target, step.reference} <= seen:
            continue
        if _resting(final, step.target, step.reference, config) and \
                not _resting(scene, step.target, step.reference, config):
            return s
    return None


def match_keyframe(plan: ManipulationPlan, scene: Oog,
                   config: PerceptionConfig | None = None) -> KeyframeMatch:
    """The plan step the scene is at (``scene``: the observed OOG, with the
    plan's object ids; ``config``: what resting on an object means)."""
    config = config or PerceptionConfig()
    ids = {o.id for o in scene.objects}
    observed = _relations(scene, ids)
    final = _relations(plan.oogs[-1], ids)
    initial = _relations(plan.oogs[0], ids)
    frame_index = {g.frame: k for k, g in enumerate(plan.oogs)}
    # Complete only with every object of the final relations in view (an
    # object not found cannot be judged done).
    final_ids = {i for pair in plan.oogs[-1].object_contacts for i in pair}
    if observed == final and final != initial and final_ids <= ids:
        beside = _standing_beside(plan, scene, config)
        if beside is None:
            return KeyframeMatch(True, None, len(plan.oogs) - 1, None, None, True,
                                 f"the final keyframe's contacts hold: {sorted(final)}")
        step = plan.steps[beside]
        k = frame_index[step.start_frame]
        return KeyframeMatch(False, beside, k, step.target, step.reference, False,
                             f"the final keyframe's contacts hold, but {step.target} stands "
                             f"against {step.reference} instead of resting on it: step {beside}, "
                             f"{step.target} -> {step.reference}")
    candidates = []
    for s, step in enumerate(plan.steps):
        k = frame_index[step.start_frame]
        if step.target not in ids or (step.reference is not None and step.reference not in ids):
            continue
        candidates.append((_jaccard(observed, _relations(plan.oogs[k], ids)), s, k))
    if not candidates:
        return KeyframeMatch(False, None, None, None, None, False,
                             "no plan step's objects are all in view")
    distance, s, k = min(candidates)
    step = plan.steps[s]
    exact = distance == 0.0
    how = "equal those of" if exact else f"are nearest (Jaccard {distance:.2f}) to those of"
    return KeyframeMatch(False, s, k, step.target, step.reference, exact,
                         f"contacts {sorted(observed)} {how} keyframe {k} (frame "
                         f"{plan.oogs[k].frame}): step {s}, {step.target} -> {step.reference}")
