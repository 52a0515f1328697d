"""Controller interface, the step contract: ``reset(measurement)``, then
``step(measurement) -> torque`` once per control period.

The contract holds outside the simulator (any loop that stamps its measurements):

* :meth:`Controller.reset` with the first measurement starts a run (clears every integral
  and buffer); :meth:`Controller.step` before any reset raises :class:`StepContractError`.
* The time stamps ``meas.t`` [s] increase: the first step may carry the reset's stamp (or
  a later one), every further step a strictly later one; otherwise
  :class:`StepContractError`.
* Integrals over time (the ISMC integrals, ``qd_eq``, the super-twisting integral) use the
  **measured** interval ``dt = t - t_previous``, so a jittered period is integrated over
  its true length. The nominal period ``Ts`` stays the unit of what is defined in steps:
  the predictor's ``d``-step horizon, the joint-limit bounds and the joint-velocity task
  (each looks one nominal period ahead). An interval within ``1e-9 Ts`` of ``Ts`` is taken
  as exactly ``Ts`` (:attr:`Controller.DT_SNAP`), so stamps ``k Ts`` computed in floating
  point give bit-for-bit the same torques as integrating with ``Ts`` itself.
* Memory is bounded: :attr:`Controller.events` is an :class:`EventLog`, a ring buffer of
  the last :attr:`Controller.EVENTS_MAXLEN` events, with the total count in
  :attr:`Controller.events_total`.
Equations: docs/equations.md §1.3.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque

import numpy as np

from ..core.errors import StepContractError
from ..core.measurement import Measurement
from ..core.model import RobotModel


class EventLog(deque):
    """A ring buffer of event dicts (the newest ``maxlen`` kept) that counts every event
    appended since it was last cleared (:attr:`total`; :attr:`dropped` of them are gone).
    A ``collections.deque``: ``append``, ``extend``, ``clear``, iteration, ``len``."""

    def __init__(self, iterable=(), maxlen: int = 1000):
        super().__init__((), maxlen)
        self.total = 0
        self.extend(iterable)

    def append(self, ev: dict) -> None:
        self.total += 1
        super().append(ev)

    def extend(self, evs) -> None:
        for ev in evs:
            self.append(ev)

    def clear(self) -> None:
        super().clear()
        self.total = 0

    @property
    def dropped(self) -> int:
        return self.total - len(self)

    def __reduce__(self):  # copy / pickle keep the count
        return (_restore_log, (list(self), self.maxlen, self.total))


def _restore_log(items, maxlen, total) -> EventLog:
    log = EventLog(items, maxlen=maxlen)
    log.total = total
    return log


class Controller(ABC):
    """Maps a measurement to a joint torque command [N m] (n,), on its *own* model.

    Subclasses implement :meth:`_reset` and :meth:`_step` (the public :meth:`reset` and
    :meth:`step` check the contract, see the module docstring, and pass ``_step`` the
    measured interval ``dt``). They declare the internal signals they expose for logging in
    ``signal_shapes`` (name -> shape) and write their current values into ``self.signals``
    at every step. The documented way to build one is its configuration object
    (:mod:`opspace.control.config`, e.g. ``OpSpaceSMPCConfig(...).build(model, Ts=..., q0=...)``).
    """

    name = "controller"
    #: events kept (the newest); older ones are counted in ``events_total`` only
    EVENTS_MAXLEN = 1000
    #: relative tolerance within which a measured interval is taken as exactly Ts
    DT_SNAP = 1e-9

    def __init__(self, model: RobotModel, Ts: float):
        self.model, self.Ts, self.n = model, float(Ts), model.n
        self.signals: dict[str, np.ndarray] = {}
        self.events: EventLog = EventLog(maxlen=self.EVENTS_MAXLEN)
        self._t_last: float | None = None  # stamp of the last reset or step
        self._stepped = False  # a step since the last reset
        self.dt = self.Ts  # the interval the last step integrated over [s]

    @property
    def events_total(self) -> int:
        """Events since the last reset, including those the ring buffer has dropped."""
        return self.events.total

    def _share_events(self, stack) -> None:
        """Make a :class:`TaskStack` (and its QP layers) append to this controller's ring
        buffer instead of an unbounded list."""
        stack.events = self.events
        for layer in ("weighted", "exact"):
            if hasattr(stack, layer):
                getattr(stack, layer).events = self.events

    def signal_shapes(self) -> dict[str, tuple[int, ...]]:
        return {}

    def compiled_reason(self) -> str | None:
        """Why this controller's periods are not run compiled (``opspace.sim.fused``), in a
        few words; None where they are. Controllers with a compiled period override it."""
        return f"the {self.name} controller has no compiled step"

    # -- the step contract ----------------------------------------------------------------
    def reset(self, meas: Measurement) -> None:
        """Initialise the controller's state from the first measurement of a run."""
        t = meas.t
        if not self._stamp_ok(t, -math.inf, True) or not self._shape_ok(meas):
            raise self._contract_error(meas, "reset", None)
        self._t_last, self._stepped, self.dt = float(t), False, self.Ts
        self._reset(meas)

    def step(self, meas: Measurement) -> np.ndarray:
        """This period's torque command [N m] (n,)."""
        last, t = self._t_last, meas.t
        try:  # _stamp_ok(t, last, not self._stepped) and _shape_ok(meas), inline (every step)
            ok = (last < t or (last == t and not self._stepped)) and t < math.inf \
                and meas.q.shape == meas.qd.shape == (self.n,)
        except (TypeError, AttributeError):  # last None (no reset), t not a number, no q
            ok = False
        if not ok:
            raise self._contract_error(meas, "step", last)
        t = float(t)
        dt = t - last
        if abs(dt - self.Ts) <= self.DT_SNAP * self.Ts:
            dt = self.Ts  # rounding of stamps k Ts: integrate with Ts exactly
        self._t_last, self._stepped, self.dt = t, True, dt
        return self._step(meas, dt)

    @staticmethod
    def _stamp_ok(t, last: float, equal_ok: bool) -> bool:
        """``t`` a finite number after ``last`` (or equal to it, when ``equal_ok``)."""
        try:
            return (last <= t if equal_ok else last < t) and t < math.inf
        except TypeError:
            return False

    def _shape_ok(self, meas: Measurement) -> bool:
        try:
            return meas.q.shape == meas.qd.shape == (self.n,)
        except AttributeError:
            return False

    def _contract_error(self, meas: Measurement, where: str, last: float | None
                        ) -> StepContractError:
        """The one-line error of a measurement :meth:`reset` or :meth:`step` refuses."""
        name = f"{self.name}.{where}()"
        if where == "step" and last is None:
            return StepContractError(f"{name} before reset(): call reset(measurement) with "
                                     "the run's first measurement")
        t = getattr(meas, "t", None)
        if isinstance(t, bool) or not isinstance(t, int | float | np.integer | np.floating):
            return StepContractError(f"{name}: the time stamp t = {t!r} is not a number [s]")
        if not math.isfinite(t):
            return StepContractError(f"{name}: the time stamp t = {t!r} s is not finite")
        if last is not None and not self._stamp_ok(t, last, not self._stepped):
            return StepContractError(
                f"{name}: the time stamp t = {float(t)!r} s does not increase (the previous "
                f"{'step' if self._stepped else 'reset'} was at t = {last!r} s)")
        return StepContractError(f"{name}: q and qd must have shape ({self.n},), got "
                                 f"{np.shape(meas.q)} and {np.shape(meas.qd)}")

    @abstractmethod
    def _reset(self, meas: Measurement) -> None:
        """Clear the state and capture what the controller holds from the first
        measurement."""

    @abstractmethod
    def _step(self, meas: Measurement, dt: float) -> np.ndarray:
        """The torque command for ``meas``; ``dt`` [s] is the measured interval since the
        previous step (since the reset on the first step, when there is nothing to
        integrate yet)."""
