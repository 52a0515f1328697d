"""Online changes of a diagonal task impedance's stiffness ``K`` and damping ``D``, without a
torque jump and without injecting energy.

A change ``(K1, D1, ramp)`` started at the gains ``(K0, D0)`` moves every task coordinate
``i`` along its own progress ``s_i`` in [0, 1]::

    K_i = K0_i + s_i (K1_i - K0_i),   D_i = D0_i + s_i (D1_i - D0_i)

``s_i`` never decreases and grows by at most ``dt / ramp`` per step (``ramp = 0``: in one
step), so K and D are monotone, reach the new values and change by at most
``|K1 - K0| dt / ramp`` per step (no torque jump).

Energy rule (per coordinate, the energy tank of passivity-based variable impedance): raising
the stiffness by ``dK`` at the deflection ``e = x - x_d`` puts ``0.5 e^2 dK`` into the
spring. A coordinate's tank starts at ``budget`` [J] when the change starts, is credited with
the energy the damper dissipated over each interval, ``D_i min(xd_i(k-1)^2, xd_i(k)^2) dt``
(the smaller end of the interval: an underestimate unless the velocity changes sign within
it), and pays for every increase; an increase is slowed to what the tank holds (a decrease is
free and credits nothing). So, with no external force, the ideal impedance's stored energy
``H_i = 0.5 M_i xd_i^2 + 0.5 K_i e_i^2`` never exceeds its value when the change started
plus ``budget`` (it may rise within that, spending what the damper dissipated before).
Consequence: at rest with a deflection (a held external force, ``xd = 0``) an increase
proceeds only with the budget.
Equations: docs/equations.md §9.5.
"""

from __future__ import annotations

import numpy as np


class ImpedanceSchedule:
    """The stiffness/damping interpolator of one controller.

    K, D : (m,) the gains now [N/m, N s/m] (or N m/rad, N m s/rad); held by reference and
    updated in place, so a QP task sharing the arrays sees the change.
    changes : scheduled changes, each ``(t [s], K1 (m,) or None, D1 (m,) or None, ramp [s],
    budget [J])``, in increasing ``t``; None keeps that gain.
    """

    def __init__(self, K: np.ndarray, D: np.ndarray, changes=()):
        self.K, self.D = K, D
        self.m = K.shape[0]
        self._pending = sorted(changes, key=lambda c: c[0])
        self._initial = (K.copy(), D.copy())
        self._touched = bool(self._pending)
        self.reset()

    def reset(self) -> None:
        """Every scheduled change pending again; back to the initial gains if a change was
        scheduled or started (else the gains are left as they are)."""
        if self._touched:
            self.K[:], self.D[:] = self._initial
        self._touched = bool(self._pending)
        self._queue = list(self._pending)
        self._active = False
        self._K0 = self._K1 = self._D0 = self._D1 = None
        self.s = np.ones(self.m)
        self.tank = np.zeros(self.m)
        self.ramp = 0.0
        self._xd_prev = None

    @property
    def active(self) -> bool:
        """A change in progress."""
        return self._active

    def start(self, K=None, D=None, ramp: float = 0.5, budget: float = 0.0) -> None:
        """Start a change from the current gains to ``K``, ``D`` ((m,) or a scalar; None:
        keep) over ``ramp`` [s] (a change in progress is replaced, from where it is)."""
        self._touched = True
        self._K0, self._D0 = self.K.copy(), self.D.copy()
        self._K1 = self._K0.copy() if K is None else np.broadcast_to(
            np.asarray(K, dtype=float), (self.m,)).copy()
        self._D1 = self._D0.copy() if D is None else np.broadcast_to(
            np.asarray(D, dtype=float), (self.m,)).copy()
        self.ramp = float(ramp)
        self.s = np.zeros(self.m)
        self.tank = np.full(self.m, float(budget))
        self._xd_prev = None
        self._active = True

    def step(self, t: float, dt: float, e: np.ndarray, xd: np.ndarray) -> None:
        """Advance to the step at time ``t`` [s], ``dt`` [s] after the previous one, at the
        deflection ``e = x - x_d`` (m,) and the task velocity ``xd`` (m,)."""
        while self._queue and t >= self._queue[0][0]:
            _, K1, D1, ramp, budget = self._queue.pop(0)
            self.start(K1, D1, ramp, budget)
        if not self._active:
            return
        # the damper's dissipation over the interval since the previous step
        if self._xd_prev is not None:
            self.tank += self.D * np.minimum(self._xd_prev ** 2, xd * xd) * dt
        self._xd_prev = np.array(xd, dtype=float)
        rate = np.inf if self.ramp <= 0.0 else dt / self.ramp
        ds = np.minimum(1.0 - self.s, rate)
        dK = self._K1 - self._K0
        cost = 0.5 * e * e * np.maximum(dK, 0.0)  # energy per unit of progress [J]
        pay = cost > 0.0
        ds[pay] = np.minimum(ds[pay], np.maximum(self.tank[pay], 0.0) / cost[pay])
        self.tank -= cost * ds
        self.s = np.minimum(self.s + ds, 1.0)
        self.K[:] = self._K0 + self.s * dK
        self.D[:] = self._D0 + self.s * (self._D1 - self._D0)
        if np.all(self.s >= 1.0):
            self.K[:], self.D[:] = self._K1, self._D1
            self._active = False
