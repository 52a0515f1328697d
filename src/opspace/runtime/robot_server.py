"""A simulated robot behind a UDP link (:class:`RobotServer`): the plant of a scenario,
stepped in real time at its period, streaming its state and applying the torque commands
that pass the link's checks (:class:`~opspace.runtime.link.CommandGate`).

Per period ``k`` (wall time ``t0 + k Ts``), in this order:

1. read every datagram that arrived (during the last period): a HELLO opens a session
   (when none is open; a HELLO from the session's own peer gets the WELCOME again),
   anything else goes through the gate; the newest command that passes is this period's;
2. the robot's hold or the command: until the session's first valid command, after
   ``command_timeout`` periods without one, and after a BYE, the robot holds by itself
   (:meth:`RobotServer.hold`); otherwise the newest valid command is applied (zero-order
   hold of the last one in a period without a new one);
3. send STATE ``k`` (the state at ``k Ts``) to the session's peer: after the read, so no
   answer to it can be applied before period ``k + 1``, however fast it comes;
4. advance the plant by one period, then sleep to the next period's start.

So a command answering STATE ``k`` that arrives within period ``k`` is applied over
``[(k+1) Ts, (k+2) Ts]``: the link adds one period of delay to the plant's own delay line
(``robot_delay``, announced in the WELCOME). STATE ``j`` says which command was applied
over the period before it (``applied_seq``), from which the client measures the delay.

The robot's own hold: its joint controller (:class:`~opspace.plant.robot_controller.
RobotSideController`, position mode, at the pose where the hold began, without its gravity
term) and the torque channel carrying the arm's weight from the robot's own (true) gravity
model, as the plant starts (``hold_initial``).

The server binds to 127.0.0.1 by default: a simulated robot is for this machine only.
"""

from __future__ import annotations

import math
import secrets
import socket
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..core.joint_gains import default_gains
from ..plant.robot_controller import RobotSideController
from . import link

#: the address the server binds to unless told otherwise
DEFAULT_HOST = "127.0.0.1"
#: round-trip times the report keeps (the newest)
RTT_KEPT = 100_000


@dataclass
class LinkFaults:
    """Faults the server injects into its STATE stream (for tests and demonstrations), by
    STATE sequence number: ``drop`` (never sent), ``late`` (sent two periods later, after
    newer ones), ``duplicate`` (sent twice), ``reorder`` (swapped with the next one),
    ``nan`` (``q[0] = NaN``); ``silent_from``: nothing sent from that period on. The
    numbers count the session's STATEs from the one sent in the period its first command
    was applied (0; no fault before it): a client's start-up time does not shift them.
    ``late`` holds a STATE back :attr:`LATE_PERIODS` periods; ``reorder`` of consecutive
    numbers shifts the stream (each is sent after the next, itself held): give every other
    number to swap pairs."""

    #: how many periods a ``late`` STATE is held back
    LATE_PERIODS = 5

    drop: frozenset = frozenset()
    late: frozenset = frozenset()
    duplicate: frozenset = frozenset()
    reorder: frozenset = frozenset()
    nan: frozenset = frozenset()
    silent_from: int | None = None

    def __post_init__(self):
        for name in FAULT_SETS:
            setattr(self, name, frozenset(int(k) for k in getattr(self, name)))

    def as_dict(self) -> dict:
        d = {name: sorted(getattr(self, name)) for name in FAULT_SETS}
        d["silent_from"] = self.silent_from
        return d

    @classmethod
    def from_dict(cls, d: dict) -> LinkFaults:
        """From ``{"drop": [k, ...], ..., "silent_from": k}`` (ValueError naming a bad
        key or value)."""
        known = (*FAULT_SETS, "silent_from")
        if not isinstance(d, dict):
            raise ValueError(f"faults = {d!r}: a JSON object like {{\"drop\": [300, 301]}}")
        for key, v in d.items():
            if key not in known:
                raise ValueError(f"faults.{key}: unknown; known: {', '.join(known)}")
            ok = (v is None or isinstance(v, int)) if key == "silent_from" else (
                isinstance(v, list) and all(isinstance(x, int) and x >= 0 for x in v))
            if not ok:
                raise ValueError(f"faults.{key} = {v!r}: a list of period numbers >= 0"
                                 if key != "silent_from" else
                                 f"faults.silent_from = {v!r}: a period number or null")
        return cls(**d)


