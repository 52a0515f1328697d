"""A target that jumps reaches the controller as a trajectory with bounded velocity and
acceleration: a second-order rate limiter per task coordinate.

The limited target ``p`` (m,) with rate ``v`` (m,) follows the goal ``g`` time-optimally
under ``|v| <= v_max``, ``|a| <= a_max`` in the discrete time of the controller::

    v(k+1) = clip(v_stop, v(k) - a_max dt, v(k) + a_max dt),  |v(k+1)| <= v_max
    p(k+1) = p(k) + dt v(k+1)

with ``v_stop`` the largest rate from which braking at ``a_max`` in the same discrete steps
stops on the goal: ``|e| / dt = v + (v - a dt) + ... + r`` with ``0 < r <= a dt``
(``e = g - p``; from the largest ``n`` with ``a dt n (n + 1) / 2 < |e| / dt``,
``v = r + n a dt``). Once on this profile the limiter stays on it and its last step lands on
the goal exactly; the finite differences of ``p`` are within the bounds by construction (a
goal that jumps back while the limiter moves is overshot by the braking distance, as it must
be). Euler-angle coordinates take the wrapped difference. Units: m, m/s, m/s^2
(rad, rad/s, rad/s^2 on angles).
Equations: docs/equations.md §9.5.
"""

from __future__ import annotations

import numpy as np

from .constraints import wrap


class TargetLimiter:
    """v_max, a_max : (m,) or scalar bounds (> 0); angle_rows : (m,) bool, the Euler-angle
    coordinates (their differences wrapped to (-pi, pi])."""

    def __init__(self, v_max, a_max, m: int, angle_rows=None):
        self.v_max = np.broadcast_to(np.asarray(v_max, dtype=float), (m,)).copy()
        self.a_max = np.broadcast_to(np.asarray(a_max, dtype=float), (m,)).copy()
        self.angle_rows = (np.zeros(m, dtype=bool) if angle_rows is None
                           else np.asarray(angle_rows, dtype=bool))
        self.m = m
        self.p = np.zeros(m)
        self.v = np.zeros(m)
        self.goal = np.zeros(m)

    def reset(self, p0: np.ndarray, goal: np.ndarray) -> None:
        """Start at ``p0`` (m,), at rest, toward ``goal`` (m,)."""
        self.p = np.array(p0, dtype=float)
        self.v = np.zeros(self.m)
        self.goal = np.array(goal, dtype=float)

    def step(self, dt: float) -> np.ndarray:
        """Advance by ``dt`` [s]; the limited target (m,) (the object's own array)."""
        if dt <= 0.0:
            return self.p
        e = self.goal - self.p
        if self.angle_rows.any():
            e[self.angle_rows] = wrap(e[self.angle_rows])
        a, vm = self.a_max, self.v_max
        E, ad = np.abs(e) / dt, a * dt  # the distance left in steps' worth [m/s]
        n = np.floor((np.sqrt(1.0 + 8.0 * E / ad) - 1.0) / 2.0)
        n = np.where((n > 0) & (ad * n * (n + 1) / 2 >= E), n - 1, n)
        v_stop = np.sign(e) * (np.minimum(ad, (E - ad * n * (n + 1) / 2) / (n + 1)) + n * ad)
        v_new = np.clip(np.clip(v_stop, self.v - ad, self.v + ad), -vm, vm)
        land = (n == 0) & (v_new == v_stop)  # the last step: onto the goal exactly
        landed = self.p + e  # angles: continuous (unwrapped); positions: the goal exactly
        landed[~self.angle_rows] = self.goal[~self.angle_rows]
        self.p = np.where(land, landed, self.p + dt * v_new)
        self.v = v_new
        return self.p
