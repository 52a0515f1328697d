"""A readable reference of the joint-space SMC's step (opspace.control.joint_smc) and of its
3rd-order form (opspace.control.joint_smc3), in Python: the kernel's formulas written out as
the thesis gives them (docs/equations.md §6, §7, §12.1), with the joint-limit QP solved by
the task stack and the torque by the model's inverse dynamics or the filtered channel's
methods. tests/test_joint_smc_kernel.py steps them and the compiled kernel on the same
measurements."""

from __future__ import annotations

import numpy as np

from opspace.control.joint_smc import JointSMCParts
from opspace.control.tasks import StepState
from opspace.core.measurement import Measurement


def reference_jerk(ref, t: float):
    """JointReference's jerk at ``t`` in Python (n,)."""
    dq = ref.q_final - ref.q_start
    s = t / ref.duration
    if ref.kind == "step" or not 0 < s < 1:
        return np.zeros_like(dq)
    return (60 - 360 * s + 360 * s**2) / ref.duration**3 * dq


def reference_at(ref, t: float):
    """JointReference's values at ``t`` in Python: (q_d, qd_d, qdd_d) (n,) each."""
    dq = ref.q_final - ref.q_start
    if ref.kind == "step":
        z = np.zeros_like(dq)
        return ref.q_final.copy(), z, z.copy()
    T = ref.duration
    s = min(max(t / T, 0.0), 1.0)
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    pd = (30 * s**2 - 60 * s**3 + 30 * s**4) / T if 0 < s < 1 else 0.0
    pdd = (60 * s - 180 * s**2 + 120 * s**3) / T**2 if 0 < s < 1 else 0.0
    return ref.q_start + p * dq, pd * dq, pdd * dq


class ReferenceJointSMC(JointSMCParts):
    """:class:`~opspace.control.joint_smc.JointSMC`'s step in Python (same parameters)."""

    name = "joint_smc_reference"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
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
            Iref += Ts * reference_at(self.reference, meas.t + j * Ts)[0]
        qr, qdr, qddr = reference_at(self.reference, meas.t + d * Ts)
        self._qr_now = qr if d == 0 else reference_at(self.reference, meas.t)[0]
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


class ReferenceJointSMC3(JointSMCParts):
    """:class:`~opspace.control.joint_smc3.JointSMC3`'s step in Python (same parameters:
    made from one by assigning ``__class__``, then :meth:`reset_state`)."""

    name = "joint_smc3_reference"

    def signal_shapes(self):
        n = self.n
        return {"sigma": (n,), "v_eq": (n,), "v_smc": (n,), "q_pred": (n,), "q_d": (n,),
                "qdd_pred": (n,)}

    reset_state = ReferenceJointSMC.reset_state
    _reset = ReferenceJointSMC._reset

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
            v_qp = self.stack.solve(StepState(meas.t, q, qd, self.Ts, order=3,
                                              qdd=self._qdd_pred, extra={"v_des": v_eq}))
            self._cut_prev = v_eq - v_qp  # the anti-windup, as at order 2
            v_eq = v_qp
        v_smc = self.switching(sigma, dt)
        v = v_eq + v_smc
        ch = self.channel
        tau = ch.torque_for_jerk(q, qd, self._qdd_pred, self._x3, v)
        ch.push(tau)
        self.predictor.push(v)
        self._q_prev = meas.q.copy()
        self._qr_prev = self._qr_now
        s = self.signals
        s["sigma"], s["v_eq"], s["v_smc"], s["q_pred"], s["q_d"] = sigma, v_eq, v_smc, q, qr
        s["qdd_pred"] = self._qdd_pred
        return tau

    def _sliding(self, meas: Measurement):
        """Predicted chain (int q, q, qd, qdd), sigma (5.9) and v_eq (5.10) at t + d Ts."""
        Ts, d, ch = self.Ts, self.d, self.channel
        qdd_now = ch.fl.acceleration(meas.q, meas.qd, ch.estimate.x3_now) \
            if ch.acceleration_source == "model" else \
            ch.measured_acceleration(meas.qd, self.dt)
        z = np.stack([self.Iq, meas.q, meas.qd, qdd_now])
        Iq, q, qd, qdd = self.predictor.predict(z)
        self._qdd_pred, self._x3 = qdd, ch.estimate.predict()
        Iref = self.Iref.copy()
        for j in range(d):
            Iref += Ts * reference_at(self.reference, meas.t + j * Ts)[0]
        t = meas.t + d * Ts
        qr, qdr, qddr = reference_at(self.reference, t)
        self._qr_now = qr if d == 0 else reference_at(self.reference, meas.t)[0]
        e, ed, edd = q - qr, qd - qdr, qdd - qddr
        sigma = self.P * edd + self.Q * ed + self.R * e + self.T * (Iq - Iref)
        v_eq = reference_jerk(self.reference, t) - (self.Q * edd + self.R * ed + self.T * e) \
            / self.P
        return q, qd, qr, sigma, v_eq
