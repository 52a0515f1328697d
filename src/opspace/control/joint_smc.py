"""Decentralized (joint-space) sliding-mode control, integral SMC and predictive SMC
(docs/equations.md §6, §7; thesis chapter 3).

Desired per-joint dynamics ``Bb e'' + Cb e' + Gb e = 0`` with ``e = q - q_ref`` (the
external-force term of (3.2) is dropped, as the thesis does from section 3.1 on).

    sigma = Bb e' + Cb e + Gb int(e) + c                                      (3.3)
    v_eq  = qdd_ref - Bb^-1 (Cb e' + Gb e)      -> QP: task v = v_eq, joint-limit bounds
    v     = v_eq* + v_smc(sigma),   tau = B_hat v + N_hat [+ tau_f_hat]

``c = 0`` for standard SMC; integral SMC chooses ``c`` so that ``sigma(0) = 0``. Where a joint
limit cuts the equivalent control, ``c`` absorbs the cut (anti-windup), so the SMC rejects the
disturbance around the constrained motion rather than pushing through the limit. With a known
delay of ``d`` steps, predictive SMC evaluates sigma, v_eq, the limits and the torque at the
state predicted ``d`` steps ahead by a chain of integrators ``(int q, q, qd)``.

Time: the integrals ``int q``, ``int q_ref`` and the anti-windup offset ``c`` integrate over
the measured intervals between the measurements' time stamps (forward Euler: the value of
step k over ``t(k+1) - t(k)``, added at step k + 1); the prediction horizon is ``d`` nominal
periods ``Ts``. See :mod:`opspace.control.base` for the step contract.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..core.measurement import Measurement
from ..core.model import RobotModel
from .base import Controller
from .constraints import JointLimitBounds
from .joint_limits import JointLimits
from .predictor import ChainPredictor
from .reference import JointReference
from .stack import TaskStack
from .switching import SwitchingFunction
from .tasks import JointAccelerationTask, StepState

if TYPE_CHECKING:
    from .filtered_channel import FilteredTorqueChannel


class JointSMC(Controller):
    """Parameters: Bb, Cb, Gb (n,) desired joint impedance [-, 1/s, 1/s^2 relative to Bb];
    reference; switching; ``ismc``; ``delay`` known to the controller and ``prediction``
    ("none", "euler", "zoh"); ``limits`` (JointLimits or None); QP ``solver`` name.

    The documented way to build one is :class:`opspace.control.config.JointSMCConfig`
    (validated keywords; it builds the reference, switching function and limits); this
    constructor takes the built parts."""

    name = "joint_smc"

    def __init__(self, model: RobotModel, Ts: float, Bb, Cb, Gb, reference: JointReference,
                 switching: SwitchingFunction, ismc: bool = True, delay: int = 0,
                 prediction: str = "none", limits: JointLimits | None = None,
                 solver: str = "daqp", friction_compensation: bool = False,
                 channel: FilteredTorqueChannel | None = None):
        super().__init__(model, Ts)
        #: torques through the controller's model of a filtered channel (section 5.3.1):
        #: the desired acceleration ``v`` is tracked by feedback linearisation; None: by
        #: inverse dynamics
        self.channel = channel
        n = self.n
        self.Bb, self.Cb, self.Gb = (np.broadcast_to(np.asarray(a, dtype=float), (n,)).copy()
                                     for a in (Bb, Cb, Gb))
        self.reference, self.switching, self.ismc = reference, switching, ismc
        self.d = delay if prediction != "none" else 0
        self.predictor = ChainPredictor(n, 2, self.d, Ts, integral=True,
                                        method="euler" if prediction == "none" else prediction)
        self.limits = limits
        # the QP: the desired joint acceleration as a task, the joint limits as bounds
        self.stack = TaskStack(n, [JointAccelerationTask(n)],
                               bounds=[JointLimitBounds(limits)] if limits is not None else [],
                               solver=solver, formulation="normal")
        self._share_events(self.stack)
        self.friction_compensation = friction_compensation
        self.reset_state()

    def signal_shapes(self):
        n = self.n
        return {"sigma": (n,), "v_eq": (n,), "v_smc": (n,), "q_pred": (n,), "q_d": (n,)}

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
        if self.channel is not None:
            self.channel.reset(meas.q, meas.qd)
        self.reset_state()

    def _sliding(self, meas: Measurement):
        """Predicted state, sliding variable and equivalent control at t + d Ts."""
        Ts, d = self.Ts, self.d
        z = np.stack([self.Iq, meas.q, meas.qd])
        Iq, q, qd = self.predictor.predict(z)
        Iref = self.Iref.copy()
        for j in range(d):
            Iref += Ts * self.reference(meas.t + j * Ts)[0]
        qr, qdr, qddr = self.reference(meas.t + d * Ts)
        self._qr_now = qr if d == 0 else self.reference(meas.t)[0]
        e, ed = q - qr, qd - qdr
        sigma = self.Bb * ed + self.Cb * e + self.Gb * (Iq - Iref)
        v_eq = qddr - (self.Cb * ed + self.Gb * e) / self.Bb
        return q, qd, qr, sigma, v_eq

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
            # anti-windup: where a limit cuts v_eq, move the surface with it, so that sigma'
            # measures the deviation from the *constrained* nominal motion and the SMC
            # rejects only the disturbance instead of pushing through the limit (c moves by
            # dt Bb (v_eq - v_qp) at the next step, dt the measured interval)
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

    def _step_state(self, meas: Measurement, q, qd, v_eq) -> StepState:
        """What the joint-limit QP sees (at the predicted state)."""
        return StepState(meas.t, q, qd, self.Ts, extra={"v_des": v_eq})

    def _torque(self, meas: Measurement, q, qd, v, dt: float) -> np.ndarray:
        """The torque that realises the acceleration ``v`` at the (predicted) state."""
        ch = self.channel
        if ch is None:
            tau = self.model.inverse_dynamics(q, qd, v)
            if self.friction_compensation:
                tau = tau + self.model.friction_torque(q, qd)
            return tau
        qdd, x3 = ch.state(q, qd, meas.q, meas.qd, dt)
        tau = ch.torque_for_jerk(q, qd, qdd, x3, ch.jerk_for_acceleration(q, qd, qdd, v, dt))
        ch.push(tau)
        return tau
