"""Plant pieces against analytic solutions; the integrator's convergence and energy."""

import friction_reference
import numpy as np
import pinocchio as pin
import pytest

from opspace.core.torque_filter import F1, F2
from opspace.plant import DelayLine, FrictionModel, Plant, TorqueFilter, Wrench
from opspace.robots import YUMI_FRICTION, load_robot, planar2
from opspace.sim.scenario import load_scenario
from opspace.sim.simulate import simulate


# -- torque filters -------------------------------------------------------------------------
def _step_response(num, den, t_end=0.1, h=1e-4):
    f = TorqueFilter(num, den, n=1)
    t, y = [], []
    for k in range(int(round(t_end / h))):
        t.append(k * h)
        y.append(f.output(np.ones(1))[0])
        f.advance(np.ones(1), h)
    return np.array(t), np.array(y)


def test_F1_step_response_is_analytic():
    t, y = _step_response(*F1)
    exact = 74.93 / 72.9 * (1 - np.exp(-72.9 * t))
    np.testing.assert_allclose(y, exact, atol=1e-12)


def test_F2_step_response_is_analytic():
    t, y = _step_response(*F2)
    # poles -alpha +- j omega; y = 1 + e^{-alpha t} (A cos wt + B sin wt), y(0)=0, y'(0)=-24.42
    alpha = 304.3 / 2
    omega = np.sqrt(2.486e4 - alpha**2)
    A = -1.0
    B = (-24.42 + alpha * A) / omega
    exact = 1 + np.exp(-alpha * t) * (A * np.cos(omega * t) + B * np.sin(omega * t))
    np.testing.assert_allclose(y, exact, atol=1e-10)
    assert TorqueFilter(*F2, n=1).dc_gain == pytest.approx(1.0)


def test_filter_rejects_improper():
    with pytest.raises(ValueError, match="degree"):
        TorqueFilter([1.0, 2.0, 3.0], [1.0, 1.0], n=1)


# -- friction -------------------------------------------------------------------------------
def test_friction_is_continuous_at_the_band_edges():
    f = FrictionModel(YUMI_FRICTION)
    q = np.linspace(-1, 1, 7)
    th = YUMI_FRICTION.qd_th
    for s in (+1, -1):
        inside = f.torque(q, s * th * (1 - 1e-12))
        outside = f.torque(q, s * th * (1 + 1e-12))
        np.testing.assert_allclose(inside, outside, atol=1e-9)
    np.testing.assert_allclose(f.torque(q, np.zeros(7)), YUMI_FRICTION.eta * (q + 0.0))


def test_friction_matches_formula_outside_band_and_opposes_motion():
    p = YUMI_FRICTION
    f = FrictionModel(p)
    qd = np.array([0.5, -0.3, 1.0, -2.0, 0.05, -0.02, 3.0])
    q = np.zeros(7)
    expect = (p.tc + (p.ts - p.tc) * np.exp(-p.a * np.abs(qd))) * np.sign(qd) + p.kv * qd
    np.testing.assert_allclose(f.torque(q, qd), expect + p.eta * (q + p.q0))
    assert np.all(f.torque(q, qd) * qd > 0)
    # derivative against finite differences
    eps = 1e-7
    fd = (f.torque(q, qd + eps) - f.torque(q, qd - eps)) / (2 * eps)
    np.testing.assert_allclose(f.dtorque_dqd(q, qd), fd, rtol=1e-5)


