"""The simulated robot behind its UDP link (opspace.runtime.robot_server.RobotServer), run
for real on 127.0.0.1 in a background thread and spoken to with plain UDP sockets.

The reference is the protocol of opspace.runtime.link's module docstring and the server's
per-period contract in robot_server's module docstring:

* every bad packet kind (short, oversized, magic, version, kind, joints, token, peer,
  out_of_sequence, stale, non_finite, over_limit) is dropped, counted under its reason
  (exactly once per packet sent) and never applied; the robot holds by itself until the
  session's first valid command;
* valid commands answering the newest STATE are applied; after ``command_timeout``
  periods without one, and after a BYE from the peer, the robot holds by itself;
* a HELLO from another socket does not take an open session over;
* the server binds to 127.0.0.1 by default and ``opspace serve`` refuses a non-loopback
  ``--host``.

The plant is the cheap scenario ``fig2_9_smc_sta`` at 250 Hz (Ts = 4 ms; its robot is the
7-joint YuMi left arm, ``srv.n`` joints with ``srv.plant.effort_max``).
"""

from __future__ import annotations

import socket
import struct
import threading
import time

import numpy as np
import pytest

from opspace.runtime import link
from opspace.runtime.robot_server import DEFAULT_HOST
from opspace.runtime.session import make_server

#: wall-clock timing over a real link: run alone on the machine (tools/run_tests)
pytestmark = pytest.mark.realtime

SCENARIO = "fig2_9_smc_sta"
RATE = 250.0  # [Hz]: Ts = 4 ms
TS = 1.0 / RATE
RECV_TIMEOUT = 1.0  # [s] on every blocking recv
# While the robot holds by itself it is a stiff PD at the pose where the hold began, with
# the arm's weight carried by its own true gravity model: nothing else acts on the arm, so
# it barely moves (measured ~1e-16 rad here: the arm starts at rest, and the commands of
# these tests are the hold's own measured torque). 1e-3 rad is far above that and far below
# what the unheld arm falls under gravity: 0.07 rad in 100 ms at zero torque.
HOLD_DRIFT_MAX = 1e-3  # [rad]
# Slack for the test's own thread: a command that must pass the gate answers the newest
# STATE, but on a loaded machine the test thread can fall several periods behind the
# server (which catches up after an overrun), so the sessions here allow MAX_AGE periods
# (100 ms; the default is 3) and, unless a test is about it, a command timeout of
# COMMAND_TIMEOUT periods (0.8 s; the default at 250 Hz is 5): once a session has timed out
# the server no longer passes its peer's datagrams through the gate at all.
MAX_AGE = 25  # [periods]
COMMAND_TIMEOUT = 200  # [periods]


# --- the server in a background thread --------------------------------------------------

class ServerThread:
    """``make_server(SCENARIO, rate=RATE)`` serving in a daemon thread (bounded by
    ``max_periods`` and ``max_wall``); :meth:`finish` stops it and returns the report's
    ``as_dict()``; use as a context manager so the server is always stopped and closed."""

    def __init__(self, max_wall: float = 4.0, command_timeout: int = COMMAND_TIMEOUT,
                 max_age: int = MAX_AGE):
        self.srv = make_server(SCENARIO, rate=RATE, command_timeout=command_timeout)
        self.srv.max_age = int(max_age)  # read by serve() when a session opens
        self.max_periods = int(max_wall / TS) + 10
        self.max_wall = max_wall
        self.report: dict | None = None
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        try:
            rep = self.srv.serve(self.max_periods, self.max_wall, end_with_session=False)
            self.report = rep.as_dict()
        except BaseException as exc:  # re-raised in the test's thread by finish()
            self.error = exc

    def __enter__(self) -> ServerThread:
        self.thread.start()
        return self

    def finish(self) -> dict:
        self.srv.stop()
        self.thread.join(5.0)
        assert not self.thread.is_alive(), "the server did not stop"
        if self.error is not None:
            raise self.error
        assert self.report is not None
        return self.report

    def __exit__(self, *exc) -> None:
        try:
            self.srv.stop()
            self.thread.join(5.0)
        finally:
            self.srv.close()

    @property
    def address(self):
        return self.srv.address


