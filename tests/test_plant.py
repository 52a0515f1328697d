"""Plant pieces against analytic solutions; the integrator's convergence and energy."""

import numpy as np
import pinocchio as pin
import pytest

from opspace.plant import DelayLine, FrictionModel, Plant, TorqueFilter, Wrench
from opspace.plant.torque_filter import F1, F2
from opspace.robots import YUMI_FRICTION, load_robot
from opspace.scenario import load_scenario
from opspace.simulate import simulate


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
def _trajectory(substeps, friction, T=1.0):
    """Closed-loop reference trajectory: the inverse-dynamics move of fig. 2.4a, 1 s, with
    the joints coming to rest (so friction's stiff band is crossed and held)."""
    sc = load_scenario("fig2_4a_id_exact", [f"substeps={substeps}", f"duration={T}",
                                            f"plant.friction={str(friction).lower()}"])
    b = sc.build()
    return simulate(b.plant, b.controller, T).q


@pytest.mark.parametrize("friction", [False, True])
def test_integrator_converges_when_halving_the_step(friction):
    """Halving the sub-step (4 -> 8 at Ts = 1 ms) changes the trajectory by < 2e-5 rad, and
    the next halving shrinks the change by > 2.5x (second order would be 4x)."""
    a, b, c = (_trajectory(s, friction) for s in (4, 8, 16))
    d1, d2 = np.abs(a - b).max(), np.abs(b - c).max()
    assert d1 < 2e-5
    assert d2 < d1 / 2.5


def test_kinetic_energy_conserved_without_friction_torque_or_gravity():
    """Free motion: KE drifts by < 1e-6 (relative) over 1 s (ROS2, 4 sub-steps, Ts 1 ms)."""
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


def test_wrench_enters_as_jacobian_transpose():
    """A planar arm held by gravity compensation: a vertical force F at the tip gives
    qdd = B^-1 J^T F at the first step."""
    m = load_robot("planar2", with_friction=False)
    q0 = np.array([0.3, 0.5])
    F = np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
    plant = Plant(m, 1e-5, substeps=1, q0=q0, wrench=Wrench(F), saturate=False)
    plant.advance(m.gravity(q0))
    J = m.kinematics(q0).J
    qdd = np.linalg.solve(m.mass_matrix(q0), J.T @ F)
    np.testing.assert_allclose(plant.qd / 1e-5, qdd, rtol=1e-4)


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

    from opspace.progress import Progress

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
