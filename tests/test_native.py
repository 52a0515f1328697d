"""The compiled dynamics (opspace._native.Dynamics, Pinocchio's C++ templates on a model
rebuilt joint by joint) against Pinocchio's Python bindings on the same model."""

import numpy as np
import pinocchio as pin
import pytest

from opspace.core import native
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
    fast, ref = load_robot(name), load_robot(name)
    ref.native_kinematics = False
    assert fast._native_twin() is not None and ref._native_twin() is None
    for _ in range(20):
        q = rng.uniform(np.maximum(ref.q_min, -2.0), np.minimum(ref.q_max, 2.0))
        qd = rng.normal(size=ref.n)
        for a, b in zip(fast.frame_pass(q, qd), ref.frame_pass(q, qd), strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * max(1.0, np.abs(b).max()))
        kf, kr = fast.kinematics(q, qd), ref.kinematics(q, qd)
        for field in ("p", "R", "theta", "J", "Jd_qd", "JA", "JdA_qd", "E"):
            a, b = getattr(kf, field), getattr(kr, field)
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-11 * max(1.0, np.abs(b).max()),
                                       err_msg=field)
        np.testing.assert_allclose(fast.pose(q), ref.pose(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast.position(q), ref.position(q), rtol=0, atol=1e-12)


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
    ref = load_robot("yumi_left")
    ref.native_kinematics = False
    ref.model.jointPlacements[2] = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5]))
    np.testing.assert_allclose(robot.pose(q), ref.pose(q), atol=1e-12)  # ... until told
    assert np.abs(robot.pose(q) - before).max() > 0.01
