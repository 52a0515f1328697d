"""Fault monitor of the experiment on the robot (thesis chapter 6; docs/equations.md §15.2).

Pure logic, no simulation: the experiment loop calls :meth:`FaultMonitor.check` once per
control period with what it measured, what it commands and how long the controller took.
The monitor keeps the counters the persistent checks need and returns the first
:class:`Fault` it finds this period (or None). The state machine
(:mod:`opspace.experiment.state_machine`) takes any fault to its safe hold.

Checks, in the order :meth:`FaultMonitor.check` applies them (:data:`CHECK_ORDER`; the
first one that fires is returned, but every check updates its counters every period):

1. ``link_lost``: no fresh measurement for more than ``N = round(link_timeout / Ts)``
   consecutive periods. First, because it decides the kind of safe hold (a damped stop, see
   :attr:`~opspace.experiment.state_machine.ExperimentStateMachine.safe_hold_mode`) and with a
   lost link none of the other data is current.
2. ``non_finite_measurement``: a NaN or inf in ``q`` or ``qd``.
3. ``non_finite_command``: a NaN or inf in ``tau`` (checked after the measurement: a
   non-finite measurement usually poisons the command, and its cause is the measurement).
4. ``end_stop``: a joint beyond ``[q_min - margin, q_max + margin]`` (strictly), or the
   plant reported an end-stop contact (``at_end_stop``). An instantaneous hard event.
5. ``torque_saturation``: ``|tau_i| >= saturation_fraction * effort_max_i`` for more than
   ``N = round(saturation_time / Ts)`` consecutive periods, per joint.
6. ``sliding_divergence``: ``||sigma||_2 > sigma_max``, a non-finite ``sigma``, or
   ``||sigma||`` strictly increasing over the last ``W = round(sigma_growth_window / Ts)``
   periods (``W + 1`` samples) by at least ``sigma_growth_factor`` and ending at
   ``>= sigma_growth_floor``. ``sigma = None`` (a controller without a sliding variable)
   skips the check and clears its window.
7. ``missed_deadline``: ``compute_time > deadline`` (default ``Ts``) for more than
   ``max_consecutive_misses`` consecutive periods, **or** more than
   ``floor(miss_fraction * M)`` misses among the last ``M = round(miss_window / Ts)``
   periods. Both rules: the first catches a controller that has stopped keeping up, the
   second one that keeps up on average but jitters over the deadline too often.
   ``compute_time = None`` (not measured) skips the period for both rules.

Trend checks come after the instantaneous ones, timing last: a period with several faults
reports the one nearest its cause.

"More than N periods" is exact: with ``N = 50`` the 50th consecutive saturated period is
still fine and the 51st returns the fault (tests/test_faults.py checks each threshold this
way). A count rounds to the nearest integer number of periods, ``round(time / Ts)``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..core.errors import ConfigError

#: kinds of faults the :class:`FaultMonitor` reports
FAULT_KINDS = ("non_finite_measurement", "non_finite_command", "torque_saturation",
               "end_stop", "sliding_divergence", "missed_deadline", "link_lost")

#: kinds of faults the state machine itself raises: a state that took too long
MACHINE_FAULT_KINDS = ("timeout",)

#: every kind a :class:`Fault` may have
ALL_FAULT_KINDS = FAULT_KINDS + MACHINE_FAULT_KINDS

#: the order in which :meth:`FaultMonitor.check` applies its checks (its priority)
CHECK_ORDER = ("link_lost", "non_finite_measurement", "non_finite_command", "end_stop",
               "torque_saturation", "sliding_divergence", "missed_deadline")


@dataclass(frozen=True)
class Fault:
    """A fault: its ``kind`` (one of :data:`ALL_FAULT_KINDS`), the time ``t`` [s] of the
    period that found it and a one-line human-readable ``detail``."""

    kind: str
    t: float
    detail: str = ""

    def __post_init__(self):
        if self.kind not in ALL_FAULT_KINDS:
            raise ValueError(f"Fault.kind = {self.kind!r}: one of {', '.join(ALL_FAULT_KINDS)}")

    def as_dict(self) -> dict:
        """A JSON-ready dict ``{"kind", "t", "detail"}``."""
        return {"kind": self.kind, "t": float(self.t), "detail": self.detail}

    def __str__(self) -> str:
        return f"{self.kind} at t = {self.t:.6g} s" + (f": {self.detail}" if self.detail else "")


@dataclass(frozen=True)
class FaultLimits:
    """Thresholds of the :class:`FaultMonitor`; times in seconds, converted to periods by
    ``round(time / Ts)``. Each default and its reason (also in :data:`LIMIT_REASONS`):

    saturation_time = 0.05 s
        A torque clipped at its limit for a few periods is normal in a fast transient
        (the reaching phase of a sliding-mode controller); held for 50 ms (50 periods at
        1 kHz, 12 at 250 Hz) the controller has lost authority on that joint.
    saturation_fraction = 0.999
        A command counts as saturated at ``|tau| >= 0.999 effort_max``: a command clipped
        to the limit equals it up to rounding; 0.1 % below covers a clip done in another
        unit or precision.
    end_stop_margin = 0.03 rad
        The plant's mechanical stops are 0.03 rad past the software limits
        (:mod:`opspace.plant.end_stops`, ``mujoco_plant.STOP_MARGIN``): beyond them the
        joint is in the stop. Between the limit and the stop the joint-limit bounds of the
        controller are still able to bring it back, so that is no fault.
    sigma_max = 100
        Far beyond normal operation: over the thesis scenarios ``||sigma||_2`` peaks at
        0.06-4.5 (2nd order), 3.1 (3rd order) and 8.3 (3rd order with friction, its
        reaching phase), measured over 3 s of each.
    sigma_growth_factor = 10, sigma_growth_window = 0.5 s, sigma_growth_floor = 1.0
        ``||sigma||`` rising strictly at every period for 0.5 s by a factor 10 to at least
        1 is exponential divergence, not a transient: in those scenarios the longest
        strictly rising stretch of ``||sigma||`` lasts 0.38 s, and sliding variables live
        within the boundary layer (0.1-0.2) once sliding. The floor keeps the relative test
        from firing on growth among tiny values (an ISMC starts at ``sigma = 0``).
    deadline = None (= Ts)
        A period's computation must end within the period.
    max_consecutive_misses = 3
        One late period holds the previous torque one more period (zero-order hold),
        harmless; more than three in a row is a controller that no longer keeps up.
    miss_fraction = 0.1, miss_window = 1.0 s
        More than 10 % of the periods of the last second late is systematic overload even
        if never more than three in a row: the effective delay the design assumed is gone.
    link_timeout = 0.02 s
        No fresh measurement for 20 ms (20 periods at 1 kHz, 5 lost packets of ABB's
        250 Hz external-motion interface, whose normal lag is 10-25 ms) is beyond a link's
        jitter: the external controller is flying blind.
    """

    saturation_time: float = 0.05
    saturation_fraction: float = 0.999
    end_stop_margin: float = 0.03
    sigma_max: float = 100.0
    sigma_growth_factor: float = 10.0
    sigma_growth_window: float = 0.5
    sigma_growth_floor: float = 1.0
    deadline: float | None = None
    max_consecutive_misses: int = 3
    miss_fraction: float = 0.1
    miss_window: float = 1.0
    link_timeout: float = 0.02

    def __post_init__(self):
        _number(self, "saturation_time", 0.0)
        _number(self, "saturation_fraction", 0.0, strict=True, maximum=1.0)
        _number(self, "end_stop_margin", 0.0)
        _number(self, "sigma_max", 0.0, strict=True)
        _number(self, "sigma_growth_factor", 1.0, strict=True)
        _number(self, "sigma_growth_window", 0.0, strict=True)
        _number(self, "sigma_growth_floor", 0.0)
        if self.deadline is not None:
            _number(self, "deadline", 0.0, strict=True)
        v = self.max_consecutive_misses
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
            raise ConfigError("FaultLimits.max_consecutive_misses", v, "an integer >= 0")
        _number(self, "miss_fraction", 0.0, maximum=1.0)
        _number(self, "miss_window", 0.0, strict=True)
        _number(self, "link_timeout", 0.0)


#: one-line reason of each default of :class:`FaultLimits`
LIMIT_REASONS = {
    "saturation_time": "held 50 ms at the limit, the joint has lost authority (a transient "
                       "clip lasts a few periods)",
    "saturation_fraction": "a clipped command equals the limit up to rounding",
    "end_stop_margin": "the plant's mechanical stops are 0.03 rad past the software limits",
    "sigma_max": "thesis scenarios peak at ||sigma|| <= 8.3 (3rd order with friction)",
    "sigma_growth_factor": "x10 in a strictly rising window is exponential divergence",
    "sigma_growth_window": "longest strictly rising stretch in thesis scenarios is 0.38 s",
    "sigma_growth_floor": "ignore relative growth among tiny values (ISMC starts at 0)",
    "deadline": "None = Ts: a period's computation must end within the period",
    "max_consecutive_misses": "one late period only holds the torque one more period; "
                              "more than 3 in a row is a controller not keeping up",
    "miss_fraction": "more than 10 % late over the window is systematic overload",
    "miss_window": "1 s: long enough for a rate, short enough to react",
    "link_timeout": "20 ms without a fresh measurement is beyond a link's jitter "
                    "(ABB EGM: 4 ms packets, 10-25 ms lag)",
}


def _number(obj, name: str, minimum: float, strict: bool = False,
            maximum: float | None = None) -> None:
    """Check that field ``name`` of ``obj`` is a finite real number in its range;
    :class:`~opspace.core.errors.ConfigError` (a ValueError) naming field, value and range."""
    v = getattr(obj, name)
    rel = ">" if strict else ">="
    allowed = f"a finite number {rel} {minimum}" + (f" and <= {maximum}" if maximum is not None
                                                    else "")
    label = f"{type(obj).__name__}.{name}"
    if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
        raise ConfigError(label, v, allowed)
    v = float(v)
    if not math.isfinite(v) or (v <= minimum if strict else v < minimum) or (
            maximum is not None and v > maximum):
        raise ConfigError(label, v, allowed)


def periods(time: float, Ts: float) -> int:
    """``round(time / Ts)``: a duration [s] as a whole number of control periods."""
    return int(round(time / Ts))


class FaultMonitor:
    """Per-period fault checks of the experiment (see the module docstring for each check
    and their order).

    Parameters
    ----------
    Ts : control period [s], > 0.
    effort_max : torque limits [N m] (n,), > 0 (the saturation check).
    q_min, q_max : software position limits [rad] (n,); ``+-inf`` for an unlimited joint.
    limits : :class:`FaultLimits` (defaults if None).

    Attributes after each :meth:`check`: :attr:`fault` (what that check returned),
    :attr:`first_fault` (the first fault since :meth:`reset`), and the counters
    ``stale_count``, ``saturation_count`` (n,), ``miss_run``, ``misses_in_window``,
    ``sigma_rising`` (consecutive strict increases of ``||sigma||``).
    """

    def __init__(self, Ts: float, effort_max, q_min, q_max, limits: FaultLimits | None = None):
        if isinstance(Ts, bool) or not isinstance(Ts, int | float | np.integer | np.floating) \
                or not math.isfinite(float(Ts)) or float(Ts) <= 0:
            raise ConfigError("FaultMonitor.Ts", Ts, "a finite number > 0 [s]")
        self.Ts = float(Ts)
        self.effort_max = np.array(effort_max, dtype=float).reshape(-1)
        self.n = self.effort_max.size
        if self.n == 0 or not np.all(np.isfinite(self.effort_max)) \
                or np.any(self.effort_max <= 0):
            raise ConfigError("FaultMonitor.effort_max", effort_max,
                              "a non-empty array of finite numbers > 0 [N m]")
        self.q_min = self._limit_array("q_min", q_min)
        self.q_max = self._limit_array("q_max", q_max)
        if np.any(self.q_min > self.q_max):
            raise ConfigError("FaultMonitor.q_min", q_min, "q_min <= q_max for every joint")
        self.limits = FaultLimits() if limits is None else limits
        if not isinstance(self.limits, FaultLimits):
            raise ConfigError("FaultMonitor.limits", limits, "a FaultLimits or None")
        lim = self.limits
        self.deadline = self.Ts if lim.deadline is None else float(lim.deadline)
        #: saturated periods tolerated in a row (the next one is a fault)
        self.saturation_periods = periods(lim.saturation_time, self.Ts)
        #: periods without a fresh measurement tolerated in a row
        self.link_periods = periods(lim.link_timeout, self.Ts)
        #: periods of the sigma growth window (W; the window holds W + 1 samples)
        self.growth_periods = max(1, periods(lim.sigma_growth_window, self.Ts))
        #: periods of the deadline-miss window (M) and misses tolerated in it
        self.miss_window_periods = max(1, periods(lim.miss_window, self.Ts))
        self.misses_allowed = int(math.floor(lim.miss_fraction * self.miss_window_periods
                                             + 1e-9))
        self.lower = self.q_min - lim.end_stop_margin
        self.upper = self.q_max + lim.end_stop_margin
        self.saturation_level = lim.saturation_fraction * self.effort_max
        self.reset()

    def _limit_array(self, name: str, value) -> np.ndarray:
        a = np.array(value, dtype=float).reshape(-1)
        if a.size == 1 and self.n > 1:
            a = np.full(self.n, float(a[0]))
        if a.shape != (self.n,) or np.any(np.isnan(a)):
            raise ConfigError(f"FaultMonitor.{name}", value,
                              f"({self.n},) numbers (+-inf for an unlimited joint)")
        return a

    def reset(self) -> None:
        """Clear every counter and the recorded faults (a new experiment)."""
        self.stale_count = 0
        self.saturation_count = np.zeros(self.n, dtype=int)
        self.miss_run = 0
        self._miss_window: deque[bool] = deque(maxlen=self.miss_window_periods)
        self.misses_in_window = 0
        self._sigma_norms: deque[float] = deque(maxlen=self.growth_periods + 1)
        self.sigma_rising = 0
        self.fault: Fault | None = None
        self.first_fault: Fault | None = None

    # -- the per-period check -------------------------------------------------------------
    def check(self, t: float, meas_q, meas_qd, fresh: bool, tau, sigma=None,
              compute_time: float | None = None, at_end_stop: bool = False) -> Fault | None:
        """Run every check for the period at time ``t`` [s]; the first fault found in
        :data:`CHECK_ORDER`, or None.

        ``meas_q``, ``meas_qd``: the measurement used this period (n,); ``fresh``: it is new
        this period (its sequence number or time stamp advanced); ``tau``: the torque command
        (n,); ``sigma``: the controller's sliding variable (any length) or None;
        ``compute_time``: the controller's compute time this period [s] or None (not
        measured); ``at_end_stop``: the plant reported an end-stop contact this period.
        """
        q = self._vector("meas_q", meas_q)
        qd = self._vector("meas_qd", meas_qd)
        u = self._vector("tau", tau)
        found = {
            "link_lost": self._check_link(t, fresh),
            "non_finite_measurement": self._check_measurement(t, q, qd),
            "non_finite_command": self._check_command(t, u),
            "end_stop": self._check_end_stop(t, q, at_end_stop),
            "torque_saturation": self._check_saturation(t, u),
            "sliding_divergence": self._check_sigma(t, sigma),
            "missed_deadline": self._check_deadline(t, compute_time),
        }
        fault = next((found[k] for k in CHECK_ORDER if found[k] is not None), None)
        self.fault = fault
        if fault is not None and self.first_fault is None:
            self.first_fault = fault
        return fault

    def _vector(self, name: str, value) -> np.ndarray:
        a = np.asarray(value, dtype=float).reshape(-1)
        if a.shape != (self.n,):
            raise ValueError(f"{name}: shape {np.shape(value)}, expected ({self.n},)")
        return a

    # -- the checks (each updates its counters, then returns a Fault or None) ------------
    def _check_link(self, t, fresh) -> Fault | None:
        self.stale_count = 0 if fresh else self.stale_count + 1
        if self.stale_count > self.link_periods:
            return Fault("link_lost", t, f"no fresh measurement for {self.stale_count} "
                         f"periods (> {self.link_periods} = link_timeout "
                         f"{self.limits.link_timeout:g} s)")
        return None

    @staticmethod
    def _non_finite(name: str, a: np.ndarray) -> str | None:
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size == 0:
            return None
        return f"{name}[{', '.join(str(int(j)) for j in bad)}] = " \
               f"{', '.join(repr(float(a[j])) for j in bad)}"

    def _check_measurement(self, t, q, qd) -> Fault | None:
        parts = [p for p in (self._non_finite("q", q), self._non_finite("qd", qd)) if p]
        return Fault("non_finite_measurement", t, "; ".join(parts)) if parts else None

    def _check_command(self, t, u) -> Fault | None:
        msg = self._non_finite("tau", u)
        return Fault("non_finite_command", t, msg) if msg else None

    def _check_end_stop(self, t, q, at_end_stop) -> Fault | None:
        with np.errstate(invalid="ignore"):
            beyond = np.flatnonzero((q > self.upper) | (q < self.lower))
        if beyond.size:
            j = int(beyond[0])
            side, stop = ("upper", self.upper[j]) if q[j] > self.upper[j] \
                else ("lower", self.lower[j])
            return Fault("end_stop", t, f"joint {j} at q = {q[j]:.6g} rad beyond its {side} "
                         f"stop {stop:.6g} rad (limit +- margin "
                         f"{self.limits.end_stop_margin:g})")
        if at_end_stop:
            return Fault("end_stop", t, "the plant reported an end-stop contact")
        return None

    def _check_saturation(self, t, u) -> Fault | None:
        with np.errstate(invalid="ignore"):
            sat = np.abs(u) >= self.saturation_level
        self.saturation_count = np.where(sat, self.saturation_count + 1, 0)
        over = np.flatnonzero(self.saturation_count > self.saturation_periods)
        if over.size:
            j = int(over[0])
            return Fault("torque_saturation", t, f"joint {j} at |tau| >= "
                         f"{self.saturation_level[j]:.6g} N m for {self.saturation_count[j]} "
                         f"periods (> {self.saturation_periods} = saturation_time "
                         f"{self.limits.saturation_time:g} s)")
        return None

    def _check_sigma(self, t, sigma) -> Fault | None:
        if sigma is None:
            self._sigma_norms.clear()
            self.sigma_rising = 0
            return None
        s = np.asarray(sigma, dtype=float).reshape(-1)
        norm = float(np.linalg.norm(s)) if s.size else 0.0
        if not math.isfinite(norm) or not np.all(np.isfinite(s)):
            self._sigma_norms.clear()
            self.sigma_rising = 0
            return Fault("sliding_divergence", t, "non-finite sigma")
        prev = self._sigma_norms[-1] if self._sigma_norms else None
        self.sigma_rising = self.sigma_rising + 1 if prev is not None and norm > prev else 0
        self._sigma_norms.append(norm)
        lim = self.limits
        if norm > lim.sigma_max:
            return Fault("sliding_divergence", t,
                         f"||sigma|| = {norm:.6g} > sigma_max {lim.sigma_max:g}")
        W = self.growth_periods
        if self.sigma_rising >= W and norm >= lim.sigma_growth_floor:
            first = self._sigma_norms[0]  # W periods ago (the deque holds W + 1 samples)
            if norm >= lim.sigma_growth_factor * first:
                return Fault("sliding_divergence", t,
                             f"||sigma|| rose strictly for {W} periods from {first:.6g} to "
                             f"{norm:.6g} (factor >= {lim.sigma_growth_factor:g}, "
                             f"window {lim.sigma_growth_window:g} s)")
        return None

    def _check_deadline(self, t, compute_time) -> Fault | None:
        if compute_time is None:
            return None
        ct = float(compute_time)
        miss = not (ct <= self.deadline)  # a NaN compute time counts as a miss
        self.miss_run = self.miss_run + 1 if miss else 0
        if len(self._miss_window) == self._miss_window.maxlen and self._miss_window[0]:
            self.misses_in_window -= 1
        self._miss_window.append(miss)
        self.misses_in_window += int(miss)
        K = self.limits.max_consecutive_misses
        if self.miss_run > K:
            return Fault("missed_deadline", t, f"compute time over the deadline "
                         f"{self.deadline:.6g} s for {self.miss_run} periods in a row (> {K})")
        if self.misses_in_window > self.misses_allowed:
            return Fault("missed_deadline", t, f"{self.misses_in_window} of the last "
                         f"{len(self._miss_window)} periods over the deadline "
                         f"{self.deadline:.6g} s (> {self.misses_allowed} = miss_fraction "
                         f"{self.limits.miss_fraction:g} of {self.miss_window_periods})")
        return None

