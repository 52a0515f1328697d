"""The runtime's per-period parts without the link: the torque and torque-rate limits
against their closed form, the task-error clip against the geometry it promises, the hold,
the robot-adds-gravity flag, and the supervisor's logging of each limit."""

from __future__ import annotations

import time

import numpy as np
import pytest

from opspace.core.measurement import Measurement
from opspace.runtime.limits import RuntimeLimits, TaskErrorClip, TorqueLimiter
from opspace.runtime.supervisor import RuntimeSupervisor
from opspace.sim.scenario import load_scenario


@pytest.fixture(scope="module")
def default_controller():
    return load_scenario(None).build().controller


@pytest.fixture(scope="module")
def joint_controller():
    return load_scenario("fig2_9_smc_sta").build().controller


def test_torque_limiter_is_the_closed_form():
    em = np.array([10.0, 5.0, 1.0])
    lim = TorqueLimiter(em, rate=1000.0, Ts=1e-3)  # 1 N m per period
    prev = np.array([0.0, 4.5, -0.5])
    out, clip, rate = lim.apply(np.array([0.4, 20.0, -3.0]), prev)
    # joint 1: within both; joint 2: clipped to 5 then rate-limited to 4.5 + 1 = 5.5 -> 5;
    # joint 3: clipped to -1, within the rate (0.5 from -0.5)
    np.testing.assert_array_equal(out, [0.4, 5.0, -1.0])
    assert clip and not rate
    out, clip, rate = lim.apply(np.array([3.0, 0.0, 0.0]), out)
    np.testing.assert_array_equal(out, [1.4, 4.0, 0.0])  # +-1 N m per period
    assert rate and not clip
    np.testing.assert_array_equal(lim.clipped, [0, 1, 1])
    np.testing.assert_array_equal(lim.rated, [1, 1, 0])


def test_torque_limiter_replaces_non_finite_entries_by_the_previous_command():
    lim = TorqueLimiter(np.ones(3), rate=1000.0, Ts=1e-3)
    out, _, _ = lim.apply(np.array([np.nan, np.inf, 0.2]), np.array([0.1, -0.3, 0.0]))
    np.testing.assert_array_equal(out, [0.1, -0.3, 0.2])


def test_task_error_clip_keeps_the_target_within_reach(default_controller):
    c = default_controller
    q = np.zeros(c.n)
    x = c.model.pose(q)[:3]
    original = np.array(c.x_d, dtype=float)
    try:
        c.x_d = x + np.array([1.0, 0.0, 0.0])  # 1 m away
        clip = TaskErrorClip(c, 0.3)
        assert clip.applies
        assert clip.apply(q)
        np.testing.assert_allclose(c.x_d, x + [0.3, 0.0, 0.0], atol=1e-12)
        assert clip.active_periods == 1
        # within reach: the target is the original one again
        clip.x_d = x + np.array([0.0, 0.1, 0.0])
        assert not clip.apply(q)
        np.testing.assert_allclose(c.x_d, x + [0.0, 0.1, 0.0], atol=1e-12)
    finally:
        c.x_d = original
        c.__dict__.pop("x_d_target", None)


def test_task_error_clip_does_not_apply_to_a_joint_space_controller(joint_controller):
    assert not TaskErrorClip(joint_controller, 0.3).applies


def start(sup, q):
    sup.warmup(q)
    sup.start(Measurement(t=0.0, q=q, qd=np.zeros(q.size)))


def test_supervisor_logs_each_limit_when_it_becomes_active(default_controller):
    c = default_controller
    sup = RuntimeSupervisor(c, RuntimeLimits(torque_rate=1000.0))
    q = np.zeros(c.n)
    start(sup, q)
    sup.tau_prev = np.zeros(c.n)  # a channel at zero: the controller's first torque jumps
    tau = sup.period(Measurement(t=c.Ts, q=q, qd=np.zeros(c.n)), True, time.perf_counter())
    assert np.all(np.abs(tau) <= 1000.0 * c.Ts + 1e-12)
    kinds = [e["kind"] for e in sup.events]
    assert kinds.count("torque_rate") == 1
    sup.period(Measurement(t=2 * c.Ts, q=q, qd=np.zeros(c.n)), True, time.perf_counter())
    assert [e["kind"] for e in sup.events].count("torque_rate") == 1  # one episode, logged once


