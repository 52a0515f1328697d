"""Decentralized (joint-space) sliding-mode control of 3rd order through a filtered torque
channel (docs/equations.md §12.1; thesis 5.7-5.10, fig. 5.5).

With feedback linearisation of robot + first-order filter (:mod:`.filtered_channel`) the
plant is ``qddd = v`` per joint. The desired joint dynamics (5.7, the external-force term
dropped as in section 3.1 on) ``P e''' + Q e'' + R e' + T e = 0``, ``e = q - q_ref``, give

    sigma = P e'' + Q e' + R e + T int(e) + c                                 (5.9)
    v_eq  = qddd_ref - P^-1 (Q e'' + R e' + T e)                             (5.10)
    v     = v_eq* + v_smc(sigma),   tau = FL(q, qd, qdd, x3, v)               (5.14)

``c``: integral SMC (``sigma(0) = 0``) and the joint-limit anti-windup, as in
:class:`~opspace.control.joint_smc.JointSMC`. With a known delay of ``d`` steps the state
``(int q, q, qd, qdd)`` is predicted ``d`` steps ahead by the chain of three integrators
(5.27, 5.28); ``qdd`` now is the model's acceleration under the filtered torque the channel
model gives (or the difference of the measured velocity). Joint limits: jerk bounds (5.36).
"""

from __future__ import annotations

import numpy as np

from ..core.measurement import Measurement
from ..core.model import RobotModel
from .filtered_channel import FilteredTorqueChannel
from .joint_limits import JointLimits
from .joint_smc import JointSMCParts
from .predictor import ChainPredictor
from .reference import JointReference
from .switching import SwitchingFunction
from .tasks import StepState


class JointSMC3(JointSMCParts):
    """Parameters: P, Q, R, T (n,) desired 3rd-order joint dynamics [-, 1/s, 1/s^2, 1/s^3
    relative to P]; ``channel`` (required): the filtered channel the torque goes through;
    the rest as :class:`~opspace.control.joint_smc.JointSMC`. Its step runs in Python."""

    name = "joint_smc3"

    def __init__(self, model: RobotModel, Ts: float, P, Q, R, T, reference: JointReference,
                 switching: SwitchingFunction, channel: FilteredTorqueChannel,
                 ismc: bool = True, delay: int = 0, prediction: str = "none",
                 limits: JointLimits | None = None, solver: str = "daqp"):
        n = model.n
        P, Q, R, T = (np.broadcast_to(np.asarray(a, dtype=float), (n,)).copy()
                      for a in (P, Q, R, T))
        # the base's Bb / Cb / Gb play the roles of P (sigma's leading coefficient, used by
        # the anti-windup), Q and R; T is the integral's
        super().__init__(model, Ts, P, Q, R, reference, switching, ismc=ismc, delay=delay,
                         prediction=prediction, limits=limits, solver=solver,
                         channel=channel)
        self.P, self.Q, self.R, self.T = P, Q, R, T
        self.predictor = ChainPredictor(n, 3, self.d, Ts, integral=True,
                                        method="euler" if prediction == "none" else prediction)
        self._qdd_pred = np.zeros(n)
        self._x3 = np.zeros(n)
        self.reset_state()

    def signal_shapes(self):
        return {**super().signal_shapes(), "qdd_pred": (self.n,)}

    def reset_state(self) -> None:
        self.Iq = np.zeros(self.n)    # int q   [rad s], forward Euler as the predictor
        self.Iref = np.zeros(self.n)  # int q_ref
        self.c = np.zeros(self.n)
        self._first = True
        # this step's integrands, integrated over the interval to the next stamp (at the
        # next step, when that interval is measured)
        self._q_prev = self._qr_prev = self._cut_prev = None

    def _reset(self, meas: Measurement) -> None:
        self.reference.reset(meas.q)
        self.switching.reset()
        self.predictor.reset()
        self.stack.reset(meas.q, None)
        self.channel.reset(meas.q, meas.qd)
        self.reset_state()

    def _step(self, meas: Measurement, dt: float) -> np.ndarray:
        if not self._first:  # the integrals over the measured interval since the last step
            self.Iq += dt * self._q_prev
            self.Iref += dt * self._qr_prev
            if self._cut_prev is not None:
                self.c += dt * self.Bb * self._cut_prev
        q, qd, qr, sigma, v_eq = self._sliding(meas)
        if self._first:
            self._first = False
            if self.ismc:
                self.c = -sigma  # integral SMC: sigma(0) = 0
        sigma = sigma + self.c
        if self.limits is not None:
            v_qp = self.stack.solve(self._step_state(meas, q, qd, v_eq))
            # anti-windup: where a limit cuts v_eq, move the surface with it (c moves by
            # dt P (v_eq - v_qp) at the next step, dt the measured interval)
            self._cut_prev = v_eq - v_qp
            v_eq = v_qp
        v_smc = self.switching(sigma, dt)
        v = v_eq + v_smc
        tau = self._torque(meas, q, qd, v, dt)
        self.predictor.push(v)
        self._q_prev = meas.q.copy()
        self._qr_prev = self._qr_now
        s = self.signals
        s["sigma"], s["v_eq"], s["v_smc"], s["q_pred"], s["q_d"] = sigma, v_eq, v_smc, q, qr
        return tau

    def _sliding(self, meas: Measurement):
        Ts, d, ch = self.Ts, self.d, self.channel
        qdd_now = ch.fl.acceleration(meas.q, meas.qd, ch.estimate.x3_now) \
            if ch.acceleration_source == "model" else \
            ch.measured_acceleration(meas.qd, self.dt)
        z = np.stack([self.Iq, meas.q, meas.qd, qdd_now])
        Iq, q, qd, qdd = self.predictor.predict(z)
        self._qdd_pred, self._x3 = qdd, ch.estimate.predict()
        Iref = self.Iref.copy()
        for j in range(d):
            Iref += Ts * self.reference(meas.t + j * Ts)[0]
        t = meas.t + d * Ts
        qr, qdr, qddr = self.reference(t)
        self._qr_now = qr if d == 0 else self.reference(meas.t)[0]
        e, ed, edd = q - qr, qd - qdr, qdd - qddr
        sigma = self.P * edd + self.Q * ed + self.R * e + self.T * (Iq - Iref)
        v_eq = self.reference.jerk(t) - (self.Q * edd + self.R * ed + self.T * e) / self.P
        return q, qd, qr, sigma, v_eq

    def _step_state(self, meas: Measurement, q, qd, v_eq) -> StepState:
        return StepState(meas.t, q, qd, self.Ts, order=3, qdd=self._qdd_pred,
                         extra={"v_des": v_eq})

    def _torque(self, meas: Measurement, q, qd, v, dt: float) -> np.ndarray:
        ch = self.channel
        tau = ch.torque_for_jerk(q, qd, self._qdd_pred, self._x3, v)
        ch.push(tau)
        self.signals["qdd_pred"] = self._qdd_pred
        return tau
