"""The experiment of thesis chapter 6 (figure 6.3) around any controller:
:class:`ExperimentController`.

It is the program on the external PC. Each control period it reads the measurement, runs
the :class:`~opspace.experiment.state_machine.ExperimentStateMachine` with the
:class:`~opspace.experiment.faults.FaultMonitor`'s verdict, commands the robot's own joint
controller (:class:`~opspace.plant.robot_controller.RobotSideController`, inside the plant)
and returns the torque feed-forward ``tau_fw`` [N m] (n,) that goes through the robot's
delay line and filter:

* MOVE_TO_START: the robot's PID tracks a Ruckig trajectory (:class:`JointTrajectory`) from
  where the arm is to ``q_start``; ``tau_fw = 0``.
* SETTLE: the PID holds ``q_start``; the arm's weight is handed over to the channel: over
  ``settle_dwell`` the PID's gravity share falls 1 -> 0 while ``tau_fw`` rises 0 -> the
  controller's hold command (its model's gravity through its filter model), so that at the
  hand-over the channel is in the state the controller's filter estimate assumes.
* HANDOVER: the controller is reset (its impedance starts here) and drives ``tau_fw``; the
  PID's gains ramp 1 -> 0 over ``handover_time`` (bumpless: no torque step).
* IMPEDANCE: the controller alone (the PID's gains zero).
* RETURN: the PID takes over again, holding the pose of that moment, its weight ramping
  0 -> 1 over ``return_time`` while ``tau_fw`` is the controller's torque scaled by the
  complement; DONE: the PID holds, ``tau_fw = 0``.
* SAFE_HOLD (any state, on a fault): ``"hold"``: the PID holds the last finite measured
  pose within the end stops (``[q_min - margin, q_max + margin]``: a reading beyond them, a
  joint pressing into its stop or an encoder glitch, is not a pose to hold); the arm's
  weight stays split between the PID's gravity and the channel as it was (``tau_fw`` the
  channel's share of the hold command there), so the switch does not depend on what the
  controller did; ``"damped"`` (the link is lost): the robot's controller alone brakes the
  arm (``-kd qd`` plus its gravity), ``tau_fw = 0``. A link lost during a ``"hold"`` turns
  it into the damped stop (event ``{"kind": "safe_hold_mode", "from": "hold", "to":
  "damped"}``).

A non-finite torque is never returned: the command is checked before it leaves, and a
non-finite one is a ``non_finite_command`` fault whose safe-hold command is sent instead.
Stale measurements (a stamp that does not advance: the link delivered nothing new) are
allowed, unlike :class:`~opspace.control.base.Controller`'s contract: they are counted by
the monitor (``link_lost`` after ``link_timeout``), the controller is not stepped on them
and the last command is held.

The robot's controller lives in the plant and is commanded here directly, as over a
working link; with the link lost the robot would brake by itself, which the damped hold
stands for.
Equations: docs/equations.md §15.3.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..control.base import Controller, EventLog
from ..control.hold import hold_command
from ..core.measurement import Measurement
from ..plant.robot_controller import RobotSideController
from .faults import FaultLimits, FaultMonitor
from .otg import JointTrajectory
from .state_machine import ExperimentStateMachine, Inputs, MachineConfig, State

#: the state's number in the logged signal ``state`` (its Enum order)
STATE_INDEX = {s: i for i, s in enumerate(State)}


class ExperimentController(Controller):
    """The experiment program around ``inner`` (module docstring).

    Parameters
    ----------
    inner : the external controller (any :class:`Controller`), reset at the hand-over.
    robot : the robot's own joint controller, the plant's ``robot_controller``.
    q_start : start pose of the impedance phase [rad] (n,).
    machine : :class:`MachineConfig`; limits : :class:`FaultLimits`.
    otg_limits : ``(v_max, a_max, j_max)`` of the move to ``q_start`` [rad/s, rad/s^2,
        rad/s^3], scalars or (n,).
    monitor_deadline : hand the monitor the controller's compute time (real-time runs);
        False in simulation, which is not real time.
    """

    name = "experiment"

    def __init__(self, inner: Controller, robot: RobotSideController, q_start,
                 machine: MachineConfig | None = None, limits: FaultLimits | None = None,
                 otg_limits=(1.0, 2.0, 20.0), monitor_deadline: bool = False):
        super().__init__(inner.model, inner.Ts)
        self.inner, self.robot = inner, robot
        self.q_start = np.array(q_start, dtype=float)
        self.machine = ExperimentStateMachine(self.q_start, machine)
        m = self.model
        self.monitor = FaultMonitor(self.Ts, m.effort_max, m.q_min, m.q_max, limits)
        self.otg_limits = tuple(np.broadcast_to(np.asarray(x, dtype=float), (self.n,)).copy()
                                for x in otg_limits)
        self.monitor_deadline = bool(monitor_deadline)
        self.otg: JointTrajectory | None = None
        self.t_impedance: float | None = None  # when the controller took over [s]

    @property
    def events(self) -> EventLog:
        """The machine's events (state transitions, faults) and the controller's, merged
        (the controller clears its own at the hand-over's reset)."""
        inner = self.inner.events
        out = EventLog(maxlen=self._own.maxlen + inner.maxlen)
        out.extend(self._own)
        out.extend(inner)
        out.total = self._own.total + inner.total
        return out

    @events.setter
    def events(self, log: EventLog) -> None:
        self._own = log

    def signal_shapes(self) -> dict[str, tuple[int, ...]]:
        return {**self.inner.signal_shapes(), "state": (), "pid_weight": (),
                "gravity_share": ()}

    # -- the step contract, with stale measurements allowed --------------------------------
    def step(self, meas: Measurement) -> np.ndarray:
        """This period's ``tau_fw`` [N m] (n,); a measurement whose stamp does not advance
        is stale (see the module docstring), not a contract error."""
        if self._t_last is None:
            return super().step(meas)  # the contract's "step before reset" error
        t = getattr(meas, "t", None)
        # the first step may carry the reset's stamp (the contract's rule): fresh, and the
        # period of the reset itself (the clock counts periods from the reset's stamp)
        first = not self._stepped
        fresh = (isinstance(t, int | float | np.floating) and not isinstance(t, bool)
                 and math.isfinite(t) and self._shape_ok(meas)
                 and (t > self._t_last or (first and t == self._t_last)))
        if not (first and fresh and t == self._t_last):
            self._k += 1
        self._clock = self._t0 + self._k * self.Ts
        if fresh:
            self._t_last, self._stepped = float(t), True
        return self._period(meas, fresh)

    def _step(self, meas: Measurement, dt: float) -> np.ndarray:  # pragma: no cover
        return self._period(meas, True)  # (step() above does not call it)

    def _reset(self, meas: Measurement) -> None:
        self.machine.reset()
        self.monitor.reset()
        self.robot.reset()
        self.robot.set_mode("position", meas.t)
        self.robot.set_setpoint(meas.q)
        self._t0, self._k = float(meas.t), 0
        self._clock = self._t0
        self._tau = np.zeros(self.n)
        self._hold_cmd = np.zeros(self.n)
        self._share = 0.0  # the channel's share of the arm's weight (SETTLE's ramp)
        self._compute: float | None = None
        self.otg, self.t_impedance = None, None
        self.signals = {k: np.zeros(s) for k, s in self.signal_shapes().items()}
        self._last_meas = meas
        self._own.clear()
        self.machine.update(meas.t, Inputs(q=meas.q, qd=meas.qd))
        self._own.append({"t": float(meas.t), "kind": "state", "from": "INIT",
                            "to": self.machine.state.name, "reason": "start"})
        self._enter(meas.t, meas)

    # -- one period ---------------------------------------------------------------------------
    def _period(self, meas: Measurement, fresh: bool) -> np.ndarray:
        t = self._clock
        if fresh:
            self._last_meas = meas
        finite = fresh and bool(np.all(np.isfinite(meas.q)) and np.all(np.isfinite(meas.qd)))
        tau = self._command(t, meas, fresh, finite)
        sigma = self.inner.signals.get("sigma") if self.machine.closed_loop else None
        fault = self.monitor.check(t, meas.q, meas.qd, fresh, tau, sigma=sigma,
                                   compute_time=self._compute if self.monitor_deadline
                                   else None)
        rob = self.robot
        mon = self.monitor
        # a pose to hold: finite and within the end stops (not one the end-stop check
        # refuses), else the machine keeps the last one that was
        holdable = finite and bool(np.all(meas.q >= mon.lower) and np.all(meas.q <= mon.upper))
        mode = self.machine.safe_hold_mode
        state = self.machine.update(t, Inputs(
            q=meas.q if holdable else None, qd=meas.qd if holdable else None,
            otg_done=self.otg is not None and self.otg.done, fault=fault))
        if not self.machine.changed and state is State.SAFE_HOLD \
                and self.machine.safe_hold_mode != mode:  # hold -> damped: the link is lost
            self._own.append({"t": t, "kind": "safe_hold_mode", "from": mode,
                              "to": self.machine.safe_hold_mode, "fault": "link_lost"})
            self._enter(t, meas)
            tau = self._safe_command(meas)
        if self.machine.changed:
            h = self.machine.history[-1]
            ev = {"t": t, "kind": "state", "from": h.source.name, "to": h.target.name,
                  "reason": h.reason}
            if state is State.SAFE_HOLD and self.machine.fault is not None:
                ev.update(fault=self.machine.fault.kind, detail=self.machine.fault.detail,
                          mode=self.machine.safe_hold_mode)
            self._own.append(ev)
            self._enter(t, meas)
            if state is State.SAFE_HOLD:
                tau = self._safe_command(meas)
        if not np.all(np.isfinite(tau)):  # never leaves (the monitor has seen it above)
            tau = self._safe_command(meas)
        self._tau = tau
        self.signals["state"] = np.asarray(float(STATE_INDEX[state]))
        self.signals["pid_weight"] = np.asarray(rob.blend(t))
        self.signals["gravity_share"] = np.asarray(rob.gravity_scale)
        return tau

    def _command(self, t: float, meas: Measurement, fresh: bool, finite: bool) -> np.ndarray:
        """The command of the present state (before this period's transition)."""
        s, rob, c = self.machine.state, self.robot, self.machine.config
        self._compute = None
        if s is State.MOVE_TO_START:
            q, qd, _ = self.otg.step()
            rob.set_setpoint(q, qd)
            return np.zeros(self.n)
        if s is State.SETTLE:
            dwell = c.settle_dwell
            self._share = 1.0 if dwell == 0 else min(1.0, self.machine.time_in_state(t) / dwell)
            rob.gravity_scale = 1.0 - self._share
            return self._share * self._hold_cmd
        if s in (State.HANDOVER, State.IMPEDANCE, State.RETURN):
            if not fresh:
                return self._tau  # nothing new: hold the last command
            if not finite:
                return np.full(self.n, np.nan)  # a fault; replaced before it leaves
            c0 = time.perf_counter()
            tau = self.inner.step(meas)
            self._compute = time.perf_counter() - c0
            for k in self.inner.signal_shapes():
                self.signals[k] = self.inner.signals[k]
            if s is State.RETURN:
                w = rob.blend(t)
                rob.gravity_scale = w
                tau = (1.0 - w) * tau
            return tau
        if s is State.SAFE_HOLD:
            return self._tau if self.machine.safe_hold_mode == "hold" else np.zeros(self.n)
        return np.zeros(self.n)  # INIT, DONE

    def _enter(self, t: float, meas: Measurement) -> None:
        """What entering the machine's (new) state commands."""
        s, rob, c = self.machine.state, self.robot, self.machine.config
        if s is State.MOVE_TO_START:
            self.otg = JointTrajectory(meas.q, meas.qd, self.q_start, *self.otg_limits,
                                       self.Ts)
        elif s is State.SETTLE:
            rob.set_setpoint(self.q_start)
            self._hold_cmd = self._hold_command(self.q_start)
        elif s is State.HANDOVER:
            last = self._last_meas  # the last fresh measurement: its stamp starts the run
            self.inner.reset(last)
            self.t_impedance = float(last.t)
            rob.gravity_scale = 0.0
            rob.ramp_to("torque", t, c.handover_time)
        elif s is State.RETURN:
            rob.set_setpoint(self.machine.hold_position)
            rob.ramp_to("position", t, c.return_time)
        elif s is State.DONE:  # the PID's ramp back ends now (not set_mode: that would
            rob.gravity_scale = 1.0  # clear its integral if the ramp is a rounding short)
        elif s is State.SAFE_HOLD:
            hold = self.machine.hold_position
            if self.machine.safe_hold_mode == "damped" or hold is None:
                rob.set_mode("damped", t)
                rob.gravity_scale = 1.0
            else:  # the weight stays split as it was: the channel keeps its share
                share = 1.0 - rob.gravity_scale
                rob.set_mode("position", t)
                rob.set_setpoint(hold)
                self._hold_cmd = share * self._hold_command(hold)

    def _safe_command(self, meas: Measurement) -> np.ndarray:
        if self.machine.safe_hold_mode == "hold" and self.machine.hold_position is not None:
            self._tau = self._hold_cmd
            return self._hold_cmd
        return np.zeros(self.n)

    def _hold_command(self, q: np.ndarray) -> np.ndarray:
        return hold_command(self.inner, q)

    @property
    def config(self):
        """The controller's configuration (the experiment's own is the scenario's
        ``[experiment]`` section)."""
        return getattr(self.inner, "config", None)

    def constraint_info(self) -> dict:
        """The controller's constraints, held from the hand-over on (none before it)."""
        info = dict(self.inner.constraint_info()) if hasattr(self.inner, "constraint_info") \
            else {}
        if self.t_impedance is None:
            return {}
        info["t_start"] = self.t_impedance
        return info

    @property
    def timeline(self) -> list[tuple[float, float, State]]:
        return self.machine.timeline()
