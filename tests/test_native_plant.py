"""The compiled control period (opspace.plant.native_plant) against Plant.advance in Python.

Both plants get the same commands; after every period the compiled one is put back on the
reference's state, so each comparison is of one period from the same state (what the
compiled step must reproduce: 1e-10), and a free run of both shows how far round-off alone
carries them apart."""

import numpy as np
import pytest

from opspace.core import native
from opspace.core.torque_filter import F1, F2
from opspace.plant import Plant, TorqueFilter, Wrench
from opspace.robots import load_robot


class _Hold:
    """A robot controller stub: a PD hold about the start pose [N m]."""

    def __init__(self, q0):
        self.q0 = np.array(q0)

    def torque(self, t, q, qd):
        return 5.0 * (self.q0 - q) - 0.5 * qd


def _plants(robot, filt, friction, substeps, saturate=True, direct=False, **kw):
    out = []
    for nat in (False, True):
        f = TorqueFilter(*filt, robot.n) if filt is not None else None
        q0 = np.clip(np.linspace(-0.4, 0.6, robot.n), robot.q_min + 0.2, robot.q_max - 0.2)
        out.append(Plant(robot, 1e-3, substeps=substeps, delay=2, torque_filter=f,
                         friction=friction, saturate=saturate, q0=q0, native=nat,
                         robot_controller=_Hold(q0) if direct else None, **kw))
    return out


def _commands(robot, plant, k, amp):
    g = robot.gravity(plant.q0)
    t = k * plant.Ts
    return g + amp * robot.effort_max * np.sin(2 * np.pi * (1.3 + np.arange(robot.n)) * t)


def _sync(dst, src):
    dst.q, dst.qd = src.q.copy(), src.qd.copy()
    if src.filter is not None:
        dst.filter.x = src.filter.x.copy()


CASES = [  # robot, filter, friction, substeps, command amplitude (of the effort limit)
    ("yumi_left", F2, True, 2, 0.05),
    ("yumi_left", F2, False, 2, 0.05),
    ("yumi_left", F1, True, 1, 0.05),
    ("yumi_left", None, True, 4, 0.05),
    ("yumi_left", None, False, 2, 0.05),
    ("yumi_left", F2, True, 2, 1.5),   # saturating
    ("planar2", None, True, 2, 0.2),
]


@pytest.mark.parametrize("name, filt, friction, substeps, amp", CASES)
def test_one_period_matches_the_python_period(name, filt, friction, substeps, amp):
    robot = load_robot(name)
    ref, fast = _plants(robot, filt, friction, substeps)
    worst = {"q": 0.0, "qd": 0.0, "tau_m": 0.0, "x": 0.0}
    sat = 0
    for k in range(400):
        u = _commands(robot, ref, k, amp)
        ref.advance(u)
        fast.advance(u)
        worst["q"] = max(worst["q"], np.abs(fast.q - ref.q).max())
        worst["qd"] = max(worst["qd"], np.abs(fast.qd - ref.qd).max()
                          / max(1.0, np.abs(ref.qd).max()))
        worst["tau_m"] = max(worst["tau_m"], np.abs(fast.tau_m - ref.tau_m).max()
                             / max(1.0, np.abs(ref.tau_m).max()))
        if filt is not None:
            worst["x"] = max(worst["x"], np.abs(fast.filter.x - ref.filter.x).max()
                             / max(1.0, np.abs(ref.filter.x).max()))
        np.testing.assert_array_equal(fast.saturated, ref.saturated)
        sat += int(ref.saturated.any())
        _sync(fast, ref)
    # most periods are quiet (a run without friction can drift to an end stop: those
    # periods run in Python on both)
    assert fast.native_periods > 100 and ref.native_periods == 0
    assert fast.kink_steps == ref.kink_steps
    assert max(worst.values()) < 1e-10, worst
    if amp > 1.0:
        assert sat > 100  # the saturating case does saturate
    if friction and name == "yumi_left":
        assert ref.kink_steps > 0  # the ROS2 redo was exercised


