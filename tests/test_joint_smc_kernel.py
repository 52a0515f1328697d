"""The joint-space SMC's compiled kernel (src/native/joint_smc_core.hpp), at orders 2 and 3,
against independent references: its reference trajectory against the quintic's closed form
and finite differences, its step against the step written out in Python
(tests/joint_smc_reference.py: the thesis's formulas, the joint-limit QP solved by the task
stack, the torque by the model's inverse dynamics or the filtered channel's methods), on the
measurements of every catalogue scenario of the joint-space SMCs."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from joint_smc_reference import ReferenceJointSMC, ReferenceJointSMC3

from opspace.control.joint_smc import JointSMC
from opspace.control.joint_smc3 import JointSMC3
from opspace.control.reference import JointReference
from opspace.control.switching import SWITCHING_NAMES, Sign, SwitchingFunction
from opspace.core.measurement import Measurement
from opspace.sim.scenario import catalogue, load_scenario
from opspace.sim.simulate import simulate

STEPS = 300  # control periods compared per scenario
#: kernel vs the Python reference, relative to max(1, |tau|): both compute in double with the
#: same operations up to the order of a few sums (numpy's BLAS against Eigen's products)
TOL = 1e-10

SCENARIOS = sorted(name for name in catalogue()
                   if load_scenario(name).data["controller"]["type"] == "joint_smc")
SCENARIOS3 = sorted(name for name in catalogue()
                    if load_scenario(name).data["controller"]["type"] == "joint_smc3")
#: each kernel's Python reference
REFERENCE = {JointSMC: ReferenceJointSMC, JointSMC3: ReferenceJointSMC3}


def test_the_catalogue_has_joint_smc_scenarios_of_every_kind():
    kinds = set()
    for name in SCENARIOS:
        c = load_scenario(name).data["controller"]
        kinds.add(c["switching"])
    assert {"sign", "saturation", "sigmoid", "sta"} <= kinds
    assert len(SCENARIOS) >= 8


@pytest.mark.parametrize("T", [0.5, 1.0, 2.0])
def test_the_compiled_reference_is_the_quintic(T):
    q0, qf = np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.4, -0.1])
    ref = JointReference(qf, kind="quintic", duration=T)
    ref.reset(q0)
    for t in np.linspace(-0.1, T + 0.1, 41):
        s = min(max(t / T, 0.0), 1.0)
        q, qd, qdd = ref(t)
        np.testing.assert_allclose(q, q0 + (10 * s**3 - 15 * s**4 + 6 * s**5) * (qf - q0),
                                   rtol=0, atol=1e-15)
    # its derivatives are those of its positions (central differences)
    h = 1e-6
    for t in np.linspace(0.05 * T, 0.95 * T, 9):
        qd, qdd = ref(t)[1], ref(t)[2]
        np.testing.assert_allclose(qd, (ref(t + h)[0] - ref(t - h)[0]) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(qdd, (ref(t + h)[1] - ref(t - h)[1]) / (2 * h), atol=1e-6)
    # rest at both ends
    for t in (0.0, T):
        assert not ref(t)[1].any() and not ref(t)[2].any()
    np.testing.assert_array_equal(ref(T)[0], q0 + (qf - q0))


def test_a_step_reference_is_its_target_at_once():
    ref = JointReference(np.array([0.3, 0.2]))
    ref.reset(np.zeros(2))
    q, qd, qdd = ref(0.0)
    np.testing.assert_array_equal(q, [0.3, 0.2])
    assert not qd.any() and not qdd.any()


def _pair(name, *overrides):
    """The scenario's controller twice: the kernel's and the Python reference (the same
    parts, its own copies)."""
    sc = load_scenario(name, list(overrides))
    built = sc.build()
    ctrl = built.controller
    assert type(ctrl) in REFERENCE
    ref = copy.copy(sc.build().controller)
    ref.__class__ = REFERENCE[type(ctrl)]
    ref.reset_state()
    return built, ctrl, ref


def _compare(ctrl, ref, t, q, qd):
    worst = 0.0
    for k in range(len(t)):
        m = Measurement(float(t[k]), q[k], qd[k])
        if k == 0:
            ctrl.reset(m)
            ref.reset(m)
        a, b = ctrl.step(m), ref.step(m)
        err = float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))
        worst = max(worst, err)
        assert err <= TOL, f"step {k}: {err:.2e}"
        for key in ref.signal_shapes():
            np.testing.assert_allclose(ctrl.signals[key], ref.signals[key], rtol=0,
                                       atol=TOL * max(1.0, float(np.max(np.abs(
                                           ref.signals[key])))), err_msg=f"{key} at {k}")
    return worst


@pytest.mark.parametrize("name", SCENARIOS)
def test_the_kernel_steps_as_the_reference_on_every_scenario(name):
    built, ctrl, ref = _pair(name)
    res = simulate(built.plant, ctrl, STEPS * ctrl.Ts)
    assert len(res.t) >= STEPS - 1
    _compare(ctrl, ref, res.t, res.q, res.qd)
    # the same joint-limit clips are booked as the stack's events
    assert [e["kind"] for e in ctrl.stack.events] == [e["kind"] for e in ref.stack.events]
    assert ctrl.stack.relaxed == ref.stack.relaxed


def test_the_catalogue_has_joint_smc3_scenarios():
    assert SCENARIOS3


@pytest.mark.parametrize("name", SCENARIOS3)
def test_the_order_3_kernel_steps_as_the_reference_on_every_scenario(name):
    built, ctrl, ref = _pair(name)
    res = simulate(built.plant, ctrl, STEPS * ctrl.Ts)
    assert len(res.t) >= STEPS - 1
    _compare(ctrl, ref, res.t, res.q, res.qd)
    assert [e["kind"] for e in ctrl.stack.events] == [e["kind"] for e in ref.stack.events]


@pytest.mark.parametrize("overrides", [
    ("controller.prediction=\"euler\"", "plant.delay=2"),
    ("controller.fl_acceleration=\"model\"",),
    ("controller.fl_method=\"numerical\"",),
    ("controller.switching=\"saturation\"",),
    ("controller.ismc=false", "controller.qdd_max=0.5"),
])
def test_the_order_3_kernel_steps_as_the_reference_with_each_option(overrides):
    """The delay's prediction, the model's acceleration, the numerical rate terms (the
    channel's law from Python between the kernel's halves), the saturation, the jerk
    bounds' clip cutting often (a low acceleration limit) without the integral SMC."""
    built, ctrl, ref = _pair(SCENARIOS3[0], *overrides)
    res = simulate(built.plant, ctrl, 200 * ctrl.Ts)
    _compare(ctrl, ref, res.t, res.q, res.qd)
    assert [e["kind"] for e in ctrl.stack.events] == [e["kind"] for e in ref.stack.events]
    if "controller.qdd_max=0.5" in overrides:  # the clip did cut
        assert ctrl.stack.events and ctrl._state.clipped


