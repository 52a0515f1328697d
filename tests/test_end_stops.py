"""Mechanical end stops of the plant: force law, overshoot, energy, events, and no effect
while every joint is clear of its stops."""

import numpy as np
import pinocchio as pin
import pytest

from opspace.plant import EndStops, Plant
from opspace.plant.end_stops import OVERSHOOT
from opspace.robots import load_robot

Ts = 0.001
#: a configuration of yumi_left clear of every limit (by > 0.9 rad)
Q_MID = np.array([0.4, -1.0, -0.4, -0.9, 1.6, 1.1, -1.8])


@pytest.fixture(scope="module")
def arm():
    return load_robot("yumi_left", with_friction=False)


@pytest.fixture(scope="module")
def arm_friction():
    return load_robot("yumi_left", with_friction=True)


def _energy(model, q, qd) -> float:
    """Kinetic plus gravitational potential energy [J]."""
    return model.kinetic_energy(q, qd) + float(pin.computePotentialEnergy(model.model,
                                                                          model.data, q))


def _at_limit(model, j, side, speed):
    """Q_MID with joint j on its software limit, moving toward the stop at ``speed``."""
    q0, qd0 = Q_MID.copy(), np.zeros(model.n)
    q0[j] = model.q_max[j] if side > 0 else model.q_min[j]
    qd0[j] = side * speed
    return q0, qd0


# -- the force law ---------------------------------------------------------------------------
def test_stops_sit_past_the_limits_and_only_push_out(arm):
    es = EndStops.for_model(arm)
    np.testing.assert_allclose(es.upper, arm.q_max + es.margin)
    np.testing.assert_allclose(es.lower, arm.q_min - es.margin)
    assert 0.02 <= es.margin <= 0.05
    x = np.linspace(0.0, 0.05, 11)
    for v in np.linspace(-50.0, 50.0, 21):  # up to ~7x the fastest joint's speed limit
        for xi in x:
            up = es.torque(es.upper + xi, np.full(7, v))
            lo = es.torque(es.lower - xi, np.full(7, -v))
            assert np.all(up <= 0.0) and np.all(lo >= 0.0)  # never pulled into the stop
            # the two stops mirror each other (x recovered from q = surface +- x carries a
            # rounding error ~1e-15 rad, times k <= 1e5 N m/rad)
            np.testing.assert_allclose(up, -lo, rtol=0, atol=1e-9)
    # off the stops (even moving fast toward them) there is no force at all
    assert not np.any(es.torque(Q_MID, np.full(7, 50.0)))
    assert not np.any(es.torque(es.upper - 1e-9, np.full(7, 50.0)))


def test_stop_force_is_a_clipped_spring_damper(arm):
    es = EndStops.for_model(arm)
    x, v = 0.004, 0.3
    q = es.upper + x
    np.testing.assert_allclose(es.torque(q, np.full(7, v)), -(es.k * x + es.d * v))
    # leaving fast: the damping would pull, so the force is clipped at zero (no sticky stop)
    fast = -2.0 * es.k * x / es.d
    np.testing.assert_array_equal(es.torque(q, fast), 0.0)
    assert es.energy(q) == pytest.approx(0.5 * np.sum(es.k) * x**2)


def test_stops_for_a_urdf_without_usable_limits():
    """Zero effort and speed limits, one joint without position limits: the stops are still
    valid (positive stiffness) and the limitless side has none."""
    m = load_robot("planar2", with_friction=False)
    m.model.effortLimit[:] = 0.0
    m.model.velocityLimit[:] = 0.0
    m.model.lowerPositionLimit[1] = -np.inf
    m.model.upperPositionLimit[1] = np.inf
    es = EndStops.for_model(m)
    assert np.all(es.k >= 1.0) and np.all(np.isfinite(es.k)) and np.all(np.isfinite(es.d))
    assert es.lower[1] == -np.inf and es.upper[1] == np.inf
    assert not es.near(np.array([0.0, 1e6]), np.array([0.0, 1e3]), 1.0).any()


