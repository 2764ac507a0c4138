"""Why a policy decision could not be made: the policy's own vocabulary.

The policy says what went wrong in its own terms; a judge (``rollout``) maps
these to the failure modes of the ORION paper. ``StepFailure`` is what the
plain functions raise; the systems put a ``Failure`` value on their ports.
"""

from __future__ import annotations

import dataclasses as dc
import enum

from orion_drake.errors import OrionError


class FailureKind(str, enum.Enum):
    """What kept the policy from making a decision."""

    NO_STEP = "no_step"
    """No plan keyframe matches the scene well enough to pick a step."""
    OBJECT_NOT_SEEN = "object_not_seen"
    """A plan object of the step has no counterpart in the scene."""
    NOT_REGISTERED = "not_registered"
    """A demo object's cloud does not register onto the observed one."""
    PLAN_WITHOUT_3D = "plan_without_3d"
    """The plan has no 3D keypoints (an RGB-only plan)."""
    MOTION_UNSOLVED = "motion_unsolved"
    """Eq. (1) did not solve."""
    NO_GRASP = "no_grasp"
    """No top-down grasp fits the observed target."""
    GRASP_UNREACHABLE = "grasp_unreachable"
    """No IK solution on the way to the grasp."""
    CARRY_UNREACHABLE = "carry_unreachable"
    """No IK solution on the carry, the release or the retreat."""


@dc.dataclass(frozen=True)
class Failure:
    """A decision that could not be made: a status value on a port."""

    kind: FailureKind
    reason: str
    phase: str | None = None
    """The joint plan's phase that failed (``pre_grasp`` ... ``retreat``), if any."""


class StepFailure(OrionError):
    """Raised by the plain functions of a decision; carries a ``Failure``."""

    def __init__(self, message: str, kind: FailureKind, phase: str | None = None):
        super().__init__(message)
        self.kind = FailureKind(kind)
        self.phase = phase

    @property
    def failure(self) -> Failure:
        return Failure(self.kind, str(self), self.phase)

    def __reduce__(self):  # Copyable.
        return (StepFailure, (str(self), self.kind, self.phase))
