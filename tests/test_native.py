"""The compiled dynamics (opspace._native.Dynamics, Pinocchio's C++ templates on a model
rebuilt joint by joint) against Pinocchio's Python bindings on the same model."""

import numpy as np
import pinocchio as pin
import pytest

from opspace import native
from opspace.robots import ROBOTS, load_robot


def test_the_extension_is_built():
    # the install builds it (pyproject.toml, CMakeLists.txt); a missing one would silently
    # leave every run on the Python path
    assert native.AVAILABLE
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
