"""Controllers: the baseline's law, and that a controller never reads the plant's model."""

import numpy as np
import pinocchio as pin

from opspace.control.inverse_dynamics import InverseDynamicsController
from opspace.control.reference import JointReference
from opspace.plant import Measurement
from opspace.sim.scenario import load_scenario


def test_controller_never_touches_the_plant_model():
    """Poison the plant's (true) model with NaN inertias after building: if the controller
    read it, its torques would turn NaN or change. They must be identical and finite."""
    built = load_scenario("fig2_4b_id_uncertain").build()
    ctrl, truth = built.controller, built.truth
    assert ctrl.model is not truth and ctrl.model.model is not truth.model
    assert ctrl.model.data is not truth.data
    meas = Measurement(t=0.3, q=np.linspace(-0.2, 0.3, 7), qd=np.linspace(0.1, -0.1, 7))
    ctrl.reset(Measurement(t=0.0, q=np.zeros(7), qd=np.zeros(7)))
    before = ctrl.step(meas)
    for i in range(1, truth.model.njoints):
        I = truth.model.inertias[i]
        truth.model.inertias[i] = pin.Inertia(np.nan, I.lever * np.nan, I.inertia)
    truth.model_changed()  # the compiled twin is a copy: rebuilt from the poisoned model
    ctrl.reset(Measurement(t=0.0, q=np.zeros(7), qd=np.zeros(7)))
    after = ctrl.step(meas)
    assert not np.all(np.isfinite(truth.nonlinear_effects(meas.q, meas.qd)))  # poisoned
    assert np.all(np.isfinite(after))
    np.testing.assert_array_equal(before, after)


def test_inverse_dynamics_law_matches_equations_2_7_2_8(yumi):
    b = yumi.perturbed(n_scale=0.9)
    ref = JointReference(np.full(7, 0.2), kind="quintic", duration=1.0)
    c = InverseDynamicsController(b, 0.001, kp=25.0, kv=10.0, reference=ref)
    c.reset(Measurement(0.0, np.zeros(7), np.zeros(7)))
    q, qd = np.full(7, 0.05), np.full(7, 0.1)
    tau = c.step(Measurement(0.4, q, qd))
    q_d, qd_d, qdd_d = ref(0.4)
    v = qdd_d + 10.0 * (qd_d - qd) + 25.0 * (q_d - q)
    expect = yumi.mass_matrix(q) @ v + 0.9 * yumi.nonlinear_effects(q, qd)
    np.testing.assert_allclose(tau, expect, atol=1e-10)


def test_gravity_compensation_holds_the_arm(yumi):
    from opspace.plant import Plant
    m = yumi.perturbed(friction_scale=None)
    q0 = np.array([0.3, -0.6, 0.2, 0.5, 0.1, 0.4, 0.0])
    plant = Plant(m, 0.001, q0=q0)
    ctrl = InverseDynamicsController.gravity_compensation(yumi.perturbed(), 0.001)
    ctrl.reset(plant.measure())
    for _ in range(500):
        plant.advance(ctrl.step(plant.measure()))
    np.testing.assert_allclose(plant.q, q0, atol=1e-9)


def test_quintic_reference_is_consistent():
    ref = JointReference(np.array([1.0, -2.0]), kind="quintic", duration=2.0)
    ref.reset(np.zeros(2))
    eps = 1e-6
    for t in (0.3, 1.0, 1.7):
        q_p, qd_p, _ = ref(t + eps)
        q_m, qd_m, _ = ref(t - eps)
        q, qd, qdd = ref(t)
        np.testing.assert_allclose(qd, (q_p - q_m) / (2 * eps), atol=1e-7)
        np.testing.assert_allclose(qdd, (qd_p - qd_m) / (2 * eps), atol=1e-6)
    np.testing.assert_allclose(ref(5.0)[0], [1.0, -2.0])
