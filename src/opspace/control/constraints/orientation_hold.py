"""Orientation hold (SPEC 4.5, thesis 4.16 with its erratum): the Euler angles that are not
task coordinates follow the Groenwall form ``Theta'' + (l1 + l2) Theta' + l1 l2 (Theta -
Theta_0) = 0``, i.e. with ``Theta'' = J_A v + Jd_A qd``:

    J_A v = -Jd_A qd - (l1 + l2) J_A qd - l1 l2 wrap(Theta - Theta_0)
"""

from __future__ import annotations

import numpy as np

from ..tasks.base import EqualityConstraint, StepState, _check_order


def wrap(a: np.ndarray) -> np.ndarray:
    """Angles [rad] wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


class OrientationHold(EqualityConstraint):
    """angles: which Euler angles (0 roll, 1 pitch, 2 yaw) to hold; l1, l2 [1/s] poles."""

    name = "orientation_hold"

    def __init__(self, angles, l1: float = 3.0, l2: float = 2.0, priority: int = 1):
        super().__init__(priority)
        self.angles = np.asarray(angles, dtype=int)
        self.l1, self.l2 = float(l1), float(l2)
        self.theta0 = np.zeros(3)

    def __len__(self) -> int:
        return len(self.angles)

    def reset(self, q, kin) -> None:
        self.theta0 = kin.theta.copy()

    def rows(self, s: StepState) -> tuple[np.ndarray, np.ndarray]:
        _check_order(self, s)
        k, kin = self.angles, s.kin
        JA = kin.JA[k]
        b = (-kin.JdA_qd[k] - (self.l1 + self.l2) * (JA @ s.qd)
             - self.l1 * self.l2 * wrap(kin.theta[k] - self.theta0[k]))
        return JA, b
