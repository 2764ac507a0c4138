"""``OrionSequencer``: ORION's closed loop, one mode at a time.

Modes (kept in abstract state, with the current joint plan):
  ``reset``    move to the home configuration (the camera's unoccluded view);
  ``perceive`` pull ``keyframe_match`` (which renders the camera and runs the
               perception front-end and the OOG matcher): complete -> ``done``;
               otherwise pull ``step_plan`` (warper, optimiser, IK) -> ``execute``;
  ``execute``  follow the step's joint plan (phases pre_grasp, grasp, carry,
               release, retreat; it ends at home) -> ``perceive``; when the
               hand closes on nothing or loses what it held during the
               carry (its opening under ``min_held_width``), or when, at the
               pre-grasp pose, the target is seen to have left its place
               (``policy.grasp_watch``), the step is cut short: the arm goes
               home (``reset``) and looks again;
  ``done``     hold still. ``status`` says why: ``complete``, ``step_limit``, or
               the ``FailureKind`` of a decision that could not be made.

Inputs  ``panda.state`` [q, v] (7 + 7), ``keyframe_match`` (MatchResult),
        ``step_plan`` (StepPlanResult), ``hand.state`` [w, dw/dt] (m, m/s;
        optional: unconnected, a step is never cut short for an empty hand),
        ``depth_image`` (ImageDepth32F of the robot camera, m; optional:
        unconnected, the target is not watched).
Outputs ``panda.desired_state`` [q_d, v_d] (rad, rad/s), ``hand.position_command``
        [w] (m), ``mode`` (SequencerState: mode, phase, status, decision log),
        ``object_memory`` (plan object id -> where the policy last knew it
        to be, W, m: where it was seen at the last decision, or, for the
        step's target, where the step puts it; perception's prior),
        ``registration_memory`` (plan object id -> the registration X_WD of
        the last step that had it for reference; dropped when a step moves
        it; the warper's prior).

A decision that plans a step an earlier decision planned already (the step
did not bring its keyframe's contacts about: a missed grasp, a target
dropped or pushed) is marked ``retry`` in the decision log; a step cut short
gets ``cut_short`` (time, phase, why) in its decision's record, and the look
at the target before its grasp ``grasp_watch`` (time, pixels seen, share gone).
"""

from __future__ import annotations

import dataclasses as dc
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem, ValueProducer
from pydrake.systems.sensors import ImageDepth32F

from orion_drake.policy.config import GraspWatchConfig
from orion_drake.policy.grasp_watch import WatchedTarget, target_gone, watch_target
from orion_drake.policy.joint_plan import OPEN_WIDTH, JointPlan
from orion_drake.policy.step_planning import DecisionView, StepPlanResult
from orion_drake.systems.oog_matcher import MatchResult

MODES = ("reset", "perceive", "execute", "done")


@dc.dataclass(frozen=True)
class SequencerState:
    """Immutable: every update makes a new one."""

    mode: str = "reset"
    plan: JointPlan | None = None
    t_start: float = 0.0
    steps_done: int = 0
    status: str | None = None
    """Why the sequencer is done: complete, step_limit, or a ``FailureKind`` value."""
    reason: str = ""
    decisions: tuple = ()
    """One dict per decision: time, match, timings (s), result."""
    max_joint_step: float = 0.0
    """Largest joint change between knots of any plan followed, rad."""
    memory: dict = dc.field(default_factory=dict)
    """Plan object id -> centroid (W, m) where the policy last knew it to be."""
    registrations: dict = dc.field(default_factory=dict)
    """Plan object id -> RigidTransform X_WD, its last step's registration as
    reference (the plan's W to the world)."""
    view: DecisionView | None = None
    """What the last decision that made a plan saw and planned (for drawing)."""
    watch: WatchedTarget | None = None
    """The step's target as seen at its decision, until it is looked at again
    at the pre-grasp pose (``policy.grasp_watch``)."""


class _Trajectories:
    """The trajectories of a JointPlan (None: no plan): joint positions q
    (rad), velocities v (rad/s), finger opening w (m), over the plan's time."""

    def __init__(self, plan: JointPlan | None = None):
        self.plan = plan
        if plan is not None:
            self.q = plan.q_trajectory()
            self.v = self.q.derivative(1)
            self.w = plan.width_trajectory()


