"""The robot's own joint controller (opspace.plant.robot_controller): the PID law, modes,
the hand-over ramp, anti-windup, default gains, and a move of the YuMi to q_start with OTG."""

import numpy as np
import pytest
from scipy.linalg import expm

from opspace.core.joint_gains import default_gains
from opspace.experiment import JointTrajectory
from opspace.plant import Plant
from opspace.plant.robot_controller import RobotSideController
from opspace.robots import load_robot

KP = np.array([10.0, 20.0, 30.0])
KD = np.array([1.0, 2.0, 3.0])
KI = np.array([5.0, 0.0, 2.0])
G = np.array([0.5, -1.0, 2.0])


def gravity(q):
    return G * np.cos(q)


def test_pid_law_by_hand():
    c = RobotSideController(3, KP, KD, KI, gravity=gravity)
    q_ref, qd_ref = np.array([1.0, -1.0, 0.5]), np.array([0.1, 0.0, -0.2])
    c.set_setpoint(q_ref, qd_ref)
    states = [(0.0, [0.0, 0.0, 0.0], [0.0, 0.1, 0.0]),
              (0.01, [0.2, -0.5, 0.1], [1.0, -1.0, 0.5]),
              (0.03, [0.4, -0.8, 0.3], [0.5, -0.5, 0.2])]
    z = np.zeros(3)
    t_prev = None
    for t, q, qd in states:
        q, qd = np.array(q), np.array(qd)
        e = q_ref - q
        z = z + (0.0 if t_prev is None else (t - t_prev)) * e  # rectangle rule, end point
        t_prev = t
        expect = KP * e + KD * (qd_ref - qd) + KI * z + G * np.cos(q)
        np.testing.assert_allclose(c.torque(t, q, qd), expect, rtol=0, atol=1e-14)
    # the same time again does not integrate again
    q, qd = np.array(states[-1][1]), np.array(states[-1][2])
    np.testing.assert_allclose(c.torque(0.03, q, qd), expect, atol=1e-14)


def test_scalar_gains_and_no_gravity():
    c = RobotSideController(2, kp=4.0, kd=0.5)
    c.set_setpoint([1.0, 2.0])
    np.testing.assert_allclose(c.torque(0.0, [0.5, 2.5], [1.0, -2.0]), [1.5, -1.0])


def test_first_call_without_setpoint_holds_the_position():
    c = RobotSideController(3, KP, KD, KI)
    q = np.array([0.3, -0.2, 1.0])
    np.testing.assert_allclose(c.torque(0.0, q, np.zeros(3)), 0.0)
    np.testing.assert_array_equal(c.q_ref, q)
    # later it pulls back to the latched position
    tau = c.torque(0.01, q + 0.1, np.zeros(3))
    assert np.all(tau < 0)


def test_modes():
    c = RobotSideController(3, KP, KD, KI, gravity=gravity)
    assert c.MODES == ("position", "torque", "damped")
    assert c.mode == "position"
    q, qd = np.array([0.1, 0.2, 0.3]), np.array([1.0, -2.0, 0.5])
    c.set_setpoint(np.zeros(3))
    c.torque(0.0, q, qd)
    c.torque(0.1, q, qd)
    assert np.any(c.z != 0)
    c.set_mode("torque", 0.1)
    np.testing.assert_array_equal(c.torque(0.2, q, qd), 0.0)
    assert c.blend(0.2) == 0.0
    c.set_mode("damped", 0.2)
    np.testing.assert_allclose(c.torque(0.3, q, qd), -KD * qd + gravity(q), atol=1e-15)
    c.set_mode("position", 0.3)  # back from another mode: the integral starts afresh
    np.testing.assert_array_equal(c.z, 0.0)
    np.testing.assert_allclose(c.torque(0.3, q, qd), KP * -q - KD * qd + gravity(q))
    with pytest.raises(ValueError, match="mode"):
        c.set_mode("velocity", 0.4)
    with pytest.raises(ValueError, match="damped"):
        c.ramp_to("damped", 0.4, 0.1)
    c.set_mode("damped", 0.4)
    with pytest.raises(ValueError, match="damped"):
        c.ramp_to("torque", 0.5, 0.1)
    c.reset()
    assert c.mode == "position" and c.q_ref is None and c.blend(0.0) == 1.0