def test_a_copied_order_3_controller_goes_on_as_the_original():
    """A deep copy (and a pickle) mid-run carries the kernel's state and the channel's."""
    import pickle
    built, ctrl, _ = _pair(SCENARIOS3[0], "controller.prediction=\"euler\"", "plant.delay=2")
    res = simulate(built.plant, ctrl, 50 * ctrl.Ts)
    m = Measurement(float(res.t[-1] + ctrl.Ts), res.q[-1], res.qd[-1])
    for twin in (copy.deepcopy(ctrl), pickle.loads(pickle.dumps(ctrl))):
        np.testing.assert_array_equal(twin.Iq, ctrl.Iq)
        np.testing.assert_array_equal(twin.step(m), copy.deepcopy(ctrl).step(m))


def test_order_3_gains_assigned_between_runs_reach_the_kernel():
    """P, Q, R, T assigned after construction are the next run's (the kernel is built at
    reset from them), as in the reference; a copy's signals are views of its kernel's rows."""
    built, ctrl, ref = _pair(SCENARIOS3[0])
    for c in (ctrl, ref):
        c.P, c.Q, c.R, c.T = 2 * c.P, 2 * c.Q, 2 * c.R, 2 * c.T
    res = simulate(built.plant, ctrl, 100 * ctrl.Ts)
    _compare(ctrl, ref, res.t, res.q, res.qd)
    assert not ctrl.stack.events  # (no clip: the anti-windup, which reads Bb, never acts)
    twin = copy.deepcopy(ctrl)
    m = Measurement(float(res.t[-1] + ctrl.Ts), res.q[-1], res.qd[-1])
    twin.step(m)
    np.testing.assert_array_equal(twin.signals["sigma"], twin._out[0])


def test_the_quintics_jerk_is_the_derivative_of_its_acceleration():
    T = 1.5
    q0, qf = np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.4, -0.1])
    ref = JointReference(qf, kind="quintic", duration=T)
    ref.reset(q0)
    h = 1e-6
    for t in np.linspace(0.05 * T, 0.95 * T, 9):
        np.testing.assert_allclose(ref.jerk(t), (ref(t + h)[2] - ref(t - h)[2]) / (2 * h),
                                   atol=1e-5)
    for t in (-0.1, 0.0, T, T + 0.1):
        assert not ref.jerk(t).any()
    step = JointReference(qf)
    step.reset(q0)
    assert not step.jerk(0.5).any()


class HalfSign(SwitchingFunction):
    """A switching function of a user's: half the sign law's gain."""

    def __init__(self, K):
        self.K = np.asarray(K, dtype=float)

    def __call__(self, sigma, dt=None):
        return -0.5 * self.K * np.sign(sigma)


def test_a_users_switching_function_runs_between_the_kernels_halves():
    built, ctrl, ref = _pair("fig2_8a_smc_sign")
    assert HalfSign(1.0).code is None and Sign(1.0).code == SWITCHING_NAMES.index("sign")
    ctrl.switching, ref.switching = HalfSign(ctrl.switching.K), HalfSign(ref.switching.K)
    res = simulate(built.plant, ctrl, STEPS * ctrl.Ts)
    assert ctrl._python_switching
    _compare(ctrl, ref, res.t, res.q, res.qd)


def test_the_kernel_takes_its_parameters_at_reset():
    built, ctrl, ref = _pair("fig2_9_smc_sta")
    ctrl.Bb, ref.Bb = 2.0 * ctrl.Bb, 2.0 * ref.Bb  # changed between runs: the next run has it
    res = simulate(built.plant, ctrl, 100 * ctrl.Ts)
    _compare(ctrl, ref, res.t, res.q, res.qd)


def test_a_copied_controller_goes_on_as_the_original():
    built, ctrl, _ = _pair("fig3_4_predictive_smc")
    res = simulate(built.plant, ctrl, 50 * ctrl.Ts)
    twin = copy.deepcopy(ctrl)
    np.testing.assert_array_equal(twin.Iq, ctrl.Iq)
    m = Measurement(float(res.t[-1] + ctrl.Ts), res.q[-1], res.qd[-1])
    np.testing.assert_array_equal(twin.step(m), ctrl.step(m))


def test_a_super_twisting_of_its_own_period_advances_by_it():
    built, ctrl, ref = _pair("fig2_9_smc_sta")
    ctrl.switching.Ts = ref.switching.Ts = 2 * ctrl.Ts
    res = simulate(built.plant, ctrl, 100 * ctrl.Ts)
    _compare(ctrl, ref, res.t, res.q, res.qd)
