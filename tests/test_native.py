"""The compiled dynamics (opspace._native.Dynamics, Pinocchio's C++ templates on a model
rebuilt joint by joint) against Pinocchio's Python bindings on the same model."""

import kinematics_reference
import numpy as np
import pinocchio as pin
import pytest

from opspace.core import native
from opspace.core.rotations import rot_zyx
from opspace.robots import ROBOTS, load_robot


def test_the_extension_is_built():
    # the install builds it (pyproject.toml, CMakeLists.txt); a missing one would silently
    # leave every run on the Python path
    assert native._native.PINOCCHIO_VERSION.count(".") == 2


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_dynamics_match_pinocchio_on_every_shipped_robot(name, rng):
    robot = load_robot(name)
    m, d = robot.model, robot.data
    assert native.supports(m)
    dyn = native.dynamics(m)
    assert dyn.n == robot.n
    for _ in range(20):
        q = rng.uniform(-2.0, 2.0, robot.n)
        v, tau, a = rng.normal(size=(3, robot.n))
        ref = pin.aba(m, d, q, v, tau)
        np.testing.assert_allclose(dyn.aba(q, v, tau), ref, rtol=1e-11,
                                   atol=1e-11 * np.abs(ref).max())
        B = robot.mass_matrix(q)
        np.testing.assert_allclose(dyn.mass_matrix(q), B, rtol=0, atol=1e-12 * np.abs(B).max())
        ref = pin.rnea(m, d, q, v, a)
        np.testing.assert_allclose(dyn.rnea(q, v, a), ref, rtol=0,
                                   atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_beliefs_inverse_dynamics_is_B_a_plus_the_scaled_nonlinear_effects(name, rng):
    """``inverse_dynamics(q, v, a, s)`` (one pass) against ``B(q) a + s N(q, v)`` from
    Pinocchio's CRBA and nonlinear effects (other algorithms), and RobotModel's."""
    robot = load_robot(name)
    m, d = robot.model, robot.data
    dyn = native.dynamics(m)
    for s in (1.0, 0.9, 1.3):
        robot.n_scale = s
        for _ in range(10):
            q = rng.uniform(-2.0, 2.0, robot.n)
            v, a = rng.normal(size=(2, robot.n))
            ref = robot.mass_matrix(q) @ a + s * pin.nonLinearEffects(m, d, q, v)
            tol = 1e-12 * np.abs(ref).max()
            np.testing.assert_allclose(dyn.inverse_dynamics(q, v, a, s), ref, rtol=0, atol=tol)
            np.testing.assert_allclose(robot.inverse_dynamics(q, v, a), ref, rtol=0, atol=tol)


def test_an_unaligned_axis_and_armature_are_rebuilt(rng):
    m = pin.Model()
    parent = 0
    for i, axis in enumerate(([0.0, 0.6, 0.8], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])):
        jm = pin.JointModelRevoluteUnaligned(np.array(axis)) if i != 1 else pin.JointModelPX()
        parent = m.addJoint(parent, jm, pin.SE3.Random(), f"j{i}")
        m.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    m.armature = np.array([0.1, 0.2, 0.05])
    d = m.createData()
    dyn = native.dynamics(m)
    q, v, tau = rng.normal(size=(3, 3))
    np.testing.assert_allclose(dyn.aba(q, v, tau), pin.aba(m, d, q, v, tau), rtol=1e-11,
                               atol=1e-12)