# -- a joint driven into its stop ------------------------------------------------------------
def _drive(model, j, side, substeps, T=0.12):
    """Joint j leaves its software limit at full speed toward its stop, pushed by its full
    effort (on top of gravity compensation); the other joints are held by a joint PD."""
    q0, qd0 = _at_limit(model, j, side, model.qd_max[j])
    plant = Plant(model, Ts, substeps, q0=q0, qd0=qd0, hold_initial=False)
    es = plant.end_stops
    inertia = EndStops.inertia_estimate(model)
    kp, kd = inertia * 30.0**2, 2.0 * inertia * 30.0  # 30 rad/s, critically damped
    pen = []
    for _ in range(round(T / Ts)):
        g = model.gravity(plant.q)
        tau = g + kp * (q0 - plant.q) - kd * plant.qd
        tau[j] = g[j] + side * model.effort_max[j]
        plant.advance(tau)
        pen.append(es.penetration(plant.q))
    return plant, np.array(pen)


@pytest.mark.parametrize("friction, substeps", [(False, Plant.DEFAULT_SUBSTEPS), (False, 1),
                                                (False, 4), (True, Plant.DEFAULT_SUBSTEPS)])
def test_full_speed_full_effort_stops_within_the_overshoot(arm, arm_friction, friction,
                                                             substeps):
    """Every joint, both sides: the penetration stays below OVERSHOOT (0.02 rad past the
    stop, the design promise), no other joint is pushed into a stop, and within 0.12 s the
    joint rests against its stop under the full effort: still (|qd| < 1e-2 rad/s, inside the
    friction band), at the static penetration net torque / k, at most effort / k
    (<= 1e-3 rad), plus, with friction, the band-edge friction it may carry while creeping,
    plus 5e-5 rad for what is left of its vibration on the stop (|qd| / omega, with
    |qd| < 1e-2 rad/s and omega = sqrt(k / I) >= 270 rad/s)."""
    model = arm_friction if friction else arm
    es = EndStops.for_model(model)
    # creeping inside the friction band the joint may carry up to the band-edge friction
    fp = model.friction_params
    creep = fp.ts + fp.kv * fp.qd_th if friction else np.zeros(model.n)
    for j in range(model.n):
        for side in (+1, -1):
            plant, pen = _drive(model, j, side, substeps)
            assert np.all(np.isfinite(plant.q)) and np.all(np.isfinite(plant.qd))
            assert pen[:, j].max() <= OVERSHOOT, (j, side)
            assert np.delete(pen, j, axis=1).max() < 0.0, (j, side)
            assert abs(plant.qd[j]) < 1e-2, (j, side, plant.qd[j])
            assert 0.0 < pen[-1, j] <= (model.effort_max[j] + creep[j]) / es.k[j] + 5e-5, \
                (j, side)
            assert plant.end_stop_hits == 1, (j, side, plant.events)


# -- energy -----------------------------------------------------------------------------------
@pytest.mark.parametrize("substeps", [Plant.DEFAULT_SUBSTEPS, 1, 4])
def test_energy_does_not_grow_across_a_bounce(arm, substeps):
    """No actuation, gravity on, no friction: each joint in turn is thrown into a stop at
    half its speed limit. Over every contact episode that ends within 0.15 s (some joints
    come to rest against the stop under gravity), the mechanical energy (kinetic + gravity)
    after it is below its value before it, and the first bounce of each run dissipates.
    Off the stops the free motion conserves it. Tolerance 1e-9 J: the integrator's energy
    error off the stops over a run (RK4 at 1-4 sub-steps, measured <= 1e-11 J on ~40 J)."""
    episodes = 0
    for j in range(arm.n):
        for side in (+1, -1):
            q0, qd0 = _at_limit(arm, j, side, 0.5 * arm.qd_max[j])
            plant = Plant(arm, Ts, substeps, q0=q0, qd0=qd0, hold_initial=False)
            energy = [_energy(arm, q0, qd0)]
            touching = [False]
            for _ in range(150):
                plant.advance(np.zeros(arm.n))
                energy.append(_energy(arm, plant.q, plant.qd))
                touching.append(bool(np.any(plant.end_stops.penetration(plant.q) > 0)))
            energy, c = np.array(energy), np.array(touching)
            starts = np.flatnonzero(~c[:-1] & c[1:]) + 1
            ends = np.flatnonzero(c[:-1] & ~c[1:]) + 1
            ends = ends[ends > starts[0]] if len(starts) else ends
            assert len(starts) and plant.end_stop_hits >= 1, (j, side)
            assert np.ptp(energy[:starts[0]]) < 1e-9, (j, side)
            for k, (a, b) in enumerate(zip(starts, ends, strict=False)):
                assert energy[b] <= energy[a - 1] + 1e-9, (j, side, k)
                if k == 0:
                    assert energy[b] < energy[a - 1] - 1e-6, (j, side)
                episodes += 1
    assert episodes >= 14  # the check is not vacuous