def test_friction_kernel_equals_the_readable_reference():
    """The compiled kernel FrictionModel calls against the array expressions of
    tests/friction_reference.py: random states over four decades of speed, the band edges to
    1e-10, zero, -0, nan and +-inf, one state and stacks of states. Equal to the last bit but
    for the exponential (libm's against numpy's: a few ulp at most)."""
    p = YUMI_FRICTION
    f = FrictionModel(p)
    th = p.qd_th
    rng = np.random.default_rng(7)
    edges = [-1.0, 1.0, 0.0, -0.0, 1 - 1e-10, -(1 + 1e-10)]
    np.testing.assert_allclose(f.band_slope, friction_reference.band_slope(p), rtol=1e-15)
    for k in range(3000):
        q = rng.uniform(-2, 2, 7)
        qd = rng.uniform(-1, 1, 7) * rng.choice([1e-4, 1e-2, 1.0, 10.0])
        if k % 5 == 0:
            qd = th * rng.choice(edges, 7)
        np.testing.assert_allclose(f.torque(q, qd), friction_reference.torque(p, q, qd),
                                   rtol=1e-14, atol=1e-300)
        np.testing.assert_allclose(f.dtorque_dqd(q, qd), friction_reference.dtorque_dqd(p, qd),
                                   rtol=1e-14, atol=1e-300)
    for v in (np.nan, np.inf, -np.inf):
        qd = np.array([v, 0.1, -0.1, 0.0, v, 1.0, -1.0])
        np.testing.assert_array_equal(f.torque(np.zeros(7), qd),
                                      friction_reference.torque(p, np.zeros(7), qd))
        np.testing.assert_array_equal(f.dtorque_dqd(np.zeros(7), qd),
                                      friction_reference.dtorque_dqd(p, qd))
    Q, QD = rng.uniform(-1, 1, (2, 4, 7)), rng.uniform(-1, 1, (2, 4, 7))
    np.testing.assert_allclose(f.torque(Q, QD), friction_reference.torque(p, Q, QD),
                               rtol=1e-14)
    np.testing.assert_allclose(f.dtorque_dqd(Q, QD), friction_reference.dtorque_dqd(p, QD),
                               rtol=1e-14)
    np.testing.assert_allclose(f.torque(np.zeros(7), QD), friction_reference.torque(p, 0.0, QD),
                               rtol=1e-14)


def test_friction_rate_is_the_time_derivative_along_a_motion():
    """rate(qd, qdd) against the central difference of tau_f along q(t) = q + qd t +
    qdd t^2 / 2, away from the band's edges."""
    f = FrictionModel(YUMI_FRICTION)
    q = np.linspace(-1, 1, 7)
    qd = np.array([0.5, -0.3, 1.0, -2.0, 1e-4, -1e-4, 3.0])
    qdd = np.linspace(-2, 2, 7)
    dt = 1e-7

    def at(t):
        return f.torque(q + qd * t + 0.5 * qdd * t * t, qd + qdd * t)

    np.testing.assert_allclose(f.rate(qd, qdd), (at(dt) - at(-dt)) / (2 * dt), rtol=1e-6,
                               atol=1e-6)


def test_friction_rejects_states_of_another_size():
    f = FrictionModel(YUMI_FRICTION)
    with pytest.raises(ValueError, match="qd has 6 joints, the model 7"):
        f.torque(np.zeros(7), np.zeros(6))
    with pytest.raises(ValueError, match=r"expected \(\.\.\., 7\)"):
        f.torque(np.zeros((3, 6)), np.zeros((3, 6)))


def test_friction_model_pickles():
    import pickle
    f = FrictionModel(YUMI_FRICTION)
    g = pickle.loads(pickle.dumps(f))
    qd = np.linspace(-1, 1, 7)
    np.testing.assert_array_equal(g.torque(np.zeros(7), qd), f.torque(np.zeros(7), qd))


# -- delay ----------------------------------------------------------------------------------
@pytest.mark.parametrize("d", [0, 1, 2, 5])
def test_delay_line_delays_by_exactly_d_steps(d):
    line = DelayLine(3, d)
    inputs = [np.full(3, float(k + 1)) for k in range(12)]
    outputs = [line.push(u) for u in inputs]
    for k, y in enumerate(outputs):
        expect = inputs[k - d] if k >= d else np.zeros(3)
        np.testing.assert_array_equal(y, expect)


def test_plant_applies_the_command_d_steps_late():
    m = load_robot("planar2", with_friction=False)
    plant = Plant(m, 0.001, substeps=2, delay=3, saturate=False, hold_initial=False)
    tau0 = np.array([5.0, -2.0])
    plant.advance(tau0)
    for _ in range(2):
        plant.advance(np.zeros(2))
        assert np.all(plant.tau_m == 0)
    plant.advance(np.zeros(2))
    np.testing.assert_allclose(plant.tau_m, tau0)


def test_torque_channel_starts_holding_the_arm():
    """hold_initial: the first d motor torques are g(q0), through the filter's DC gain too,
    so the arm does not drop while the first command is in flight."""
    m = load_robot("planar2", with_friction=False)
    q0 = np.array([0.4, -0.3])
    plant = Plant(m, 0.001, substeps=2, delay=2, q0=q0, saturate=False,
                  torque_filter=TorqueFilter(*F1, n=2))
    for _ in range(2):
        plant.advance(np.zeros(2))
        np.testing.assert_allclose(plant.tau_m, m.gravity(q0), rtol=1e-9)
    np.testing.assert_allclose(plant.q, q0, atol=1e-9)


