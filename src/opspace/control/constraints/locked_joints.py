"""Locked joints (thesis 4.5): each locked joint converges to its angle at the start
``q_i0`` with the Groenwall form in joint space.

- order 2 (``v = qdd``): ``qdd_i + (l1 + l2) qd_i + l1 l2 (q_i - q_i0) = 0``, i.e.
  ``v_i = -(l1 + l2) qd_i - l1 l2 (q_i - q_i0)``;
- order 3 (``v = qddd``, the joint-space analogue of thesis 5.33):
  ``qddd_i + c2 qdd_i + c1 qd_i + c0 (q_i - q_i0) = 0`` with ``c2 = l1 + l2 + l3``,
  ``c1 = l1 l2 + l2 l3 + l1 l3``, ``c0 = l1 l2 l3``, i.e.
  ``v_i = -c2 qdd_i - c1 qd_i - c0 (q_i - q_i0)`` (needs ``StepState.qdd``).
Equations: docs/equations.md §8.6.
"""

from __future__ import annotations

import numpy as np

from ...core.declared import Structure
from ..tasks.base import EqualityConstraint, StepState, check_order, require_fields


class LockedJoints(EqualityConstraint):
    """joints: 0-based indices; n: number of joints; l1, l2, l3 [1/s] poles.

    ``l3`` (keyword only) None, the default: order 2 only, poles ``l1, l2``. ``l3`` given:
    orders 2 and 3, the order-3 rows with poles ``l1, l2, l3`` (order 2 still uses
    ``l1, l2``). The thesis gives no order-3 poles for locked joints; those of its
    orientation hold (5.4.3) are ``l1, l2, l3 = 3.5, 2.5, 1.1``.
    """

    name = "locked_joints"
    joints = Structure()  # declared (opspace.core.declared)

    def __init__(self, joints, n: int, l1: float = 3.0, l2: float = 2.0, priority: int = 0,
                 *, l3: float | None = None):
        super().__init__(priority)
        self.joints = np.asarray(sorted(joints), dtype=int)
        self.l1, self.l2 = float(l1), float(l2)
        self.l3 = None if l3 is None else float(l3)
        if self.l3 is not None:
            self.orders = (2, 3)
        self.A = np.eye(n)[self.joints]
        self.q_lock = np.zeros(n)

    def __len__(self) -> int:
        return len(self.joints)

    def reset(self, q, kin) -> None:
        self.q_lock = np.asarray(q, dtype=float).copy()

    def coefficients(self) -> tuple[float, float, float]:
        """``(c2, c1, c0)`` of the order-3 form (requires ``l3``)."""
        l1, l2, l3 = self.l1, self.l2, self.l3
        return l1 + l2 + l3, l1 * l2 + l2 * l3 + l1 * l3, l1 * l2 * l3

    def rows(self, s: StepState) -> tuple[np.ndarray, np.ndarray]:
        check_order(self, s)
        k = self.joints
        err = s.q[k] - self.q_lock[k]
        if s.order == 2:
            return self.A, -(self.l1 + self.l2) * s.qd[k] - self.l1 * self.l2 * err
        require_fields(s, self, "qdd")
        c2, c1, c0 = self.coefficients()
        return self.A, -c2 * s.qdd[k] - c1 * s.qd[k] - c0 * err
