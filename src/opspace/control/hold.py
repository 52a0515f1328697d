"""Holding the arm still: :func:`hold_command` (the torque that carries the arm's weight at a
pose in a controller's model, through its filter model if it has one) and :class:`HoldLaw`
(that command plus a critically damped joint PD about the pose). The experiment's safe hold,
the runtime's and a controller's collision reaction use them.
Equations: docs/equations.md §15.4.
"""

from __future__ import annotations

import numpy as np

from ..core.joint_gains import default_gains
from .base import Controller


def hold_command(controller: Controller, q: np.ndarray) -> np.ndarray:
    """The command [N m] (n,) that holds the arm's weight at ``q`` [rad] in
    ``controller``'s model, through its filter model if it has one (its ``channel``)."""
    ch = getattr(controller, "channel", None)
    z = np.zeros(controller.n)
    if ch is not None:
        return ch.hold_command(q, z)
    return controller.model.inverse_dynamics(q, z, z)


class HoldLaw:
    """The runtime's safe hold at ``q_hold``: the controller's hold command (its gravity
    model through its filter model) plus a critically damped joint PD at ``omega``."""

    def __init__(self, controller: Controller, omega: float, Ts: float):
        self.c, self.omega, self.Ts = controller, omega, Ts
        self.q_hold: np.ndarray | None = None

    def set(self, q: np.ndarray) -> None:
        m = self.c.model
        self.q_hold = np.clip(np.asarray(q, dtype=float), m.q_min, m.q_max)
        kp, kd, _ = default_gains(m, self.q_hold, omega=self.omega, integral_ratio=0.0,
                                  Ts=self.Ts)
        self.kp, self.kd = kp, kd
        self.base = hold_command(self.c, self.q_hold)

    def torque(self, q, qd) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            return self.base.copy()
        return self.base + self.kp * (self.q_hold - q) - self.kd * qd
