"""Joint position, velocity and acceleration limits as bounds on ``v`` (the closed forms are
in :class:`opspace.control.joint_limits.JointLimits`): acceleration bounds at order 2
(``v = qdd``), jerk bounds at order 3 (``v = qddd``, needs ``StepState.qdd``).
Equations: docs/equations.md §8.7."""

from __future__ import annotations

from ...core.declared import Structure
from ..joint_limits import JointLimits
from ..tasks.base import BoundConstraint, StepState, check_order, require_fields


class JointLimitBounds(BoundConstraint):
    name = "joint_limits"
    orders = (2, 3)
    limits = Structure()  # declared (opspace.core.declared)

    def __init__(self, limits: JointLimits):
        self.limits = limits

    def bounds(self, s: StepState):
        check_order(self, s)
        if s.order == 2:
            return self.limits.bounds(s.q, s.qd)
        require_fields(s, self, "qdd")
        return self.limits.jerk_bounds(s.q, s.qd, s.qdd)
