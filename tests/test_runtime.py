"""The real-time runtime over the UDP link, against the robot server in its own process on
127.0.0.1 (bounded: every run is a fraction of a second of control, every wait has a
timeout).

Each link and loop fault is injected and must end in the safe hold with its reason, no
non-finite torque sent, the log kept; the measured delay is handed to the predictor and a
controller whose delay is off by one step either way is reported; Ctrl-C during
``opspace rt`` ends in the safe hold and keeps the log.

The scenario is fig2_9_smc_sta (the YuMi under joint-space SMC, the cheapest 7-DOF
controller) at 250 Hz: a 4 ms period leaves the 2-core machine room for the server, the
runtime and pytest itself, so a fault the test did not inject (a missed deadline) does not
occur by accident.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from opspace.runtime.driver import UdpRobotDriver
from opspace.runtime.limits import RuntimeLimits
from opspace.runtime.realtime import PHASES, RealtimeRunner
from opspace.runtime.robot_server import LinkFaults
from opspace.runtime.session import ServerProcess, controller_factory, load_for_link, save_run

#: wall-clock timing over a real link: run alone on the machine (tools/run_tests)
pytestmark = pytest.mark.realtime

SCENARIO, RATE = "fig2_9_smc_sta", 250.0
WARMUP = 50  # periods (0.2 s); control starts at about STATE 50
#: the tests' limits: the defaults, but a deadline of 2 periods (8 ms), so that on a machine
#: slower than this one a missed deadline the test did not inject does not end its run
LIMITS = RuntimeLimits(deadline=2.0 / RATE)
DEADLINE_ARGS = ["--deadline", repr(2.0 / RATE)]
FAULT_AT = 100  # where a burst of faults starts: 100 STATEs after the first command was
# applied (the warm-up's 50 periods, then 50 under control; the run has 125)


def run_link(tmp_path, faults=None, make=None, duration=0.5, delay="measured", overrides=(),
             limits=None):
    """A run over the link against the robot server in its own process (a server thread
    would share this interpreter's lock with the runtime: its timing, and so the faults'
    periods, would depend on the machine's load)."""
    sc, ov = load_for_link(SCENARIO, overrides, RATE)
    make = make or controller_factory(sc, ov)
    limits = limits or LIMITS
    with ServerProcess(duration + 20.0, SCENARIO, overrides, RATE, None, faults) as sp:
        runner = RealtimeRunner(UdpRobotDriver(sp.address), make, duration, limits=limits,
                                delay=delay, warmup=WARMUP)
        try:
            runner.run()
        finally:
            server = sp.report()
    files = save_run(tmp_path / "run", runner, server)
    return runner, server, files


def check_safe_hold(runner, server, files, reason):
    """The run ended in the safe hold for ``reason``; every torque sent was finite and
    within the limits; the log is on disk; the robot then held by itself."""
    r = runner.report
    assert r["safe_hold"] is not None, r["ended"]
    assert r["safe_hold"]["reason"] == reason, r["safe_hold"]
    log = np.load(files[0])
    tau = log["tau_cmd"]
    assert len(tau) == r["periods"] > WARMUP
    assert np.all(np.isfinite(tau))
    em = runner.sup.c.model.effort_max
    assert np.all(np.abs(tau) <= em + 1e-9)
    rate = np.abs(np.diff(tau, axis=0)).max(initial=0.0)
    assert rate <= RuntimeLimits().torque_rate / RATE + 1e-9
    assert PHASES[log["phase"][-1]] == "safe_hold"
    saved = json.loads(files[1].read_text())
    assert saved["runtime"]["safe_hold"]["reason"] == reason
    assert server is not None and server["holds"][-1]["reason"] in ("bye", "command_timeout")
    return r


def test_a_clean_run_completes_and_reports_its_timing(tmp_path):
    runner, server, files = run_link(tmp_path)
    r = runner.report
    assert r["ended"] == "completed" and r["safe_hold"] is None
    # the controller's 0.5 s on the robot's clock: its periods with a fresh state, less any
    # state superseded (a period whose read timed out before the state came, on a loaded
    # machine, is a stale period besides them)
    a = runner.log.arrays()
    t = a["t"][a["phase"] == PHASES.index("control")]
    assert t[-1] - t[0] == pytest.approx(0.5 - 1.0 / RATE, abs=0.5 / RATE)
    fresh = r["control_periods"] - r["stale_periods"]
    assert round(0.5 * RATE) - r["superseded_states"] <= fresh <= round(0.5 * RATE)
    for key in ("compute_s", "state_interval_s", "one_way_latency_s"):
        assert r[key]["median"] > 0
    # the link measured: one period of the link plus the robot's own delay (0 here)
    assert r["delay"]["measured"] == 1 and r["delay"]["robot_delay"] == 0
    assert server["accepted"] > 0 and sum(server["dropped"].values()) == 0
    assert np.all(np.isfinite(np.load(files[0])["tau_cmd"]))


def test_lost_packets_end_in_the_safe_hold(tmp_path):
    faults = LinkFaults(drop=range(FAULT_AT, FAULT_AT + 40))
    runner, server, files = run_link(tmp_path, faults)
    r = check_safe_hold(runner, server, files, "link_lost")
    # the watchdog: link_timeout 0.02 s = 5 periods at 250 Hz; the 6th stale period in a row
    # trips (stale periods before the burst, the link's jitter, do not count)
    assert r["safe_hold"]["detail"].startswith("no fresh measurement for 6 periods")


def test_late_packets_are_dropped_and_end_in_the_safe_hold(tmp_path):
    faults = LinkFaults(late=range(FAULT_AT, FAULT_AT + 40))
    runner, server, files = run_link(tmp_path, faults)
    r = check_safe_hold(runner, server, files, "link_lost")
    assert r["dropped"].get("late", 0) >= 1
    assert "late" in r["safe_hold"]["detail"]


def test_duplicated_packets_are_dropped_and_a_burst_ends_in_the_safe_hold(tmp_path):
    faults = LinkFaults(duplicate=range(FAULT_AT, FAULT_AT + 40))
    runner, server, files = run_link(tmp_path, faults)
    r = check_safe_hold(runner, server, files, "link_degraded")
    # more than bad_packets = 10 within 0.2 s: the 11th duplicate trips it
    assert r["safe_hold"]["detail"].startswith(f"{RuntimeLimits().bad_packets + 1} bad packets")
    assert r["dropped"]["out_of_sequence"] == 40  # every duplicate dropped (the burst goes on)


def test_reordered_packets_are_dropped_and_a_burst_ends_in_the_safe_hold(tmp_path):
    faults = LinkFaults(reorder=range(FAULT_AT, FAULT_AT + 60, 2))  # swap pairs
    runner, server, files = run_link(tmp_path, faults)
    r = check_safe_hold(runner, server, files, "link_degraded")
    # the count is checked once a period, after the driver's read, which drops every stale
    # packet it finds: a period that starts late (the wall clock) reads two swapped pairs at
    # once and sees the count jump past limit + 1 (measured: 11, once in a full-suite run 12)
    lim = RuntimeLimits().bad_packets
    detail = r["safe_hold"]["detail"]
    assert detail.split()[1:3] == ["bad", "packets"], detail
    assert lim < int(detail.split()[0]) <= lim + 3, detail
    assert r["dropped"]["out_of_sequence"] == 30  # every swapped one arrives after its next


def test_a_nan_in_the_state_ends_in_the_safe_hold(tmp_path):
    # a burst: the runtime reads the newest state, a single NaN one may be superseded
    runner, server, files = run_link(tmp_path, LinkFaults(nan=range(FAULT_AT, FAULT_AT + 10)))
    r = check_safe_hold(runner, server, files, "non_finite_measurement")
    assert "q[0] = nan" in r["safe_hold"]["detail"]


class Stalling:
    """A controller that stops keeping up: from its ``after``-th step each step sleeps
    ``stall`` seconds (longer than the period)."""

    def __init__(self, inner, after: int, stall: float):
        self.inner, self.after, self.stall, self.k = inner, after, stall, 0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def reset(self, meas):
        self.k = 0
        self.inner.reset(meas)

    def step(self, meas):
        self.k += 1
        if self.k > self.after:
            time.sleep(self.stall)
        return self.inner.step(meas)


def test_a_stalled_controller_ends_in_the_safe_hold(tmp_path):
    sc, ov = load_for_link(SCENARIO, (), RATE)
    base = controller_factory(sc, ov)
    made = []

    def make(delay):
        c = base(delay)
        if delay is None:  # the warm-up's model controller: not the one in charge
            return c
        # 1.5 periods per step: every step misses its deadline, while the commands still
        # come well within the robot's command timeout (5 periods), which must not fire first
        made.append(Stalling(c, after=30, stall=1.5 / RATE))
        return made[-1]

    runner, server, files = run_link(tmp_path, make=make, limits=RuntimeLimits())
    r = check_safe_hold(runner, server, files, "missed_deadline")
    # more than max_consecutive_misses = 3 in a row: the 4th late period trips it (a miss
    # the machine's load adds before the stall may count too)
    assert r["missed_deadlines"] >= 4
    assert "4 periods in a row" in r["safe_hold"]["detail"]


def test_a_controller_exception_ends_in_the_safe_hold(tmp_path):
    sc, ov = load_for_link(SCENARIO, (), RATE)
    base = controller_factory(sc, ov)

    class Failing(Stalling):
        # fails on its 3rd step under control: the fewer periods before the failure, the
        # fewer a slow machine has to starve the robot of commands (20 steps once let the
        # robot's own 20-period command timeout fire first, in CI on a loaded hour)
        def step(self, meas):
            self.k += 1
            if self.k > 2:
                raise RuntimeError("boom")
            return self.inner.step(meas)

    def make(delay):
        c = base(delay)
        return c if delay is None else Failing(c, 0, 0.0)

    runner, server, files = run_link(tmp_path, make=make)
    r = check_safe_hold(runner, server, files, "controller_error")
    assert "boom" in r["safe_hold"]["detail"]


DELAYED = ("plant.delay=2", "controller.prediction='euler'")


def test_the_measured_delay_goes_to_the_predictor(tmp_path):
    runner, _, _ = run_link(tmp_path, overrides=DELAYED, duration=0.3)
    d = runner.report["delay"]
    # the robot's internal delay 1 plus the link's period: the scenario's 2 steps
    assert d["robot_delay"] == 1 and d["warmup_estimate"] == 2 and d["measured"] == 2
    assert d["configured"] == 2 and d["mismatch"] == 0
    assert runner.sup.c.d == 2


@pytest.mark.parametrize("off", [-1, 1])
def test_a_mis_estimated_delay_is_reported(tmp_path, off):
    # the controller is handed the delay measured over the warm-up, one step off: the delay
    # measured during the run is compared with it (on a machine too slow to answer within
    # a period the link's delay is 2 and the measured one 3: the comparison still holds)
    sc, ov = load_for_link(SCENARIO, DELAYED, RATE)
    base = controller_factory(sc, ov)

    def make(delay):
        return base(None if delay is None else delay + off)

    runner, _, _ = run_link(tmp_path, overrides=DELAYED, duration=0.3, make=make)
    d = runner.report["delay"]
    assert d["configured"] == d["warmup_estimate"] + off
    assert d["mismatch"] == d["configured"] - d["measured"]
    ev = [e for e in runner.report["events"] if e["kind"] == "delay_mismatch"]
    # reported whenever the run's delay differs from the controller's: here always, unless
    # the machine's load moved the run's own delay by exactly ``off`` from the warm-up's
    assert bool(ev) == (d["mismatch"] != 0)
    if d["measured"] == d["warmup_estimate"]:
        assert d["mismatch"] == off
    if ev:
        assert ev[0]["configured"] == d["configured"] and ev[0]["measured"] == d["measured"]


def test_ctrl_c_during_a_run_ends_in_the_safe_hold_and_keeps_the_log(tmp_path):
    out = tmp_path / "rt"
    cmd = [sys.executable, "-m", "opspace", "rt", SCENARIO, "--rate", str(RATE),
           "--duration", "30", "--out", str(out), *DEADLINE_ARGS]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            lines.append(line)
            if line.startswith("robot server started") or not line:
                break
        assert lines[-1].startswith("robot server started"), lines
        time.sleep(1.5)  # connect, warm up (0.4 s), then under control
        proc.send_signal(signal.SIGINT)
        rest, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    saved = json.loads((out / "runtime.json").read_text())
    r = saved["runtime"]
    assert r["interrupted"] and r["safe_hold"]["reason"] == "interrupted"
    log = np.load(out / "runtime.npz")
    phase = [PHASES[p] for p in log["phase"]]
    assert "control" in phase and phase[-1] == "safe_hold"
    # held for hold_time after the Ctrl-C (0.2 s = 50 periods at 250 Hz)
    assert phase.count("safe_hold") == round(RuntimeLimits().hold_time * RATE)
    assert np.all(np.isfinite(log["tau_cmd"]))
    assert saved["server"]["holds"][-1]["reason"] == "bye"
    assert "safe hold (interrupted" in rest


def test_rt_bad_input_is_one_line(capsys):
    from opspace.cli.commands import main

    assert main(["rt", SCENARIO, "--rate", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--rate" in err[0]
    assert main(["rt", "fig6_4_experiment", "--duration", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "experiment.enabled" in err[0]
    assert main(["rt", SCENARIO, "--server", "nohost"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--server" in err[0]


def test_rt_against_a_server_that_is_not_there_is_one_line(capsys, tmp_path):
    from opspace.cli.commands import main

    assert main(["rt", SCENARIO, "--server", "127.0.0.1:9", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no robot server answered" in err[0]


@pytest.mark.skipif(os.name != "posix", reason="signals")
def test_server_ignores_nothing_it_should_not():
    # the server process runs in its own session: a Ctrl-C in the terminal is the runtime's
    with ServerProcess(5.0, SCENARIO, (), RATE) as sp:
        assert os.getpgid(sp.proc.pid) != os.getpgid(0)
        assert sp.address[0] == "127.0.0.1"
        drv = UdpRobotDriver(sp.address)
        drv.connect(5.0)
        drv.close()
        rep = sp.report()
    assert rep["sessions"] == 1 and rep["holds"][-1]["reason"] == "bye"


@pytest.mark.parametrize("argv, field", [
    (["serve", SCENARIO, "--port", "70000"], "--port"),
    (["serve", SCENARIO, "--faults", '{"drop": 3}'], "faults.drop"),
    (["serve", SCENARIO, "--faults", "[1]"], "--faults"),
    (["serve", SCENARIO, "--faults", '{"lost": [1]}'], "faults.lost"),
    (["rt", SCENARIO, "--server", "127.0.0.1:99999"], "--server"),
    (["rt", SCENARIO, "--torque-rate", "-1"], "--torque-rate"),
    (["rt", SCENARIO, "--deadline", "nan"], "--deadline"),
])
def test_serve_and_rt_bad_options_are_one_line(capsys, argv, field):
    from opspace.cli.commands import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0], err


def test_rt_against_a_separately_started_server(tmp_path, capsys):
    from opspace.cli.commands import main

    report = tmp_path / "server.json"
    cmd = [sys.executable, "-m", "opspace", "serve", SCENARIO, "--rate", str(RATE),
           "--max-time", "30", "--report", str(report)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("listening on 127.0.0.1:") and "loopback only" in line, line
        address = line.split()[2]
        code = main(["rt", SCENARIO, "--rate", str(RATE), "--duration", "0.3", "--server",
                     address, "--out", str(tmp_path / "rt"), "--no-plots", *DEADLINE_ARGS])
        out = capsys.readouterr().out
        proc.communicate(timeout=30)  # the session ended: the server ends after 50 periods
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 0, out
    assert "ended: completed" in out
    server = json.loads(report.read_text())
    assert server["sessions"] == 1 and server["holds"][-1]["reason"] == "bye"
    r = json.loads((tmp_path / "rt" / "runtime.json").read_text())["runtime"]
    # the controller's 0.3 s on the robot's clock: its periods with a fresh state, less any
    # state superseded
    fresh = r["control_periods"] - r["stale_periods"]
    assert round(0.3 * RATE) - r["superseded_states"] <= fresh <= round(0.3 * RATE)
