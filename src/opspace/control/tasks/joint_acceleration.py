"""Joint-acceleration task ``v = v_des`` (the joint-space SMC's equivalent control):
the acceleration of the desired joint dynamics, kept as close as the bounds allow.
Equations: docs/equations.md §8.4."""

from __future__ import annotations

import numpy as np

from .base import StepState, Task, check_order


class JointAccelerationTask(Task):
    """``v_des`` [rad/s^2] (n,) is set by the controller in ``s.extra["v_des"]``."""

    name = "joint_acceleration"
    orders = (2, 3)  # at order 3 the same rows ask for a joint jerk [rad/s^3]
    identity_rows = True  # A = I: with bounds only, the QP is a clip (TaskStack)

    def __init__(self, n: int, priority: int = 1, weight: float = 1.0):
        super().__init__(priority, weight)
        self.A = np.eye(n)

    def rows(self, s: StepState) -> tuple[np.ndarray, np.ndarray]:
        check_order(self, s)
        return self.A, s.extra["v_des"]
