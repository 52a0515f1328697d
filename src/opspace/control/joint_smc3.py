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

The step is the joint-space SMC's kernel at order 3 (src/native/joint_smc_core.hpp), the
torque by the channel's kernel; tests/joint_smc_reference.py writes it out in Python.
"""

from __future__ import annotations

import numpy as np

from ..core import native
from ..core.model import RobotModel
from .filtered_channel import FilteredTorqueChannel
from .joint_limits import JointLimits
from .joint_smc import JointSMC
from .predictor import ChainPredictor
from .reference import JointReference
from .switching import SwitchingFunction


class JointSMC3(JointSMC):
    """Parameters: P, Q, R, T (n,) desired 3rd-order joint dynamics [-, 1/s, 1/s^2, 1/s^3
    relative to P]; ``channel`` (required): the filtered channel the torque goes through;
    the rest as :class:`~opspace.control.joint_smc.JointSMC`. Its step is the compiled
    kernel at order 3 (a switching function of the user's, or the channel's numerical rate
    terms, called from Python between its halves)."""

    name = "joint_smc3"

    def __init__(self, model: RobotModel, Ts: float, P, Q, R, T, reference: JointReference,
                 switching: SwitchingFunction, channel: FilteredTorqueChannel,
                 ismc: bool = True, delay: int = 0, prediction: str = "none",
                 limits: JointLimits | None = None, solver: str = "daqp"):
        n = model.n
        if channel.n != n:
            raise ValueError(f"channel: for {channel.n} joints, the model has {n}")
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

    def signal_shapes(self):
        return {**super().signal_shapes(), "qdd_pred": (self.n,)}

    #: the signals the kernel writes, in the rows of :attr:`_out`
    KERNEL_SIGNALS = (*JointSMC.KERNEL_SIGNALS, "qdd_pred")
    _STATE_FIELDS = (*JointSMC._STATE_FIELDS, "qdd_pred", "x3")

    def _build_kernel(self):
        k = super()._build_kernel()
        p = k.params
        p.order, p.inverse_dynamics = 3, False
        p.Bb, p.Cb, p.Gb, p.T3 = self.P, self.Q, self.R, self.T  # (the roles of Bb, Cb, Gb)
        if self.limits is not None:
            p.qddd_max = np.broadcast_to(np.asarray(self.limits.qddd_max, dtype=float),
                                         (self.n,)).copy()
        p.channel_torque = self.channel.fl.method == "analytic"
        return k

    def _step(self, meas, dt: float) -> np.ndarray:
        k, s, out, ch = self._kernel, self._state, self._out, self.channel
        x, line, u_last, qd_prev = ch.kernel_arrays()
        if not self._python_switching and k.params.channel_torque:  # the whole step compiled
            tau = np.empty(self.n)
            clipped = k.step3_into(s, ch.core, x, line, u_last, qd_prev, ch.first, meas.t,
                                   meas.q, meas.qd, dt, out, tau)
            ch.pushed()
            if self.limits is not None:
                self.stack.answer_clip(meas.t, np.array(s.v_eq_free) if clipped else None,
                                       out[1])
            return tau
        k.surface3(s, ch.core, x, line, u_last, qd_prev, ch.first, meas.t, meas.q, meas.qd, dt)
        k.finish3(s, ch.core, x, line, u_last, qd_prev, meas.q,
                  np.asarray(self.switching(np.array(s.sigma), dt), dtype=float))
        if k.params.channel_torque:
            tau = np.array(s.tau)
            ch.pushed()
        else:  # the numerical rate terms: the channel's law from Python
            tau = ch.torque_for_jerk(np.array(s.q_pred), np.array(s.qd_pred),
                                     np.array(s.qdd_pred), np.array(s.x3), np.array(s.v))
            ch.push(tau)
        v_eq = np.array(s.v_eq)
        if self.limits is not None:
            self.stack.answer_clip(meas.t, np.array(s.v_eq_free), v_eq)
        out[:] = s.sigma, v_eq, s.v_smc, s.q_pred, s.q_d, s.qdd_pred
        return tau

    # -- the compiled period (opspace.sim.fused) ----------------------------------------------
    def compiled_reason(self) -> str | None:
        if type(self) is not JointSMC3:
            return f"{type(self).__name__} has no compiled period of its own"
        if self._python_switching:
            return (f"the switching function {type(self.switching).__name__} is the user's "
                    "(called from Python between the kernel's halves)")
        if self.channel.fl.method != "analytic":
            return "the channel's numerical rate terms are computed in Python"
        return None

    def _fused_begin(self, Ts: float, signals: dict):
        """A run of compiled periods (``opspace.sim.fused``): ``(run, commit)``, or None where
        a part of this controller's step is not in the compiled loop."""
        if self._state is None or self.compiled_reason() is not None or self.Ts != Ts:
            return None
        k, st, s, ch = self._kernel, self._state, signals, self.channel
        shape = s["v_eq"].shape
        if getattr(self, "_free_log", None) is None or self._free_log.shape != shape:
            self._free_log = np.zeros(shape)  # v_eq before a joint limit's cut, per period
        free = self._free_log
        x, line, u_last, qd_prev = ch.kernel_arrays()
        first = np.array([int(ch.first)], dtype=np.int32)

        def run(pcore, twin, R_ref, k0, k1, plant_k, Ts_, dt_snap, t_last, dt, has_h, pstate,
                delay_i, h, substeps, logs, codes, na):
            q, qd, xp, dbuf, delay_d, saturated, tau_m = pstate
            return native._native.run_joint_smc3_periods(
                k, st, ch.core, x, line, u_last, qd_prev, first, pcore, twin, R_ref, k0, k1,
                plant_k, Ts_, dt_snap, t_last, dt, q, qd, xp, dbuf, delay_d, delay_i,
                saturated, tau_m, h, substeps, *logs, s["sigma"], s["v_eq"], s["v_smc"],
                s["q_pred"], s["q_d"], s["qdd_pred"], codes, free)

        def commit(periods, ts, codes, na, t_last, dt, last):
            self._t_last, self._stepped, self.dt = float(t_last), True, float(dt)
            if not first[0]:
                ch.pushed()
            if self.limits is not None:
                self.stack.answer_clips(ts, codes, free[periods], s["v_eq"][periods])
            for name, v in last.items():
                self.signals[name][...] = v

        return run, commit
