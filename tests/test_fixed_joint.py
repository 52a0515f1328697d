"""A joint the plant holds rigidly (``plant.fixed_joints``: a brake, or a joint mechanically
fixed, as the YuMi's joint 6 in the thesis's experiment): the fixed joint stays exactly at
its start under a torque and gravity, the free joints move as the reduced arm does
(Pinocchio's ``buildReducedModel`` through :meth:`RobotModel.with_frozen_joints`, an
independent model of the same robot), the compiled period is not used, and bad input is one
line naming the field.

Tolerances. The plant with a fixed joint and a plant built on the reduced model evaluate the
same equations ``B_ff qdd_f = (tau - n)_f`` by different routes (the full model's CRBA block
and RNEA against the reduced model's ABA), so they differ by rounding only: measured 1.3e-15
of the acceleration's scale over 200 random states. Over 200 periods of 1 ms (the arm
falling 0.5-1.9 rad) the two integrations stay within 4e-16 rad and 1e-14 rad/s (RK4 and
ROS34PW2 alike). The bounds, 1e-9 (rad, of the acceleration's scale) and 1e-8 rad/s, leave
room for another machine's arithmetic, while any modelling difference (a missing coupling
term, the fixed joint's inertia counted, its torque leaking to the others) is 1e-3 or more.
"""

import numpy as np
import pinocchio as pin
import pytest

from opspace.core.errors import ScenarioError
from opspace.plant import Plant
from opspace.robots import load_robot
from opspace.sim.scenario import load_scenario
from opspace.sim.simulate import run_scenario

Ts = 1e-3
FIXED = 5  # 0-based: yumi_left's joint 6, as in fig6_4_experiment
Q0 = np.array([0.3, -0.6, 0.2, 0.4, -0.5, np.pi / 2, 0.3])


@pytest.fixture(scope="module")
def robot():
    return load_robot("yumi_left")


def _reduced(model, q0=Q0, fixed=FIXED):
    name = model.joint_names[fixed]
    return model.with_frozen_joints([name], [q0[fixed]])


def _free(n=7, fixed=FIXED):
    return np.array([i for i in range(n) if i != fixed])


def test_the_free_joints_accelerate_as_the_reduced_arm(robot):
    """The plant's forward dynamics with joint 6 fixed equals the reduced model's ABA on the
    free joints, at random states and torques; the fixed joint's acceleration is zero."""
    truth = robot.replace(friction=None)
    plant = Plant(truth, Ts, q0=Q0, friction=False, end_stops=False, fixed_joints=[FIXED])
    red = _reduced(truth)
    rng = np.random.default_rng(3)
    f = _free()
    for _ in range(20):
        q = rng.uniform(truth.q_min, truth.q_max)
        q[FIXED] = Q0[FIXED]
        qd = rng.normal(0, 1.0, 7)
        qd[FIXED] = 0.0
        tau = rng.normal(0, 2.0, 7)
        a = plant._held_aba(truth.model, truth.data, q, qd, tau)
        ref = pin.aba(red.model, red.data, q[f], qd[f], tau[f])
        assert a[FIXED] == 0.0
        assert np.allclose(a[f], ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
        # the fixed joint's own torque does not reach the free joints: the brake absorbs it
        tau2 = tau.copy()
        tau2[FIXED] += 10.0
        assert np.array_equal(plant._held_aba(truth.model, truth.data, q, qd, tau2)[f], a[f])


@pytest.mark.parametrize("friction", [False, True], ids=["rk4", "rosenbrock"])
def test_a_fixed_joint_stays_put_and_the_rest_moves_as_the_reduced_arm(robot, friction):
    """Under gravity (no hold: the torque channel starts at zero) and a torque that pushes the
    fixed joint hard, its measured q stays at its start exactly and its velocity zero; the
    free joints follow a plant of the reduced model (the same integrator: RK4 without
    friction, ROS34PW2 with it) to rounding."""
    truth = robot if friction else robot.replace(friction=None)
    tau = np.array([0.5, -0.3, 0.2, 0.1, 0.05, 3.0, -0.02])  # 3 N m on the fixed joint
    full = Plant(truth, Ts, q0=Q0, friction=friction, end_stops=False, hold_initial=False,
                 fixed_joints=[FIXED])
    red_model = _reduced(truth)
    f = _free()
    red = Plant(red_model, Ts, q0=Q0[f], friction=friction, end_stops=False,
                hold_initial=False, native=False)
    for _ in range(200):
        full.advance(tau)
        red.advance(tau[f])
        m = full.measure()
        assert m.q[FIXED] == Q0[FIXED] and m.qd[FIXED] == 0.0
    assert np.abs(full.q[f] - Q0[f]).max() > 1e-2  # the free joints did move
    assert np.allclose(full.q[f], red.q, rtol=0, atol=1e-9)
    assert np.allclose(full.qd[f], red.qd, rtol=0, atol=1e-8)
    assert full.native_periods == 0  # the compiled period has no brake: Python throughout
    # the brake holds against the pushed torque and gravity: its torque is what keeps
    # qdd_6 = 0, B_6f qdd_f + n_6 - tau_6 (with friction on the joint, zero at rest)
    lam = full.brake_torque
    assert lam[f].tolist() == [0.0] * 6
    q, qd = full.q, full.qd
    a = full._held_aba(truth.model, truth.data, q, qd,
                       tau - (truth.friction.torque(q, qd) if friction else 0.0))
    B = truth.mass_matrix(q)
    n6 = pin.rnea(truth.model, truth.data, q, qd, np.zeros(7))[FIXED]
    fr6 = truth.friction.torque(q, qd)[FIXED] if friction else 0.0
    assert lam[FIXED] == pytest.approx(B[FIXED] @ a + n6 - tau[FIXED] + fr6, rel=1e-9)
    assert abs(lam[FIXED]) > 1.0


def test_no_fixed_joint_is_the_plant_as_it_was(robot):
    """fixed_joints = () changes nothing: the same trajectory, the compiled period used."""
    a = Plant(robot, Ts, q0=Q0)
    b = Plant(robot, Ts, q0=Q0, fixed_joints=())
    tau = np.full(7, 0.05)
    for _ in range(50):
        a.advance(tau)
        b.advance(tau)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.qd, b.qd)
    assert b.brake_torque.tolist() == [0.0] * 7