# -- events -----------------------------------------------------------------------------------
def test_one_event_per_contact_and_reset_clears_them(arm):
    m = load_robot("yumi_left", with_friction=False)
    m.model.gravity = pin.Motion.Zero()
    j = 3
    for side, name in ((+1, "upper"), (-1, "lower")):
        q0, qd0 = _at_limit(m, j, side, m.qd_max[j])
        plant = Plant(m, Ts, q0=q0, qd0=qd0, hold_initial=False)
        for _ in range(100):
            plant.advance(np.zeros(m.n))
        assert plant.qd[j] * side < 0  # it bounced back off the stop
        assert plant.end_stop_hits == 1 and len(plant.events) == 1
        ev = plant.events[0]
        assert ev["kind"] == "end_stop" and ev["joint"] == j and ev["side"] == name
        # it reaches the stop (0.03 rad away at ~3.1 rad/s) after ~9.6 ms; the event is
        # logged at the end of the integration step that touched it
        stop = plant.end_stops.upper[j] if side > 0 else plant.end_stops.lower[j]
        assert 0.009 < ev["t"] < 0.0105
        assert abs(ev["q"] - stop) < m.qd_max[j] * plant.h
        plant.reset()
        assert plant.events == [] and plant.end_stop_hits == 0


def test_resting_against_a_stop_is_one_contact(arm):
    """Pressed against its stop for 0.5 s by a constant torque: one event, not one per step."""
    j = 1
    q0, qd0 = _at_limit(arm, j, +1, 0.0)
    q0[j] += 0.029  # 1 mrad short of the stop surface
    plant = Plant(arm, Ts, q0=q0, qd0=qd0, hold_initial=False)
    inertia = EndStops.inertia_estimate(arm)
    kp, kd = inertia * 30.0**2, 2.0 * inertia * 30.0
    for _ in range(500):
        g = arm.gravity(plant.q)
        tau = g + kp * (q0 - plant.q) - kd * plant.qd
        tau[j] = g[j] + 10.0
        plant.advance(tau)
    assert plant.end_stop_hits == 1
    assert plant.end_stops.penetration(plant.q)[j] > 0


# -- no effect while clear of the stops --------------------------------------------------------
def test_free_motion_clear_of_the_stops_is_unchanged(arm):
    """A 0.5 s free fall that stays > 0.17 rad inside the limits is bit-for-bit the same with
    and without end stops, with and without friction."""
    for friction in (False, True):
        model = load_robot("yumi_left", with_friction=friction)
        runs = []
        for stops in (True, False):
            p = Plant(model, Ts, q0=Q_MID, qd0=np.full(7, 0.5), hold_initial=False,
                      end_stops=stops)
            traj = []
            for _ in range(500):
                p.advance(np.zeros(7))
                traj.append(np.concatenate((p.q, p.qd)))
            runs.append(np.array(traj))
            assert p.events == []
        np.testing.assert_array_equal(runs[0], runs[1])


def test_without_end_stops_a_joint_passes_its_limit_freely():
    """planar2 without gravity, elbow straight (q2 = 0, so no Coriolis torque on it): the
    shoulder turns at constant speed straight through pi + margin; with stops it bounces."""
    m = load_robot("planar2", with_friction=False)
    m.model.gravity = pin.Motion.Zero()
    q0, qd0 = np.array([np.pi - 0.05, 0.0]), np.array([1.0, 0.0])
    for stops in (False, True):
        p = Plant(m, Ts, q0=q0, qd0=qd0, hold_initial=False, end_stops=stops)
        for _ in range(200):
            p.advance(np.zeros(2))
        if stops:
            assert p.qd[0] < 0 and p.end_stop_hits == 1
        else:
            # uniform rotation: RK4 is exact up to rounding on it
            np.testing.assert_allclose(p.q, q0 + 0.2 * qd0, atol=1e-12)
            np.testing.assert_allclose(p.qd, qd0, atol=1e-12)
            assert p.events == [] and p.end_stop_hits == 0
