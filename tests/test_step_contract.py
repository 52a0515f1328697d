"""The controller step contract outside the simulator.

``controller.reset(meas)`` then ``controller.step(meas) -> tau`` with time-stamped
:class:`opspace.core.measurement.Measurement` s: a step before any reset and a time stamp that does
not increase are one-line :class:`StepContractError` s; the integrals over time use the
measured intervals between stamps (so a jittered control period is integrated over its true
length); stamps ``k Ts`` give bit-for-bit the torques of integrating with ``Ts``; the event
list is a bounded ring buffer. The closed loops here are plain Python loops against
:class:`opspace.plant.Plant`, not :func:`opspace.sim.simulate.simulate`.
"""

from __future__ import annotations

import numpy as np
import pytest

from opspace.control.base import Controller, EventLog
from opspace.control.config import (
    InverseDynamicsConfig,
    JointSMCConfig,
    OpSpaceSMPCConfig,
)
from opspace.control.switching import SuperTwisting
from opspace.core.errors import OpspaceError, StepContractError
from opspace.core.impedance import ideal_response
from opspace.core.measurement import Measurement
from opspace.plant import Plant, Wrench
from opspace.robots import load_robot
from opspace.sim.scenario import load_scenario

TS = 0.001
Q0_OP = np.array([0.0, -0.8, 0.0, 0.9, 0.0, 0.0, 0.0])  # the impedance_wrench start pose
Q_FINAL = [0.3, -0.4, 0.2, 0.5, 0.2, 0.3, 0.2]


def _robot(q0):
    """The YuMi arm (the truth) with Euler angles relative to the start pose, and the
    controller's belief ``0.9 N``."""
    robot = load_robot("yumi_left")
    robot.R_ref = robot.kinematics(q0).R
    return robot, robot.perturbed(n_scale=0.9)


def _controllers():
    _, belief = _robot(Q0_OP)
    return {
        "inverse_dynamics": InverseDynamicsConfig(q_final=Q_FINAL).build(belief, Ts=TS,
                                                                        q0=Q0_OP),
        "joint_smc": JointSMCConfig(q_final=Q_FINAL, switching="sta").build(belief, Ts=TS,
                                                                            q0=Q0_OP),
        "opspace_smpc": OpSpaceSMPCConfig(K=200.0, D=40.0, switching="sta").build(
            belief, Ts=TS, q0=Q0_OP),
    }


def _meas(t, q=Q0_OP):
    return Measurement(t, q.copy(), np.zeros(7), np.zeros(6))


# -- the contract's errors ------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["inverse_dynamics", "joint_smc", "opspace_smpc"])
def test_step_before_reset_raises(kind):
    ctrl = _controllers()[kind]
    with pytest.raises(StepContractError, match="before reset") as err:
        ctrl.step(_meas(0.0))
    assert isinstance(err.value, OpspaceError) and isinstance(err.value, RuntimeError)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("kind", ["inverse_dynamics", "joint_smc", "opspace_smpc"])
def test_a_time_stamp_that_does_not_increase_raises(kind):
    ctrl = _controllers()[kind]
    ctrl.reset(_meas(1.0))
    with pytest.raises(StepContractError, match="does not increase"):
        ctrl.step(_meas(0.999))  # before the reset's stamp
    ctrl.step(_meas(1.0))  # the first step may carry the reset's stamp (as simulate does)
    ctrl.step(_meas(1.001))
    for bad in (1.001, 1.0005):  # the same stamp again, an earlier one
        with pytest.raises(StepContractError, match="does not increase") as err:
            ctrl.step(_meas(bad))
        assert "\n" not in str(err.value) and "1.001" in str(err.value)
    with pytest.raises(StepContractError, match="not finite"):
        ctrl.step(_meas(float("nan")))
    with pytest.raises(StepContractError, match=r"shape \(7,\)"):
        ctrl.step(Measurement(1.002, np.zeros(6), np.zeros(6)))
    ctrl.step(_meas(1.002))  # a refused step changes nothing: the run goes on
    ctrl.reset(_meas(0.0))  # a reset starts a new run, earlier stamps are fine again
    ctrl.step(_meas(0.0))


def test_the_measurement_is_its_own_module_and_reexported():
    from opspace.plant import Measurement as M1
    from opspace.plant.measurement import Measurement as M2
    from opspace.plant.measurement import MeasurementOptions, Sensor  # noqa: F401

    assert M1 is M2 is Measurement
    m = Measurement(0.5, [0.1, 0.2], [0.0, 0.0], tau=[1.0, 2.0])
    assert m.q.dtype == float and m.tau.shape == (2,) and m.h is None