def test_ramp_down_linear_and_continuous():
    c = RobotSideController(3, KP, KD, KI, gravity=gravity)
    twin = RobotSideController(3, KP, KD, KI, gravity=gravity)  # stays in position mode
    for ctl in (c, twin):
        ctl.set_setpoint([0.5, -0.5, 0.2], [0.1, 0.0, 0.0])
    rng = np.random.default_rng(1)
    t0, dur, Ts = 0.05, 0.2, 0.001
    k0 = int(round(t0 / Ts))
    q, qd = rng.normal(size=3), rng.normal(size=3)
    for k in range(k0):
        q, qd = q + 0.01 * rng.normal(size=3), qd + 0.01 * rng.normal(size=3)
        c.torque(k * Ts, q, qd), twin.torque(k * Ts, q, qd)
    before = c.torque(t0, q, qd)
    twin.torque(t0, q, qd)
    c.ramp_to("torque", t0, dur)
    assert c.mode == "torque" and c.ramping(t0)
    np.testing.assert_array_equal(c.torque(t0, q, qd), before)  # no jump at the start
    for k in range(k0 + 1, k0 + int(round(dur / Ts)) + 20):
        t = k * Ts
        q, qd = q + 0.01 * rng.normal(size=3), qd + 0.01 * rng.normal(size=3)
        w = c.blend(t)
        expect_w = max(1.0 - (t - t0) / dur, 0.0)
        assert w == pytest.approx(expect_w, abs=1e-12)
        np.testing.assert_allclose(c.torque(t, q, qd), expect_w * twin.torque(t, q, qd),
                                   atol=1e-12)
    assert not c.ramping(t0 + dur)
    np.testing.assert_array_equal(c.torque(1.0, q, qd), 0.0)


def test_ramp_up_and_reversal_are_continuous():
    c = RobotSideController(2, kp=[3.0, 4.0], kd=[0.3, 0.4])
    c.set_mode("torque", 0.0)
    c.set_setpoint([1.0, 1.0])
    q, qd = np.zeros(2), np.zeros(2)
    np.testing.assert_array_equal(c.torque(0.0, q, qd), 0.0)
    c.ramp_to("position", 1.0, 0.5)
    assert c.mode == "position"
    np.testing.assert_array_equal(c.torque(1.0, q, qd), 0.0)
    assert c.blend(1.25) == pytest.approx(0.5)
    np.testing.assert_allclose(c.torque(1.25, q, qd), 0.5 * np.array([3.0, 4.0]))
    # reversed half-way: continues from the present weight, down to 0 in the new duration
    c.ramp_to("torque", 1.25, 1.0)
    assert c.blend(1.25) == pytest.approx(0.5)
    assert c.blend(1.75) == pytest.approx(0.25)
    assert c.blend(2.25) == 0.0
    # a zero-length ramp is a switch
    c.ramp_to("position", 3.0, 0.0)
    assert c.blend(3.0) == 1.0


def test_anti_windup():
    ki, lim = np.array([2.0, 4.0]), 0.5
    c = RobotSideController(2, kp=0.0, kd=0.0, ki=ki, i_limit=lim)
    free = RobotSideController(2, kp=0.0, kd=0.0, ki=ki)  # no clamp
    c.set_setpoint([1.0, -1.0]), free.set_setpoint([1.0, -1.0])
    q, qd, Ts = np.zeros(2), np.zeros(2), 0.01
    for k in range(200):  # error +-1 rad for 2 s: the free integral would give 4 and 8 N m
        tau = c.torque(k * Ts, q, qd)
        tau_free = free.torque(k * Ts, q, qd)
    np.testing.assert_allclose(tau, [lim, -lim])
    np.testing.assert_allclose(tau_free, ki * np.array([1.99, -1.99]))
    # the error reverses: the clamped integral unwinds at once (it never stored more)
    q = np.array([2.0, -2.0])  # error -1, +1
    k0 = 200
    for k in range(k0, k0 + 10):
        tau = c.torque(k * Ts, q, qd)
    np.testing.assert_allclose(tau, [lim - ki[0] * 0.1, -lim + ki[1] * 0.1])
    with pytest.raises(ValueError, match="i_limit"):
        RobotSideController(2, 1.0, 1.0, 1.0, i_limit=0.0)


@pytest.mark.parametrize("kw, name", [
    (dict(kp=[1.0, -1.0]), "kp"), (dict(kd=[1.0, 1.0, 1.0]), "kd"), (dict(ki=np.nan), "ki"),
    (dict(gravity=3.0), "gravity"),
])
def test_bad_gains_name_the_field(kw, name):
    args = dict(n=2, kp=1.0, kd=1.0) | kw
    with pytest.raises(ValueError, match=name):
        RobotSideController(**args)


