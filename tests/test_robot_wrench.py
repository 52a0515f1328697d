"""The robot's own wrench estimate as the measured wrench (``plant.measurement.wrench =
"robot"``): the controller is handed it, the momentum observer runs beside it on the same run
(its wrench logged as ``h_est``), and the runtime reports the two side by side. franky-sim
reports no wrench, so the path is tested here on injected and simulated states."""

from __future__ import annotations

import time

import numpy as np

from opspace.control.observed_wrench import ObservedWrench
from opspace.core.measurement import Measurement
from opspace.runtime.driver import DriverState
from opspace.runtime.limits import RuntimeLimits
from opspace.runtime.realtime import RealtimeRunner
from opspace.sim.scenario import load_scenario
from opspace.sim.simulate import run_scenario
from opspace.studies import franka_study as fs

ROBOT = ['plant.measurement.wrench="robot"']


def test_the_scenario_hands_the_measured_wrench_and_observes_beside_it():
    built = load_scenario("fr3_impedance", ROBOT).build()
    c = built.controller
    assert isinstance(c, ObservedWrench) and c.use == "measured"
    seen = []
    inner_step = c.inner.step

    def spy(meas):
        seen.append(None if meas.h is None else np.array(meas.h))
        return inner_step(meas)

    c.inner.step = spy
    q = np.asarray(built.plant.q)
    h = np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3])
    c.reset(Measurement(t=0.0, q=q, qd=np.zeros(7), h=h, tau=np.zeros(7)))
    for k in range(1, 4):
        c.step(Measurement(t=k * 1e-3, q=q, qd=np.zeros(7), h=h, tau=np.zeros(7)))
    assert all(np.array_equal(s, h) for s in seen)  # the robot's, not the observer's
    assert c.signals["h_est"].shape == (6,)  # the observer's, beside it


def test_in_simulation_the_robots_estimate_is_the_exact_wrench_and_shapes_the_stiffness():
    # the FR3's stiffness under a 20 N push with the robot's own wrench (ideal here); the
    # observer logged beside it sees the push too, up to the model's error
    r = fs.on_simulation("fr3_impedance", ROBOT, fs.PUSH_OFF + 0.5, push=True)
    assert abs(r["stiffness"] / 200.0 - 1.0) <= 0.10, r["stiffness"]
    res, _ = run_scenario("fr3_impedance", [*ROBOT, "duration=1.0"])
    assert "h_est" in res.signals and np.all(np.isfinite(res.signals["h_est"]))


class _ScriptedRobot:
    """A driver whose robot stands still and reports a constant wrench estimate (and, from
    the state ``error_at`` on, an error of its own)."""

    n, Ts, robot_delay = 7, 0.001, 0
    adds_gravity, adds_friction = True, False

    def __init__(self, q, h, periods, error_at=None):
        self.q, self.h, self.periods = np.asarray(q, dtype=float), np.asarray(h), periods
        self.error_at = error_at
        self.written_at: list[int] = []
        self.effort_max = np.array([87.0] * 4 + [12.0] * 3)
        self.dropped, self.k, self.sent = {}, 0, []

    def connect(self, timeout):
        pass

    def read_state(self, timeout):
        if self.k >= self.periods:
            return None
        self.k += 1
        applied = self.k - 2 if self.k >= 2 else None
        err = "robot error: joint_reflex" if self.error_at and self.k >= self.error_at \
            else None
        return DriverState(seq=self.k, t=self.k * self.Ts, q=self.q.copy(), qd=np.zeros(7),
                           tau=np.zeros(7), h=self.h.copy(), robot_hold=err is not None,
                           applied_seq=applied, t_send=np.nan, t_recv=time.perf_counter(), rtt=None,
                           error=err)

    def write_torque(self, tau, seq):
        self.sent.append(np.array(tau))
        self.written_at.append(seq)

    def close(self):
        pass


def test_the_runtime_reports_the_robots_wrench_beside_the_observers():
    sc = load_scenario("fr3_impedance", ROBOT)
    h = np.array([0.0, 5.0, 0.0, 0.0, 0.0, 0.0])
    drv = _ScriptedRobot(sc.data["robot"]["q0"], h, periods=400)
    runner = RealtimeRunner(drv, lambda d: load_scenario("fr3_impedance", ROBOT).build()
                            .controller, 0.25, limits=RuntimeLimits(deadline=1.0),
                            delay="configured", warmup=50)
    runner.run()
    w = runner.report["wrench"]
    np.testing.assert_allclose(w["robot_rms"], np.abs(h))
    assert w["observer_rms"] is not None and len(w["difference_rms"]) == 6
    log = runner.log.arrays()
    assert np.all(log["h"][np.isfinite(log["sent"])] == h)


def test_a_robot_error_ends_the_session_at_once_with_nothing_written_after_it():
    sc = load_scenario("fr3_impedance", ROBOT)
    drv = _ScriptedRobot(sc.data["robot"]["q0"], np.zeros(6), periods=400, error_at=120)
    runner = RealtimeRunner(drv, lambda d: load_scenario("fr3_impedance", ROBOT).build()
                            .controller, 0.25, limits=RuntimeLimits(deadline=1.0),
                            delay="configured", warmup=50)
    runner.run()
    rep = runner.report
    assert rep["safe_hold"]["reason"] == "robot_error"
    assert rep["safe_hold"]["detail"] == "robot error: joint_reflex"
    assert max(drv.written_at) < 120  # the state with the error was answered by nothing
    assert drv.k == 120  # and no state was read after it


def test_a_scenario_of_another_robot_is_refused_for_a_franka():
    import pytest

    from opspace.core.errors import ScenarioError
    from opspace.runtime.session import load_for_link

    with pytest.raises(ScenarioError, match="robot.name = 'xarm7': a Franka runs"):
        load_for_link("xarm7_smpc", (), None, robot="franka")
    load_for_link("panda_smpc", (), None, robot="franka")  # a Franka's model: accepted
