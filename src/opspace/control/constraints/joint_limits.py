"""Joint position, velocity and acceleration limits as bounds on ``v`` (the closed forms are
in :class:`opspace.control.joint_limits.JointLimits`)."""

from __future__ import annotations

from ..joint_limits import JointLimits
from ..tasks.base import BoundConstraint, StepState, _check_order


class JointLimitBounds(BoundConstraint):
    name = "joint_limits"

    def __init__(self, limits: JointLimits):
        self.limits = limits

    def bounds(self, s: StepState):
        _check_order(self, s)
        return self.limits.bounds(s.q, s.qd)