def test_joints_it_does_not_rebuild_are_refused():
    m = pin.Model()
    j = m.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "continuous")
    m.appendBodyToJoint(j, pin.Inertia.Random(), pin.SE3.Identity())
    assert not native.supports(m)
    with pytest.raises(ValueError, match="JointModelRX"):
        native.dynamics(m)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_kinematics_pass_matches_pinocchios_python_pass(name, rng):
    """RobotModel's kinematics (the compiled twin's) against Pinocchio's Python pass and the
    Euler maps written out in tests/kinematics_reference.py, with a reference orientation."""
    robot = load_robot(name)
    robot.R_ref = rot_zyx([0.3, -0.2, 0.5])
    for _ in range(20):
        q = rng.uniform(np.maximum(robot.q_min, -2.0), np.minimum(robot.q_max, 2.0))
        qd = rng.normal(size=robot.n)
        for a, b in zip(robot.frame_pass(q, qd), kinematics_reference.frame_pass(robot, q, qd),
                        strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * max(1.0, np.abs(b).max()))
        kf, kr = robot.kinematics(q, qd), kinematics_reference.kinematics(robot, q, qd)
        for field in ("p", "R", "theta", "J", "Jd_qd", "JA", "JdA_qd", "E"):
            a, b = getattr(kf, field), kr[field]
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-11 * max(1.0, np.abs(b).max()),
                                       err_msg=field)
        np.testing.assert_allclose(robot.pose(q), kinematics_reference.pose(robot, q), rtol=0,
                                   atol=1e-12)
        np.testing.assert_allclose(robot.position(q), kinematics_reference.pose(robot, q)[:3],
                                   rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_models_dynamics_match_pinocchios_python_algorithms(name, rng):
    """RobotModel's dynamics (the compiled twin's) against Pinocchio's Python bindings on the
    same model, with n_scale: B (CRBA), N and g, the inverse and forward dynamics, the RNEA
    derivatives and the dynamics' rate (the derivatives' products)."""
    robot = load_robot(name)
    m, d = robot.model, robot.model.createData()
    for s in (1.0, 0.9):
        robot.n_scale = s
        for _ in range(10):
            q = rng.uniform(-2.0, 2.0, robot.n)
            v, a, tau = rng.normal(size=(3, robot.n))
            B = pin.crba(m, d, q).copy()
            B[np.tril_indices(robot.n, -1)] = B.T[np.tril_indices(robot.n, -1)]
            N = pin.nonLinearEffects(m, d, q, v).copy()
            g = pin.computeGeneralizedGravity(m, d, q).copy()
            for got, want in (
                    (robot.mass_matrix(q), B), (robot.nonlinear_effects(q, v), s * N),
                    (robot.gravity(q), s * g),
                    (robot.inverse_dynamics(q, v, a), B @ a + s * N),
                    (robot.forward_dynamics(q, v, tau), np.linalg.solve(B, tau - s * N))):
                np.testing.assert_allclose(got, want, rtol=0,
                                           atol=1e-10 * max(1.0, np.abs(want).max()))
            dq, dv, da = (np.array(x) for x in pin.computeRNEADerivatives(m, d, q, v, a))
            da[np.tril_indices(robot.n, -1)] = da.T[np.tril_indices(robot.n, -1)]
            for got, want in zip(robot.rnea_derivatives(q, v, a), (dq, dv, da), strict=True):
                np.testing.assert_allclose(got, want, rtol=0,
                                           atol=1e-11 * max(1.0, np.abs(want).max()))
            dq0, dv0, _ = (np.array(x) for x in pin.computeRNEADerivatives(m, d, q, v, 0 * a))
            want = dq @ v + dv @ a - (1.0 - s) * (dq0 @ v + dv0 @ a)
            np.testing.assert_allclose(robot.dynamics_rate(q, v, a), want, rtol=0,
                                       atol=1e-10 * max(1.0, np.abs(want).max()))


def test_a_model_of_joints_the_twin_does_not_rebuild_is_refused():
    from opspace.core.errors import ModelError
    from opspace.core.model import RobotModel
    m = pin.Model()
    j = m.addJoint(0, pin.JointModelHZ(0.1), pin.SE3.Identity(), "helical")  # 1-DOF, not rebuilt
    m.appendBodyToJoint(j, pin.Inertia.Random(), pin.SE3.Identity())
    m.addFrame(pin.Frame("ee", j, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    with pytest.raises(ModelError, match="joints of type JointModelHZ; opspace takes"):
        RobotModel(m, "ee")


def test_a_model_with_its_twin_still_pickles(yumi):
    import pickle

    yumi.kinematics(np.zeros(yumi.n))
    back = pickle.loads(pickle.dumps(yumi))
    np.testing.assert_allclose(back.pose(np.full(yumi.n, 0.1)), yumi.pose(np.full(yumi.n, 0.1)))


def test_model_changed_rebuilds_the_twin_from_the_changed_model():
    robot = load_robot("yumi_left")
    q = np.full(robot.n, 0.3)
    before = robot.pose(q)
    robot.model.jointPlacements[2] = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5]))
    np.testing.assert_array_equal(robot.pose(q), before)  # the twin is a copy ...
    robot.model_changed()
    np.testing.assert_allclose(robot.pose(q), kinematics_reference.pose(robot, q),
                               atol=1e-12)  # ... until told
    assert np.abs(robot.pose(q) - before).max() > 0.01