# -- integrals over the measured intervals ----------------------------------------------------
def test_the_integrals_use_the_measured_interval():
    """After a step at the reset's stamp and one 2.5 ms later, ``int q`` (joint SMC) and
    ``int (x - x_d)`` (op-space SMPC) hold exactly 2.5 ms times the first step's integrand,
    and a step on the nominal 1 ms the same with 1 ms."""
    q1 = Q0_OP + 0.01
    _, belief = _robot(Q0_OP)
    x0 = belief.position(Q0_OP)
    for dt in (0.0025, TS):
        js = _controllers()["joint_smc"]
        op = OpSpaceSMPCConfig(x_d=x0 + [0.01, -0.02, 0.0]).build(belief, Ts=TS, q0=Q0_OP)
        for ctrl in (js, op):
            ctrl.reset(_meas(0.0))
            ctrl.step(_meas(0.0))
            ctrl.step(_meas(dt, q1))
        np.testing.assert_allclose(js.Iq, dt * Q0_OP, rtol=1e-15, atol=0)
        np.testing.assert_allclose(js.Iref, dt * np.array(Q_FINAL), rtol=1e-15, atol=0)
        np.testing.assert_allclose(op.Ix, dt * (x0 - op.x_d), rtol=1e-15, atol=0)
        assert js.dt == op.dt == dt


def test_the_super_twisting_integral_uses_the_measured_interval():
    k1, k2, Ts = np.array([2.0, 3.0]), np.array([1.5, 0.5]), 0.01
    sta = SuperTwisting(k1, k2, Ts)
    s1, s2 = np.array([0.25, -0.04]), np.array([-0.09, 0.16])
    sta(s1)
    u2 = sta(s2, dt=0.017)  # w(t1 + 17 ms) = -17 ms k2 sgn(s1)
    w1 = -0.017 * k2 * np.sign(s1)
    np.testing.assert_allclose(u2, -k1 * np.sqrt(np.abs(s2)) * np.sign(s2) + w1, rtol=1e-14)
    ref = SuperTwisting(k1, k2, Ts)  # dt = Ts (or None) is the nominal recursion itself
    ref(s1)
    sta2 = SuperTwisting(k1, k2, Ts)
    sta2(s1)
    np.testing.assert_array_equal(sta2(s2, dt=Ts), ref(s2))


def test_rounded_stamps_give_the_nominal_integration_bit_for_bit():
    """Stamps summed up (``t += Ts``, which rounds differently from ``k Ts``) give the same
    torques, bit for bit, as stamps ``k Ts``: an interval within 1e-9 Ts of Ts is Ts."""
    sc = load_scenario("fig4_6_smpc_delay_orientation")
    taus = {}
    for how in ("product", "sum"):
        b = sc.build()
        plant, ctrl = b.plant, b.controller
        ctrl.reset(plant.measure())
        t, out = 0.0, []
        for k in range(300):
            m = plant.measure()
            m.t = k * TS if how == "product" else t
            tau = ctrl.step(m)
            assert k == 0 or ctrl.dt == TS
            out.append(tau)
            plant.advance(tau)
            t += TS
        taus[how] = np.array(out)
    assert 300 * TS != sum([TS] * 300)  # the two stamp sequences do differ
    np.testing.assert_array_equal(taus["product"], taus["sum"])


# -- bounded memory -------------------------------------------------------------------------
def test_the_event_list_is_a_ring_buffer_with_a_total(monkeypatch):
    log = EventLog(maxlen=3)
    for i in range(5):
        log.append({"t": i, "kind": "x"})
    assert [e["t"] for e in log] == [2, 3, 4] and log.total == 5 and log.dropped == 2
    log.clear()
    assert len(log) == 0 and log.total == 0
    # the controller's task stack and its QP layers append to the controller's ring buffer
    monkeypatch.setattr(Controller, "EVENTS_MAXLEN", 2)
    sc = load_scenario("fig4_1_smpc_uncertain", ["controller.locked_joints=[1, 2, 3, 4, 5]"])
    b = sc.build()
    plant, ctrl = b.plant, b.controller
    assert ctrl.events is ctrl.stack.events is ctrl.stack.weighted.events
    ctrl.reset(plant.measure())
    for _ in range(500):
        plant.advance(ctrl.step(plant.measure()))
    assert len(ctrl.events) == 2 and ctrl.events_total > 2  # 4 relaxation episodes here
    ctrl.reset(plant.measure())
    assert len(ctrl.events) == 0 and ctrl.events_total == 0