# -- default gains and the YuMi -------------------------------------------------------------
Q_START = np.array([0.0, 0.0, 0.0, 0.0, 0.0, np.pi / 2, 0.0])


@pytest.fixture(scope="module")
def yumi():
    return load_robot("yumi_left")


def _sampled_spectral_radius(B, kp, kd, Ts):
    """Spectral radius of the PD loop on ``B qdd = tau`` sampled at Ts (ZOH), at rest."""
    n = len(kp)
    M = np.zeros((3 * n, 3 * n))
    M[:n, n:2 * n] = np.eye(n)
    M[n:2 * n, 2 * n:] = np.linalg.inv(B)
    E = expm(M * Ts)
    Ad, Bd = E[:2 * n, :2 * n], E[:2 * n, 2 * n:]
    return np.abs(np.linalg.eigvals(Ad - Bd @ np.hstack([np.diag(kp), np.diag(kd)]))).max()


def test_default_gains(yumi):
    w = 25.0
    kp, kd, ki = default_gains(yumi, Q_START, omega=w)
    b = np.diag(yumi.mass_matrix(Q_START))
    np.testing.assert_allclose(kp, b * w**2)
    np.testing.assert_allclose(kd, 2 * b * w)
    np.testing.assert_allclose(ki, 0.1 * b * w**3)
    # each decoupled joint b s^3 + kd s^2 + kp s + ki: real, stable poles
    for i in range(yumi.n):
        r = np.roots([b[i], kd[i], kp[i], ki[i]])
        assert np.all(r.real < 0) and np.allclose(r.imag, 0)
    # sampled at 1 ms the uncapped design is unstable at q_start (joints 1, 3 coaxial),
    # the capped one (Ts given) is stable, and only joints 1 and 3 are softened
    B = yumi.mass_matrix(Q_START)
    assert _sampled_spectral_radius(B, kp, kd, 1e-3) > 1.0
    kp_c, kd_c, _ = default_gains(yumi, Q_START, omega=w, Ts=1e-3)
    assert _sampled_spectral_radius(B, kp_c, kd_c, 1e-3) < 1.0
    softened = np.flatnonzero(kp_c < kp * (1 - 1e-12))
    np.testing.assert_array_equal(softened, [0, 2])
    with pytest.raises(ValueError, match="omega"):
        default_gains(yumi, omega=-1.0)


@pytest.mark.parametrize("friction, omega, tol", [
    (False, 25.0, 1e-3),
    # the wrist (B_77 ~ 2e-4 kg m^2) at 25 rad/s is too soft for its breakaway friction
    (True, np.array([25.0, 25.0, 25.0, 25.0, 60.0, 60.0, 60.0]), 1e-2),
])
def test_yumi_moves_to_q_start_with_otg(yumi, friction, omega, tol):
    """Robot-side PID with gravity feed-forward tracks a Ruckig trajectory from q = 0 to
    q_start on the true plant (no delay, no filter), then holds: error < tol [rad] 1 s after
    the trajectory ends, |qd| < 1e-2 rad/s over the last 0.2 s."""
    Ts = 1e-3
    kp, kd, ki = default_gains(yumi, Q_START, omega=omega, Ts=Ts)
    c = RobotSideController(yumi.n, kp, kd, ki, i_limit=2.0, gravity=yumi.gravity)
    plant = Plant(yumi, Ts, delay=0, torque_filter=None, friction=friction,
                  q0=np.zeros(yumi.n))
    tr = JointTrajectory(np.zeros(7), np.zeros(7), Q_START, v_max=np.full(7, 1.0),
                         a_max=np.full(7, 3.0), j_max=np.full(7, 20.0), Ts=Ts)
    c.set_setpoint(np.zeros(7))
    n_steps = int(round((tr.duration + 1.0) / Ts))
    track, qd_tail = 0.0, 0.0
    for k in range(n_steps):
        plant.advance(c.torque(plant.t, plant.q, plant.qd))  # tau_cmd = robot-side torque
        q_ref, qd_ref, _ = tr.step()
        c.set_setpoint(q_ref, qd_ref)
        track = max(track, np.abs(q_ref - plant.q).max())
        if k >= n_steps - 200:
            qd_tail = max(qd_tail, np.abs(plant.qd).max())
    assert tr.done
    assert np.abs(plant.q - Q_START).max() < tol
    assert qd_tail < 1e-2
    assert track < 0.1  # tracking error during the move [rad]
