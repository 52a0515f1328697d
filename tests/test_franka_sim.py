"""The Franka driver end to end against franky-sim (the vendor protocol's simulator: MuJoCo
FR3 behind libfranka's network protocol), each test with its own simulator in a child
process on its own loopback address, every run and wait bounded in time.

The scenario is fr3_impedance (op-space SMPC, a Cartesian impedance, orientation hold, a
null-space posture). What the tests hold the run to, with the reason of each bound:

* the run ends ``completed`` with the controller's update rate >= 500 Hz median and the
  longest gap between two torque updates < 25 ms (half franky's 50 ms torque watchdog);
* no limiter did the work: the runtime's torque-rate limiter and clip acted in 0 periods
  and the robot applied exactly the torque sent in every state (a limiter acting is a
  fault of the law, not a fix);
* the commanded torque, before any limiter, changes by more than 1 N m in one update on
  at most 0.1 % of updates (a real Franka aborts at 1 N m per 1 ms step:
  ``controller_torque_discontinuity``);
* the impedance tracking error (rms, worst axis) within 2x of the same scenario simulated
  on MuJoCo;
* a force pushed on the simulated hand reveals the stiffness asked within 10 %;
* the simulator killed mid-run ends in ``link_lost`` with nothing non-finite sent; a
  non-finite or over-limit torque of the controller never reaches the robot; Ctrl-C leaves
  the robot in its own hold and keeps the log.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("franky", reason="franky-control (the Franka's protocol) not installed")
pytest.importorskip("franky_sim", reason="franky-sim not installed")

from opspace.runtime.franky_sim import FrankySim  # noqa: E402
from opspace.runtime.realtime import PHASES  # noqa: E402
from opspace.runtime.session import (  # noqa: E402
    controller_factory,
    load_for_link,
    run_on_franka,
)
from opspace.studies import franka_study as fs  # noqa: E402

#: wall-clock timing against a simulator in real time: run alone (tools/run_tests)
pytestmark = pytest.mark.realtime

SCENARIO = "fr3_impedance"
OBSERVER = ['plant.measurement.wrench="observer"']
_hosts = itertools.count(10)


def _host() -> str:
    """A loopback address of its own for each simulator (franky-sim binds libfranka's
    fixed ports on it)."""
    return f"127.0.{os.getpid() % 200 + 20}.{next(_hosts)}"


def _control(runner):
    a = runner.log.arrays()
    return a, a["phase"] == PHASES.index("control")


def test_the_impedance_is_held_smoothly_at_the_robots_rate(tmp_path):
    host = _host()
    with FrankySim(host, max_time=120.0):
        out = tmp_path / "rt"
        p = subprocess.run([sys.executable, "-m", "opspace", "rt", SCENARIO, "--franka", host,
                            "--duration", "10", "--out", str(out), "--no-plots"],
                           capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stdout + p.stderr
    rep = json.loads((out / "runtime.json").read_text())["runtime"]
    assert rep["ended"] == "completed"
    assert rep["update"]["rate_hz_median"] >= 500.0
    assert rep["update"]["longest_gap_s"] < 0.025
    ts = rep["torque_steps"]
    assert ts["step_max"] == 1.0 and ts["share"] <= 1e-3, ts
    lim = rep["limits"]
    assert lim["torque_rate_acted"] == 0 and lim["torque_clip_acted"] == 0
    assert rep["driver"]["unmatched_states"] == 0 and rep["driver"]["dropped_commands"] == 0
    sim = rep["simulated"]
    assert sim["engine"] == "mujoco" and sim["ratio_rms"] <= 2.0, sim
    assert "controller updates: median" in p.stdout


def test_a_push_on_the_hand_reveals_the_stiffness_asked():
    # the wrench from the momentum observer (franky-sim reports none): without a measured
    # wrench the SMC rejects the push as a disturbance (measured: 8760 N/m for 200 asked)
    sc, _ = load_for_link(SCENARIO, OBSERVER, None, robot="franka")
    K = float(np.atleast_1d(sc.data["controller"]["K"])[0])
    host = _host()
    with FrankySim(host, pushes=fs.push_schedule(), max_time=120.0):
        r = fs.on_robot(host, SCENARIO, OBSERVER, duration=fs.PUSH_OFF + 0.5, push=True)
    assert r["ended"] == "completed"
    assert abs(r["stiffness"] / K - 1.0) <= 0.10, r["stiffness"]


def test_a_simulator_killed_mid_run_ends_in_link_lost_with_nothing_non_finite_sent():
    host = _host()
    with FrankySim(host, max_time=60.0) as sim:
        killer = threading.Timer(2.0, sim.kill)
        killer.start()
        try:
            t0 = time.monotonic()
            runner, _ = run_on_franka(host, SCENARIO, duration=8.0)
            took = time.monotonic() - t0
        finally:
            killer.cancel()
    rep = runner.report
    assert rep["safe_hold"]["reason"] == "link_lost", rep["safe_hold"]
    assert took < 6.0  # ended at the loss, not at the run's end
    a, _ = _control(runner)
    assert np.all(np.isfinite(a["tau_cmd"][np.isfinite(a["sent"])]))
    # nothing written once the loss was found: the last logged period was not sent
    assert not np.isfinite(a["sent"][-1])


class _Bad:
    """A controller that commands NaN once and far over the limits once."""

    def __init__(self, inner, at_nan: int, at_big: int):
        self.inner, self.k = inner, 0
        self.at_nan, self.at_big = at_nan, at_big

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def reset(self, meas):
        self.k = 0
        return self.inner.reset(meas)

    def step(self, meas):
        tau = np.array(self.inner.step(meas), dtype=float)
        self.k += 1
        if self.k == self.at_big:
            tau[0] = 500.0
        if self.k == self.at_nan:
            tau[:] = np.nan
        return tau


def test_an_over_limit_or_nan_torque_never_reaches_the_robot():
    sc, ov = load_for_link(SCENARIO, (), None, robot="franka")
    base = controller_factory(sc, ov)
    host = _host()
    with FrankySim(host, max_time=60.0):
        runner, _ = run_on_franka(host, SCENARIO, duration=3.0,
                                  make=lambda d: _Bad(base(d), at_nan=800, at_big=300))
    rep = runner.report
    assert rep["safe_hold"]["reason"] == "non_finite_command"
    a, _ = _control(runner)
    sent = a["tau_cmd"][np.isfinite(a["sent"])]
    assert np.all(np.isfinite(sent))
    assert np.all(np.abs(sent) <= runner.driver.effort_max)
    assert rep["limits"]["torque_clip_acted"] >= 1  # the 500 N m command: clipped
    assert runner.driver.dropped_commands == 0  # nothing the driver had to refuse


def test_ctrl_c_leaves_the_robot_in_its_own_hold_and_keeps_the_log(tmp_path):
    import franky

    host = _host()
    out = tmp_path / "rt"
    with FrankySim(host, max_time=90.0):
        p = subprocess.Popen([sys.executable, "-m", "opspace", "rt", SCENARIO, "--franka",
                              host, "--duration", "20", "--out", str(out), "--no-plots",
                              "--compare", "none"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
        try:
            end = time.monotonic() + 60.0
            for line in p.stdout:  # the first line is printed before the session
                if line.startswith("scenario ") or time.monotonic() > end:
                    break
            time.sleep(3.0)
            p.send_signal(signal.SIGINT)
            stdout, stderr = p.communicate(timeout=60)
        finally:
            if p.poll() is None:
                p.kill()
        assert p.returncode == 130, stdout + stderr
        robot = franky.Robot(host, realtime_config=franky.RealtimeConfig.Ignore)
        assert not robot.is_in_control and not robot.has_errors
        q1 = np.array(robot.state.q)
        time.sleep(0.5)
        q2 = np.array(robot.state.q)
    assert np.max(np.abs(q2 - q1)) < 1e-3  # held still by the robot itself
    rep = json.loads((out / "runtime.json").read_text())["runtime"]
    assert rep["interrupted"] and rep["safe_hold"]["reason"] == "interrupted"
    log = np.load(out / "runtime.npz")
    assert np.sum(log["phase"] == PHASES.index("control")) > 1000
