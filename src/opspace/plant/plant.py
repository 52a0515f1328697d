"""The plant: the true robot driven by a torque command (SPEC section 3).

    B(q) qdd + C(q, qd) qd + g(q) + tau_f(q, qd) = tau_m + J(q)^T h

``tau_m`` is the command, held over the control period, delayed by ``d`` steps, filtered
(optional) and saturated at the effort limits. Integration: ``substeps`` fixed steps per
control period of the second-order Rosenbrock-W method ROS2, whose linear solve takes the
friction's velocity slope implicitly; this keeps the scheme stable inside the friction's steep
linear band ``|qd| < qd_th``, where an explicit method would need micro-second steps.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .delay import DelayLine
from .measurement import Measurement, MeasurementOptions, Sensor
from .torque_filter import TorqueFilter

if TYPE_CHECKING:
    from ..model import RobotModel


class Wrench:
    """External wrench on the end-effector [N, N m] (6,), world-aligned at the frame.

    A constant ``value`` applied for ``t_on <= t < t_off``, or any function of time.
    """

    def __init__(self, value=None, t_on: float = 0.0, t_off: float = np.inf,
                 function: Callable[[float], np.ndarray] | None = None):
        self.value = np.zeros(6) if value is None else np.asarray(value, dtype=float)
        if self.value.shape != (6,):
            raise ValueError(f"wrench value: expected 6 components, got {self.value.shape}")
        self.t_on, self.t_off, self.function = t_on, t_off, function

    def __call__(self, t: float) -> np.ndarray:
        if self.function is not None:
            return np.asarray(self.function(t), dtype=float)
        return self.value if self.t_on <= t < self.t_off else np.zeros(6)


class Plant:
    """The simulated robot. Only the simulation loop talks to it.

    Parameters
    ----------
    model : the true RobotModel (its friction is the true friction).
    Ts : control period [s]; substeps : integrator steps per period.
    delay : torque-channel delay [control steps].
    torque_filter : per-joint filter between delay and saturation, or None.
    saturate : clip the motor torque at the model's effort limits.
    wrench : external wrench on the end-effector.
    q0, qd0 : initial state [rad], [rad/s].
    hold_initial : start the torque channel holding q0 against gravity (the robot's own
        controller held the arm before the run); False: it starts at zero torque.
    """

    GAMMA = 1.0 + 1.0 / np.sqrt(2.0)  # ROS2's gamma

    def __init__(self, model: RobotModel, Ts: float, substeps: int = 4, delay: int = 0,
                 torque_filter: TorqueFilter | None = None, saturate: bool = True,
                 wrench: Wrench | None = None, sensor: MeasurementOptions | None = None,
                 q0=None, qd0=None, friction: bool = True, hold_initial: bool = True):
        if Ts <= 0 or substeps < 1:
            raise ValueError(f"Ts = {Ts}, substeps = {substeps}: need Ts > 0, substeps >= 1")
        self.model, self.Ts, self.substeps = model, Ts, substeps
        self.h = Ts / substeps
        n = model.n
        self.n = n
        self.delay = DelayLine(n, delay)
        self.filter = torque_filter
        self.saturate = saturate
        self.effort_max = model.effort_max
        self.wrench = wrench if wrench is not None else Wrench()
        self.friction = model.friction if friction else None
        self.sensor = Sensor(sensor or MeasurementOptions(), Ts, n)
        self.hold_initial = hold_initial
        self.q0 = np.zeros(n) if q0 is None else np.array(q0, dtype=float)
        self.qd0 = np.zeros(n) if qd0 is None else np.array(qd0, dtype=float)
        self._m, self._d, self._f = model.model, model.data, model.frame_id
        self.reset()

    def reset(self) -> None:
        self.t, self.k = 0.0, 0
        self.q, self.qd = self.q0.copy(), self.qd0.copy()
        # before the run the robot's own controller held the arm: the torque channel (delay
        # line and filter) starts full of the torque that holds q0 against gravity, so the
        # first d steps do not drop the arm
        hold = self.model.gravity(self.q0) if self.hold_initial else None
        if hold is not None and self.filter is not None:
            hold = hold / self.filter.dc_gain  # the command whose filtered torque holds
        self.delay.reset(hold)
        if self.filter is not None:
            self.filter.reset(hold)
        self.sensor.reset()
        self.tau_m = np.zeros(self.n)  # mean motor torque over the last period
        self.saturated = np.zeros(self.n, dtype=bool)

    def wrench_now(self) -> np.ndarray:
        return self.wrench(self.t)

    def measure(self) -> Measurement:
        return self.sensor.read(self.t, self.q, self.qd, self.wrench(self.t))

    def _motor_torque(self, u: np.ndarray) -> np.ndarray:
        tau = self.filter.output(u) if self.filter is not None else u
        if self.saturate:
            sat = np.abs(tau) > self.effort_max
            self.saturated |= sat
            tau = np.clip(tau, -self.effort_max, self.effort_max)
        return tau

    def _generalised_force(self, q, qd, tau_m, t) -> np.ndarray:
        """Everything but inertia on the right-hand side: ``tau_m + J^T h - tau_f``."""
        w = self.wrench(t)
        tau = tau_m
        if np.any(w):
            J = pin.computeFrameJacobian(self._m, self._d, q, self._f, pin.LOCAL_WORLD_ALIGNED)
            tau = tau + J.T @ w
        if self.friction is not None:
            tau = tau - self.friction.torque(q, qd)
        return tau

    def advance(self, tau_cmd: np.ndarray) -> None:
        """Apply this period's command and integrate the plant over one period ``Ts``.

        Each sub-step is one step of the 2-stage Rosenbrock-W method ROS2 (Verwer et al.,
        1999; second order for any approximate Jacobian, L-stable for the exact one) on
        ``y = (q, qd)``, with the approximate Jacobian holding only the friction's velocity
        slope ``-B^-1 max(dtau_f/dqd, 0)``, the stiff part (inside the band ``|qd| < qd_th``).
        The Stribeck region's negative slope is left explicit: it is a physical
        instability (stick-slip), which no integrator should damp away.
        """
        u = self.delay.push(np.asarray(tau_cmd, dtype=float))
        m, d, h = self._m, self._d, self.h
        g = self.GAMMA * h
        q, qd = self.q, self.qd
        tau_sum = np.zeros(self.n)
        self.saturated[:] = False
        tau_a = self._motor_torque(u)
        for _ in range(self.substeps):
            if self.filter is not None:
                self.filter.advance(u, h)
                tau_b = self._motor_torque(u)
            else:
                tau_b = tau_a
            tau_sum += 0.5 * (tau_a + tau_b)
            B = self.model.mass_matrix(q)
            W = B.copy()
            if self.friction is not None:
                slope = np.maximum(self.friction.dtorque_dqd(q, qd), 0.0)
                W[np.diag_indices(self.n)] += g * slope
            # stage 1: W k1 = F(y_n)
            rhs1 = self._generalised_force(q, qd, tau_a, self.t) - pin.nonLinearEffects(m, d, q,
                                                                                         qd)
            k1_qd = np.linalg.solve(W, rhs1)
            k1_q = qd + g * k1_qd
            # stage 2: W k2 = F(y_n + h k1) - 2 k1
            q2, qd2 = q + h * k1_q, qd + h * k1_qd
            qdd2 = pin.aba(m, d, q2, qd2, self._generalised_force(q2, qd2, tau_b, self.t + h))
            k2_qd = np.linalg.solve(W, B @ (qdd2 - 2.0 * k1_qd))
            k2_q = (qd2 - 2.0 * k1_q) + g * k2_qd
            q = q + h * (1.5 * k1_q + 0.5 * k2_q)
            qd = qd + h * (1.5 * k1_qd + 0.5 * k2_qd)
            tau_a = tau_b
            self.t += h
        self.q, self.qd = q, qd
        self.k += 1
        self.t = self.k * self.Ts  # no drift from summing sub-steps
        self.tau_m = tau_sum / self.substeps