def test_the_robot_controllers_torque_enters_alike(yumi):
    ref, fast = _plants(yumi, F2, True, 2, direct=True)
    for k in range(200):
        u = _commands(yumi, ref, k, 0.05)
        ref.advance(u)
        fast.advance(u)
        assert np.abs(fast.qd - ref.qd).max() < 1e-10
        _sync(fast, ref)
    assert fast.native_periods == 200


def _pd(robot, plant, k):
    """A gravity-compensated PD about a slow sine around the start pose [N m]."""
    t = k * plant.Ts
    q_ref = plant.q0 + 0.2 * np.sin(2 * np.pi * 0.5 * t)
    return robot.gravity(plant.q) + 20.0 * (q_ref - plant.q) - 2.0 * plant.qd


def test_a_free_run_stays_within_round_off(yumi):
    # no re-sync: 1 s of the F2 + friction plant under a PD (each on its own state; stick-slip,
    # band edges crossed); round-off grows through the friction's kinks but stays far below
    # any physical scale
    ref, fast = _plants(yumi, F2, True, 2)
    for k in range(1000):
        ref.advance(_pd(yumi, ref, k))
        fast.advance(_pd(yumi, fast, k))
    assert ref.kink_steps > 0 and fast.native_periods == 1000
    # measured here: 3.7e-9 rad and 5e-8 rad/s apart after 1 s, on a 0.27 rad motion; the
    # bounds leave round-off of another BLAS a factor of 30 (and are 1e-6 of the motion)
    assert np.abs(fast.q - ref.q).max() < 1e-7
    assert np.abs(fast.qd - ref.qd).max() < 1e-6


def test_wrench_and_end_stops_take_the_python_period(yumi):
    # an acting wrench: every period in Python
    _, fast = _plants(yumi, F2, True, 2, wrench=Wrench([0.0, 0.0, -5.0, 0.0, 0.0, 0.0]))
    for k in range(20):
        fast.advance(_commands(yumi, fast, k, 0.05))
    assert fast.native_periods == 0
    # a joint started at its limit: near its stop, so those periods run in Python
    _, fast = _plants(yumi, None, True, 2)
    fast.q0[0] = yumi.q_max[0] + 0.025  # 5 mm off the stop surface
    fast.reset()
    for k in range(20):
        fast.advance(_commands(yumi, fast, k, 0.05))
    assert fast.native_periods < 20
    # switched off: always Python
    ref, _ = _plants(yumi, F2, True, 2)
    for k in range(5):
        ref.advance(_commands(yumi, ref, k, 0.05))
    assert ref.native_periods == 0


def test_the_compiled_stop_test_is_end_stops_near(yumi, rng):
    _, fast = _plants(yumi, F2, True, 2)
    core = fast._native_core()
    es = fast.end_stops
    hits = 0
    for _ in range(2000):
        q = rng.uniform(es.lower - 0.05, es.upper + 0.05)
        qd = rng.normal(scale=3.0, size=yumi.n)
        T = rng.choice([1e-3, 5e-4, 4e-3])
        ref = bool(es.near(q, qd, T).any())
        assert core.stops_near(q, qd, T) == ref
        hits += ref
    assert 200 < hits < 1990  # both answers occur


def test_the_compiled_friction_is_the_friction_model(yumi, rng):
    fm = yumi.friction
    fr = native.friction(fm)
    th = fm.p.qd_th
    for _ in range(500):
        q = rng.uniform(-2.0, 2.0, yumi.n)
        # inside the band, at and around its edges, in the Stribeck region, at rest
        qd = rng.choice([-1.0, 1.0], yumi.n) * th * rng.choice([0.0, 0.5, 1.0, 1.0 + 1e-12,
                                                                 3.0, 300.0], yumi.n)
        np.testing.assert_allclose(fr.torque(q, qd), fm.torque(q, qd), rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(fr.dtorque_dqd(qd), fm.dtorque_dqd(q, qd), rtol=1e-14,
                                   atol=1e-15)
