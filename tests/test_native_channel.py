"""The filtered channel's whole compiled step (``ChannelCore.step``) against the same step
composed of its pieces (``state``, ``jerk_for_acceleration``, ``torque_for_jerk``, ``push``,
each a kernel call): the same commands and the same channel state over runs of steps, for
every option the whole step takes, and the options it leaves to the composition. (The law
itself is checked against the plant it linearises in tests/test_feedback_linearization.py
and tests/test_controllers3.py, the prediction against the filter's exact steps in
tests/test_filter_estimate.py.)"""

import copy
import pickle

import numpy as np
import pytest

from opspace.control.filtered_channel import FilteredTorqueChannel
from opspace.core.torque_filter import F1
from opspace.robots import load_robot

Ts = 1e-3


def _belief(friction=True, n_scale=0.9):
    robot = load_robot("yumi_left")
    return robot.perturbed(n_scale=n_scale, mass_scale=1.05,
                           friction_scale=0.95 if friction else None) if friction else \
        robot.replace(friction=None).perturbed(n_scale=n_scale, mass_scale=1.05)


def _pair(model, **kw):
    return FilteredTorqueChannel(model, Ts, F1, **kw), FilteredTorqueChannel(model, Ts, F1, **kw)


def _composed(ch, q, qd, meas_q, meas_qd, dt, a, ext=None):
    """FilteredTorqueChannel.step as its pieces."""
    qdd, x3 = ch.state(q, qd, meas_q, meas_qd, dt, ext=ext)
    v = ch.jerk_for_acceleration(q, qd, qdd, a, dt)
    tau = ch.torque_for_jerk(q, qd, qdd, x3, v)
    ch.push(tau)
    return tau


def _state(ch):
    est = ch.estimate
    return (est.filter.x.copy(), est.line.copy(), est.u_last.copy(), ch._qd_prev.copy(),
            ch._first)


def _run(fast, ref, rng, steps=60, ext=False):
    q0 = rng.uniform(-1.0, 1.0, 7)
    qd0 = rng.normal(size=7) * 0.5
    for ch in (fast, ref):
        ch.reset(q0, qd0)
    worst = 0.0
    q, qd = q0.copy(), qd0.copy()
    for k in range(steps):
        dt = Ts if k % 7 else Ts * rng.uniform(0.8, 1.3)  # irregular intervals too
        meas_q, meas_qd = q, qd
        qp = q + 2 * Ts * qd  # a predicted state
        qdp = qd + rng.normal(size=7) * 1e-2
        a = rng.normal(size=7) * 3.0
        e = rng.normal(size=7) if ext else None
        tf = fast.step(qp, qdp, meas_q, meas_qd, dt, a, ext=e)
        tr = _composed(ref, qp, qdp, meas_q, meas_qd, dt, a, ext=e)
        scale = max(1.0, float(np.abs(tr).max()))
        worst = max(worst, float(np.abs(tf - tr).max()) / scale)
        for x, y in zip(_state(fast), _state(ref), strict=True):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-10 * max(1.0, np.abs(y).max()))
        q = q + dt * qd
        qd = qd + dt * rng.normal(size=7)
    return worst


@pytest.mark.parametrize("delay", [0, 1, 2])
@pytest.mark.parametrize("options", [
    {},  # the default law: friction off, the measured difference, discrete
    {"friction": True},
    {"friction": True, "friction_rate": True},
    {"acceleration": "model", "friction": True},
    {"discrete": False},
])
def test_the_whole_step_is_its_pieces(delay, options, rng):
    model = _belief(friction=True)
    fast, ref = _pair(model, delay=delay, **options)
    assert fast.step_core() is not None
    worst = _run(fast, ref, rng, ext=delay == 1)
    assert worst <= 1e-10, worst


def test_exact_nominal_model_and_frictionless_belief(rng):
    fast, ref = _pair(_belief(friction=False, n_scale=1.0), delay=2)
    assert _run(fast, ref, rng) <= 1e-10


def test_options_it_does_not_take_are_composed(rng):
    """The numerical rate terms and the integrated reference have no whole compiled step:
    the step is composed of the pieces (the numerical rates handed to the kernel's law)."""
    model = _belief()
    for kw in ({"method": "numerical"}, {"reference": "integrated"}):
        ch = FilteredTorqueChannel(model, Ts, F1, delay=2, **kw)
        assert ch.step_core() is None
        ch.reset(np.zeros(7), np.zeros(7))
        assert np.all(np.isfinite(ch.step(np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(7),
                                          Ts, np.ones(7))))


def test_numerical_rate_terms_approach_the_analytic_ones(rng):
    """The numerical method's central differences against the kernel's analytic rate terms
    (Pinocchio's RNEA derivatives): two algorithms, one answer, to the difference's
    truncation and rounding (a few 1e-9 of the terms with eps = 1e-6)."""
    model = _belief(friction=False)
    an = FilteredTorqueChannel(model, Ts, F1).fl
    nu = FilteredTorqueChannel(model, Ts, F1, method="numerical").fl
    for _ in range(5):
        q, qd, qdd = rng.uniform(-1, 1, 7), rng.normal(size=7), rng.normal(size=7) * 3
        ra, rn = an.rate_terms(q, qd, qdd), nu.rate_terms(q, qd, qdd)
        np.testing.assert_allclose(rn, ra, rtol=0, atol=1e-6 * max(1.0, np.abs(ra).max()))


def test_the_core_follows_a_changed_model_and_pickles(rng):
    model = _belief()
    ch = FilteredTorqueChannel(model, Ts, F1, delay=2)
    core = ch.step_core()
    assert ch.step_core() is core
    model.model_changed()
    assert ch.step_core() is not core
    fast, ref = pickle.loads(pickle.dumps(ch)), copy.deepcopy(ch)
    assert _run(fast, ref, rng, steps=10) <= 1e-10


def test_arrays_of_another_size_are_refused_not_read_past():
    """The kernels index their arrays unchecked; the bindings check every size first."""
    ch = FilteredTorqueChannel(_belief(), Ts, F1, delay=2)
    ch.reset(np.zeros(7), np.zeros(7))
    with pytest.raises(ValueError, match="filtered channel"):
        ch.estimate.push(np.zeros(6))
    with pytest.raises(ValueError, match="one value per joint"):
        ch.fl.torque(np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(9))
    with pytest.raises(ValueError, match="ext needs n values"):
        ch.state(np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(7), Ts, ext=np.zeros(3))
    with pytest.raises(ValueError, match="one value per joint"):
        ch.torque_for_jerk(np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(5))


def test_a_changed_channel_period_reaches_the_held_command(rng):
    """Ts is declared: the core's discrete coefficients follow an assignment of it."""
    ch = FilteredTorqueChannel(_belief(), Ts, F1)
    b1 = ch.core.b
    ch.Ts = 2 * Ts
    assert ch.core.b != b1 and ch.core.Ts == 2 * Ts
