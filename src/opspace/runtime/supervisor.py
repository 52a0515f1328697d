"""The per-period logic of the real-time runtime, without the link:
:class:`RuntimeSupervisor` (the controller's command or the safe hold, the fault monitor,
the limits), so it can be tested on any state. Equations: docs/equations.md §15.4.
"""

from __future__ import annotations

import time

import numpy as np

from ..control.base import Controller
from ..control.hold import HoldLaw
from ..core.measurement import Measurement
from ..experiment.faults import FaultLimits, FaultMonitor
from .limits import RuntimeLimits, TaskErrorClip, TorqueLimiter

#: why the runtime entered its safe hold: the monitor's faults and the runtime's own
RUNTIME_REASONS = ("link_lost", "non_finite_measurement", "non_finite_command", "end_stop",
                   "torque_saturation", "sliding_divergence", "missed_deadline",
                   "link_degraded", "robot_hold", "robot_error", "controller_error",
                   "interrupted")


class RuntimeSupervisor:
    """The per-period logic of the runtime, without the link (so it can be tested on any
    state): the controller's command or the safe hold, the fault monitor, the limits.

    controller : any :class:`~opspace.control.base.Controller` (built for the robot's
    period). limits : :class:`RuntimeLimits`; fault_limits : the monitor's
    :class:`FaultLimits` (deadline set from ``limits.deadline``). adds_gravity : the robot
    adds gravity itself (the controller's model gravity is subtracted from its command).
    robot_effort : the robot's own torque limits (n,) [N m] (None: the model's only): the
    command is kept within both.
    """

    def __init__(self, controller: Controller, limits: RuntimeLimits | None = None,
                 fault_limits: FaultLimits | None = None, adds_gravity: bool = False,
                 robot_effort: np.ndarray | None = None):
        self.c = controller
        self.limits = lim = limits or RuntimeLimits()
        m, Ts = controller.model, controller.Ts
        self.Ts = Ts
        fl = fault_limits or FaultLimits()
        if lim.deadline is not None:
            fl = FaultLimits(**{**fl.__dict__, "deadline": lim.deadline})
        self.monitor = FaultMonitor(Ts, m.effort_max, m.q_min, m.q_max, fl)
        self.deadline = self.monitor.deadline
        effort = m.effort_max if robot_effort is None else np.minimum(
            m.effort_max, np.asarray(robot_effort, dtype=float))  # the robot's too
        self.limiter = TorqueLimiter(effort, lim.torque_rate, Ts)
        self.clip = TaskErrorClip(controller, lim.task_error)
        self.hold = HoldLaw(controller, lim.hold_omega, Ts)
        self.adds_gravity = bool(adds_gravity)
        self.events: list[dict] = []
        self.phase = "warmup"
        self.reason: str | None = None
        self.t_hold: float | None = None
        self.tau_prev = np.zeros(controller.n)
        self.tau_raw = self.tau_prev
        self.step_time = np.nan
        self._active = {"torque_clip": False, "torque_rate": False, "task_error_clip": False}
        self._last_good_q: np.ndarray | None = None
        self.drops = None  # () -> str: the link's drop counts, for a link_lost detail

    # -- phases -------------------------------------------------------------------------------
    def warmup(self, q) -> None:
        """Hold at ``q`` before the controller starts (the warm-up)."""
        self.hold.set(q)
        self.phase = "warmup"

    def start(self, meas: Measurement) -> None:
        """The controller takes over from this measurement on (its reset)."""
        self.c.reset(meas)
        self.monitor.reset()
        self.phase = "control"
        self.events.append({"t": float(meas.t), "kind": "control_start"})

    def enter_safe_hold(self, t: float, reason: str, detail: str = "") -> None:
        """Drop the controller and hold (once; a later reason is logged, not applied)."""
        if self.phase == "safe_hold":
            return
        q = self._last_good_q if self._last_good_q is not None else self.hold.q_hold
        if q is not None:
            self.hold.set(q)
        self.phase, self.reason, self.t_hold = "safe_hold", reason, float(t)
        self.events.append({"t": float(t), "kind": "safe_hold", "reason": reason,
                            "detail": detail})

    # -- one period ---------------------------------------------------------------------------
    def period(self, meas: Measurement, fresh: bool, t_start: float,
               link_fault: tuple[str, str] | None = None) -> np.ndarray:
        """This period's command [N m] (n,): finite and within the limits.

        ``meas``: the newest measurement (the last one if not ``fresh``); ``t_start``: the
        monotonic time the state arrived (the compute time runs from it); ``link_fault``:
        ``(reason, detail)`` of a fault the link found, or None."""
        t = float(meas.t)
        q, qd = np.asarray(meas.q, dtype=float), np.asarray(meas.qd, dtype=float)
        finite = bool(np.all(np.isfinite(q)) and np.all(np.isfinite(qd)))
        mon = self.monitor
        if finite and np.all(q >= mon.lower) and np.all(q <= mon.upper):
            self._last_good_q = q.copy()
        tau = None
        sigma = None
        self.step_time = np.nan  # the controller's own step [s] (nan: it did not step)
        if self.phase == "control":
            if fresh and finite:
                self.clip_active = self.clip.apply(q)
                self._flag("task_error_clip", self.clip_active, t)
                t_step = time.perf_counter()
                try:
                    tau = np.asarray(self.c.step(meas), dtype=float)
                    self.step_time = time.perf_counter() - t_step
                except Exception as exc:  # noqa: BLE001 - a failing step: hold, keep the log
                    self.enter_safe_hold(t, "controller_error", f"{type(exc).__name__}: {exc}")
                    tau = None
                else:
                    if self.adds_gravity and np.all(np.isfinite(tau)):
                        tau = tau - self.c.model.gravity(q)
                    sigma = self.c.signals.get("sigma")
            elif fresh:
                tau = np.full(self.c.n, np.nan)  # the monitor sees the bad measurement
            else:
                tau = self.tau_prev  # nothing new: hold the last command
        if tau is None:
            tau = self._hold_torque(q, qd)
        compute = time.perf_counter() - t_start
        if self.phase == "control":
            fault = mon.check(t, q, qd, fresh, tau, sigma=sigma, compute_time=compute)
            if fault is None and link_fault is not None:
                self.enter_safe_hold(t, *link_fault)
            elif fault is not None:
                detail = fault.detail
                if fault.kind == "link_lost" and self.drops is not None:
                    detail += f"; dropped: {self.drops()}"
                self.enter_safe_hold(t, fault.kind, detail)
            if self.phase == "safe_hold":
                tau = self._hold_torque(q, qd)
        elif self.phase == "warmup":
            # the hold's own checks (no deadline: the warm-up steps the controller dry)
            fault = mon.check(t, q, qd, fresh, tau)
            if fault is not None:
                self.enter_safe_hold(t, fault.kind, fault.detail + " (warm-up)")
            elif link_fault is not None:
                self.enter_safe_hold(t, *link_fault)
            if self.phase == "safe_hold":
                tau = self._hold_torque(q, qd)
        self.tau_raw = tau  # before the limits: what the controller (or the hold) asked
        out, clip, rate = self.limiter.apply(tau, self.tau_prev)
        self._flag("torque_clip", clip, t)
        self._flag("torque_rate", rate, t)
        if not np.all(np.isfinite(out)):  # cannot happen (limiter replaces them): be sure
            out = np.zeros(self.c.n)
        self.tau_prev = out
        return out

    def _hold_torque(self, q, qd) -> np.ndarray:
        """The safe hold's command, less the model's gravity where the robot adds it."""
        tau = self.hold.torque(q, qd)
        if self.adds_gravity:
            q = np.asarray(q, dtype=float)
            tau = tau - self.c.model.gravity(q if np.all(np.isfinite(q)) else self.hold.q_hold)
        return tau

    def _flag(self, kind: str, active: bool, t: float) -> None:
        """Log an episode of a limit at its start."""
        if active and not self._active[kind]:
            self.events.append({"t": t, "kind": kind})
        self._active[kind] = active
