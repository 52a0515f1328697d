"""Task-space impedance, order 2 (thesis 4.8-4.9) and order 3 (thesis
5.19-5.26).

Order 2 (:class:`ImpedanceTask`, ``v = qdd``): the desired closed loop
``M x'' + D x' + K (x - x_d) = h`` on the selected task coordinates, with
``x'' = J v + Jd qd``, gives the rows

    A = M J,   b = h - M Jd qd - D J qd - K (x - x_d)      (m rows, m = task coordinates)

Order 3 (:class:`ImpedanceTask3`, ``v = qddd``): the desired closed loop
``I = P x''' + Q x'' + R x' + T (x - x_d) - h = 0`` (5.19)-(5.20), with
``x''' = J v + 2 Jd qdd + Jdd qd`` (5.22d), gives

    A = P J,   b = h - T (x - x_d) - R J qd - Q (J qdd + Jd qd) - P (2 Jd qdd + Jdd qd)

(5.25)-(5.26) with the erratum of 5.24 (``2 Jd``, printed ``2 J-bar``) and with the target
``x_d`` and wrench ``h`` that 5.26 leaves out.
Equations: docs/equations.md §8.2 (order 2), §12.3 (order 3).
"""

from __future__ import annotations

import numpy as np

from ...core.declared import Structure
from .base import StepState, Task, check_order, require_fields


class ImpedanceTask(Task):
    """M, D, K: (m,) diagonal task impedance [kg, N s/m, N/m] (or the angular analogues).

    A float array given is held, not copied: a controller that changes its gains online
    (:class:`~opspace.control.impedance_schedule.ImpedanceSchedule`) updates it in place."""

    name = "impedance"
    M, D, K = (Structure() for _ in range(3))  # declared (opspace.core.declared)

    def __init__(self, M, D, K, priority: int = 1, weight: float = 1e10):
        super().__init__(priority, weight)
        self.M, self.D, self.K = (np.asarray(a, dtype=float) for a in (M, D, K))

    def rows(self, s: StepState) -> tuple[np.ndarray, np.ndarray]:
        check_order(self, s)
        A = self.M[:, None] * s.J
        b = s.h - self.M * s.Jd_qd - self.D * s.xd - self.K * s.dx
        return A, b


class ImpedanceTask3(Task):
    """The 3rd-order task impedance at controller order 3 (``v = qddd``).

    P, Q, R, T: (m,) diagonals of ``P x''' + Q x'' + R x' + T (x - x_d) = h`` [kg s, kg,
    N s/m, N/m] (or the angular analogues); thesis 5.4.3: ``P = 1, Q = 4, R = 5, T = 2``.
    Needs ``StepState.xdd`` and ``StepState.jerk_bias``.
    """

    name = "impedance"
    orders = (3,)
    P, Q, R, T = (Structure() for _ in range(4))  # declared (opspace.core.declared)

    def __init__(self, P, Q, R, T, priority: int = 1, weight: float = 1e10):
        super().__init__(priority, weight)
        self.P, self.Q, self.R, self.T = (np.asarray(a, dtype=float) for a in (P, Q, R, T))

    def rows(self, s: StepState) -> tuple[np.ndarray, np.ndarray]:
        check_order(self, s)
        require_fields(s, self, "xdd", "jerk_bias")
        A = self.P[:, None] * s.J
        b = s.h - self.T * s.dx - self.R * s.xd - self.Q * s.xdd - self.P * s.jerk_bias
        return A, b
