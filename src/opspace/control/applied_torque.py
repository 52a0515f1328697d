"""The torque a controller believes reached the joints over the last period:
:class:`AppliedTorque`.

A controller knows its own commands; the joints get them through the torque channel. This
is the channel as the controller models it: the delay line of ``delay`` periods and, if it
has one, its torque-filter model (:class:`~opspace.control.filter_estimate.FilterEstimate`:
the mean of the filter's output over the period, by the trapezoidal rule). It starts, as
the plant's channel does, full of the torque that holds the start pose. The momentum
observer of :class:`~opspace.control.observed_wrench.ObservedWrench` and of
:class:`~opspace.control.collision_reflex.CollisionReflex` is fed from it.
Equations: docs/equations.md §13.2.
"""

from __future__ import annotations

import numpy as np

from .filter_estimate import FilterEstimate


class AppliedTorque:
    """``n`` joints, period ``Ts`` [s]; ``delay`` [periods] the delay the controller knows;
    ``filter_model``: ``(num, den)`` of its torque-filter model, or None. :attr:`last` [N m]
    (n,) is the torque over the period that starts now, as known."""

    def __init__(self, n: int, Ts: float, delay: int = 0, filter_model=None):
        self.delay = int(delay)
        self.filter = None if filter_model is None else FilterEstimate(
            *filter_model, n, Ts, delay=self.delay)

    def reset(self, hold: np.ndarray) -> None:
        """The channel full of ``hold`` [N m] (n,)."""
        hold = np.asarray(hold, dtype=float)
        if self.filter is not None:
            self.filter.reset(hold)
        self._line = [hold.copy() for _ in range(self.delay)]  # commands on their way
        self.last = hold.copy()

    def push(self, tau: np.ndarray) -> None:
        """Record this step's command ``tau`` [N m] (n,): :attr:`last` becomes what is
        applied over the next period."""
        if self.filter is not None:
            x3_start = self.filter.x3_now
            self.filter.push(tau)
            self.last = 0.5 * (x3_start + self.filter.x3_now)
            return
        if self.delay:
            self._line.append(np.asarray(tau, dtype=float).copy())
            self.last = self._line.pop(0)
        else:
            self.last = np.asarray(tau, dtype=float).copy()
