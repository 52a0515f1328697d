"""The real-time runtime: any controller against a robot through a
:class:`~opspace.runtime.driver.RobotDriver`, at the robot's rate, with what a real loop
needs and a simulation never does (:class:`RealtimeRunner`):

* **deadline monitoring**: per period, the time from the state's arrival to the command's
  departure (``compute``), its median / p99 / max and the missed deadlines (``compute >
  deadline``, default the period) in the report; the chapter-6
  :class:`~opspace.experiment.faults.FaultMonitor` (deadline check on) turns persistent misses
  into a fault;
* **a watchdog**: no fresh state for more than ``link_timeout`` (the monitor's
  ``link_lost``) is a fault; so is a burst of bad packets (``link_degraded``: more than
  ``bad_packets`` dropped by the driver within ``bad_window``: duplicated, reordered, late or
  malformed states) and a robot that says it holds by itself while the controller runs
  (``robot_hold``);
* **torque and torque-rate limits** (:class:`~opspace.runtime.limits.TorqueLimiter`:
  ``|tau| <= effort_max``, ``|tau_k - tau_{k-1}| <= torque_rate Ts``, default 1000 N m/s per
  joint as torque-controlled arms enforce) and a **task-error clip**
  (:class:`~opspace.runtime.limits.TaskErrorClip`: the target an op-space controller sees is
  kept within ``task_error`` of the end-effector), each logged when it becomes active and
  counted;
* **a measured delay**: every STATE says which command was applied over the period before
  it, so ``d = seq - 1 - applied_seq + robot_delay`` periods is the delay the predictor has
  to bridge; measured over the warm-up it is handed to the controller (``delay =
  "measured"``), and a controller whose delay differs from the one measured during the run
  is reported (``delay_mismatch``);
* **the safe hold**: on any fault, Ctrl-C or a controller exception, the controller is
  dropped and the arm held at its last finite pose within the end stops (the
  controller's own gravity model through its filter model, plus a soft joint PD), for
  ``hold_time``; then the session ends and the robot holds by itself. A lost link ends the
  session at once (nothing sent would arrive): the robot's own hold takes over after its
  command timeout. No non-finite torque is ever sent: every command is checked last.
* **the garbage collector** frozen during the loop (``gc="frozen"``: collected, frozen and
  disabled; re-enabled after), the usual cause of missed 1 kHz deadlines in Python.

The phases: connect, warm-up (``warmup`` periods of the hold at the start pose, the delay
measured), the controller (reset with the first state after the warm-up, stepped on every
fresh state for ``duration``), the end (a last hold period, then BYE).
Equations: docs/equations.md §15.4.
"""

from __future__ import annotations

import time
from collections import deque
from contextlib import nullcontext
from dataclasses import dataclass

import numpy as np

from ..core.collector import paused
from ..core.measurement import Measurement
from ..experiment.faults import FaultLimits
from ..sim.metrics import torque_steps
from .driver import DriverState, RobotDriver
from .limits import RuntimeLimits
from .supervisor import RuntimeSupervisor

#: reasons after which nothing sent reaches the robot: the session ends at once and the
#: robot's own hold takes over
ENDS_AT_ONCE = ("link_lost", "robot_error")

#: controllers built before the warm-up, for the link delays 1 .. CANDIDATES periods
CANDIDATES = 4

#: the runtime's phase in the logged ``phase`` array
PHASES = ("warmup", "control", "safe_hold")


