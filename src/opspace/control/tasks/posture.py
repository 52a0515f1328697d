"""Posture task: a joint-space PD toward a posture ``q_p`` in the null space of the tasks
above it, ``v = -kd qd - kp (q - q_p)`` on the selected joints.
Equations: docs/equations.md §8.4."""

from __future__ import annotations

import numpy as np

from ...core.declared import Structure
from .base import StepState, Task, check_order


class PostureTask(Task):
    """q_p [rad] (n,) or None (the first measured q); kp [1/s^2], kd [1/s]."""

    name = "posture"
    q_p, kp, kd = Structure(), Structure(), Structure()  # declared (opspace.core.declared)

    def __init__(self, n: int, q_p=None, kp: float = 25.0, kd: float = 10.0,
                 priority: int = 2, weight: float = 1.0):
        super().__init__(priority, weight)
        self.n, self.kp, self.kd = n, float(kp), float(kd)
        self.q_p = None if q_p is None else np.asarray(q_p, dtype=float)
        self._fixed = q_p is not None
        self.A = np.eye(n)

    def reset(self, q, kin) -> None:
        if not self._fixed:
            self.q_p = np.asarray(q, dtype=float).copy()

    def rows(self, s: StepState) -> tuple[np.ndarray, np.ndarray]:
        check_order(self, s)
        return self.A, -self.kd * s.qd - self.kp * (s.q - self.q_p)