# -- integrator -----------------------------------------------------------------------------
@pytest.mark.parametrize("name, order", [("ROS34PW2", 3), ("ROS2", 2)])
def test_rosenbrock_w_tableaus_keep_their_order_with_any_jacobian(name, order):
    """The transformed tableaus, on a forced damped pendulum, with the exact Jacobian replaced
    by zero and by a random matrix (a W-method keeps its order for any): halving the step
    cuts the error by 2^order (measured 7.8-8.0 for order 3, 3.7-4.0 for order 2; bound
    2^order * 0.85)."""
    from opspace.plant import integrators

    R = getattr(integrators, name)

    def f(t, y):
        return np.array([y[1], -np.sin(y[0]) - 0.3 * y[1] + np.cos(2 * t)])

    def run(N, J):
        y, h = np.array([1.0, 0.2]), 1.0 / N
        Minv = np.linalg.inv(np.eye(2) / (R.gamma * h) - J)
        for k in range(N):
            U = np.zeros((R.stages, 2))
            for i in range(R.stages):
                Y = y + R.a[i, :i] @ U[:i]
                U[i] = Minv @ (f(k * h + R.alpha[i] * h, Y) + R.c[i, :i] @ U[:i] / h)
            y = y + R.m @ U
        return y

    for J in (np.zeros((2, 2)), np.random.default_rng(1).normal(size=(2, 2))):
        ref = run(2048, J)
        e1, e2 = (np.abs(run(N, J) - ref).max() for N in (32, 64))
        assert e1 / e2 > 0.85 * 2**order


def _trajectory(substeps, friction, T=1.0):
    """Closed-loop reference trajectory: the inverse-dynamics move of fig. 2.4a, 1 s, with
    the joints coming to rest (so friction's stiff band is crossed and held)."""
    sc = load_scenario("fig2_4a_id_exact", [f"substeps={substeps}", f"duration={T}",
                                            f"plant.friction={str(friction).lower()}"])
    b = sc.build()
    return simulate(b.plant, b.controller, T).q


@pytest.mark.parametrize("friction, base", [(False, 1), (True, 4)])
def test_integrator_converges_when_halving_the_step(friction, base):
    """Halving the sub-step (``base`` -> 2 ``base`` sub-steps at Ts = 1 ms) changes the
    trajectory by < 2e-5 rad, and the next halving shrinks the change by > 2.5x (second
    order would be 4x). Without friction the plant steps with RK4, 4th order, so there the
    shrink must also exceed 8x; it starts at 1 sub-step because from 4 on the changes are at
    rounding level (~1e-14 rad). With friction the ROS34PW2/ROS2 steps start at 4 sub-steps,
    as this test always did."""
    a, b, c = (_trajectory(s, friction) for s in (base, 2 * base, 4 * base))
    d1, d2 = np.abs(a - b).max(), np.abs(b - c).max()
    assert d1 < 2e-5
    assert d2 < d1 / 2.5
    if not friction:
        assert d2 < d1 / 8


@pytest.mark.parametrize("substeps", [Plant.DEFAULT_SUBSTEPS, 1, 4])
def test_a_joint_pushed_below_breakaway_creeps_inside_the_friction_band(substeps):
    """The last wrist joint, gravity compensated, pushed by 0.5-0.69 N m: less than the
    friction at the band's edge (tau_th = 0.70 N m), so it must creep at
    v = tau / (tau_th / qd_th) inside the band and never break away. (A plain ROS34PW2 step
    throws it out of the band, where the Stribeck friction is lower, and it spins up to
    ~5 rad/s; the steps that cross the band edge are therefore redone with ROS2.) rtol 1e-5:
    the other joints' residual creep couples in (measured 4.6e-7 at 1, 2 and 4 sub-steps)."""
    m = load_robot("yumi_left")
    fp = m.friction_params
    f = FrictionModel(fp)
    slope = f.dtorque_dqd(np.zeros(7), np.zeros(7))[6]  # the band's slope tau_th / qd_th
    q0 = np.array([0.4, -1.0, -0.4, -0.9, 1.6, 1.1, -1.8])
    for push in (0.5, 0.6, 0.69):
        assert push < slope * fp.qd_th[6]
        plant = Plant(m, 0.001, substeps, q0=q0, saturate=False)
        vmax = 0.0
        for _ in range(50):
            tau = m.gravity(plant.q)
            tau[6] += push
            plant.advance(tau)
            vmax = max(vmax, abs(plant.qd[6]))
        assert vmax < fp.qd_th[6], (push, vmax)
        assert plant.qd[6] == pytest.approx(push / slope, rel=1e-5)


