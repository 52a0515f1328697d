"""The simulation loop's periods compiled: one call of the compiled loop (``src/native/
loop_core.hpp``: ``_native.run_periods`` for the op-space SMPC's ``SMPCCore``,
``_native.run_joint_smc_periods`` and ``run_joint_smc3_periods`` for the joint-space SMC's
kernel at orders 2 and 3) runs a run of periods of
:func:`opspace.sim.simulate.simulate` - the exact sensor's reading, the controller's measured
interval and its compiled step, the log row, the torque channel's delay line and the plant's
compiled quiet period (``Plant``'s ``PlantCore``) - in the order of the Python loop.

A controller takes part through ``_fused_begin(Ts, signals) -> (run, commit) | None``: ``run``
calls its compiled loop with the loop's common arguments (:meth:`FusedPeriods.run`),
``commit(periods, ts, codes, na, t_last, dt, last)`` leaves the controller as its compiled
steps would (``periods``: the slice of the logs' rows the run wrote).

It applies where every part of a period has its compiled path: an :class:`~opspace.control.
opspace_smpc.OpSpaceSMPC` or ``OpSpaceSMPC3`` whose step is the compiled one, a
:class:`~opspace.control.joint_smc.JointSMC` with a compiled switching law and no filtered
channel or a :class:`~opspace.control.joint_smc3.JointSMC3` with a compiled switching law and the
channel's analytic rate terms, a
:class:`~opspace.plant.Plant`
on its compiled quiet path (no wrench, no robot controller, no end stop in contact), and an
exact sensor. It hands the loop back where a part would: before a period whose plant has an
end stop within reach or whose controller step needs the Python step (the Python loop runs
that period), and after a period with a non-finite torque or state. The per-period loop
(``simulate(..., fused=False)``) is the reference: ``tests/test_fused.py`` compares the two
bit for bit. The logged controller time of a compiled period is the compiled step's alone.
"""

from __future__ import annotations

import signal
import threading

import numpy as np

#: periods per call at most (the progress bar and Ctrl-C are served between calls)
CHUNK = 50
#: after a run that could not begin, the periods to wait before the next try, doubling to
#: this many (near an end stop every period would hand back at once)
MAX_BACKOFF = 64
#: methods whose replacement on the instance (a test's spy, a user's wrapper) keeps the run
#: in the Python loop, where they are called
OWN_METHODS = {"plant": ("measure", "advance", "wrench_now", "_advance_native", "_native_core"),
               "controller": ("step", "_step", "_step_compiled", "_step_core")}
#: run_periods' stop codes
DONE, CONTROLLER, PLANT, TORQUE, STATE = range(5)


