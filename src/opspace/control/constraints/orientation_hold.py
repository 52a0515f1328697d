"""Orientation hold (thesis 4.16 with its erratum; order 3: thesis 5.32-5.35): the
Euler angles that are not task coordinates converge to their start ``Theta_0`` with the
Groenwall form.

Order 2 (``v = qdd``): ``Theta'' + (l1 + l2) Theta' + l1 l2 (Theta - Theta_0) = 0``, i.e.
with ``Theta'' = J_A v + Jd_A qd``:

    J_A v = -Jd_A qd - (l1 + l2) J_A qd - l1 l2 wrap(Theta - Theta_0)

Order 3 (``v = qddd``): ``Theta''' + c2 Theta'' + c1 Theta' + c0 (Theta - Theta_0) = 0``
with ``c2 = l1 + l2 + l3``, ``c1 = l1 l2 + l2 l3 + l1 l3``, ``c0 = l1 l2 l3`` (poles
``-l1, -l2, -l3``; 5.33 with ``Theta_0`` constant), i.e. with
``Theta''' = J_A v + 2 Jd_A qdd + Jdd_A qd`` and ``Theta'' = J_A qdd + Jd_A qd`` (5.34):

    J_A v = -(2 Jd_A qdd + Jdd_A qd) - c2 Theta'' - c1 J_A qd - c0 wrap(Theta - Theta_0)

(5.35); ``Theta''`` and the jerk bias come from ``StepState.jerk`` (rows 3-5).
Equations: docs/equations.md §8.5.
"""

from __future__ import annotations

import numpy as np

from ...core.declared import Structure
from ..tasks.base import EqualityConstraint, StepState, check_order, require_fields


def wrap(a: np.ndarray) -> np.ndarray:
    """Angles [rad] wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


class OrientationHold(EqualityConstraint):
    """angles: which Euler angles (0 roll, 1 pitch, 2 yaw) to hold; l1, l2, l3 [1/s] poles.

    ``l3`` (keyword only) None, the default: order 2 only, poles ``l1, l2``. ``l3`` given:
    orders 2 and 3, the order-3 rows with poles ``l1, l2, l3`` (order 2 still uses
    ``l1, l2``). Thesis 5.4.3 (order 3): ``OrientationHold(angles, 3.5, 2.5, l3=1.1)``.
    """

    name = "orientation_hold"
    angles = Structure()  # declared (opspace.core.declared)

    def __init__(self, angles, l1: float = 3.0, l2: float = 2.0, priority: int = 1, *,
                 l3: float | None = None):
        super().__init__(priority)
        self.angles = np.asarray(angles, dtype=int)
        self.l1, self.l2 = float(l1), float(l2)
        self.l3 = None if l3 is None else float(l3)
        if self.l3 is not None:
            self.orders = (2, 3)
        self.theta0 = np.zeros(3)

    def __len__(self) -> int:
        return len(self.angles)

    def reset(self, q, kin) -> None:
        self.theta0 = kin.theta.copy()

    def coefficients(self) -> tuple[float, float, float]:
        """``(c2, c1, c0)`` of the order-3 form (requires ``l3``)."""
        l1, l2, l3 = self.l1, self.l2, self.l3
        return l1 + l2 + l3, l1 * l2 + l2 * l3 + l1 * l3, l1 * l2 * l3

    def rows(self, s: StepState) -> tuple[np.ndarray, np.ndarray]:
        check_order(self, s)
        if s.order == 3:
            require_fields(s, self, "kin", "qdd", "jerk")
        k, kin = self.angles, s.kin
        JA = kin.JA[k]
        err = wrap(kin.theta[k] - self.theta0[k])
        if s.order == 2:
            b = (-kin.JdA_qd[k] - (self.l1 + self.l2) * (JA @ s.qd)
                 - self.l1 * self.l2 * err)
            return JA, b
        c2, c1, c0 = self.coefficients()
        b = (-s.jerk.bias[3 + k] - c2 * s.jerk.acc[3 + k] - c1 * (JA @ s.qd) - c0 * err)
        return JA, b
