"""The filtered channel's compiled step (``opspace._native.ChannelCore``) against
``FilteredTorqueChannel.step`` on its Python methods (``native = False``, the reference):
the same commands and the same channel state over runs of steps, for every option the
compiled step takes, and the options it leaves to Python."""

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
    fast = FilteredTorqueChannel(model, Ts, F1, **kw)
    ref = FilteredTorqueChannel(model, Ts, F1, **kw)
    ref.native = False
    return fast, ref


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
        tr = ref.step(qp, qdp, meas_q, meas_qd, dt, a, ext=e)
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
def test_the_compiled_step_matches_the_python_step(delay, options, rng):
    model = _belief(friction=True)
    fast, ref = _pair(model, delay=delay, **options)
    assert fast._native_core() is not None and ref._native_core() is not None
    worst = _run(fast, ref, rng, ext=delay == 1)
    assert worst <= 1e-10, worst


def test_exact_nominal_model_and_frictionless_belief(rng):
    fast, ref = _pair(_belief(friction=False, n_scale=1.0), delay=2)
    assert _run(fast, ref, rng) <= 1e-10


def test_options_it_does_not_take_stay_in_python(rng):
    model = _belief()
    for kw in ({"method": "numerical"}, {"reference": "integrated"}):
        ch = FilteredTorqueChannel(model, Ts, F1, delay=2, **kw)
        assert ch._native_core() is None
    ref = load_robot("yumi_left")
    ref.native_kinematics = False  # no compiled twin: the Python path
    assert FilteredTorqueChannel(ref, Ts, F1)._native_core() is None


def test_the_core_follows_a_changed_model_and_pickles(rng):
    model = _belief()
    ch = FilteredTorqueChannel(model, Ts, F1, delay=2)
    core = ch._native_core()
    assert ch._native_core() is core
    model.model_changed()
    assert ch._native_core() is not core
    ch2 = pickle.loads(pickle.dumps(ch))
    ch3 = copy.deepcopy(ch)
    fast, ref = ch2, ch3
    ref.native = False
    assert _run(fast, ref, rng, steps=10) <= 1e-10