#: the kinds of :class:`LinkFaults` given as sets of periods
FAULT_SETS = ("drop", "late", "duplicate", "reorder", "nan")


@dataclass
class ServerReport:
    """What the server saw (JSON-ready through :meth:`as_dict`)."""

    periods: int = 0
    sessions: int = 0
    peer: tuple | None = None
    accepted: int = 0
    dropped: dict = field(default_factory=dict)
    applied_periods: int = 0  # periods in which a client's command was applied
    hold_periods: int = 0  # periods the robot held by itself
    holds: list = field(default_factory=list)  # {"t", "reason"} each time it began to hold
    overruns: int = 0  # periods whose work ran past the period
    # round trips [s] of accepted commands (the newest RTT_KEPT: memory stays bounded)
    rtt: deque = field(default_factory=lambda: deque(maxlen=RTT_KEPT))
    hold_drift: float = 0.0  # largest |q - q_hold| [rad] while holding
    ended: str = ""
    wall_s: float = 0.0  # wall time of the loop [s]
    Ts: float = 0.0

    def as_dict(self) -> dict:
        rtt = np.asarray(self.rtt)
        return {"periods": self.periods, "sessions": self.sessions,
                "peer": None if self.peer is None else list(self.peer),
                "accepted": self.accepted, "dropped": dict(self.dropped),
                "applied_periods": self.applied_periods, "hold_periods": self.hold_periods,
                "holds": self.holds, "overruns": self.overruns,
                "rtt_median_s": float(np.median(rtt)) if rtt.size else None,
                "rtt_p99_s": float(np.percentile(rtt, 99)) if rtt.size else None,
                "hold_drift_rad": self.hold_drift, "ended": self.ended,
                "wall_s": self.wall_s,
                # simulated time per wall time: < 1 when the plant cannot keep the rate
                "realtime_factor": self.periods * self.Ts / self.wall_s if self.wall_s
                else None}