class Client:
    """A plain UDP socket on 127.0.0.1 (every blocking recv with a timeout)."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(RECV_TIMEOUT)
        self.address = self.sock.getsockname()

    def close(self) -> None:
        self.sock.close()

    def send(self, server, data: bytes) -> None:
        self.sock.sendto(data, server)

    def recv(self, timeout: float = RECV_TIMEOUT) -> link.Packet:
        self.sock.settimeout(timeout)
        try:
            data, _ = self.sock.recvfrom(4096)
        finally:
            self.sock.settimeout(RECV_TIMEOUT)
        return link.decode(data)

    def hello(self, server) -> link.Packet:
        """Open a session: HELLO, then the WELCOME (decoded)."""
        self.send(server, link.encode_hello())
        p = self.recv()
        assert p.kind == link.WELCOME, link.KIND_NAMES.get(p.kind)
        return p

    def drain(self) -> list[link.Packet]:
        """Every packet already waiting (non-blocking)."""
        out = []
        self.sock.settimeout(0.0)
        try:
            while True:
                try:
                    data, _ = self.sock.recvfrom(4096)
                except (BlockingIOError, TimeoutError):
                    break
                out.append(link.decode(data))
        finally:
            self.sock.settimeout(RECV_TIMEOUT)
        return out

    def newest_state(self) -> link.Packet:
        """The newest STATE: one blocking recv, then whatever else is already waiting."""
        states = [p for p in [self.recv(), *self.drain()] if p.kind == link.STATE]
        while not states:
            states = [p for p in [self.recv(), *self.drain()] if p.kind == link.STATE]
        return states[-1]

    def state_at_least(self, seq: int) -> link.Packet:
        """The first STATE with sequence number >= ``seq`` (then the newest waiting)."""
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            p = self.newest_state()
            if p.seq >= seq:
                return p
        raise AssertionError(f"no STATE {seq} within 5 s")

    def settle(self, periods: int = 4) -> link.Packet:
        """Wait ``periods`` STATEs past the newest one waiting now: every datagram sent
        before this call has then been read by the server (it reads them in the period
        after sending a STATE)."""
        return self.state_at_least(self.newest_state().seq + periods)


@pytest.fixture
def clients():
    made: list[Client] = []

    def make() -> Client:
        c = Client()
        made.append(c)
        return c

    yield make
    for c in made:
        c.close()


def hold_torque(state: link.Packet, effort_max) -> np.ndarray:
    """A torque that keeps the arm about where it is: the measured motor torque of the
    STATE (the hold's own, while the robot holds), inside the limits."""
    return np.clip(state.tau, -0.9 * effort_max, 0.9 * effort_max)


def expected_drops(**counts) -> dict:
    d = {r: 0 for r in link.DROP_REASONS}
    d.update(counts)
    return d


def with_value(a: np.ndarray, j: int, value: float) -> np.ndarray:
    out = np.array(a, dtype=float)
    out[j] = value
    return out


def with_byte(data: bytes, offset: int, value: int) -> bytes:
    return data[:offset] + bytes([value]) + data[offset + 1:]


# --- 1. bad packets are dropped, counted and never applied ------------------------------

def test_every_bad_packet_is_dropped_counted_and_nothing_is_applied(clients):
    with ServerThread(max_wall=4.0) as st:
        a, b = clients(), clients()
        welcome = a.hello(st.address)
        token, n = welcome.token, welcome.n
        emax = np.asarray(welcome.effort_max)
        assert n == st.srv.n
        assert np.allclose(emax, st.srv.plant.effort_max)
        assert welcome.Ts == pytest.approx(TS)
        max_age = st.srv.max_age
        # a newest STATE old enough that `newest - max_age - 1` is a valid number
        s = a.state_at_least(max_age + 5)
        assert s.flags & link.FLAG_ROBOT_HOLD and s.applied_seq == link.NO_SEQ
        zero = np.zeros(n)
        seq = iter(range(100, 10_000))

        def fresh(tau=zero, token=token, nseq=None) -> bytes:
            """A COMMAND answering the newest STATE (read just now)."""
            ss = a.newest_state().seq
            return link.encode_command(token, next(seq) if nseq is None else nseq, ss,
                                       time.monotonic(), tau)

        valid = fresh()
        assert len(valid) == link.packet_size(link.COMMAND, n)
        sent = {}

        def send(reason, data, sock=a):
            sock.send(st.address, data)
            sent[reason] = sent.get(reason, 0) + 1

        send("short", valid[:5])                                   # a few bytes
        send("short", valid[:-1])                                  # a COMMAND less a byte
        send("oversized", fresh() + b"\x00")                       # a COMMAND plus a byte
        send("magic", b"XXXX" + fresh()[4:])
        send("version", with_byte(fresh(), 4, link.PROTOCOL_VERSION + 1))
        send("kind", with_byte(fresh(), 5, 9))                     # no such kind
        st_pkt = link.encode_state(token, next(seq), link.NO_SEQ, 0.0, 0.0, -1.0, zero,
                                   zero, zero)
        send("kind", st_pkt)                                       # a STATE to the robot
        send("joints", fresh(tau=np.zeros(n + 1)))                 # n + 1, well formed
        send("token", fresh(token=token ^ 0x10))
        send("peer", fresh(), sock=b)                              # the right token, from B
        ss = a.newest_state().seq
        send("stale", link.encode_command(token, next(seq), ss - max_age - 1,
                                          time.monotonic(), zero))  # too old
        send("stale", link.encode_command(token, next(seq), ss + 1000,
                                          time.monotonic(), zero))  # from the future
        send("non_finite", fresh(tau=with_value(zero, 0, np.nan)))
        send("non_finite", fresh(tau=with_value(zero, n - 1, np.inf)))
        send("over_limit", fresh(tau=with_value(zero, 0, 1.01 * emax[0])))
        send("over_limit", fresh(tau=with_value(zero, n - 1, -1.01 * emax[n - 1])))
        last = a.settle(4)
        # nothing applied: the STATEs still say the robot holds, no command applied
        assert last.flags & link.FLAG_ROBOT_HOLD and last.applied_seq == link.NO_SEQ
        rep = st.finish()
    assert set(sent) == set(link.DROP_REASONS) - {"out_of_sequence", "late", "ended"}
    assert rep["dropped"] == expected_drops(**sent)
    assert rep["accepted"] == 0
    assert rep["applied_periods"] == 0
    assert rep["hold_periods"] == rep["periods"] > 0
    assert [h["reason"] for h in rep["holds"]] == ["start"]
    assert rep["sessions"] == 1 and rep["peer"] == list(a.address)
    assert rep["hold_drift_rad"] < HOLD_DRIFT_MAX  # the robot's own hold (see the bound)


def test_duplicate_and_lower_seq_are_out_of_sequence(clients):
    with ServerThread(max_wall=4.0) as st:
        a = clients()
        welcome = a.hello(st.address)
        token, emax = welcome.token, np.asarray(welcome.effort_max)
        s = a.state_at_least(3)
        first = link.encode_command(token, 10, s.seq, time.monotonic(),
                                    hold_torque(s, emax))
        a.send(st.address, first)
        # applied: a later STATE names it
        deadline = time.monotonic() + 2.0
        while True:
            p = a.newest_state()
            if p.applied_seq == s.seq:
                break
            assert time.monotonic() < deadline, "the valid command was never applied"
        assert not p.flags & link.FLAG_ROBOT_HOLD
        s = a.newest_state()
        a.send(st.address, first)                                  # the same packet again
        a.send(st.address, link.encode_command(token, 10, s.seq, time.monotonic(),
                                               hold_torque(s, emax)))  # its seq, fresh
        a.send(st.address, link.encode_command(token, 9, s.seq, time.monotonic(),
                                               hold_torque(s, emax)))  # a lower seq
        a.settle(4)
        rep = st.finish()
    assert rep["accepted"] == 1
    assert rep["dropped"] == expected_drops(out_of_sequence=3)
    assert rep["applied_periods"] > 0


# --- 2. applied commands, then the command timeout --------------------------------------

def test_valid_commands_are_applied_then_the_robot_holds_on_timeout(clients):
    ct = 25  # [periods]: 100 ms without a command (slack for a loaded machine)
    with ServerThread(max_wall=4.0, command_timeout=ct) as st:
        assert st.srv.command_timeout == ct
        a = clients()
        welcome = a.hello(st.address)
        assert welcome.command_timeout == ct
        token, emax = welcome.token, np.asarray(welcome.effort_max)
        s = a.state_at_least(3)
        n_cmd, answered = 10, []
        for i in range(n_cmd):
            a.send(st.address, link.encode_command(token, i, s.seq, time.monotonic(),
                                                   hold_torque(s, emax)))
            answered.append(s.seq)
            t_answered = s.t_robot  # the last command's STATE's time
            s = a.state_at_least(s.seq + 1)  # one command per period
        # applied: the STATEs name the commands' STATEs and do not flag the hold
        applied = [p for p in [s, *a.drain()] if p.kind == link.STATE]
        assert any(p.applied_seq in answered and not p.flags & link.FLAG_ROBOT_HOLD
                   for p in applied)
        # no more commands: after command_timeout periods the robot holds by itself
        end = a.state_at_least(s.seq + ct + 6)
        assert end.flags & link.FLAG_ROBOT_HOLD and end.applied_seq == link.NO_SEQ
        rep = st.finish()
    assert rep["accepted"] == n_cmd
    assert rep["dropped"] == expected_drops()
    assert rep["applied_periods"] >= n_cmd
    assert rep["applied_periods"] + rep["hold_periods"] == rep["periods"]
    assert [h["reason"] for h in rep["holds"]] == ["start", "command_timeout"]
    # read no earlier than the period of the STATE it answered; the hold begins in the
    # first period more than ct periods after that
    assert rep["holds"][1]["t"] >= t_answered + (ct + 1) * TS - 1e-9
    assert rep["hold_drift_rad"] < HOLD_DRIFT_MAX  # the robot's own hold (see the bound)



def test_commands_after_the_session_ended_are_dropped_as_ended(clients):
    ct = 25
    with ServerThread(max_wall=4.0, command_timeout=ct) as st:
        a = clients()
        welcome = a.hello(st.address)
        token, emax = welcome.token, np.asarray(welcome.effort_max)
        s = a.state_at_least(3)
        a.send(st.address, link.encode_command(token, 1, s.seq, time.monotonic(),
                                               hold_torque(s, emax)))
        end = a.state_at_least(s.seq + ct + 6)  # timed out: the robot holds
        assert end.flags & link.FLAG_ROBOT_HOLD
        for i in range(3):  # a late client: never applied, but counted
            a.send(st.address, link.encode_command(token, 2 + i, end.seq, time.monotonic(),
                                                   hold_torque(end, emax)))
        a.state_at_least(end.seq + 4)
        rep = st.finish()
    assert rep["accepted"] == 1
    assert rep["dropped"] == expected_drops(ended=3)
    assert [h["reason"] for h in rep["holds"]] == ["start", "command_timeout"]


# --- 3. BYE, and the default bind address -----------------------------------------------

def test_bye_from_the_peer_makes_the_robot_hold(clients):
    with ServerThread(max_wall=4.0) as st:
        a = clients()
        welcome = a.hello(st.address)
        token, emax = welcome.token, np.asarray(welcome.effort_max)
        s = a.state_at_least(3)
        for i in range(5):
            a.send(st.address, link.encode_command(token, i, s.seq, time.monotonic(),
                                                   hold_torque(s, emax)))
            s = a.state_at_least(s.seq + 1)
        assert not s.flags & link.FLAG_ROBOT_HOLD
        a.send(st.address, link.encode_bye(token))
        time.sleep(10 * TS)
        a.drain()
        # the session ended: no more STATEs
        with pytest.raises(TimeoutError):
            a.recv(timeout=10 * TS)
        rep = st.finish()
    assert rep["accepted"] == 5
    assert rep["dropped"] == expected_drops()
    assert [h["reason"] for h in rep["holds"]] == ["start", "bye"]
    assert rep["hold_drift_rad"] < HOLD_DRIFT_MAX  # the robot's own hold (see the bound)


def test_server_binds_to_loopback_by_default():
    assert DEFAULT_HOST == "127.0.0.1"
    srv = make_server(SCENARIO, rate=RATE)
    try:
        assert srv.address[0] == "127.0.0.1"
        assert srv.address[1] > 0
        # the defaults the slack above departs from
        assert srv.max_age == 3 and srv.command_timeout == 5
    finally:
        srv.close()


# --- 4. a second HELLO does not take the session over -----------------------------------

def test_hello_from_another_socket_does_not_take_the_session_over(clients):
    with ServerThread(max_wall=4.0) as st:
        a, b = clients(), clients()
        welcome = a.hello(st.address)
        token, emax = welcome.token, np.asarray(welcome.effort_max)
        a.state_at_least(3)
        b.send(st.address, link.encode_hello())
        # no WELCOME to B (nothing at all), and none again to A
        with pytest.raises(TimeoutError):
            b.recv(timeout=0.3)
        assert all(p.kind == link.STATE and p.token == token for p in a.drain())
        # B's commands: without a token ("token"), with A's ("peer"), a BYE ("peer")
        s = a.newest_state()
        tau = hold_torque(s, emax)
        b.send(st.address, link.encode_command(0, 1, s.seq, time.monotonic(), tau))
        b.send(st.address, link.encode_command(token, 2, s.seq, time.monotonic(), tau))
        b.send(st.address, link.encode_bye(token))
        a.settle(4)
        # the session is still A's: its command is accepted, its STATEs keep coming
        s = a.newest_state()
        a.send(st.address, link.encode_command(token, 3, s.seq, time.monotonic(),
                                               hold_torque(s, emax)))
        last = a.settle(4)
        assert not last.flags & link.FLAG_ROBOT_HOLD
        with pytest.raises(TimeoutError):
            b.recv(timeout=0.05)
        rep = st.finish()
    assert rep["sessions"] == 1 and rep["peer"] == list(a.address)
    assert rep["dropped"] == expected_drops(token=2, peer=2)  # HELLO + command; command + BYE
    assert rep["accepted"] == 1
    assert [h["reason"] for h in rep["holds"]] == ["start"]


# --- the CLI ----------------------------------------------------------------------------

def test_cli_serve_refuses_a_non_loopback_host(capsys):
    from opspace.cli.commands import main

    code = main(["serve", SCENARIO, "--host", "0.0.0.0", "--max-time", "1"])
    out, err = capsys.readouterr()
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "--host" in lines[0] and "0.0.0.0" in lines[0]
    assert "listening" not in out


def test_header_layout_used_here():
    """The byte offsets patched above (version at 4, kind at 5) are the docstring's."""
    assert link.HEADER.size == 20
    assert struct.unpack_from("<4sBB", link.encode_hello()) == (link.MAGIC,
                                                                link.PROTOCOL_VERSION,
                                                                link.HELLO)
