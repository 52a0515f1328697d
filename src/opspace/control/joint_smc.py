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

The step is a compiled kernel (``opspace._native.JointSMCKernel``, src/native/
joint_smc_core.hpp) with its parameters (``JointSMCParams``, taken from this object at every
reset) and the run's state (``JointSMCState``); the joint-limit QP of one identity task under
bounds is its closed-form minimiser, a clip. A switching function other than the six of
:mod:`.switching` is called from Python between the kernel's two halves (``surface``,
``finish``); a filtered channel takes the kernel's desired acceleration (its own step).
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING

import numpy as np

from ..core import native
from ..core.measurement import Measurement
from ..core.model import RobotModel
from .base import Controller
from .constraints import JointLimitBounds
from .joint_limits import JointLimits
from .predictor import ChainPredictor
from .reference import JointReference
from .stack import TaskStack
from .switching import SwitchingFunction
from .tasks import JointAccelerationTask

if TYPE_CHECKING:
    from .filtered_channel import FilteredTorqueChannel


class JointSMCParts(Controller):
    """What the joint-space SMCs (:class:`JointSMC`, order 3's
    :class:`~opspace.control.joint_smc3.JointSMC3`) are built of. Parameters: Bb, Cb, Gb (n,)
    desired joint impedance [-, 1/s, 1/s^2 relative to Bb];
    reference; switching; ``ismc``; ``delay`` known to the controller and ``prediction``
    ("none", "euler", "zoh"); ``limits`` (JointLimits or None); QP ``solver`` name.

    The documented way to build one is :class:`opspace.control.config.JointSMCConfig`
    (validated keywords; it builds the reference, switching function and limits); this
    constructor takes the built parts."""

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

    def signal_shapes(self):
        n = self.n
        return {"sigma": (n,), "v_eq": (n,), "v_smc": (n,), "q_pred": (n,), "q_d": (n,)}


