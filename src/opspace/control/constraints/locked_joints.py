"""Locked joints (thesis 4.5): each locked joint follows ``qdd_i + (l1 + l2) qd_i + l1 l2
(q_i - q_i0) = 0`` about its angle at the start, i.e. ``v_i = -(l1 + l2) qd_i - l1 l2
(q_i - q_i0)``."""

from __future__ import annotations

import numpy as np

from ..tasks.base import EqualityConstraint, StepState, _check_order


class LockedJoints(EqualityConstraint):
    """joints: 0-based indices; n: number of joints; l1, l2 [1/s]."""

    name = "locked_joints"

    def __init__(self, joints, n: int, l1: float = 3.0, l2: float = 2.0, priority: int = 0):
        super().__init__(priority)
        self.joints = np.asarray(sorted(joints), dtype=int)
        self.l1, self.l2 = float(l1), float(l2)
        self.A = np.eye(n)[self.joints]
        self.q_lock = np.zeros(n)

    def __len__(self) -> int:
        return len(self.joints)

    def reset(self, q, kin) -> None:
        self.q_lock = np.asarray(q, dtype=float).copy()

    def rows(self, s: StepState) -> tuple[np.ndarray, np.ndarray]:
        _check_order(self, s)
        k = self.joints
        return self.A, (-(self.l1 + self.l2) * s.qd[k]
                        - self.l1 * self.l2 * (s.q[k] - self.q_lock[k]))
