"""Torques through a filtered, delayed torque channel (thesis 5.3, figs. 5.2, 5.6).

A filter-aware controller computes a desired joint *jerk* ``v`` (3rd-order controllers) or a
desired joint *acceleration* ``a`` (the chapter-4 controllers, section 5.3.1), and this
object turns it into the torque command that realises it through the controller's model
of the channel:

- :class:`~opspace.control.filter_estimate.FilterEstimate` gives the filtered torque
  ``x3`` at the time the command arrives (``d`` steps ahead);
- ``qdd`` at that time (``acceleration``): ``"difference"`` (default), the backward
  difference of the measured velocity (the thesis's numerical differentiation) plus the
  change the model predicts over the delay; or ``"model"``, the model's
  ``B^-1 (x3 + J^T h - N_hat - tau_f_hat)``, which carries the model error: with
  ``N_hat = 0.9 N`` it is off by ``0.1 B^-1 g`` (about 1.5 rad/s^2 on the 2-DOF arm),
  which the 3rd-order SMC must then reject in its jerk channel (on fig5_5_smc3: 0.53 rad
  rms tracking error with "model" against 1.7e-3 with "difference");
- the simplified feedback linearisation (5.14) gives ``tau`` with ``qddd = v``
  (:class:`~opspace.control.feedback_linearization.FeedbackLinearization`);
- for a desired acceleration, the linear outer loop (5.15) on the triple integrator makes
  ``qdd`` follow it (``reference``):

  * ``"acceleration"`` (default): ``v = k2 (a - qdd)``, i.e. ``qdd`` follows ``a`` with the
    first-order lag ``k2 / (s + k2)`` (80 rad/s with table 6.1's gains); ``k0, k1`` are not
    used, since the chapter-4 controller already closes the position and velocity loops.
    No feed-forward of ``a'``: the switching part of ``a`` changes every step, and its
    difference quotient would pass the chattering to the torque amplified by the filter's
    inverse ``(s + beta) / alpha`` (measured on fig5_4_fl_smc: torque total variation
    1.4e4 N m/s on joint 1 with it, 244 without, at the same tracking error);
  * ``"integrated"``: the reference state ``(q_r, qd_r, a)`` integrates ``a`` (forward
    Euler, from the measured state at the start) and
    ``v = a' + k0 (q_r - q) + k1 (qd_r - qd) + k2 (a - qdd)`` (5.15) with all three gains.

The external torque ``J^T h`` (when the controller knows the wrench) is taken as constant
over a step: it enters ``qdd`` but not the rate terms.
Equations: docs/equations.md §11.6.
"""

from __future__ import annotations

import numpy as np

from ..core import declared, native
from ..core.declared import Structure
from ..core.model import RobotModel
from .feedback_linearization import FeedbackLinearization
from .filter_estimate import FilterEstimate
from .outer_loop import K_CARE_THESIS, LinearOuterLoop

ACCELERATION_SOURCES = ("model", "difference")
FL_REFERENCES = ("acceleration", "integrated")