# -- jittered control periods ---------------------------------------------------------------
TICKS = 10  # the plant integrates in ticks of Ts / 10; a control period is a whole number


def _jittered_loop(cfg, q0, duration, lo, hi, stamps, wrench=None, seed=3):
    """A plain closed loop: measure, step, hold the torque over the next control period.

    What is jittered: the control period, ``Ts * uniform(lo, hi)`` (seeded), rounded to the
    plant's tick ``Ts / 10`` (so 7 to 16 ticks). The plant (:class:`Plant` at a period of
    ``Ts / 10``, one RK4 step per tick) integrates each period's true length with the
    torque held, and stamps its measurements with the true time. ``stamps = "measured"``
    gives the controller those stamps; ``"nominal"`` stamps ``k Ts`` instead, i.e. a
    controller that integrates as if every period lasted ``Ts`` (what it did before the
    step contract). Returns the stamps, the controlled coordinates and the ideal impedance
    response from the same start (:func:`ideal_response` in true time).
    """
    robot, belief = _robot(q0)
    ctrl, imp = cfg.build_with_impedance(belief, Ts=TS, q0=q0, wrench=wrench)
    plant = Plant(robot, TS / TICKS, substeps=1, q0=q0, friction=False, wrench=wrench)
    rng = np.random.default_rng(seed)
    ctrl.reset(plant.measure())
    t, x, k = [], [], 0
    while plant.t < duration:
        m = plant.measure()
        if stamps == "nominal":
            m = Measurement(k * TS, m.q, m.qd, m.h)
        tau = ctrl.step(m)
        t.append(plant.t)
        x.append(plant.q.copy() if imp.coordinate == "joint"
                 else robot.pose(plant.q)[imp.idx])
        for _ in range(int(round(TICKS * rng.uniform(lo, hi)))):
            plant.advance(tau)
        k += 1
    t, x = np.array(t), np.array(x)
    x_ref, _ = ideal_response(imp, x[0], np.zeros(x.shape[1]), t)
    return t, x, x_ref


H = np.array([4.0, -2.0, 3.0])  # [N], from t = 0.5 s (the impedance_wrench scenario)
K_OP = 200.0  # [N/m]: K^-1 h = (0.02, -0.01, 0.015) m


def _opspace_figures(lo, hi, stamps):
    cfg = OpSpaceSMPCConfig(M=1.0, D=40.0, K=K_OP, switching="saturation", smc_K=50.0,
                            delta=0.2)
    t, x, x_ref = _jittered_loop(cfg, Q0_OP, 3.0, lo, hi, stamps,
                                 wrench=Wrench([*H, 0.0, 0.0, 0.0], t_on=0.5))
    shaped = float(np.max(np.abs((x[-1] - x[0]) / (H / K_OP) - 1.0)))
    tracking = float(np.abs(x - x_ref)[t >= 0.5].max())
    return shaped, tracking


def _joint_figure(lo, hi, stamps):
    cfg = JointSMCConfig(q_final=Q_FINAL, switching="saturation", smc_K=50.0, delta=0.2)
    t, q, q_ref = _jittered_loop(cfg, np.zeros(7), 2.0, lo, hi, stamps)
    return float(np.abs(q - q_ref).max())


SYMMETRIC, LATE = (0.7, 1.3), (1.0, 1.6)  # periods 0.7-1.3 Ts; a loop that overruns


def test_opspace_smpc_holds_the_impedance_with_jittered_periods():
    """Op-space SMPC (``0.9 N``, saturation SMC) under a constant force: with the measured
    stamps the steady displacement is ``K^-1 h`` to 2e-5 relative (2.5e-6 on regular
    periods, the claim "shaping") and the path stays within 0.2 mm of the ideal impedance
    response, for jittered periods of 0.7-1.3 Ts and for a loop that overruns (1.0-1.6 Ts).
    Integrating with the nominal Ts instead, the overrunning loop misses both by far (an
    impedance slower by the mean period ratio: 3.5e-4 relative, 1.8 mm). With zero-mean
    jitter (0.7-1.3 Ts) the nominal integration is only slightly worse (its time-base errors
    average out; both integrals of the sliding variable share them, so the steady balance
    ``K (x - x_d) = h`` holds either way): that case is not asserted to differ."""
    for lo, hi in (SYMMETRIC, LATE):
        shaped, tracking = _opspace_figures(lo, hi, "measured")
        assert shaped < 2e-5, (lo, hi, shaped)
        assert tracking < 2e-4, (lo, hi, tracking)
    shaped_nom, tracking_nom = _opspace_figures(*LATE, "nominal")
    assert shaped_nom > 2e-5 and tracking_nom > 10 * tracking, (shaped_nom, tracking_nom)