@dataclass
class RunLog:
    """The runtime's preallocated log, ``K`` periods at most (arrays cut to ``k`` on
    save)."""

    t: np.ndarray
    seq: np.ndarray
    fresh: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau_meas: np.ndarray
    tau_cmd: np.ndarray
    compute: np.ndarray
    latency: np.ndarray  # t_recv - t_send of the state [s]
    arrival: np.ndarray  # t_recv [s] (monotonic)
    delay: np.ndarray  # measured total delay [periods], -1: unknown
    phase: np.ndarray
    tau_raw: np.ndarray  # the command before the runtime's limits [N m]
    step: np.ndarray  # the controller's own step [s] (nan: it did not step)
    h: np.ndarray  # the robot's wrench estimate in the state [N, N m] (nan: none)
    h_est: np.ndarray  # the controller's observer's wrench (its h_est; nan: none)
    sent: np.ndarray  # when the command was written [s] (monotonic), nan: not sent
    k: int = 0

    @classmethod
    def empty(cls, K: int, n: int) -> RunLog:
        z = np.zeros
        return cls(t=z(K), seq=np.full(K, -1), fresh=z(K, dtype=bool), q=z((K, n)),
                   qd=z((K, n)), tau_meas=z((K, n)), tau_cmd=z((K, n)), compute=z(K),
                   latency=np.full(K, np.nan), arrival=np.full(K, np.nan),
                   delay=np.full(K, -1), phase=z(K, dtype=np.int8), tau_raw=z((K, n)),
                   step=np.full(K, np.nan), sent=np.full(K, np.nan),
                   h=np.full((K, 6), np.nan), h_est=np.full((K, 6), np.nan))

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name)[: self.k] for name in
                ("t", "seq", "fresh", "q", "qd", "tau_meas", "tau_cmd", "compute", "latency",
                 "arrival", "delay", "phase", "tau_raw", "step", "sent", "h", "h_est")}


def _wrenches(h: np.ndarray, h_est: np.ndarray) -> dict | None:
    """The robot's wrench estimate beside the controller's observer's, over the controller's
    updates (K, 6) each: their rms per row and the rms of their difference [N, N m]; None
    without the robot's."""
    ok = np.all(np.isfinite(h), axis=1)
    if not ok.any():
        return None
    both = ok & np.all(np.isfinite(h_est), axis=1)

    def rms(x):
        return np.sqrt(np.mean(x ** 2, axis=0)).tolist() if x.shape[0] else None

    return {"robot_rms": rms(h[ok]), "observer_rms": rms(h_est[both]),
            "difference_rms": rms(h[both] - h_est[both])}


