"""Rational per-joint torque filters ``F(s) = num(s) / den(s)`` (thesis eq. 5.1).

The filter state is part of the plant's ODE. With the input held constant over a step
(zero-order hold) the linear filter is advanced exactly by the matrix exponential.
Equations: docs/equations.md §3.2.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm
from scipy.signal import tf2ss

#: The thesis's identified first-order filter F1(s) = 74.93 / (s + 72.9).
F1 = ((74.93,), (1.0, 72.9))
#: The second-order filter F2(s) = (-24.42 s + 2.486e4) / (s^2 + 304.3 s + 2.486e4).
F2 = ((-24.42, 2.486e4), (1.0, 304.3, 2.486e4))
NAMED_FILTERS = {"F1": F1, "F2": F2}


class TorqueFilter:
    """The same SISO filter on each of ``n`` joints.

    Parameters
    ----------
    num, den : polynomial coefficients in s, highest power first; proper (deg num <= deg den).
    n : number of joints.
    """

    def __init__(self, num, den, n: int):
        num = np.atleast_1d(np.asarray(num, dtype=float))
        den = np.atleast_1d(np.asarray(den, dtype=float))
        if len(num) > len(den):
            raise ValueError(f"filter num {num.tolist()}: must not have higher degree than den")
        if den[0] == 0:
            raise ValueError(f"filter den {den.tolist()}: leading coefficient must be non-zero")
        A, B, C, D = tf2ss(num, den)
        self.num, self.den, self.n = num, den, n
        self.A, self.B = A, B[:, 0]
        self.C, self.D = C[0], float(D[0, 0])
        self.order = A.shape[0]
        self.x = np.zeros((n, self.order))  # (n, order) state per joint
        self._h = None

    @property
    def dc_gain(self) -> float:
        return float(self.num[-1] / self.den[-1])

    def reset(self, u0: np.ndarray | None = None) -> None:
        """Zero state, or the steady state for a constant input ``u0`` (n,)."""
        self.x[:] = 0.0
        if u0 is not None and self.order:
            xss = -np.linalg.solve(self.A, self.B)  # state per unit input
            self.x[:] = np.outer(u0, xss)

    def _discretise(self, h: float) -> None:
        k = self.order
        M = np.zeros((k + 1, k + 1))
        M[:k, :k], M[:k, k] = self.A, self.B
        E = expm(M * h)
        self._Ad, self._Bd, self._h = E[:k, :k], E[:k, k], h

    def discrete(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """The exact zero-order-hold step over ``h`` [s]: ``(Ad, Bd)``, (order, order) and
        (order,), with ``x(t + h) = Ad x(t) + Bd u`` per joint (what :meth:`advance` applies)."""
        if self._h != h:
            self._discretise(h)
        return self._Ad, self._Bd

    def output(self, u: np.ndarray) -> np.ndarray:
        """Filter output y = C x + D u for input u (n,)."""
        return self.x @ self.C + self.D * u

    def advance(self, u: np.ndarray, h: float) -> None:
        """Advance the state by ``h`` seconds with ``u`` held constant (exact)."""
        if self.order == 0:
            return
        if self._h != h:
            self._discretise(h)
        self.x = self.x @ self._Ad.T + np.outer(u, self._Bd)
