"""Joint-space plans: timed knots of the 7 arm joints and the finger opening.

``JointPlanBuilder`` turns tool-frame motions (straight Cartesian segments, with
orientation interpolated by SLERP) into joint knots through IK, seeded knot to
knot so that the arm moves continuously, and subdivides so that no joint moves
more than ``max_joint_step`` (rad) between consecutive knots.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.trajectories import PiecewisePolynomial

from orion_drake.geometry import slerp_quaternion
from orion_drake.policy.ik import PandaKinematics

OPEN_WIDTH = 0.08
"""Finger opening of the open hand, m."""
CLOSED_WIDTH = 0.0
"""Commanded opening to grasp: the fingers stop on the object at the force limit."""


@dc.dataclass
class JointPlan:
    """Knots of a joint-space plan. ``times`` (N,) s, ``q`` (N, 7) rad,
    ``width`` (N,) m of commanded finger opening."""

    times: np.ndarray
    q: np.ndarray
    width: np.ndarray
    labels: list[str] = dc.field(default_factory=list)
    """One phase name per knot (``approach``, ``grasp``, ``carry``, ...)."""

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def q_trajectory(self) -> PiecewisePolynomial:
        """Arm positions, C1 and shape preserving (no overshoot between knots)."""
        return PiecewisePolynomial.CubicShapePreserving(
            self.times, self.q.T, zero_end_point_derivatives=True
        )

    def width_trajectory(self) -> PiecewisePolynomial:
        return PiecewisePolynomial.FirstOrderHold(self.times, self.width[None, :])

    def max_joint_step(self) -> float:
        """Largest change of one joint between consecutive knots, rad."""
        if len(self.times) < 2:
            return 0.0
        return float(np.max(np.abs(np.diff(self.q, axis=0))))


class JointPlanBuilder:
    """Appends motions to a plan that starts at arm joints ``q_start``."""

    def __init__(self, kinematics: PandaKinematics, q_start: np.ndarray,
                 width: float = OPEN_WIDTH, max_joint_step: float = 0.2):
        self.kin = kinematics
        self.max_joint_step = max_joint_step
        self._t = [0.0]
        self._q = [np.asarray(q_start, float).copy()]
        self._w = [width]
        self._labels = ["start"]

    @property
    def q(self) -> np.ndarray:
        return self._q[-1]

    @property
    def X_WG(self) -> RigidTransform:
        return self.kin.X_WG(self.q)

    def _append(self, dt: float, q: np.ndarray, width: float, label: str) -> None:
        # Subdivide in joint space so that no joint jumps by more than the limit.
        q0, w0 = self._q[-1], self._w[-1]
        n = max(1, int(np.ceil(np.max(np.abs(q - q0)) / self.max_joint_step)))
        for k in range(1, n + 1):
            s = k / n
            self._t.append(self._t[-1] + dt / n)
            self._q.append(q0 + s * (q - q0))
            self._w.append(w0 + s * (width - w0))
            self._labels.append(label)

    def checkpoint(self) -> int:
        """A mark of the plan so far, for ``rewind``."""
        return len(self._t)

    def rewind(self, mark: int) -> None:
        """Drops everything added after ``checkpoint`` returned ``mark``."""
        for seq in (self._t, self._q, self._w, self._labels):
            del seq[mark:]

    def wait(self, duration: float, label: str = "wait") -> None:
        self._append(duration, self.q, self._w[-1], label)

    def grip(self, width: float, duration: float, label: str = "grip") -> None:
        """Changes the commanded finger opening (m) over ``duration`` (s)."""
        self._append(duration, self.q, width, label)

    def move_joints(self, q_goal: np.ndarray, joint_speed: float = 0.6,
                    label: str = "move") -> None:
        """Joint-space move at ``joint_speed`` (rad/s) of the fastest joint."""
        q_goal = np.asarray(q_goal, float)
        dt = max(0.5, float(np.max(np.abs(q_goal - self.q))) / joint_speed)
        self._append(dt, q_goal, self._w[-1], label)

    def move_linear(self, X_WG_goal: RigidTransform, speed: float = 0.12,
                    label: str = "move", step: float = 0.01,
                    angular_speed: float = 0.8) -> None:
        """Straight tool-frame path to ``X_WG_goal`` at ``speed`` (m/s), the
        orientation by SLERP, an IK solve every ``step`` m (or 0.1 rad)."""
        X0 = self.X_WG
        p0, p1 = X0.translation(), X_WG_goal.translation()
        q0 = X0.rotation().ToQuaternion()
        q1 = X_WG_goal.rotation().ToQuaternion()
        angle = X0.rotation().InvertAndCompose(X_WG_goal.rotation()).ToAngleAxis().angle()
        distance = float(np.linalg.norm(p1 - p0))
        n = max(1, int(np.ceil(max(distance / step, angle / 0.1))))
        duration = max(distance / speed, angle / angular_speed, 0.3)
        for k in range(1, n + 1):
            s = k / n
            R = RotationMatrix(slerp_quaternion(q0, q1, s))
            X = RigidTransform(R, p0 + s * (p1 - p0))
            q = self.kin.solve(X, q_seed=self.q)
            self._append(duration / n, q, self._w[-1], label)

    def build(self) -> JointPlan:
        return JointPlan(np.array(self._t), np.array(self._q), np.array(self._w),
                         list(self._labels))