class RealtimeRunner:
    """Runs ``make_controller(delay)`` against ``driver`` (module docstring).

    make_controller : ``delay [periods] -> Controller`` (called once, after the warm-up,
        with the measured delay when ``delay == "measured"``, else with None).
    duration : the controller's time [s]; warmup : warm-up periods.
    gc_mode : "frozen" or "default" (Python's collector left as it is).
    """

    def __init__(self, driver: RobotDriver, make_controller, duration: float,
                 limits: RuntimeLimits | None = None, fault_limits: FaultLimits | None = None,
                 delay: str = "measured", warmup: int = 100, gc_mode: str = "frozen"):
        if delay not in ("measured", "configured"):
            raise ValueError(f"delay = {delay!r}: 'measured' or 'configured'")
        if gc_mode not in ("frozen", "default"):
            raise ValueError(f"gc_mode = {gc_mode!r}: 'frozen' or 'default'")
        self.driver, self.make_controller = driver, make_controller
        self.duration, self.warmup = float(duration), int(warmup)
        self.limits = limits or RuntimeLimits()
        self.fault_limits = fault_limits
        self.delay_mode, self.gc_mode = delay, gc_mode
        self.sup: RuntimeSupervisor | None = None
        self.log: RunLog | None = None
        self.report: dict = {}
        self.metrics: dict | None = None  # set by session.save_run (the tracking error)

    def run(self, connect_timeout: float = 2.0) -> dict:
        """Connect, warm up, control, end; returns the report (also :attr:`report`). Ctrl-C
        at any point ends in the safe hold; the log is kept in :attr:`log`."""
        drv = self.driver
        drv.connect(connect_timeout)
        Ts, n = drv.Ts, drv.n
        # periods at most: the robot's periods of the run, twice (a period without a fresh
        # state counts too; a robot slower than its clock has more of them)
        K = self.warmup + 2 * int(round(self.duration / Ts)) \
            + int(round(self.limits.hold_time / Ts)) + 10
        self.log = log = RunLog.empty(K, n)
        self._bad: deque = deque()
        interrupted = False
        pause = paused(collect=True) if self.gc_mode == "frozen" else nullcontext()
        wall0 = time.perf_counter()
        try:
            with pause:
                try:
                    self._loop(log, K)
                except KeyboardInterrupt:
                    interrupted = True
                    self._interrupted_hold(log, K)
        finally:
            try:
                drv.close()
            except OSError:
                pass
            except KeyboardInterrupt:  # during the robot's own stop: it goes on by itself
                interrupted = True
        if self.sup is not None:
            self.sup.clip.restore()
        self.report = self._report(time.perf_counter() - wall0, interrupted)
        return self.report

    # -- the loop -------------------------------------------------------------------------------
    def _read(self, last: DriverState | None, timeout: float):
        st = self.driver.read_state(timeout)
        return (st, True) if st is not None else (last, False)

    def _link_fault(self, t: float) -> tuple[str, str] | None:
        lim = self.limits
        total = sum(self.driver.dropped.values())
        self._bad.append((t, total))
        while self._bad and self._bad[0][0] < t - lim.bad_window:
            self._bad.popleft()
        bad = total - self._bad[0][1]
        if bad > lim.bad_packets:
            return ("link_degraded", f"{bad} bad packets in {lim.bad_window:g} s "
                    f"(> {lim.bad_packets}): {self._drops()}")
        return None

    def _drops(self) -> str:
        return ", ".join(f"{k} {v}" for k, v in self.driver.dropped.items() if v) or "none"

    def _loop(self, log: RunLog, K: int) -> None:
        drv, Ts = self.driver, self.driver.Ts
        # before the first command the robot holds by itself: build what the run needs now
        # (the controller for each delay the link can plausibly show), not in the loop
        dry = self._hold_controller()
        cands = {}
        if self.delay_mode == "measured":
            cands = {d: self.make_controller(d)
                     for d in range(drv.robot_delay + 1, drv.robot_delay + 1 + CANDIDATES)}
        st, fresh = self._read(None, 1.0)
        if st is None:
            raise ConnectionError("the robot sent no state within 1 s of the session")
        self._state = st
        delays: list[int] = []
        sup = self._supervisor(None, st)  # hold-only during the warm-up
        controller = None
        hold_end = t_end = None
        dry_started = False
        k = 0
        t_wait = Ts * 1.5  # a state is due every period; a missing one is a stale period
        while k < K:
            if k > 0:
                st, fresh = self._read(self._state, t_wait)
                self._state = st
            t0 = st.t_recv if fresh else time.perf_counter()
            d = st.seq - 1 - st.applied_seq + drv.robot_delay \
                if fresh and st.applied_seq is not None else -1
            meas = self._meas(st)
            if k < self.warmup:
                # the warm-up: the hold is sent, the controller steps on the states "dry"
                # (its torque discarded) so that its compute time shapes the delay measured
                # here, and its first-call costs are paid before it is in charge
                if d >= 0 and k >= self.warmup // 2:
                    delays.append(d)
                if fresh and sup.phase == "warmup":
                    try:
                        if not dry_started:
                            dry.reset(meas)
                            dry_started = True
                        else:
                            dry.step(meas)
                    except Exception as exc:  # noqa: BLE001 - the controller fails: hold
                        sup.enter_safe_hold(float(meas.t), "controller_error",
                                            f"{type(exc).__name__}: {exc} (warm-up)")
            elif controller is None and sup.phase == "warmup":
                est = int(np.median(delays)) if delays else None
                self.delay_warmup = est
                if self.delay_mode == "measured" and est is not None:
                    controller = cands.get(est) or self.make_controller(est)
                else:
                    controller = dry  # the scenario's delay; reset below
                sup = self._supervisor(controller, st, sup)
                sup.start(meas)
                t_end = float(meas.t) + self.duration - Ts  # the last period's stamp
            link_fault = None
            if fresh and st.error is not None:  # the robot ended the session on its side
                link_fault = ("robot_error", st.error)
            elif sup.phase == "control":
                if st.robot_hold and fresh:
                    link_fault = ("robot_hold", "the robot holds by itself: commands are "
                                  "not applied")
                link_fault = self._link_fault(float(meas.t)) or link_fault
            if link_fault is not None and link_fault[0] == "robot_error" \
                    and sup.phase != "safe_hold":
                sup.enter_safe_hold(float(meas.t), *link_fault)
            tau = sup.period(meas, fresh, t0, link_fault)
            log.compute[k] = time.perf_counter() - t0
            if (sup.phase == "safe_hold" and sup.reason in ENDS_AT_ONCE) \
                    or (fresh and st.error is not None):
                self._record(log, k, st, fresh, tau, d, sup)
                k += 1
                break  # nothing sent arrives: the robot's own hold takes over
            drv.write_torque(tau, st.seq)
            log.sent[k] = time.perf_counter()
            self._record(log, k, st, fresh, tau, d, sup)
            k += 1
            if sup.phase == "safe_hold":
                if hold_end is None:
                    hold_end = k + int(round(self.limits.hold_time / Ts))
                if k >= hold_end:
                    break
            elif t_end is not None and float(meas.t) >= t_end - 0.5 * Ts:
                break  # the controller's time, on the robot's clock
        log.k = k

    def _supervisor(self, controller, st: DriverState, prev=None) -> RuntimeSupervisor:
        c = controller if controller is not None else self._hold_controller()
        sup = RuntimeSupervisor(c, self.limits, self.fault_limits,
                                adds_gravity=self.driver.adds_gravity,
                                robot_effort=getattr(self.driver, "effort_max", None))
        sup.drops = self._drops
        sup.warmup(st.q)
        if prev is not None:
            sup.tau_prev = prev.tau_prev
            sup.events = prev.events
            sup.hold.set(prev.hold.q_hold)
        self.sup = sup
        return sup

    def _hold_controller(self):
        """The controller whose model the warm-up's hold uses: the one the runner will
        run, built once for the model (delay None)."""
        if not hasattr(self, "_model_controller"):
            self._model_controller = self.make_controller(None)
        return self._model_controller

    @staticmethod
    def _meas(st: DriverState) -> Measurement:
        return Measurement(t=st.t, q=st.q, qd=st.qd, h=st.h, tau=st.tau)

    def _record(self, log: RunLog, k: int, st: DriverState, fresh: bool, tau, d: int,
                sup: RuntimeSupervisor) -> None:
        log.t[k], log.seq[k], log.fresh[k] = st.t, st.seq, fresh
        log.q[k], log.qd[k], log.tau_meas[k], log.tau_cmd[k] = st.q, st.qd, st.tau, tau
        log.tau_raw[k] = sup.tau_raw
        log.step[k] = sup.step_time
        if st.h is not None:
            log.h[k] = st.h
        if np.isfinite(sup.step_time):  # the controller stepped: its observer's wrench
            h_est = sup.c.signals.get("h_est")
            if h_est is not None:
                log.h_est[k] = h_est
        if fresh:
            log.latency[k] = st.t_recv - st.t_send
            log.arrival[k] = st.t_recv
        log.delay[k] = d
        log.phase[k] = PHASES.index(sup.phase)
        log.k = k + 1

    def _interrupted_hold(self, log: RunLog, K: int) -> None:
        """Ctrl-C: the safe hold for ``hold_time`` (a second Ctrl-C ends it at once)."""
        sup = self.sup
        if sup is None or self.log is None or sup.reason in ENDS_AT_ONCE:
            return  # nothing sent would arrive: the robot holds by itself
        st = getattr(self, "_state", None)
        t = float(st.t) if st is not None else 0.0
        sup.enter_safe_hold(t, "interrupted", "Ctrl-C")
        if st is None:
            return
        k = log.k
        end = min(K, k + int(round(self.limits.hold_time / self.driver.Ts)))
        try:
            while k < end:
                st2 = self.driver.read_state(self.driver.Ts * 1.5)
                fresh = st2 is not None
                st = st2 if fresh else st
                t0 = st.t_recv if fresh else time.perf_counter()
                if fresh and st.error is not None:
                    break  # the robot ended the session: nothing sent arrives
                tau = sup.period(self._meas(st), fresh, t0)
                self.driver.write_torque(tau, st.seq)
                log.sent[k] = time.perf_counter()
                self._record(log, k, st, fresh, tau, -1, sup)
                k += 1
        except KeyboardInterrupt:
            pass

    # -- the report -------------------------------------------------------------------------------
    def _report(self, wall: float, interrupted: bool) -> dict:
        log, sup, drv = self.log, self.sup, self.driver
        a = log.arrays()
        ctrl = a["phase"] == PHASES.index("control")
        comp = a["compute"][(a["phase"] > 0) & a["fresh"]]  # from the control on
        Ts = drv.Ts
        deadline = sup.deadline if sup is not None else Ts
        arr = a["arrival"][np.isfinite(a["arrival"])]
        gaps = np.diff(arr)
        lat = a["latency"][np.isfinite(a["latency"])]
        dl = a["delay"][ctrl & (a["delay"] >= 0)]
        c = sup.c if sup is not None else None
        configured = getattr(c, "d", None)  # the delay the controller predicts over
        values, counts = np.unique(dl, return_counts=True) if dl.size else ([], [])
        d_run = int(values[int(np.argmax(counts))]) if dl.size else None
        mismatch = None if (d_run is None or configured is None) else int(configured) - d_run
        events = list(sup.events) if sup is not None else []
        # what the controller itself reacted to (a collision reflex's detection), at the
        # time of the measured state it reacted on
        events += [dict(e) for e in (getattr(c, "events", None) or ())
                   if isinstance(e, dict) and e.get("kind") == "collision"]
        if mismatch:
            events.append({"t": float(a["t"][-1]) if log.k else 0.0, "kind": "delay_mismatch",
                           "configured": int(configured), "measured": d_run})

        def stats(x):
            if x.size == 0:
                return None
            return {"median": float(np.median(x)), "p99": float(np.percentile(x, 99)),
                    "max": float(np.max(x)), "mean": float(np.mean(x))}

        sent = a["sent"]
        stepped = ctrl & a["fresh"] & np.isfinite(sent)  # the controller's own updates
        upd = np.diff(sent[stepped])
        out = sent[np.isfinite(sent) & (a["phase"] > 0)]  # every command from the control on
        gaps_out = np.diff(out)
        raw = a["tau_raw"][stepped]
        update = None if upd.size == 0 else {
            "rate_hz_median": float(1.0 / np.median(upd)),
            "rate_hz_mean": float(upd.size / max(float(np.sum(upd)), 1e-12)),
            "interval_s": stats(upd),
            "longest_gap_s": float(np.max(gaps_out)) if gaps_out.size else None}
        steps = None
        if raw.shape[0] >= 2:
            steps = torque_steps(raw, step_max=self.limits.torque_rate * Ts)
        rep_drv = drv.report() if hasattr(drv, "report") else None
        return {
            "Ts": Ts, "periods": int(log.k), "control_periods": int(ctrl.sum()),
            "update": update, "torque_steps": steps, "driver": rep_drv,
            "step_s": stats(a["step"][stepped]),
            "wrench": _wrenches(a["h"][stepped], a["h_est"][stepped]),
            "overhead_s": stats(a["compute"][stepped] - a["step"][stepped]),
            "command_age_s": None if d_run is None else d_run * Ts,
            "wall_time_s": wall, "gc": self.gc_mode,
            "ended": ("safe_hold: " + sup.reason) if sup is not None and sup.reason
            else "completed",
            "safe_hold": None if sup is None or sup.reason is None else
            {"reason": sup.reason, "t": sup.t_hold,
             "detail": next((e["detail"] for e in sup.events if e["kind"] == "safe_hold"), "")},
            "interrupted": interrupted,
            "compute_s": stats(comp), "deadline_s": deadline,
            "missed_deadlines": int(np.sum(comp > deadline)),
            "stale_periods": int(np.sum(~a["fresh"][a["phase"] > 0])),  # from the control on
            "state_interval_s": stats(gaps), "state_jitter_s":
                None if gaps.size < 2 else float(np.std(gaps)),
            "one_way_latency_s": stats(lat),
            "delay": {"warmup_estimate": getattr(self, "delay_warmup", None),
                      "configured": None if configured is None else int(configured),
                      "measured": d_run,
                      "counts": {int(v): int(n_) for v, n_ in zip(values, counts,
                                                                   strict=True)},
                      "mismatch": mismatch, "robot_delay": drv.robot_delay},
            "dropped": {k: int(v) for k, v in drv.dropped.items() if v},
            "superseded_states": int(getattr(drv, "superseded", 0)),
            "limits": None if sup is None else {
                "torque_rate_Nm_per_s": self.limits.torque_rate,
                "torque_rate_periods": sup.limiter.rated.tolist(),
                "torque_rate_acted": sup.limiter.acted_rate,
                "torque_clip_acted": sup.limiter.acted_clip,
                "torque_clip_periods": sup.limiter.clipped.tolist(),
                "task_error_m": self.limits.task_error,
                "task_error_clip_periods": sup.clip.active_periods,
                "task_error_clip_applies": sup.clip.applies},
            "events": events,
        }