def test_kinetic_energy_conserved_without_friction_torque_or_gravity():
    """Free motion: KE drifts by < 1e-6 (relative) over 1 s (4 sub-steps, Ts 1 ms; RK4, which
    measures ~3e-15 here, ~7e-13 at 1 sub-step)."""
    m = load_robot("yumi_left", with_friction=False)
    m.model.gravity = pin.Motion.Zero()
    plant = Plant(m, 0.001, substeps=4, q0=np.full(7, 0.1), qd0=np.linspace(-1, 1, 7),
                  saturate=False)
    e0 = m.kinetic_energy(plant.q, plant.qd)
    for _ in range(1000):
        plant.advance(np.zeros(7))
    e1 = m.kinetic_energy(plant.q, plant.qd)
    assert abs(e1 - e0) / e0 < 1e-6


def test_saturation_clips_at_effort_limits():
    m = load_robot("planar2", with_friction=False)
    plant = Plant(m, 0.001, substeps=1, saturate=True)
    plant.advance(np.array([1e4, -1e4]))
    np.testing.assert_allclose(plant.tau_m, [m.effort_max[0], -m.effort_max[1]])
    assert plant.saturated.all()


def _planar2_jacobian(q):
    """The planar arm's end-effector Jacobian (6, 2), world-aligned, by differentiating the
    closed-form forward kinematics of opspace.robots.planar2 by hand: in-plane x -> world x,
    in-plane y -> world z, both joint axes along world -y (so the angular row is about y)."""
    p = planar2.DEFAULT
    s1, s12 = np.sin(q[0]), np.sin(q[0] + q[1])
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    J = np.zeros((6, 2))
    J[0] = [-p.a1 * s1 - p.a2 * s12, -p.a2 * s12]  # d x / d q
    J[2] = [p.a1 * c1 + p.a2 * c12, p.a2 * c12]    # d y_plane / d q = d z_world / d q
    J[4] = [-1.0, -1.0]                            # both axes along -y
    return J


def test_planar2_hand_jacobian_matches_its_forward_kinematics():
    q, eps = np.array([0.3, 0.5]), 1e-6
    J = _planar2_jacobian(q)
    for j in range(2):
        dq = np.zeros(2)
        dq[j] = eps
        fd = (planar2.forward_kinematics(q + dq) - planar2.forward_kinematics(q - dq)) / (2 * eps)
        np.testing.assert_allclose(J[[0, 2], j], fd, atol=1e-9)  # central difference: O(eps^2)


def test_wrench_enters_as_jacobian_transpose():
    """A planar arm held by gravity compensation (closed-form g): a wrench h at the tip moves it
    exactly as the joint torque J^T h does, J from the closed form, not from the model. The
    wrench has every component; the out-of-plane force and the in-plane moments (x, z) must do
    nothing. rtol 1e-6: over the one 0.1 ms step the arm moves ~5e-8 rad from rest, so the
    plant's J(q) at its stages differs from J(q0) by that much relatively."""
    m = load_robot("planar2", with_friction=False)
    q0 = np.array([0.3, 0.5])
    h = np.array([3.0, -4.0, 10.0, 0.5, 2.0, -1.0])
    hold = planar2.g(q0)
    Ts = 1e-4
    pw = Plant(m, Ts, q0=q0, wrench=Wrench(h), saturate=False)
    pt = Plant(m, Ts, q0=q0, saturate=False)
    pw.advance(hold)
    pt.advance(hold + _planar2_jacobian(q0).T @ h)
    assert np.abs(pt.qd).min() > 1e-4  # it does move
    np.testing.assert_allclose(pw.qd, pt.qd, rtol=1e-6)
    np.testing.assert_allclose(pw.q - q0, pt.q - q0, rtol=1e-6)