class JointSMC(JointSMCParts):
    """Joint-space SMC / ISMC / predictive SMC of order 2, its step the compiled kernel
    (the module's docstring); parameters as :class:`JointSMCParts`."""

    name = "joint_smc"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._kernel = self._state = None
        self._python_switching = False

    # the run's integrals [rad s] and the ISMC offset, as the kernel holds them
    @property
    def Iq(self) -> np.ndarray:
        return np.array(self._state.Iq)

    @property
    def Iref(self) -> np.ndarray:
        return np.array(self._state.Iref)

    @property
    def c(self) -> np.ndarray:
        return np.array(self._state.c)

    def _reset(self, meas: Measurement) -> None:
        self.reference.reset(meas.q)
        self.switching.reset()
        self.predictor.reset()
        self.stack.reset(meas.q, None)
        if self.channel is not None:
            self.channel.reset(meas.q, meas.qd)
        self._kernel = self._build_kernel()
        self._state = native._native.JointSMCState()
        self._state.reset(self._kernel.params, np.asarray(meas.q, dtype=float))
        self._bind_signals()

    #: the signals the kernel writes, in the rows of :attr:`_out`
    KERNEL_SIGNALS = ("sigma", "v_eq", "v_smc", "q_pred", "q_d")

    def _bind_signals(self) -> None:
        """This run's signals as the rows of one (5, n) array the kernel writes each step in
        place (:attr:`signals` holds views of them: read a step's values, or copy them)."""
        self._out = np.zeros((len(self.KERNEL_SIGNALS), self.n))
        self.signals.update(zip(self.KERNEL_SIGNALS, self._out, strict=True))

    #: the run's state a copy or pickle carries (the kernel is rebuilt from the parameters)
    _STATE_FIELDS = ("Iq", "Iref", "c", "q_prev", "qr_prev", "cut_prev", "has_cut_prev",
                     "first", "q_start", "pbuf", "p_i", "sw_w", "sw_fprev", "has_fprev",
                     "sigma", "v_eq", "v_smc", "v", "q_pred", "qd_pred", "q_d", "tau",
                     "clipped", "v_eq_free")

    def __getstate__(self):
        out = self.__dict__.copy()
        st = out.pop("_state")
        out["_kernel"] = None
        out["_state_fields"] = None if st is None else {
            f: copy.copy(getattr(st, f)) for f in self._STATE_FIELDS}
        return out

    def __setstate__(self, state):
        fields = state.pop("_state_fields")
        self.__dict__.update(state)
        self._state = None
        if fields is not None:
            self._kernel = self._build_kernel()
            self._state = native._native.JointSMCState()
            for f, v in fields.items():
                setattr(self._state, f, v)
        if getattr(self, "_out", None) is not None:  # the signals: views of the rows again
            self.signals.update(zip(self.KERNEL_SIGNALS, self._out, strict=True))

    def _build_kernel(self):
        """The kernel with this controller's parameters as they are now."""
        k = native._native.JointSMCKernel(self.model.twin)  # (the model's own, kept alive)
        p = k.params
        p.d, p.Ts = self.d, self.Ts
        p.Bb, p.Cb, p.Gb, p.ismc = self.Bb, self.Cb, self.Gb, bool(self.ismc)
        p.pA, p.pBv = self.predictor.A, self.predictor.Bv
        ref = self.reference
        p.ref_kind, p.q_final = ref.KINDS.index(ref.kind), ref.q_final
        p.ref_duration = ref.duration
        lim = self.limits
        if lim is not None:
            p.has_limits = True
            p.q_min, p.q_max, p.qd_max, p.qdd_max = lim.q_min, lim.q_max, lim.qd_max, lim.qdd_max
            p.lim_Ts = lim.Ts
        sw = self.switching
        self._python_switching = sw.code is None
        if not self._python_switching:
            g = sw.gains(self.n)
            p.switching, p.sta_delta, p.sta_Ts = sw.code, g.sta_delta, g.Ts
            p.sw_K, p.sw_delta, p.sw_k1, p.sw_k2 = (np.array(a) for a in (g.K, g.delta, g.k1,
                                                                           g.k2))
        p.inverse_dynamics = self.channel is None
        fr = self.model.friction
        p.friction_comp = bool(self.friction_compensation) and fr is not None
        if p.friction_comp:
            p.fc = native.friction(fr)
        p.n_scale = float(self.model.n_scale)
        return k

    def _step(self, meas: Measurement, dt: float) -> np.ndarray:
        k, s, out = self._kernel, self._state, self._out
        if not self._python_switching and self.channel is None:  # the whole step compiled
            tau = np.empty(self.n)
            clipped = k.step_into(s, meas.t, meas.q, meas.qd, dt, out, tau)
            if self.limits is not None:
                self.stack.answer_clip(meas.t, np.array(s.v_eq_free) if clipped else None,
                                       out[1])
            return tau
        if self._python_switching:  # a switching function of the user's, between the halves
            k.surface(s, meas.t, meas.q, meas.qd, dt)
            k.finish(s, meas.q, np.asarray(self.switching(np.array(s.sigma), dt), dtype=float))
        else:
            k.step(s, meas.t, meas.q, meas.qd, dt)
        v_eq = np.array(s.v_eq)
        if self.limits is not None:
            self.stack.answer_clip(meas.t, np.array(s.v_eq_free), v_eq)
        ch = self.channel
        if ch is None:
            tau = np.array(s.tau)
        else:
            tau = ch.step(np.array(s.q_pred), np.array(s.qd_pred), meas.q, meas.qd, dt,
                          np.array(s.v))
        out[:] = s.sigma, v_eq, s.v_smc, s.q_pred, s.q_d
        return tau

    # -- the compiled period (opspace.sim.fused) ----------------------------------------------
    def compiled_reason(self) -> str | None:
        """Why this controller's periods are not run compiled, in a few words (None: they
        are)."""
        if type(self) is not JointSMC:
            return f"{type(self).__name__} has no compiled period of its own"
        if self._python_switching:
            return (f"the switching function {type(self.switching).__name__} is the user's "
                    "(called from Python between the kernel's halves)")
        if self.channel is not None:
            return "the filtered channel's step follows the kernel in Python"
        return None

    def _fused_begin(self, Ts: float, signals: dict):
        """A run of compiled periods (``opspace.sim.fused``): ``(run, commit)``, or None where
        a part of this controller's step is not in the compiled loop (a switching function
        of the user's, a filtered channel, a subclass)."""
        if type(self) is not JointSMC or self._state is None or self._python_switching \
                or self.channel is not None or self.Ts != Ts:
            return None
        k, st, s = self._kernel, self._state, signals
        shape = s["v_eq"].shape
        if getattr(self, "_free_log", None) is None or self._free_log.shape != shape:
            self._free_log = np.zeros(shape)  # v_eq before a joint limit's cut, per period
        free = self._free_log

        def run(pcore, twin, R_ref, k0, k1, plant_k, Ts_, dt_snap, t_last, dt, has_h, pstate,
                delay_i, h, substeps, logs, codes, na):
            q, qd, x, dbuf, delay_d, saturated, tau_m = pstate
            return native._native.run_joint_smc_periods(
                k, st, pcore, twin, R_ref, k0, k1, plant_k, Ts_, dt_snap, t_last, dt, q, qd, x,
                dbuf, delay_d, delay_i, saturated, tau_m, h, substeps, *logs, s["sigma"],
                s["v_eq"], s["v_smc"], s["q_pred"], s["q_d"], codes, free)

        def commit(periods, ts, codes, na, t_last, dt, last):
            self._t_last, self._stepped, self.dt = float(t_last), True, float(dt)
            if self.limits is not None:
                self.stack.answer_clips(ts, codes, free[periods], s["v_eq"][periods])
            for name, v in last.items():
                self.signals[name][...] = v

        return run, commit
