"""Joint-velocity (minimal-effort) task (thesis 4.10): ``Ts v = -qd``, i.e. the velocity after
one step ``qd + Ts v`` as small as possible. Below the impedance it selects, among the
accelerations that realise the impedance, the one that brakes the null-space motion."""

from __future__ import annotations

import numpy as np

from .base import StepState, Task, _check_order


class JointVelocityTask(Task):
    name = "joint_velocity"

    def __init__(self, n: int, Ts: float, priority: int = 2, weight: float = 1.0):
        super().__init__(priority, weight)
        self.A = Ts * np.eye(n)
        #: ``||A||``: the task's rows are ``Ts`` times the identity (for the lexicographic test)
        self.row_scale = float(Ts)

    def rows(self, s: StepState) -> tuple[np.ndarray, np.ndarray]:
        _check_order(self, s)
        return self.A, -s.qd