def test_filtered_torque_enters_at_its_exact_zoh_value():
    """Torque filter F1 at rest, a step command, no gravity: over one period the joint
    velocity is B^-1 times the integral of the filter's analytic step response
    (alpha / beta) (1 - e^{-beta t}) u, because every stage sees the filter's exact output at
    its instant. rtol 1e-6: from rest the arm moves ~2e-7 rad in 1 ms, which changes B(q) by
    ~1e-7 relatively (measured 1.0e-7); the integration error of the smooth response is far
    below (RK4, ~ (beta h)^4 / 2880 ~ 4e-11 at h = 0.5 ms). Evaluating the filter only at the
    sub-step ends (as the former ROS2 plant did) misses by 7.5e-4 at 4 sub-steps."""
    m = load_robot("planar2", with_friction=False)
    m.model.gravity = pin.Motion.Zero()
    q0, u, Ts = np.array([0.3, 0.5]), np.array([2.0, -1.0]), 1e-3
    plant = Plant(m, Ts, q0=q0, torque_filter=TorqueFilter(*F1, n=2), saturate=False,
                  hold_initial=False)
    plant.advance(u)
    alpha, beta = 74.93, 72.9
    integral = alpha / beta * (Ts - (1 - np.exp(-beta * Ts)) / beta) * u
    np.testing.assert_allclose(plant.qd, np.linalg.solve(planar2.B(q0), integral), rtol=1e-6)


# -- measurements ----------------------------------------------------------------------------
def test_sensor_quantisation_difference_velocity_and_seeded_noise():
    from opspace.plant import MeasurementOptions, Sensor

    q, qd, h = np.array([0.12345, -0.5]), np.array([0.3, -0.1]), np.arange(6.0)
    s = Sensor(MeasurementOptions(quantization=0.01, velocity="difference"), 0.001, 2)
    m0 = s.read(0.0, q, qd, h)
    np.testing.assert_allclose(m0.q, [0.12, -0.5])
    np.testing.assert_array_equal(m0.qd, 0.0)  # no previous sample yet
    m1 = s.read(0.001, q + 0.0201, qd, h)
    np.testing.assert_allclose(m1.qd, [0.02 / 0.001, 0.02 / 0.001])
    np.testing.assert_array_equal(m1.h, h)
    a = Sensor(MeasurementOptions(noise_q=1e-3, noise_qd=1e-2, seed=3), 0.001, 2)
    b = Sensor(MeasurementOptions(noise_q=1e-3, noise_qd=1e-2, seed=3), 0.001, 2)
    ma, mb = a.read(0.0, q, qd, h), b.read(0.0, q, qd, h)
    np.testing.assert_array_equal(ma.q, mb.q)
    assert 0 < np.abs(ma.q - q).max() < 5e-3
    assert Sensor(MeasurementOptions(wrench="none"), 0.001, 2).read(0, q, qd, h).h is None


def test_progress_prints_quarters_when_not_a_terminal():
    import io

    from opspace.core.progress import Progress

    buf = io.StringIO()
    p = Progress(100, label="sim", after=0.0, stream=buf)
    for k in range(0, 101, 5):
        p.update(k, k / 100, 1.0)
    p.close()
    lines = buf.getvalue().splitlines()
    assert [ln.split()[1] for ln in lines] == ["25%", "50%", "75%", "100%"]


def test_friction_position_term_and_continuity_with_eta():
    """With eta != 0 the position term eta (q + q0) is added everywhere, and the model stays
    continuous at the band edges (the band's midline carries the same term)."""
    from dataclasses import replace

    p = replace(YUMI_FRICTION, eta=np.full(7, 0.3), q0=np.full(7, 0.1))
    f = FrictionModel(p)
    q = np.linspace(-1, 1, 7)
    np.testing.assert_allclose(f.torque(q, np.zeros(7)), 0.3 * (q + 0.1))
    th = p.qd_th
    for s in (+1, -1):
        np.testing.assert_allclose(f.torque(q, s * th * (1 - 1e-12)),
                                   f.torque(q, s * th * (1 + 1e-12)), atol=1e-9)
    qd = np.full(7, 0.5)
    base = FrictionModel(YUMI_FRICTION).torque(q, qd)
    np.testing.assert_allclose(f.torque(q, qd) - base, 0.3 * (q + 0.1))


def test_a_friction_change_in_place_reaches_every_compiled_copy():
    """FrictionModel's kernel copies the parameters: after an in-place change,
    model_changed refreshes it, and the plant's compiled period is rebuilt on the new model
    and friction (RobotModel.version in its key)."""
    truth = load_robot("yumi_left")
    plant = Plant(truth, 1e-3)
    core = plant._native_core()
    q, qd = np.zeros(7), np.full(7, 0.5)
    before = truth.friction.torque(q, qd)
    truth.friction_params.tc[...] *= 2.0
    np.testing.assert_array_equal(truth.friction.torque(q, qd), before)  # a copy ...
    truth.model_changed()
    assert np.all(np.abs(truth.friction.torque(q, qd)) > np.abs(before))  # ... until told
    assert plant._native_core() is not core
