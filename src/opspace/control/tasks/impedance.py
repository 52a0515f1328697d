"""Task-space impedance, order 2 (SPEC 4.5; thesis 4.8-4.9).

The desired closed loop ``M x'' + D x' + K (x - x_d) = h`` on the selected task coordinates,
with ``x'' = J v + Jd qd``, gives the rows

    A = M J,   b = h - M Jd qd - D J qd - K (x - x_d)      (m rows, m = task coordinates)
"""

from __future__ import annotations

import numpy as np

from .base import StepState, Task, _check_order


class ImpedanceTask(Task):
    """M, D, K: (m,) diagonal task impedance [kg, N s/m, N/m] (or the angular analogues)."""

    name = "impedance"

    def __init__(self, M, D, K, priority: int = 1, weight: float = 1e10):
        super().__init__(priority, weight)
        self.M, self.D, self.K = (np.asarray(a, dtype=float) for a in (M, D, K))

    def rows(self, s: StepState) -> tuple[np.ndarray, np.ndarray]:
        _check_order(self, s)
        A = self.M[:, None] * s.J
        b = s.h - self.M * s.Jd_qd - self.D * s.xd - self.K * s.dx
        return A, b