def test_joint_smc_holds_the_impedance_with_jittered_periods():
    """Joint ISMC (``0.9 N``, saturation) on a step to ``q_final``: with the measured stamps
    the joints follow the ideal impedance response within 5e-3 rad (2.7e-3 on regular and
    on jittered periods); integrating with the nominal Ts, the overrunning loop (1.0-1.6 Ts)
    is off by 0.06 rad (the sliding surface's integral runs slow by the period ratio)."""
    for lo, hi in (SYMMETRIC, LATE):
        err = _joint_figure(lo, hi, "measured")
        assert err < 5e-3, (lo, hi, err)
    err_nom = _joint_figure(*LATE, "nominal")
    assert err_nom > 10 * err, (err_nom, err)


# -- the example of docs/api.md --------------------------------------------------------------
DOCS_EXAMPLE = '''\
import numpy as np
import pinocchio as pin

import opspace

q0 = np.array([0.0, -0.8, 0.0, 0.9, 0.0, 0.0, 0.0])
arm = opspace.load_robot("yumi_left")                # stands in for your arm (its URDF)
arm = arm.replace(R_ref=arm.kinematics(q0).R)        # Euler angles relative to the start
belief = arm.perturbed(n_scale=0.9)                  # the controller's model: N_hat = 0.9 N
cfg = opspace.OpSpaceSMPCConfig(M=1.0, D=40.0, K=200.0, switching="saturation", smc_K=50.0)
ctrl = cfg.build(belief, Ts=0.001, q0=q0)            # task x, y, z; target: the start

# "the robot": Pinocchio's forward dynamics in 0.1 ms semi-implicit Euler ticks, a control
# period that jitters between 0.8 and 1.2 ms, a constant push h on the flange from t = 0.5 s
rng = np.random.default_rng(0)
h = np.array([4.0, -2.0, 3.0, 0.0, 0.0, 0.0])        # [N, N m], world-aligned
t, q, qd, dt = 0.0, q0.copy(), np.zeros(7), 1e-4
ctrl.reset(opspace.Measurement(t, q.copy(), qd.copy(), h=np.zeros(6)))
while t < 3.0:
    w = h if t >= 0.5 else np.zeros(6)
    tau = ctrl.step(opspace.Measurement(t, q.copy(), qd.copy(), h=w))
    for _ in range(rng.integers(8, 13)):             # this period: 8 to 12 ticks
        J = arm.kinematics(q).J                      # (6, 7), world-aligned
        qd = qd + dt * pin.aba(arm.model, arm.data, q, qd, tau + J.T @ w)
        q = q + dt * qd
        t += dt
print(arm.position(q) - arm.position(q0))            # K^-1 h = (0.02, -0.01, 0.015) m
'''


def test_the_docs_example_runs_and_shapes_the_impedance(capsys):
    """docs/api.md's example (a controller built in Python, driven by a plain loop with no
    opspace plant and no opspace.sim.simulate: Pinocchio's forward dynamics, jittered control
    periods of 0.8-1.2 ms) runs as written and displaces the flange by ``K^-1 h`` (rtol 1e-4:
    at rest the integral terms make ``K (x - x_d) = h`` exact; the rest is the decayed
    transient). The guide must show exactly this code."""
    from pathlib import Path

    ns: dict = {}
    exec(compile(DOCS_EXAMPLE, "docs/api.md example", "exec"), ns)  # noqa: S102
    out = capsys.readouterr().out
    assert out.startswith("[")
    disp = ns["arm"].position(ns["q"]) - ns["arm"].position(ns["q0"])
    np.testing.assert_allclose(disp, [0.02, -0.01, 0.015], rtol=1e-4)  # K^-1 h, at rest
    guide = (Path(__file__).resolve().parent.parent / "docs" / "api.md").read_text()
    assert DOCS_EXAMPLE in guide