class FilteredTorqueChannel:
    """model : the controller's belief; Ts [s]; filter_model : (num, den) of the controller's
    filter model, first order ``alpha / (s + beta)``; delay : the controller's delay estimate
    [steps]; method : "analytic" or "numerical" rate terms; acceleration : one of
    ACCELERATION_SOURCES; friction : the model's friction in the law (in the hold torque
    of :meth:`reset` and, with ``acceleration="model"``, in the acceleration);
    friction_rate : also its rate ``d tau_f_hat / dt`` in the linearisation (5.13). Off by
    default: the friction model's band ``|qd| < qd_th`` is steep (tens of N m s/rad), so the
    term multiplies the measured acceleration by that slope each time a joint slows through
    zero; measured, it makes the default scenario on an F2 plant diverge and raises the torque
    variation of ``fig5_15_smpc3_friction`` 25-fold. Left out, the friction's rate is a
    disturbance the outer loop, closed on the measured acceleration, rejects; gains : (k0, k1, k2)
    of the outer loop [1/s^3, 1/s^2, 1/s]; reference : one of FL_REFERENCES; discrete : the
    held command realises the mean rate over the period (see :meth:`torque_for_jerk`)."""

    #: what the compiled step copies, declared (:mod:`opspace.core.declared`): replace the
    #: parts (a new estimate, linearisation or loop), do not change them in place
    (model, Ts, estimate, alpha, beta, discrete, acceleration_source, reference, friction, fl,
     loop) = (Structure() for _ in range(11))

    def __init__(self, model: RobotModel, Ts: float, filter_model, delay: int = 0,
                 method: str = "analytic", acceleration: str = "difference",
                 friction: bool = False, gains=K_CARE_THESIS,
                 reference: str = "acceleration", discrete: bool = True,
                 friction_rate: bool = False):
        n = model.n
        self.model, self.Ts, self.n = model, float(Ts), n
        self.estimate = FilterEstimate(*filter_model, n, Ts, delay=delay)
        fo = self.estimate.first_order
        if fo is None:
            num, den = filter_model
            raise ValueError(f"filter model num={list(num)}, den={list(den)}: feedback "
                             "linearisation needs a first-order model alpha / (s + beta)")
        self.alpha, self.beta = fo
        self.discrete = bool(discrete)
        if acceleration not in ACCELERATION_SOURCES:
            raise ValueError(f"acceleration {acceleration!r}: one of {ACCELERATION_SOURCES}")
        if reference not in FL_REFERENCES:
            raise ValueError(f"reference {reference!r}: one of {FL_REFERENCES}")
        self.acceleration_source, self.reference = acceleration, reference
        self.friction = bool(friction)
        self.fl = FeedbackLinearization(model, self.alpha, self.beta, method=method,
                                        friction=self.friction,
                                        friction_rate=friction_rate)
        self.loop = LinearOuterLoop(*gains)
        self._core = self._core_rev = None
        self._no_ext = np.zeros(0)
        self.reset(np.zeros(n), np.zeros(n))

    def hold_torque(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The filtered torque [N m] (n,) that holds the arm at ``(q, qd)`` in the model
        (its gravity, Coriolis and friction torque there): what :meth:`reset` assumes."""
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        hold = self.model.inverse_dynamics(q, qd, np.zeros(self.n))
        if self.friction:
            hold = hold + self.model.friction_torque(q, qd)
        return hold

    def hold_command(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The command [N m] (n,) whose steady state through the filter model is
        :meth:`hold_torque`: what to send on the channel before a hand-over so that the
        channel really is in the state :meth:`reset` assumes."""
        return self.hold_torque(q, qd) / self.estimate.filter.dc_gain

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        """The channel in steady state holding the arm at ``q`` (the model's gravity and
        friction torque there), the references at the measured state."""
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        self.estimate.reset(self.hold_torque(q, qd))
        self._qd_prev = qd.copy()
        self._first = True
        self._a_prev = np.zeros(self.n)
        self._z_ref = np.stack([q, qd, np.zeros(self.n)])

    @property
    def core(self):
        """The compiled channel (``_native.ChannelCore``) on the linearisation's and the
        estimate's kernels as they are now: rebuilt after a declared change (the model's
        ``n_scale``, its twin, the channel's own parameters)."""
        rev = declared.revision()
        if self._core is not None and self._core_rev == rev:
            return self._core
        c = native._native.ChannelCore(self.fl.kernel, self.estimate.kernel)
        c.alpha, c.beta, c.Ts = self.alpha, self.beta, self.Ts
        a = np.exp(-self.beta * self.Ts)  # the filter model's ZOH step x3(k+1) = a x3 + b tau
        c.one_minus_a, c.b, c.discrete = 1.0 - a, self.alpha * (1.0 - a) / self.beta, \
            self.discrete
        c.difference = self.acceleration_source == "difference"
        c.k2 = float(self.loop.k2)
        self._core, self._core_rev = c, rev
        return c

    def step_core(self):
        """:attr:`core` where its whole :meth:`step` applies (the analytic rate terms, the
        "acceleration" reference), else None (the step is then composed of its pieces)."""
        if self.reference != "acceleration" or self.fl.method != "analytic":
            return None
        return self.core

    def state(self, q, qd, meas_q, meas_qd, dt: float, ext: np.ndarray | None = None):
        """``(qdd, x3)`` at the state ``(q, qd)`` the command acts on (the predicted one):
        x3 from the channel model; qdd by the chosen source: "model", the model's
        acceleration under x3; "difference", the measured acceleration now (backward
        difference of the measured velocity ``meas_qd``) plus the change the model predicts
        from now (``meas_q, meas_qd`` under x3 now) to the predicted state, so the model
        error cancels out of the level. ``ext``: known ``J^T h`` (n,) or None. Remembers
        ``meas_qd`` for the next difference."""
        qdd, x3 = np.empty(self.n), np.empty(self.n)
        self.core.state(*self._floats(q, qd, meas_q, meas_qd), dt,
                        self._no_ext if ext is None else np.asarray(ext, dtype=float),
                        self._first, *self.estimate.state_arrays(), self._qd_prev, qdd, x3)
        return qdd, x3

    @staticmethod
    def _floats(*arrays):
        return (np.asarray(a, dtype=float) for a in arrays)

    def measured_acceleration(self, meas_qd: np.ndarray, dt: float) -> np.ndarray:
        """Backward difference of the measured velocity [rad/s^2] (n,) (zero at the first
        step); remembers ``meas_qd`` for the next step."""
        return self.core.measured_acceleration(np.asarray(meas_qd, dtype=float), dt,
                                               self._first, self._qd_prev)

    def torque_for_jerk(self, q, qd, qdd, x3, v) -> np.ndarray:
        """``tau`` (n,) [N m] that makes ``qddd = v`` (5.14), held over the period.

        ``discrete`` (default): the continuous law asks the filtered torque to change at the
        rate ``r = B v + Bd qdd + Nd (+ tau_fd)``; a command held over ``Ts`` through the
        filter gives that rate only at the period's start (``x3`` relaxes toward
        ``alpha tau / beta`` meanwhile, a ``beta Ts / 2`` = 3.6 % shortfall for F1 at 1 ms
        on every term). The held command whose *mean* rate over the period is ``r``, by the
        filter's exact zero-order-hold step ``x3(k+1) = a x3 + b tau``
        (``a = exp(-beta Ts)``, ``b = alpha (1 - a) / beta``), is
        ``tau = (Ts r + (1 - a) x3) / b``; it tends to the continuous law as ``Ts -> 0``."""
        q, qd, qdd, x3, v = self._floats(q, qd, qdd, x3, v)
        if self.fl.method == "analytic":
            return self.core.torque_for_jerk(q, qd, qdd, x3, v)
        return self.core.torque_for_rate(q, v, self.fl.rate_terms(q, qd, qdd), x3)

    def jerk_for_acceleration(self, q, qd, qdd, a, dt: float) -> np.ndarray:
        """The outer loop's jerk (n,) [rad/s^3] that makes ``qdd`` follow ``a``."""
        a = np.asarray(a, dtype=float)
        zr = self._z_ref
        if self.reference == "integrated":
            a_rate = np.zeros(self.n) if self._first else (a - self._a_prev) / dt
            if not self._first:  # forward Euler over the measured interval
                zr[0] += dt * zr[1]
                zr[1] += dt * self._a_prev
            else:
                zr[0], zr[1] = q, qd
            zr[2] = a
            z = np.stack([q, qd, qdd])
            v = self.loop.jerk(zr, z, a_rate)
        else:
            v = self.core.outer_jerk(a, np.asarray(qdd, dtype=float))
        self._a_prev = a
        self._first = False
        return v

    def step(self, q, qd, meas_q, meas_qd, dt: float, a,
             ext: np.ndarray | None = None) -> np.ndarray:
        """The command [N m] (n,) that makes ``qdd`` follow the desired acceleration ``a``
        (n,) at the (predicted) state ``(q, qd)``: :meth:`state`, then
        :meth:`jerk_for_acceleration`, :meth:`torque_for_jerk` and :meth:`push`, in one
        compiled call where :meth:`step_core` applies."""
        core = self.step_core()
        if core is None:
            qdd, x3 = self.state(q, qd, meas_q, meas_qd, dt, ext=ext)
            v = self.jerk_for_acceleration(q, qd, qdd, a, dt)
            tau = self.torque_for_jerk(q, qd, qdd, x3, v)
            self.push(tau)
            return tau
        n = self.n
        a = np.asarray(a, dtype=float)
        tau, qdd, x3 = np.empty(n), np.empty(n), np.empty(n)
        core.step(q, qd, meas_q, meas_qd, dt, self._no_ext if ext is None else ext, a,
                  self._first, *self.estimate.state_arrays(), self._qd_prev, tau, qdd, x3)
        self._a_prev = a
        self._first = False
        return tau

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_core"] = state["_core_rev"] = None  # compiled objects do not pickle
        return state

    def kernel_arrays(self):
        """The state arrays a compiled step advances in place: the filter model's ``x``,
        delay ``line``, ``u_last`` (:meth:`FilterEstimate._state`) and the last measured
        velocity (the backward difference's)."""
        return (*self.estimate.state_arrays(), self._qd_prev)

    @property
    def first(self) -> bool:
        """No command pushed since :meth:`reset` (the backward difference is zero then)."""
        return self._first

    def pushed(self, a: np.ndarray | None = None) -> None:
        """A compiled step pushed its command into :meth:`kernel_arrays` (having tracked
        the desired acceleration ``a`` (n,), for the order-2 laws; None: a jerk)."""
        if a is not None:
            self._a_prev = a
        self._first = False

    @property
    def last_acceleration(self) -> np.ndarray:
        """The desired acceleration of the last step [rad/s^2] (n,) (zeros after
        :meth:`reset`)."""
        return self._a_prev

    def push(self, tau_cmd: np.ndarray) -> None:
        """Record the command sent this step."""
        self.estimate.push(tau_cmd)
        self._first = False