class RobotServer:
    """The simulated robot (module docstring) around ``plant`` (a
    :class:`~opspace.plant.Plant`; its ``robot_controller`` is replaced by the hold's).

    host, port : where to bind (port 0: any free port; :attr:`address` after binding).
    command_timeout : periods without a valid command after which the robot holds.
    max_age : the oldest STATE a command may answer [periods].
    faults : :class:`LinkFaults` to inject, or None.
    adds_gravity, adds_friction : announced in the WELCOME (this simulated robot adds
        neither: the commanded torque is the motor's).
    """

    def __init__(self, plant, host: str = DEFAULT_HOST, port: int = 0,
                 command_timeout: int = 20, max_age: int = 3,
                 faults: LinkFaults | None = None, hold_omega: float = 25.0):
        self.plant = plant
        self.Ts, self.n = plant.Ts, plant.n
        self.command_timeout = int(command_timeout)
        self.max_age = int(max_age)
        self.faults = faults or LinkFaults()
        m = plant.model
        q0 = np.asarray(plant.q0, dtype=float)
        kp, kd, _ = default_gains(m, q0, omega=hold_omega, integral_ratio=0.0, Ts=self.Ts)
        self.rc = RobotSideController(self.n, kp, kd, gravity=None)
        plant.robot_controller = self.rc
        self.robot_delay = int(getattr(getattr(plant, "delay", None), "d", 0))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, int(port)))
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.report = ServerReport()
        self._stop = False

    # -- the robot's own hold ---------------------------------------------------------------
    def _hold_channel(self, q: np.ndarray) -> np.ndarray:
        """The channel command that carries the arm's weight at ``q`` (true gravity,
        through the plant's filter's DC gain)."""
        g = self.plant.model.gravity(q)
        f = getattr(self.plant, "filter", None)
        return g if f is None else g / f.dc_gain

    def hold(self, t: float, reason: str) -> None:
        """Begin to hold by itself at the present pose (``reason`` logged)."""
        q = np.array(self.plant.q, dtype=float)
        self._hold_q = q
        self._hold_cmd = self._hold_channel(q)
        self.rc.set_mode("position", t)
        self.rc.gravity_scale = 0.0
        self.rc.set_setpoint(q)
        self._holding = True
        self.report.holds.append({"t": float(t), "reason": reason})

    def _release(self, t: float) -> None:
        self.rc.set_mode("torque", t)
        self._holding = False

    def stop(self) -> None:
        """Ask :meth:`serve` to end after the present period."""
        self._stop = True

    # -- the loop ---------------------------------------------------------------------------
    def serve(self, max_periods: int, max_wall: float | None = None,
              end_with_session: bool = True, linger_periods: int = 50) -> ServerReport:
        """Run the robot for at most ``max_periods`` periods and ``max_wall`` seconds of
        wall time; with ``end_with_session``, also end ``linger_periods`` after a session
        ended (BYE or command timeout). Returns the :class:`ServerReport`."""
        p, rep, Ts, fl = self.plant, self.report, self.Ts, self.faults
        p.reset()
        self.hold(0.0, "start")
        gate: link.CommandGate | None = None
        token = 0
        cmd = self._hold_cmd
        applied_seq, last_valid_k, started = link.NO_SEQ, None, False
        ended_at: int | None = None
        sent_at = np.zeros(256)  # monotonic send time of STATE k at [k % 256]
        held: deque = deque()  # (send at period, bytes) of late / reordered STATEs
        rtt = -1.0
        perf = time.perf_counter
        t0 = perf()
        wall_end = math.inf if max_wall is None else t0 + max_wall
        k = k_open = 0
        seq_first: int | None = None  # the STATE sent when the first command was applied
        try:
            while k < max_periods and not self._stop:
                # 1. what arrived (answers to STATE k - 1 and older)
                new = None
                applied_prev = applied_seq  # what was applied over the period ending now
                while True:
                    try:
                        data, addr = self.sock.recvfrom(2048)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:  # e.g. ICMP port unreachable from a vanished client
                        continue
                    if gate is None or ended_at is not None:
                        if _is_hello(data):
                            token = secrets.randbits(63) | 1
                            gate = link.CommandGate(token, addr, self.n, p.effort_max,
                                                    self.max_age)
                            rep.sessions += 1
                            rep.peer = tuple(addr)
                            started, last_valid_k, ended_at = False, None, None
                            seq_first = None
                            k_open, applied_seq = k, link.NO_SEQ  # STATE 0 this period
                            held.clear()
                            self._welcome(token, addr)
                        elif gate is not None:  # after the session's end: never applied
                            gate.dropped.add("ended")
                        continue
                    if _is_hello(data) and tuple(addr) == gate.peer:
                        self._welcome(token, addr)  # the WELCOME was lost: again
                        continue
                    c = gate.check(data, addr, k - 1 - k_open)
                    if c is not None and (new is None or c.seq > new.seq):
                        new = c
                    if c is not None:
                        rtt = perf() - sent_at[c.state_seq % 256]
                        rep.rtt.append(rtt)
                # 2. hold or command for [k Ts, (k+1) Ts]
                if gate is not None and ended_at is None:
                    if gate.bye:
                        self.hold(p.t, "bye")
                        ended_at = k
                    elif new is not None:
                        if self._holding:
                            self._release(p.t)
                        if not started:
                            seq_first = k - k_open  # the faults count from here
                        started, last_valid_k = True, k
                        cmd, applied_seq = new.tau, new.state_seq
                    elif started and k - last_valid_k > self.command_timeout:
                        self.hold(p.t, "command_timeout")
                        ended_at = k
                if self._holding:
                    cmd, applied_seq = self._hold_cmd, link.NO_SEQ
                    rep.hold_periods += 1
                    rep.hold_drift = max(rep.hold_drift,
                                         float(np.max(np.abs(p.q - self._hold_q))))
                else:
                    rep.applied_periods += 1
                # 3. STATE k (after the drain: a command answering it is applied next period)
                seq = k - k_open  # the session's STATE number
                f = -1 if seq_first is None else seq - seq_first  # the faults' number
                if gate is not None and not gate.bye and seq >= 0 and (
                        fl.silent_from is None or f < fl.silent_from):
                    meas = p.measure()
                    q = np.array(meas.q, dtype=float)
                    if f in fl.nan:
                        q[0] = math.nan
                    now = perf()
                    sent_at[seq % 256] = now
                    pkt = link.encode_state(token, seq, applied_prev, p.t, now, rtt, q,
                                            meas.qd, p.tau_m, meas.h,
                                            robot_hold=self._holding)
                    self._send_with_faults(seq, f, pkt, held, gate.peer)
                    while held and held[0][0] <= seq:
                        self.sock.sendto(held.popleft()[1], gate.peer)
                # 4. the plant, then wait
                p.advance(cmd)
                k += 1
                rep.periods = k
                if not (np.all(np.isfinite(p.q)) and np.all(np.isfinite(p.qd))):
                    rep.ended = "plant state diverged"
                    break
                if end_with_session and ended_at is not None \
                        and k - ended_at > linger_periods:
                    rep.ended = "session ended"
                    break
                now = perf()
                if now > wall_end:
                    rep.ended = "wall-time limit"
                    break
                next_start = t0 + k * Ts
                if now > next_start:
                    rep.overruns += 1
                _sleep_until(next_start)
            else:
                rep.ended = rep.ended or ("stopped" if self._stop else "period limit")
        finally:
            rep.wall_s, rep.Ts = perf() - t0, Ts
            if gate is not None:
                rep.dropped = dict(gate.dropped)
                rep.accepted = gate.accepted
        return rep

    def _welcome(self, token: int, addr) -> None:
        self.sock.sendto(link.encode_welcome(token, self.n, self.Ts, self.robot_delay,
                                             self.command_timeout, self.plant.effort_max),
                         addr)

    def _send_with_faults(self, seq: int, f: int, pkt: bytes, held: deque, peer) -> None:
        """Send STATE ``seq`` (fault number ``f``) as the faults say."""
        fl = self.faults
        if f in fl.drop:
            return
        if f in fl.late:
            held.append((seq + fl.LATE_PERIODS, pkt))
            return
        if f in fl.reorder:
            held.append((seq + 1, pkt))  # goes out after STATE seq + 1
            return
        self.sock.sendto(pkt, peer)
        if f in fl.duplicate:
            self.sock.sendto(pkt, peer)

    def close(self) -> None:
        self.sock.close()


def _is_hello(data: bytes) -> bool:
    """A well-formed HELLO (a bare header: any longer datagram, e.g. every COMMAND, is
    answered without a decode here; the gate decodes it once)."""
    if len(data) != link.HEADER.size:
        return False
    try:
        return link.decode(data).kind == link.HELLO
    except link.LinkError:
        return False


def _sleep_until(t_wall: float, spin: float = 2e-4) -> None:
    """Sleep until ``time.perf_counter() >= t_wall``: ``time.sleep`` for all but the last
    ``spin`` seconds, then a busy wait (the scheduler's wake-up is late by tens of
    microseconds)."""
    perf = time.perf_counter
    rest = t_wall - perf() - spin
    if rest > 0:
        time.sleep(rest)
    while perf() < t_wall:
        pass
