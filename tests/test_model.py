"""RobotModel against independent references: closed forms, finite differences, identities."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_state
from kinematics_reference import euler_rate_matrix

from opspace.core.rotations import euler_zyx, rot_zyx
from opspace.robots import planar2


def test_planar2_closed_forms_through_robotmodel(planar, rng):
    p = planar2.Planar2Params()
    for _ in range(20):
        q, qd = random_state(planar, rng, 3.0)
        np.testing.assert_allclose(planar.mass_matrix(q), planar2.B(q, p), atol=1e-10)
        np.testing.assert_allclose(planar.nonlinear_effects(q, qd),
                                   planar2.C_thesis(q, qd, p) @ qd + planar2.g(q, p), atol=1e-10)
        np.testing.assert_allclose(planar.gravity(q), planar2.g(q, p), atol=1e-10)


def test_pinocchio_identities(yumi, rng):
    for _ in range(10):
        q, qd = random_state(yumi, rng)
        z = np.zeros(yumi.n)
        np.testing.assert_allclose(yumi.nonlinear_effects(q, qd),
                                   pin.rnea(yumi.model, yumi.data, q, qd, z), atol=1e-12)
        np.testing.assert_allclose(yumi.gravity(q), pin.rnea(yumi.model, yumi.data, q, z, z),
                                   atol=1e-12)
        qdd = rng.standard_normal(yumi.n)
        np.testing.assert_allclose(yumi.inverse_dynamics(q, qd, qdd),
                                   yumi.mass_matrix(q) @ qdd + yumi.nonlinear_effects(q, qd),
                                   atol=1e-10)


def test_jacobian_against_finite_differences(yumi, rng):
    eps = 1e-6
    for _ in range(5):
        q, _ = random_state(yumi, rng)
        kin = yumi.kinematics(q)
        for i in range(yumi.n):
            dq = np.zeros(yumi.n)
            dq[i] = eps
            pp, pm = yumi.kinematics(q + dq), yumi.kinematics(q - dq)
            np.testing.assert_allclose(kin.J[:3, i], (pp.p - pm.p) / (2 * eps), atol=1e-8)
            # angular: R' R^T = [omega]x
            W = (pp.R - pm.R) / (2 * eps) @ kin.R.T
            omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
            np.testing.assert_allclose(kin.J[3:, i], omega, atol=1e-8)
            np.testing.assert_allclose(kin.JA[:, i], (pp.theta - pm.theta) / (2 * eps),
                                       atol=1e-7)


def test_jdot_qd_against_finite_differences(yumi, rng):
    """d/dt (J(q(t))) qd along q(t) = q + t qd, by central differences in t."""
    eps = 1e-6
    for _ in range(5):
        q, qd = random_state(yumi, rng)
        kin = yumi.kinematics(q, qd)
        kp, km = yumi.kinematics(q + eps * qd), yumi.kinematics(q - eps * qd)
        np.testing.assert_allclose(kin.Jd_qd, (kp.J - km.J) @ qd / (2 * eps), atol=1e-6)
        np.testing.assert_allclose(kin.JdA_qd, (kp.JA - km.JA) @ qd / (2 * eps), atol=1e-6)


def test_task_selection(yumi, rng):
    q, qd = random_state(yumi, rng)
    kin = yumi.kinematics(q, qd)
    idx = np.array([0, 2, 4])  # x, z, pitch
    np.testing.assert_allclose(kin.x(idx), [kin.p[0], kin.p[2], kin.theta[1]])
    np.testing.assert_allclose(kin.J_task(idx), np.vstack([kin.J[[0, 2]], kin.JA[[1]]]))
    np.testing.assert_allclose(kin.Jd_qd_task(idx), [kin.Jd_qd[0], kin.Jd_qd[2], kin.JdA_qd[1]])


def test_euler_roundtrip_and_rate_matrix(rng):
    """The compiled angles of rot_zyx's rotation, and the rate map (the reference the
    compiled kinematics are compared with in tests/test_native.py) against R' R^T."""
    for _ in range(20):
        th = rng.uniform([-3, -1.4, -3], [3, 1.4, 3])
        np.testing.assert_allclose(euler_zyx(rot_zyx(th)), th, atol=1e-12)
        # omega = E theta_dot: compare with R' R^T by finite differences
        thd = rng.standard_normal(3)
        eps = 1e-6
        W = (rot_zyx(th + eps * thd) - rot_zyx(th - eps * thd)) / (2 * eps) @ rot_zyx(th).T
        np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], euler_rate_matrix(th) @ thd,
                                   atol=1e-8)


def test_euler_reference_is_respected(yumi, rng):
    q, _ = random_state(yumi, rng)
    m = yumi.perturbed()
    m.R_ref = yumi.kinematics(q).R
    np.testing.assert_allclose(m.kinematics(q).theta, 0.0, atol=1e-12)


def test_rnea_derivatives_against_finite_differences(yumi, rng):
    q, qd = random_state(yumi, rng)
    qdd = rng.standard_normal(yumi.n)
    dq, dv, da = yumi.rnea_derivatives(q, qd, qdd)
    eps = 1e-6
    for i in range(yumi.n):
        e = np.zeros(yumi.n)
        e[i] = eps
        fd_q = (yumi.inverse_dynamics(q + e, qd, qdd) - yumi.inverse_dynamics(q - e, qd, qdd))
        fd_v = (yumi.inverse_dynamics(q, qd + e, qdd) - yumi.inverse_dynamics(q, qd - e, qdd))
        np.testing.assert_allclose(dq[:, i], fd_q / (2 * eps), atol=1e-6)
        np.testing.assert_allclose(dv[:, i], fd_v / (2 * eps), atol=1e-6)
    np.testing.assert_allclose(da, yumi.mass_matrix(q), atol=1e-10)


def test_perturbed_is_a_separate_scaled_instance(yumi, rng):
    q, qd = random_state(yumi, rng)
    b = yumi.perturbed(n_scale=0.9, mass_scale=1.2, friction_scale=1.05)
    assert b.model is not yumi.model and b.data is not yumi.data
    np.testing.assert_allclose(b.nonlinear_effects(q, qd),
                               0.9 * 1.2 * yumi.nonlinear_effects(q, qd), rtol=1e-10)
    np.testing.assert_allclose(b.mass_matrix(q), 1.2 * yumi.mass_matrix(q), rtol=1e-10)
    np.testing.assert_allclose(b.friction_torque(q, qd), 1.05 * yumi.friction_torque(q, qd))
    # the original is untouched
    assert yumi.n_scale == 1.0
    assert b.perturbed(friction_scale=None).friction is None


def test_inverse_kinematics_reaches_and_reports_unreachable(yumi):
    q, res = yumi.inverse_kinematics(np.array([0.4, 0.1, 0.5]), np.zeros(7))
    assert res < 1e-5
    np.testing.assert_allclose(yumi.position(q), [0.4, 0.1, 0.5], atol=1e-5)
    _, res_far = yumi.inverse_kinematics(np.array([2.0, 0.0, 0.5]), np.zeros(7))
    assert res_far > 0.5


def test_bad_frame_names_the_known_frames(yumi):
    from opspace.core.errors import ModelError
    from opspace.core.model import RobotModel
    with pytest.raises(ModelError, match="no_such_frame"):
        RobotModel(yumi.model, "no_such_frame")
