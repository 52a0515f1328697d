"""Finite state machine of the experiment on the robot (thesis chapter 6, figure 6.3;
docs/equations.md §15.1).

Pure logic, no simulation: the experiment loop calls :meth:`ExperimentStateMachine.update`
once per control period with an :class:`Inputs` and acts on the state it returns.

States (:class:`State`) and who drives the robot in each:

=============  ============================================================================
INIT           nothing yet; left at the first update.
MOVE_TO_START  "open loop": the robot's own controller (joint PID) follows the online
               trajectory generation (OTG) to ``q_start``.
SETTLE         the robot's controller holds ``q_start`` until the arm is there and still.
HANDOVER       the PID gains ramp from 1 to 0 over ``handover_time``; the external
               impedance controller drives the torque feed-forward channel ``tau_fw``.
IMPEDANCE      "closed loop": the external controller alone, for ``experiment_duration``.
RETURN         the PID gains ramp back from 0 to 1 over ``return_time``, holding the
               position at the start of RETURN, the external controller still on.
DONE           the robot's controller holds the position; the program ends.
SAFE_HOLD      after a fault, from any state: the robot's controller holds the position
               (``safe_hold_mode == "hold"``) or, if the fault is ``link_lost``, makes a
               damped stop (``"damped"``). At once, no ramp: a fault does not wait.
=============  ============================================================================

The transitions are data (:data:`TRANSITIONS`, printable with :func:`format_transitions`).
Each update makes at most one transition, checked in this order:

1. a fault: ``inputs.fault`` is not None, or ``inputs.link_ok`` is False (then the machine
   records a ``Fault("link_lost", t, "link_ok is False")``, ahead of ``inputs.fault`` if
   both, as in the monitor's order) -> SAFE_HOLD, from any state;
2. the state's normal condition (the next state of the experiment);
3. the state's timeout (MOVE_TO_START, SETTLE, HANDOVER, RETURN) -> SAFE_HOLD with a
   ``Fault("timeout", ...)``: a condition met within its time wins over the timeout.

A timeout is a :class:`~opspace.experiment.faults.Fault` of kind ``"timeout"``
(:data:`~opspace.experiment.faults.MACHINE_FAULT_KINDS`), so :attr:`~ExperimentStateMachine.fault`
is always a Fault. SAFE_HOLD is absorbing: only :meth:`~ExperimentStateMachine.reset`
leaves it. Faults arriving in SAFE_HOLD are appended to :attr:`~ExperimentStateMachine.faults`
(the first stays :attr:`~ExperimentStateMachine.fault`); a later ``link_lost`` turns a
``"hold"`` into a ``"damped"`` one (a hold needs the link no more than a damped stop does, but
the safe hold must not be weaker than what the newest fault asks for).

Whether the arm is at the start is computed by the machine from the measured ``q``, ``qd``
(:meth:`~ExperimentStateMachine.at_start`): ``max |q - q_start| <= settle_pos_tol`` and
``max |qd| <= settle_speed_tol``; SETTLE -> HANDOVER needs it continuously for
``settle_dwell``. The end of the gain ramps is reported by the robot-side controller
(``inputs.handover_done``, ``inputs.return_done``) or, left None, timed by the machine
(``handover_time``, ``return_time``; :meth:`~ExperimentStateMachine.pid_gain_scale` is the
schedule). The experiment's end is timed by the machine (``experiment_duration``).

Times compare with a tolerance :data:`TIME_EPS` (1e-9 s) so that sums of periods (``k * Ts``
in floating point) meet their thresholds: a duration is over at ``elapsed >= d - TIME_EPS``,
a timeout fires at ``elapsed > timeout + TIME_EPS``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

import numpy as np

from ..core.errors import ConfigError
from .faults import Fault

#: tolerance of time comparisons [s]
TIME_EPS = 1e-9


#: faults kept in :attr:`ExperimentStateMachine.faults` (a persisting fault arrives every
#: period in SAFE_HOLD; the first ones say what happened)
MAX_FAULTS = 100


class State(Enum):
    """States of the experiment (figure 6.3)."""

    INIT = "init"
    MOVE_TO_START = "move_to_start"
    SETTLE = "settle"
    HANDOVER = "handover"
    IMPEDANCE = "impedance"
    RETURN = "return"
    DONE = "done"
    SAFE_HOLD = "safe_hold"


class Transition(NamedTuple):
    """A row of the transition table: ``(source, target, condition, description)``."""

    source: State
    target: State
    condition: str
    description: str


_FAULT_DESCRIPTION = ("inputs.fault is not None or inputs.link_ok is False: the robot's "
                      "controller holds the position (a damped stop if link_lost)")

#: the transition table, as data
TRANSITIONS: tuple[Transition, ...] = (
    Transition(State.INIT, State.MOVE_TO_START, "start",
               "first update: the robot's controller (joint PID) starts the OTG move to "
               "q_start (open loop)"),
    Transition(State.MOVE_TO_START, State.SETTLE, "otg_done",
               "inputs.otg_done: the trajectory generator has reached the end of its "
               "trajectory to q_start"),
    Transition(State.SETTLE, State.HANDOVER, "settled",
               "max abs(q - q_start) <= settle_pos_tol and max abs(qd) <= settle_speed_tol, "
               "continuously for settle_dwell; the PID gains start ramping to zero"),
    Transition(State.HANDOVER, State.IMPEDANCE, "handover_done",
               "inputs.handover_done (or, if None, handover_time in HANDOVER): the PID "
               "gains are zero, the external controller alone drives tau_fw (closed loop)"),
    Transition(State.IMPEDANCE, State.RETURN, "experiment_done",
               "experiment_duration in IMPEDANCE: the PID gains ramp back up, holding the "
               "position"),
    Transition(State.RETURN, State.DONE, "return_done",
               "inputs.return_done (or, if None, return_time in RETURN): the robot's "
               "controller holds the position alone; the program ends"),
    Transition(State.MOVE_TO_START, State.SAFE_HOLD, "timeout",
               "move_timeout in MOVE_TO_START without otg_done"),
    Transition(State.SETTLE, State.SAFE_HOLD, "timeout",
               "settle_timeout in SETTLE without settling"),
    Transition(State.HANDOVER, State.SAFE_HOLD, "timeout",
               "ramp_timeout in HANDOVER without handover_done"),
    Transition(State.RETURN, State.SAFE_HOLD, "timeout",
               "ramp_timeout in RETURN without return_done"),
) + tuple(Transition(s, State.SAFE_HOLD, "fault", _FAULT_DESCRIPTION)
          for s in State if s is not State.SAFE_HOLD)

#: the normal (non-fault, non-timeout) transition out of each state that has one
_NEXT = {tr.source: tr for tr in TRANSITIONS if tr.condition not in ("fault", "timeout")}


def format_transitions(transitions=TRANSITIONS) -> str:
    """The transition table as a Markdown table (for documentation and reports)."""
    rows = ["| from | to | condition | description |", "|---|---|---|---|"]
    rows += [f"| {tr.source.name} | {tr.target.name} | {tr.condition} | {tr.description} |"
             for tr in transitions]
    return "\n".join(rows)


@dataclass(frozen=True)
class MachineConfig:
    """Tolerances and times of the :class:`ExperimentStateMachine` (SI units).

    settle_pos_tol [rad] = 0.005: "at the start" position tolerance, per joint (5 mrad,
        ~2.5 mm at the YuMi's 0.5 m reach: small against the experiment's motions).
    settle_speed_tol [rad/s] = 0.01: "still" speed tolerance, per joint.
    settle_dwell [s] = 0.2: how long the arm must be at the start and still, without a
        break, before the hand-over (a passing zero of an oscillation does not count).
    handover_time [s] = 0.5: the PID gain ramp 1 -> 0 (0: switch at once).
    experiment_duration [s] = 10.0: time in IMPEDANCE.
    return_time [s] = 0.5: the PID gain ramp 0 -> 1 at the end (0: switch at once).
    move_timeout [s] = 30.0: longest time in MOVE_TO_START (the OTG move).
    settle_timeout [s] = 5.0: longest time in SETTLE; > settle_dwell.
    ramp_timeout [s] = 2.0: longest time in HANDOVER and in RETURN; > handover_time and
        > return_time.

    Invalid values raise :class:`~opspace.core.errors.ConfigError` (a ValueError) naming the
    field, the value and what is allowed.
    """

    settle_pos_tol: float = 0.005
    settle_speed_tol: float = 0.01
    settle_dwell: float = 0.2
    handover_time: float = 0.5
    experiment_duration: float = 10.0
    return_time: float = 0.5
    move_timeout: float = 30.0
    settle_timeout: float = 5.0
    ramp_timeout: float = 2.0

    def __post_init__(self):
        for name, strict in (("settle_pos_tol", True), ("settle_speed_tol", True),
                             ("settle_dwell", False), ("handover_time", False),
                             ("experiment_duration", True), ("return_time", False),
                             ("move_timeout", True), ("settle_timeout", True),
                             ("ramp_timeout", True)):
            self._number(name, strict)
        if not self.settle_timeout > self.settle_dwell:
            self._fail("settle_timeout", f"> settle_dwell = {self.settle_dwell:g}")
        longest = max(self.handover_time, self.return_time)
        if not self.ramp_timeout > longest:
            self._fail("ramp_timeout", f"> max(handover_time, return_time) = {longest:g}")

    def _number(self, name: str, strict: bool) -> None:
        v = getattr(self, name)
        ok = not isinstance(v, bool) and isinstance(v, int | float | np.integer | np.floating)
        if ok:
            f = float(v)
            ok = math.isfinite(f) and (f > 0 if strict else f >= 0)
        if not ok:
            self._fail(name, "> 0" if strict else ">= 0")

    def _fail(self, name: str, rule: str) -> None:
        raise ConfigError(f"MachineConfig.{name}", getattr(self, name),
                          f"a finite number [s, rad or rad/s] {rule}")


@dataclass
class Inputs:
    """What the experiment loop gives :meth:`ExperimentStateMachine.update` each period.

    q [rad], qd [rad/s] : the measured joint state (n,), or None (then the arm does not
        count as at the start).
    otg_done : the trajectory generator has finished its trajectory to ``q_start``.
    handover_done : the robot-side controller reports its gain ramp to zero finished; None:
        the machine times it (``handover_time``).
    return_done : likewise for the ramp back up; None: ``return_time``.
    fault : a fault found this period (:meth:`opspace.experiment.faults.FaultMonitor.check`),
        or None.
    link_ok : False when the link to the robot is declared lost (a ``link_lost`` fault).
    """

    q: np.ndarray | None = None
    qd: np.ndarray | None = None
    otg_done: bool = False
    handover_done: bool | None = None
    return_done: bool | None = None
    fault: Fault | None = None
    link_ok: bool = True


class HistoryEntry(NamedTuple):
    """A transition made: time [s], source, target, reason and the table's condition.
    ``reason`` is the condition for a normal transition, the fault's kind (``"timeout"``
    for a timeout) for one to SAFE_HOLD."""

    t: float
    source: State
    target: State
    reason: str
    condition: str


class ExperimentStateMachine:
    """The experiment of figure 6.3 as an explicit state machine (module docstring).

    Parameters
    ----------
    q_start : start configuration [rad] (n,).
    config : :class:`MachineConfig` (defaults if None).

    Attributes: :attr:`state`, :attr:`history` (list of :class:`HistoryEntry`),
    :attr:`fault` (first fault, None unless in SAFE_HOLD), :attr:`faults` (all faults
    received in SAFE_HOLD, the first included), :attr:`safe_hold_mode` (None, ``"hold"`` or
    ``"damped"``), :attr:`hold_position` (the last finite measured ``q`` when RETURN or
    SAFE_HOLD was entered, or None), :attr:`changed` (the last update made a transition).
    """

    TRANSITIONS = TRANSITIONS

    def __init__(self, q_start, config: MachineConfig | None = None):
        q0 = np.array(q_start, dtype=float)
        if q0.ndim != 1 or q0.size == 0 or not np.all(np.isfinite(q0)):
            raise ConfigError("q_start", q_start, "a non-empty 1-D array of finite numbers [rad]")
        self.q_start = q0
        self.n = q0.size
        self.config = MachineConfig() if config is None else config
        if not isinstance(self.config, MachineConfig):
            raise ConfigError("config", config, "a MachineConfig or None")
        self.reset()

    def reset(self) -> None:
        """Back to INIT with an empty history (the only way out of SAFE_HOLD)."""
        self.state = State.INIT
        self.history: list[HistoryEntry] = []
        self.fault: Fault | None = None
        self.faults: list[Fault] = []
        self.safe_hold_mode: str | None = None
        self.hold_position: np.ndarray | None = None
        self.changed = False
        self._t_first: float | None = None
        self._t_last: float | None = None
        self._t_enter: float | None = None
        self._settled_since: float | None = None
        self._last_q: np.ndarray | None = None

    # -- queries --------------------------------------------------------------------------
    def time_in_state(self, t: float) -> float:
        """Time [s] since the current state was entered (0 before the first update)."""
        return 0.0 if self._t_enter is None else float(t) - self._t_enter

    def at_start(self, q, qd) -> bool:
        """``max|q - q_start| <= settle_pos_tol`` and ``max|qd| <= settle_speed_tol``
        (False if ``q`` or ``qd`` is None or not finite)."""
        if q is None or qd is None:
            return False
        q = self._vector("q", q)
        qd = self._vector("qd", qd)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            return False
        c = self.config
        return bool(np.max(np.abs(q - self.q_start)) <= c.settle_pos_tol
                    and np.max(np.abs(qd)) <= c.settle_speed_tol)

    @property
    def closed_loop(self) -> bool:
        """The external controller drives ``tau_fw`` (HANDOVER, IMPEDANCE, RETURN)."""
        return self.state in (State.HANDOVER, State.IMPEDANCE, State.RETURN)

    @property
    def finished(self) -> bool:
        """The program has ended (DONE or SAFE_HOLD)."""
        return self.state in (State.DONE, State.SAFE_HOLD)

    def pid_gain_scale(self, t: float) -> float:
        """The machine's schedule of the robot PID's gain weight at time ``t`` [s]: 1 in the
        open-loop states, DONE and SAFE_HOLD; linear 1 -> 0 over ``handover_time`` in
        HANDOVER; 0 in IMPEDANCE; linear 0 -> 1 over ``return_time`` in RETURN."""
        c, s, dt = self.config, self.state, self.time_in_state(t)
        if s is State.HANDOVER:
            return 0.0 if c.handover_time == 0 else float(np.clip(1 - dt / c.handover_time,
                                                                   0.0, 1.0))
        if s is State.IMPEDANCE:
            return 0.0
        if s is State.RETURN:
            return 1.0 if c.return_time == 0 else float(np.clip(dt / c.return_time, 0.0, 1.0))
        return 1.0

    def timeline(self, t_end: float | None = None) -> list[tuple[float, float, State]]:
        """``[(t_start, t_end, state)]`` of the states visited, in order, for plotting; the
        last one ends at ``t_end`` (default: the last update's time). Empty before the first
        update. A state left in the update that entered it has ``t_start == t_end``."""
        if self._t_first is None:
            return []
        out, t0, state = [], self._t_first, State.INIT
        for h in self.history:
            out.append((t0, h.t, state))
            t0, state = h.t, h.target
        out.append((t0, self._t_last if t_end is None else float(t_end), state))
        return out

    # -- the per-period update ------------------------------------------------------------
    def update(self, t: float, inputs: Inputs) -> State:
        """Advance by one control period at time ``t`` [s] (non-decreasing) with
        ``inputs``; at most one transition; returns the (new) state."""
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"t = {t!r}: a finite time [s]")
        if self._t_last is not None and t < self._t_last:
            raise ValueError(f"t = {t!r}: must not decrease (last update at {self._t_last!r})")
        if self._t_first is None:
            self._t_first = self._t_enter = t
        self._t_last = t
        self.changed = False
        if inputs.q is not None:
            q = self._vector("inputs.q", inputs.q)
            if np.all(np.isfinite(q)):
                self._last_q = q.copy()

        now = self._faults_now(t, inputs)
        if self.state is State.SAFE_HOLD:
            self.faults.extend(now[:max(0, MAX_FAULTS - len(self.faults))])  # bounded
            if any(f.kind == "link_lost" for f in now):
                self.safe_hold_mode = "damped"
            return self.state
        if now:
            self._to_safe_hold(t, now, "fault")
            return self.state

        tr = _NEXT.get(self.state)
        if tr is not None and self._condition(t, tr.condition, inputs):
            self._go(t, tr.target, tr.condition, tr.condition, inputs)
            return self.state

        timeout = self._timeout()
        if timeout is not None and self.time_in_state(t) > timeout[1] + TIME_EPS:
            name, limit = timeout
            self._to_safe_hold(t, [Fault("timeout", t, f"{self.state.name}: {name} = "
                                         f"{limit:g} s exceeded")], "timeout")
        return self.state

    # -- internals ------------------------------------------------------------------------
    def _vector(self, name: str, value) -> np.ndarray:
        a = np.asarray(value, dtype=float).reshape(-1)
        if a.shape != (self.n,):
            raise ValueError(f"{name}: shape {np.shape(value)}, expected ({self.n},)")
        return a

    def _timeout(self) -> tuple[str, float] | None:
        c = self.config
        return {State.MOVE_TO_START: ("move_timeout", c.move_timeout),
                State.SETTLE: ("settle_timeout", c.settle_timeout),
                State.HANDOVER: ("ramp_timeout", c.ramp_timeout),
                State.RETURN: ("ramp_timeout", c.ramp_timeout)}.get(self.state)

    def _condition(self, t: float, name: str, inputs: Inputs) -> bool:
        c, dt = self.config, self.time_in_state(t)
        if name == "start":
            return True
        if name == "otg_done":
            return bool(inputs.otg_done)
        if name == "settled":
            if not self.at_start(inputs.q, inputs.qd):
                self._settled_since = None
                return False
            if self._settled_since is None:
                self._settled_since = t
            return t - self._settled_since >= c.settle_dwell - TIME_EPS
        if name == "handover_done":
            if inputs.handover_done is not None:
                return bool(inputs.handover_done)
            return dt >= c.handover_time - TIME_EPS
        if name == "experiment_done":
            return dt >= c.experiment_duration - TIME_EPS
        if name == "return_done":
            if inputs.return_done is not None:
                return bool(inputs.return_done)
            return dt >= c.return_time - TIME_EPS
        raise AssertionError(f"no condition {name!r}")  # pragma: no cover

    def _go(self, t: float, target: State, reason: str, condition: str,
            inputs: Inputs | None) -> None:
        self.history.append(HistoryEntry(t, self.state, target, reason, condition))
        self.state = target
        self._t_enter = t
        self.changed = True
        self._settled_since = None
        if target is State.SETTLE and inputs is not None \
                and self.at_start(inputs.q, inputs.qd):
            self._settled_since = t  # the dwell may start in the period that enters SETTLE
        if target in (State.RETURN, State.SAFE_HOLD):
            self.hold_position = None if self._last_q is None else self._last_q.copy()

    @staticmethod
    def _faults_now(t: float, inputs: Inputs) -> list[Fault]:
        """This period's faults: a lost link (``link_ok`` False) first, as in the
        monitor's CHECK_ORDER, then ``inputs.fault``."""
        now = []
        if inputs.fault is not None:
            if not isinstance(inputs.fault, Fault):
                raise TypeError(f"inputs.fault = {inputs.fault!r}: a Fault or None")
            now.append(inputs.fault)
        if not inputs.link_ok and not any(f.kind == "link_lost" for f in now):
            now.insert(0, Fault("link_lost", t, "link_ok is False"))
        return now

    def _to_safe_hold(self, t: float, faults: list[Fault], condition: str) -> None:
        self.fault = faults[0]
        self.faults = list(faults)
        damped = any(f.kind == "link_lost" for f in faults)
        self.safe_hold_mode = "damped" if damped else "hold"
        self._go(t, State.SAFE_HOLD, self.fault.kind, condition, None)