class FusedPeriods:
    """The compiled periods of one run of ``simulate``, into its preallocated logs.

    ``logs``: the run's arrays ``t, q, qd, tau_cmd, pose, wrench, tau_m, ctrl_time`` and
    ``signals`` (name -> array), each with one row per period.
    """

    def __init__(self, plant, controller, logs: dict):
        self.plant, self.controller, self.logs = plant, controller, logs
        K = len(logs["t"])
        self.codes, self.na = np.zeros(K, dtype=np.int32), np.zeros(K, dtype=np.int32)
        self._next_try, self._backoff = 0, 1
        #: periods run compiled; why runs stopped early
        self.periods = 0
        self.stops = {CONTROLLER: 0, PLANT: 0, TORQUE: 0, STATE: 0}
        self._pending = None  # a Ctrl-C held back during the last run

    @staticmethod
    def _excluded(plant, controller) -> str | None:
        """Why this pair cannot run a compiled period at all (a plant or
        controller without the compiled period, or one whose :data:`OWN_METHODS` are
        replaced on the instance), in a few words; None where it can."""
        # (the classes': a wrapper that forwards attributes to an inner controller must not
        # have the inner one's compiled period stand in for its own step)
        if getattr(type(plant), "_fused_begin", None) is None:
            return f"the plant ({type(plant).__name__}) has no compiled period"
        if getattr(type(controller), "_fused_begin", None) is None:
            return controller.compiled_reason() or \
                f"the controller ({type(controller).__name__}) has no compiled period"
        for obj, kind in ((plant, "plant"), (controller, "controller")):
            replaced = [name for name in OWN_METHODS[kind] if name in vars(obj)]
            if replaced:
                return f"the {kind}'s {replaced[0]} is replaced on the instance"
        return None

    @classmethod
    def why_not(cls, plant, controller) -> str | None:
        """Why the periods of this pair ran in Python, in a few words (None: no part kept
        them there for the whole run)."""
        plant_reason = getattr(plant, "compiled_reason", None)
        return cls._excluded(plant, controller) or (plant_reason() if plant_reason else None) \
            or controller.compiled_reason()

    @classmethod
    def for_run(cls, plant, controller, logs: dict) -> FusedPeriods | None:
        """The fused runner, or None where no period of this pair can be compiled
        (:meth:`_excluded`)."""
        if cls._excluded(plant, controller) is not None:
            return None
        return cls(plant, controller, logs)

    def due(self, k: int) -> bool:
        """Whether to try the compiled periods at period ``k``."""
        return k >= self._next_try

    def run(self, k0: int, k1: int) -> tuple[int, int]:
        """Periods ``k0 .. k1 - 1``, as far as they can be compiled: ``(periods done,
        stop code)``; the plant and the controller are left as the Python loop would."""
        pl, ctrl, L = self.plant, self.controller, self.logs
        p = pl._fused_begin()
        c = ctrl._fused_begin(pl.Ts, L["signals"]) if p is not None else None
        if c is None:
            return self._missed(k0)
        pcore, twin, has_h, pstate = p
        run, commit = c
        s = L["signals"]
        logs = (L["t"], L["q"], L["qd"], L["tau_cmd"], L["pose"], L["wrench"], L["tau_m"],
                L["ctrl_time"])
        held = _InterruptsHeld()
        with held:  # (the call and the commit: never a half-committed state)
            done, stop, kinks, plant_k, t_last, dt, delay_i = run(
                pcore, twin, pl.model.R_ref, k0, k1, pl.k, pl.Ts, ctrl.DT_SNAP, ctrl._t_last,
                ctrl.dt, has_h, pstate, pl.delay.index, pl.h, pl.substeps, logs, self.codes,
                self.na)
            if done:
                sl = slice(k0, k0 + done)
                last = k0 + done - 1
                pl._fused_commit(pstate, plant_k, kinks, L["q"][last].copy())
                pl.delay.index = int(delay_i)
                commit(sl, L["t"][sl], self.codes[sl], self.na[sl], t_last, dt,
                       {name: s[name][last].copy() for name in s})
        self._pending = held.pending
        if stop != DONE:
            self.stops[stop] += 1
        if done == 0:
            return self._missed(k0)
        self.periods += done
        self._backoff = 1
        return done, stop

    def deliver_interrupt(self) -> None:
        """Deliver a Ctrl-C held back during the last run (once the loop has counted its
        periods): its handler runs now (the default one raises KeyboardInterrupt)."""
        pending, self._pending = self._pending, None
        if pending is not None:
            handler, signum, frame = pending
            handler(signum, frame)

    def handbacks(self) -> dict[str, int]:
        """Runs that stopped before their last period, by why: the controller's step needed
        the Python step, the plant left its quiet path, a non-finite torque or state."""
        names = {CONTROLLER: "controller", PLANT: "plant", TORQUE: "torque", STATE: "state"}
        return {names[k]: v for k, v in self.stops.items()}

    def _missed(self, k: int) -> tuple[int, int]:
        self._next_try = k + self._backoff
        self._backoff = min(2 * self._backoff, MAX_BACKOFF)
        return 0, CONTROLLER


class _InterruptsHeld:
    """Ctrl-C (SIGINT) held back while a run of compiled periods is called and committed:
    the compiled run advances the controller's and the plant's arrays in place, and an
    interrupt raised between its return and the commit would leave them half advanced.
    ``pending``: ``(handler, signum, frame)`` of one that came, for
    :meth:`FusedPeriods.deliver_interrupt`. Outside the main thread, or under a handler that
    is not a Python function (ignored, the default action), it does nothing."""

    __slots__ = ("_old", "pending")

    def __enter__(self):
        self._old, self.pending = None, None
        if threading.current_thread() is threading.main_thread():
            old = signal.getsignal(signal.SIGINT)
            if callable(old):
                self._old = old
                signal.signal(signal.SIGINT, self._hold)
        return self

    def _hold(self, signum, frame) -> None:
        self.pending = (self._old, signum, frame)

    def __exit__(self, kind, value, tb) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