@pytest.mark.parametrize("fixed, qd0", [([7], None), ([-1], None), ([0, 0], None),
                                        (list(range(7)), None), ([5], [0.0] * 5 + [0.1, 0.0])])
def test_plant_rejects_bad_fixed_joints(robot, fixed, qd0):
    with pytest.raises(ValueError, match="fixed"):
        Plant(robot, Ts, q0=Q0, qd0=qd0, fixed_joints=fixed)


def test_the_experiment_with_joint_6_fixed_holds_it_in_closed_loop():
    """The chapter-6 experiment, its plant's joint 6 fixed at pi/2 as on the thesis's arm
    (the controller still locks 5-7 on its full model): the measured joint 6 never leaves
    pi/2, its torque is absorbed, and with the friction compensation off the other locked
    joints stay within 2 mrad. (With
    the thesis's compensation, at the predicted velocity through the friction law's steep
    band, locked joint 5 creeps, the compensation winds its torque up until it breaks away:
    claim C15 measures it.) The compiled period is not used."""
    res, built = run_scenario("fig6_4_experiment", ["duration=1.5",
                                                    "controller.friction_compensation=false"])
    assert built.plant.fixed.tolist() == [5] and built.plant.native_periods == 0
    assert np.all(res.q[:, 5] == np.pi / 2) and np.all(res.qd[:, 5] == 0.0)
    states = [e["to"] for e in res.meta["events"] if e.get("kind") == "state"]
    assert "IMPEDANCE" in states and "SAFE_HOLD" not in states
    dev = res.meta["metrics"]["constraints"]["locked_max_dev"]
    assert dev[1] == 0.0 and max(dev) < 2e-3, dev
    assert list(built.controller.inner.locked) == [4, 5, 6]  # the controller's own lock


@pytest.mark.parametrize("override, words", [
    ("plant.fixed_joints=[8]", "plant.fixed_joints = [8]: "),
    ("plant.fixed_joints=[0]", "plant.fixed_joints = [0]: "),
    ("plant.fixed_joints=[2, 2]", "distinct joint numbers between 1 and 7"),
    ("plant.fixed_joints=[1, 2, 3, 4, 5, 6, 7]", "leaving at least one joint free"),
    ("plant.fixed_joints=[1.5]", "plant.fixed_joints = "),
    ('plant.fixed_joints="6"', "plant.fixed_joints = "),
    ("robot.qd0=[0, 0, 0, 0, 0, 0.1, 0]", "robot.qd0 of joint 6 is not 0"),
    ("experiment.q_start=[0, 0, 0, 0, 0, 1.0, 0]", "joint 6 is in plant.fixed_joints"),
])
def test_bad_fixed_joints_are_one_line_errors(override, words):
    with pytest.raises(ScenarioError) as e:
        load_scenario("fig6_4_experiment", [override] if "fixed" in override
                      else ["plant.fixed_joints=[6]", override])
    msg = str(e.value)
    assert "\n" not in msg and words in msg


def test_mujoco_has_no_brake():
    with pytest.raises(ScenarioError, match="plant.fixed_joints = \\[2\\]: needs plant.engine"):
        load_scenario("default", ["plant.fixed_joints=[2]", 'plant.engine="mujoco"'])
