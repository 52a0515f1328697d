"""Inverse dynamics + joint impedance, the baseline (docs/equations.md §4, thesis eqs. 2.7, 2.8).

    tau = B_hat(q) v + N_hat(q, qd) [+ tau_f_hat(q, qd)]
    v   = qdd_d + Kv (qd_d - qd) + Kp (q_d - q)

Gravity compensation is the special case ``Kp = Kv = 0`` with a resting reference.
"""

from __future__ import annotations

import numpy as np

from ..core.measurement import Measurement
from ..core.model import RobotModel
from .base import Controller
from .reference import JointReference


class InverseDynamicsController(Controller):
    """Parameters: kp [1/s^2] (n,), kv [1/s] (n,), reference, friction_compensation.

    The documented way to build one is :class:`opspace.control.config.InverseDynamicsConfig`
    (validated keywords, the reference from ``q_final`` / ``x_final``); this constructor
    takes the built parts. It has no state integrated over time."""

    name = "inverse_dynamics"

    def __init__(self, model: RobotModel, Ts: float, kp, kv, reference: JointReference,
                 friction_compensation: bool = False):
        super().__init__(model, Ts)
        self.kp = np.broadcast_to(np.asarray(kp, dtype=float), (self.n,)).copy()
        self.kv = np.broadcast_to(np.asarray(kv, dtype=float), (self.n,)).copy()
        self.reference = reference
        self.friction_compensation = friction_compensation

    @classmethod
    def gravity_compensation(cls, model: RobotModel, Ts: float) -> InverseDynamicsController:
        """``tau = N_hat(q, qd)``: holds the arm where it is (no stiffness)."""
        return cls(model, Ts, 0.0, 0.0, JointReference(np.zeros(model.n)))

    def signal_shapes(self):
        return {"q_d": (self.n,), "v": (self.n,)}

    def _reset(self, meas: Measurement) -> None:
        self.reference.reset(meas.q)

    def _step(self, meas: Measurement, dt: float) -> np.ndarray:
        q_d, qd_d, qdd_d = self.reference(meas.t)
        v = qdd_d + self.kv * (qd_d - meas.qd) + self.kp * (q_d - meas.q)
        tau = self.model.inverse_dynamics(meas.q, meas.qd, v)
        if self.friction_compensation:
            tau = tau + self.model.friction_torque(meas.q, meas.qd)
        self.signals["q_d"], self.signals["v"] = q_d, v
        return tau
