"""Joint-velocity (minimal-effort) task: the velocity after one step as small as possible.
Below the impedance it selects, among the commands that realise the impedance, the one that
brakes the null-space motion.

- order 2 (thesis 4.10, 4.12-4.13; ``v = qdd``): ``qd(k+1) = qd + Ts v``, rows
  ``A = Ts I``, ``b = -qd``;
- order 3 (thesis 5.29-5.30; ``v = qddd``): ``qd(k+1) = qd + Ts qdd + Ts^2/2 v``, rows
  ``A = Ts^2/2 I``, ``b = -(qd + Ts qdd)`` (needs ``StepState.qdd``).

In both, ``A v - b = qd(k+1)``; unconstrained, the minimiser makes ``qd(k+1) = 0``.
Equations: docs/equations.md §8.3.
"""

from __future__ import annotations

import numpy as np

from ...core.declared import Structure
from .base import StepState, Task, check_order, require_fields


class JointVelocityTask(Task):
    """n joints, Ts [s] the control period (the one of the rows; ``StepState.Ts`` is not
    read)."""

    name = "joint_velocity"
    orders = (2, 3)
    Ts = Structure()  # declared (opspace.core.declared)

    def __init__(self, n: int, Ts: float, priority: int = 2, weight: float = 1.0):
        super().__init__(priority, weight)
        self.Ts = float(Ts)
        self._A = {2: self.Ts * np.eye(n), 3: 0.5 * self.Ts**2 * np.eye(n)}
        #: the order-2 rows' matrix ``Ts I`` (kept for callers that read it)
        self.A = self._A[2]

    def row_scale(self, order: int = 2) -> float:
        """``||A||`` at controller ``order``: ``Ts`` (order 2), ``Ts^2 / 2`` (order 3); the
        rows are that times the identity."""
        if order not in self.orders:
            raise NotImplementedError(f"{type(self).__name__} has no rows at controller "
                                      f"order {order} (has {self.orders})")
        return float(self._A[order][0, 0])

    def rows(self, s: StepState) -> tuple[np.ndarray, np.ndarray]:
        check_order(self, s)
        if s.order == 2:
            return self._A[2], -s.qd
        require_fields(s, self, "qdd")
        return self._A[3], -(s.qd + self.Ts * s.qdd)