def test_the_safe_hold_holds_the_last_pose_within_the_limits(default_controller):
    c = default_controller
    sup = RuntimeSupervisor(c)
    q = np.full(c.n, 0.1)
    start(sup, q)
    bad = Measurement(t=c.Ts, q=np.full(c.n, np.nan), qd=np.zeros(c.n))
    tau = sup.period(bad, True, time.perf_counter())
    assert sup.phase == "safe_hold" and sup.reason == "non_finite_measurement"
    assert np.all(np.isfinite(tau))
    np.testing.assert_array_equal(sup.hold.q_hold, q)  # the last finite pose
    # at the held pose at rest the hold is the controller's gravity hold command
    sup.tau_prev = sup.hold.base.copy()
    tau = sup.period(Measurement(t=2 * c.Ts, q=q, qd=np.zeros(c.n)), True, time.perf_counter())
    np.testing.assert_allclose(tau, sup.hold.base, atol=1e-12)


def test_a_robot_that_adds_gravity_gets_the_command_without_it(joint_controller):
    c = joint_controller
    q = np.full(c.n, 0.2)
    meas = [Measurement(t=k * c.Ts, q=q, qd=np.zeros(c.n)) for k in range(2)]
    big = RuntimeLimits(torque_rate=1e12)
    plain, grav = RuntimeSupervisor(c, big), RuntimeSupervisor(c, big, adds_gravity=True)
    start(plain, q)
    a = plain.period(meas[1], True, time.perf_counter())
    start(grav, q)  # reset: the same controller from the same state
    b = grav.period(meas[1], True, time.perf_counter())
    np.testing.assert_allclose(a - b, c.model.gravity(q), atol=1e-9)


def test_a_second_clip_on_the_same_controller_keeps_the_true_target(default_controller):
    c = default_controller
    original = np.array(c.x_d, dtype=float)
    try:
        q = 0.9 * c.model.q_min  # far from the target: clipped
        first = TaskErrorClip(c, 0.05)
        assert first.apply(q)
        assert not np.allclose(c.x_d, original)
        second = TaskErrorClip(c, 0.05)
        np.testing.assert_array_equal(second.x_d, original)
        first.restore()
        np.testing.assert_array_equal(c.x_d, original)
    finally:
        c.x_d = original
        c.__dict__.pop("x_d_target", None)


def test_task_error_clip_moves_a_rate_limited_controllers_goal_not_its_x_d():
    """With a target rate limiter the controller's x_d is the limiter's output: the clip
    sets the limiter's goal (set_target) and restores the controller's own target."""
    from opspace.core.measurement import Measurement

    sc = load_scenario("smooth_target_jump")
    c = sc.build().controller
    q = np.asarray(sc.data["robot"]["q0"], dtype=float)
    c.reset(Measurement(t=0.0, q=q, qd=np.zeros(c.n)))
    own = np.array(c.x_target, dtype=float)
    x = c.model.pose(q)[:3]
    clip = TaskErrorClip(c, 0.05)
    assert clip.applies and clip.limited
    np.testing.assert_array_equal(clip.x_d, own)
    x_d_before = np.array(c.x_d, dtype=float)
    assert clip.apply(q)  # the jump is 0.3 m: clipped to 5 cm
    np.testing.assert_allclose(np.linalg.norm(c.x_target[:3] - x), 0.05, rtol=1e-12)
    np.testing.assert_array_equal(c.x_d, x_d_before)  # the limiter's output is left alone
    clip.restore()
    np.testing.assert_array_equal(c.x_target, own)