class OrionSequencer(LeafSystem):
    def __init__(self, q_home: np.ndarray, max_steps: int = 4, period: float = 0.05,
                 reset_speed: float = 0.6, min_held_width: float = 0.003,
                 watch: GraspWatchConfig | None = None):
        """``min_held_width``: the hand holds something in a carry when its
        opening is at least this, m (closed on nothing, it reads 0);
        ``watch``: the look at the target before the grasp (default settings
        when None)."""
        super().__init__()
        self._q_home = np.asarray(q_home, float)
        self._max_steps = max_steps
        self._reset_speed = reset_speed
        self._min_held_width = min_held_width
        self._watch = watch or GraspWatchConfig()
        self._robot = self.DeclareVectorInputPort("panda.state", 14)
        self._hand = self.DeclareVectorInputPort("hand.state", 2)
        self._depth = self.DeclareAbstractInputPort("depth_image", AbstractValue.Make(ImageDepth32F()))
        self._match = self.DeclareAbstractInputPort("keyframe_match",
                                                    AbstractValue.Make(MatchResult.empty()))
        self._plan = self.DeclareAbstractInputPort("step_plan",
                                                   AbstractValue.Make(StepPlanResult()))
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(SequencerState()))
        # The current plan's trajectories, rebuilt only when the state changes.
        self._trajectories_cache = self.DeclareCacheEntry(
            "trajectories", ValueProducer(
                allocate=lambda: AbstractValue.Make(_Trajectories()),
                calc=lambda context, value: value.set_value(
                    _Trajectories(self._state(context).plan))),
            {self.abstract_state_ticket(self._state_index)})
        deps = {self.abstract_state_ticket(self._state_index), self.time_ticket()}
        self.DeclareVectorOutputPort("panda.desired_state", 14, self._calc_desired, deps)
        self.DeclareVectorOutputPort("hand.position_command", 1, self._calc_hand, deps)
        self.DeclareAbstractOutputPort("mode", lambda: AbstractValue.Make(SequencerState()),
                                       self._calc_mode,
                                       {self.abstract_state_ticket(self._state_index)})
        self.DeclareAbstractOutputPort("object_memory", lambda: AbstractValue.Make({}),
                                       self._calc_memory,
                                       {self.abstract_state_ticket(self._state_index)})
        self.DeclareAbstractOutputPort("registration_memory", lambda: AbstractValue.Make({}),
                                       lambda context, output: output.set_value(
                                           dict(self._state(context).registrations)),
                                       {self.abstract_state_ticket(self._state_index)})
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    # -- helpers -------------------------------------------------------------
    def _reset_plan(self, q: np.ndarray) -> JointPlan:
        duration = max(0.5, float(np.max(np.abs(self._q_home - q))) / self._reset_speed)
        n = max(1, int(np.ceil(np.max(np.abs(self._q_home - q)) / 0.2)))
        s = np.linspace(0.0, 1.0, n + 1)
        return JointPlan(duration * s, q[None] + s[:, None] * (self._q_home - q)[None],
                         np.full(n + 1, OPEN_WIDTH), ["reset"] * (n + 1))

    def _trajectories(self, context) -> _Trajectories:
        return self._trajectories_cache.Eval(context)

    def _state(self, context) -> SequencerState:
        return context.get_abstract_state(self._state_index).get_value()

    def _set(self, state, new: SequencerState) -> None:
        state.get_mutable_abstract_state(self._state_index).set_value(new)

    # -- events --------------------------------------------------------------
    def _initialize(self, context, state):
        q = np.asarray(self._robot.Eval(context)[:7])
        plan = self._reset_plan(q)
        self._set(state, SequencerState("reset", plan, context.get_time(),
                                         max_joint_step=plan.max_joint_step()))

    def _holds_nothing(self, context, s: SequencerState) -> bool:
        """Whether the step's carry is under way with the hand closed on nothing."""
        if s.mode != "execute" or not self._hand.HasValue(context):
            return False
        k = self._knot(context, s)
        return (s.plan.labels[k] == "carry" and s.plan.width[k] < 0.5 * OPEN_WIDTH
                and float(self._hand.Eval(context)[0]) < self._min_held_width)

    def _depth_now(self, context) -> np.ndarray | None:
        if not self._depth.HasValue(context):
            return None
        return np.asarray(self._depth.Eval(context).data)[..., 0]

    def _check_due(self, context, s: SequencerState) -> bool:
        """Whether the watched target is to be looked at now: the arm has
        reached the pre-grasp pose and begins its descent."""
        return s.watch is not None and s.mode == "execute" and \
            s.plan.labels[self._knot(context, s)] == "grasp"

    def _check_target(self, context, state, s: SequencerState) -> None:
        """Looks at the watched target once: the step is cut short when it
        has gone, else it goes on (and the target is no longer watched)."""
        depth = self._depth_now(context)
        gone, share, seen = (False, 0.0, 0) if depth is None else \
            target_gone(s.watch, depth, self._watch)
        look = {"time_s": round(context.get_time(), 4), "seen_px": seen,
                "gone_share": round(share, 3)}
        decisions = s.decisions[:-1] + (dict(s.decisions[-1], grasp_watch=look),)
        s = dc.replace(s, watch=None, decisions=decisions)
        if gone:
            self._cut_short(context, state, s, "the target left its place before the grasp")
        else:
            self._set(state, s)

    def _cut_short(self, context, state, s: SequencerState,
                   why: str = "the hand closed on nothing in the carry") -> None:
        """Ends the step now: home, then perceive (the step counts as done).
        The target is remembered where its decision saw it, not where the
        step would have put it."""
        q = np.asarray(self._robot.Eval(context)[:7])
        memory = dict(s.memory)
        if s.view is not None:
            seen = s.view.observed_W.get(s.view.target)
            if seen is not None and len(seen):
                memory[s.view.target] = np.asarray(seen, float).mean(axis=0)
            else:
                memory.pop(s.view.target, None)
        plan = self._reset_plan(q)
        t = context.get_time()
        decisions = s.decisions
        if decisions:
            last = dict(decisions[-1], cut_short={
                "time_s": round(t, 4), "phase": self.phase(context), "why": why})
            decisions = decisions[:-1] + (last,)
        self._set(state, dc.replace(s, mode="reset", plan=plan, t_start=t, watch=None,
                                    memory=memory,
                                    steps_done=s.steps_done + 1, decisions=decisions,
                                    max_joint_step=max(s.max_joint_step, plan.max_joint_step())))

    def _update(self, context, state):
        s = self._state(context)
        t = context.get_time()
        if s.mode in ("reset", "execute"):
            if s.plan is not None and t - s.t_start < s.plan.duration:
                if self._holds_nothing(context, s):
                    self._cut_short(context, state, s)
                    return
                if self._check_due(context, s):
                    self._check_target(context, state, s)
                    return
                return EventStatus.DidNothing()
            steps = s.steps_done + (1 if s.mode == "execute" else 0)
            if s.mode == "execute" and s.plan.width[-1] < 0.5 * OPEN_WIDTH:
                # The step ended holding the target (the demonstration ends
                # so, pouring): the task is done when it does.
                self._set(state, dc.replace(s, mode="done", steps_done=steps, status="complete",
                                            reason="the plan ends holding the target"))
                return
            self._set(state, dc.replace(s, mode="perceive", steps_done=steps))
            return
        if s.mode != "perceive":
            return EventStatus.DidNothing()
        if s.steps_done >= self._max_steps:
            self._set(state, dc.replace(s, mode="done", status="step_limit",
                                        reason=f"{s.steps_done} steps done, task not complete"))
            return
        t0 = time.perf_counter()
        result = matched = self._match.Eval(context)
        t_match = time.perf_counter() - t0
        match = result.match
        memory = dict(s.memory, **{k: np.asarray(v, float) for k, v in result.positions_W.items()})
        s = dc.replace(s, memory=memory)
        record = {"time_s": round(t, 4), "match": match.reason, "complete": match.complete,
                  "step": match.step, "timings_s": dict(result.timings_s),
                  "decide_wall_s": t_match}
        if result.measured.get("filtered") or result.measured.get("replaned"):
            record["camera"] = dict(result.measured)
        if match.complete:
            self._set(state, dc.replace(s, mode="done", status="complete", reason=match.reason,
                                        decisions=s.decisions + (record,)))
            return
        t1 = time.perf_counter()
        result = self._plan.Eval(context)
        record["decide_wall_s"] = t_match + time.perf_counter() - t1
        if result.failure is not None:
            kind = result.failure.kind.value
            record["failure"] = kind
            record["reason"] = result.failure.reason
            self._set(state, dc.replace(s, mode="done", status=kind, reason=result.failure.reason,
                                        decisions=s.decisions + (record,)))
            return
        step_plan = result.plan
        warped = step_plan.warped
        if any(d.get("step") == match.step and "plan_duration_s" in d for d in s.decisions):
            record["retry"] = True
        record["timings_s"].update(warped.timings_s)
        record["timings_s"].update(step_plan.timings_s)
        record.update({
            "target_fitness": round(warped.target_registration.fitness, 4),
            "reference_fitness": None if warped.reference_registration is None
            else round(warped.reference_registration.fitness, 4),
            "eq1_residual_m2": step_plan.motion.residual,
            "solver": step_plan.motion.solver,
            "grasp_p_W": [round(float(v), 4) for v in step_plan.grasp.X_WG.translation()],
            "plan_duration_s": round(step_plan.joint_plan.duration, 3),
        })
        plan = step_plan.joint_plan
        # The step moves its target by the optimised motion.
        X = step_plan.motion.transforms[-1] @ step_plan.motion.transforms[0].inverse()
        memory[warped.step.target] = X.multiply(warped.target_points_W.mean(axis=0))
        registrations = {k: v for k, v in s.registrations.items() if k != warped.step.target}
        if warped.reference_registration is not None:
            registrations[warped.step.reference] = warped.reference_registration.X
        self._set(state, dc.replace(
            s, mode="execute", plan=plan, t_start=t, decisions=s.decisions + (record,),
            registrations=registrations, view=DecisionView.of(len(s.decisions), step_plan),
            watch=self._watch_target(context, matched, warped.step.target),
            max_joint_step=max(s.max_joint_step, plan.max_joint_step())))

    def _watch_target(self, context, matched: MatchResult, target: str) -> WatchedTarget | None:
        """The step's target as the decision saw it (None: not watched)."""
        depth = self._depth_now(context)
        mask = matched.masks.get(target)
        if not self._watch.enabled or depth is None or mask is None or mask.shape != depth.shape:
            return None
        noise = float(matched.measured.get("table_noise_mm", 0.0)) / 1000.0
        return watch_target(target, mask, depth, noise, self._watch)

    # -- outputs -------------------------------------------------------------
    def _hold(self, s: SequencerState):
        if s.plan is None:
            return self._q_home, OPEN_WIDTH
        return s.plan.q[-1], float(s.plan.width[-1])

    def _calc_desired(self, context, output: BasicVector):
        s = self._state(context)
        if s.mode in ("reset", "execute") and s.plan is not None:
            tr = self._trajectories(context)
            tau = float(np.clip(context.get_time() - s.t_start, 0.0, s.plan.duration))
            output.SetFromVector(np.concatenate([tr.q.value(tau).ravel(), tr.v.value(tau).ravel()]))
            return
        q, _ = self._hold(s)
        output.SetFromVector(np.concatenate([q, np.zeros(7)]))

    def _calc_hand(self, context, output: BasicVector):
        s = self._state(context)
        if s.mode in ("reset", "execute") and s.plan is not None:
            tr = self._trajectories(context)
            tau = float(np.clip(context.get_time() - s.t_start, 0.0, s.plan.duration))
            output.SetFromVector(tr.w.value(tau).ravel())
            return
        output.SetFromVector([self._hold(s)[1]])

    def _calc_mode(self, context, output):
        output.set_value(self._state(context))

    def _calc_memory(self, context, output):
        output.set_value(self._state(context).memory)

    def phase(self, context) -> str:
        """The current phase label (``reset``, ``pre_grasp``, ..., ``done``)."""
        s = self._state(context)
        if s.mode != "execute" or s.plan is None:
            return s.mode
        return s.plan.labels[self._knot(context, s)]

    @staticmethod
    def _knot(context, s: SequencerState) -> int:
        """Index of the plan knot the current time is heading for (the last at the end)."""
        k = int(np.searchsorted(s.plan.times, context.get_time() - s.t_start))
        return min(k, len(s.plan.labels) - 1)
