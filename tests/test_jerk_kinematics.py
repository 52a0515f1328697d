"""End-effector acceleration and jerk bias (opspace.control.jerk_kinematics.task_jerk).

Two independent references:

- planar2: closed forms by hand. With ``e(phi) = (cos phi, sin phi)``, ``e_perp = (-sin
  phi, cos phi)`` and ``phi`` each link's absolute angle (``q1``, ``q1 + q2``), the tip is
  ``a1 e(phi1) + a2 e(phi2)`` (:func:`opspace.robots.planar2.forward_kinematics`); along a
  trajectory ``d2/dt2 e = e_perp phi'' - e phi'^2`` and ``d3/dt3 e = e_perp (phi''' -
  phi'^3) - 3 e phi' phi''``, so at ``qddd = 0`` the bias is ``sum a (-e_perp phi'^3 - 3 e
  phi' phi'')``. In-plane (x, y) is world (x, z); pitch is ``-(q1 + q2)`` (linear in q: no
  bias) while ``|q1 + q2| < pi/2``, roll and yaw are constant. Tolerance 1e-8 relative (to
  ``1 + max |reference|``): the central difference of :func:`task_jerk` is measured at
  ~2e-10 (its O(h^2) truncation and O(eps/h) rounding balance near 1e-10, see its module
  docstring).
- yumi_left: the pose alone (``RobotModel.pose``, no Jacobians) along ``q(t) = q + qd t +
  qdd t^2/2`` differentiated by 9-point central stencils with step ``TAU = 3e-3 s``: the
  3rd-derivative stencil is 6th-order accurate (truncation ~ TAU^6 |x^(9)| ~ 1e-15 w^9)
  with rounding ~ 7.5 eps / TAU^3 ~ 3e-8; measured error of the reference ~2e-8 (position)
  and ~8e-8 (Euler angles, whose bias reaches ~70 rad/s^3 at |cos pitch| >= 0.5). Tolerance
  1e-7 relative (to ``1 + max |reference|``) on the jerk bias, 1e-8 on the acceleration.
  States with |cos pitch| < 0.5 are skipped (the Euler angles' rates blow up near pitch =
  +-pi/2, where no Euler-angle task is meaningful).
"""

from fractions import Fraction
from math import factorial

import numpy as np
import pytest

from opspace.control.constraints import wrap
from opspace.control.jerk_kinematics import TaskJerk, default_step, task_jerk
from opspace.robots import planar2

TAU = 3e-3
OFFSETS = tuple(range(-4, 5))


def fd_weights(offsets, k: int) -> np.ndarray:
    """Weights ``w`` with ``sum w_j f(o_j tau) = tau^k f^(k)(0) + O(tau^len)`` (exact rational
    solve of the Taylor conditions)."""
    n = len(offsets)
    rows = [[Fraction(o) ** i / factorial(i) for o in offsets] + [Fraction(int(i == k))]
            for i in range(n)]
    for c in range(n):
        p = next(r for r in range(c, n) if rows[r][c] != 0)
        rows[c], rows[p] = rows[p], rows[c]
        rows[c] = [a / rows[c][c] for a in rows[c]]
        for r in range(n):
            if r != c and rows[r][c] != 0:
                f = rows[r][c]
                rows[r] = [a - f * b for a, b in zip(rows[r], rows[c], strict=True)]
    return np.array([float(rows[i][n]) for i in range(n)])


W = [fd_weights(OFFSETS, k) for k in range(4)]


def pose_derivatives(model, traj, tau: float = TAU) -> list[np.ndarray]:
    """``x, x', x'', x'''`` (each (6,)) at t = 0 of ``model.pose(traj(t))`` by 9-point
    stencils; the Euler angles are unwrapped about their value at t = 0."""
    X = np.array([model.pose(traj(o * tau)) for o in OFFSETS])
    mid = len(OFFSETS) // 2
    X[:, 3:] = X[mid, 3:] + wrap(X[:, 3:] - X[mid, 3:])
    return [X[mid]] + [W[k] @ X / tau**k for k in (1, 2, 3)]


def polynomial(q, qd, qdd, v=None):
    """``t -> q + qd t + qdd t^2/2 (+ v t^3/6)``."""
    v = np.zeros_like(q) if v is None else v
    return lambda t: q + qd * t + 0.5 * qdd * t * t + v * t**3 / 6.0


def euler_ok(model, q) -> bool:
    return abs(np.cos(model.pose(q)[4])) >= 0.5


def planar_reference(q, qd, qdd, p=planar2.DEFAULT):
    """(acc, bias) of the tip in the plane (2,) each, by hand (module docstring)."""
    acc, bias = np.zeros(2), np.zeros(2)
    for a, phi, w, al in ((p.a1, q[0], qd[0], qdd[0]),
                          (p.a2, q[0] + q[1], qd[0] + qd[1], qdd[0] + qdd[1])):
        e, e_perp = np.array([np.cos(phi), np.sin(phi)]), np.array([-np.sin(phi), np.cos(phi)])
        acc += a * (e_perp * al - e * w * w)
        bias += a * (-e_perp * w**3 - 3.0 * e * w * al)
    return acc, bias


@pytest.mark.parametrize("scale", [0.1, 1.0, 4.0])
def test_planar2_matches_the_hand_derived_closed_forms(planar, rng, scale):
    for _ in range(20):
        q = rng.uniform(-3, 3, 2)
        q[1] = wrap(rng.uniform(-1.4, 1.4) - q[0])  # |pitch| < 1.4: no Euler-angle flip
        qd, qdd = scale * rng.uniform(-1, 1, 2), scale**2 * rng.uniform(-3, 3, 2)
        # the mapping the reference relies on: in-plane (x, y) = world (x, z)
        pose = planar.pose(q)
        np.testing.assert_allclose(pose[[0, 2]], planar2.forward_kinematics(q), atol=1e-12)
        np.testing.assert_allclose(wrap(pose[4] + q[0] + q[1]), 0.0, atol=1e-12)
        tj = task_jerk(planar, q, qd, qdd)
        acc, bias = planar_reference(q, qd, qdd)
        acc6 = np.array([acc[0], 0.0, acc[1], 0.0, -(qdd[0] + qdd[1]), 0.0])
        bias6 = np.array([bias[0], 0.0, bias[1], 0.0, 0.0, 0.0])
        np.testing.assert_allclose(tj.acc, acc6, rtol=0,
                                   atol=1e-8 * (1 + np.abs(acc6).max()))
        np.testing.assert_allclose(tj.bias, bias6, rtol=0,
                                   atol=1e-8 * (1 + np.abs(bias6).max()))


def test_yumi_matches_finite_differences_of_the_pose(yumi, rng):
    checked = 0
    while checked < 15:
        q = rng.uniform(-1.5, 1.5, 7)
        if not euler_ok(yumi, q):
            continue
        checked += 1
        qd, qdd = rng.uniform(-1, 1, 7), rng.uniform(-3, 3, 7)
        _, _, x2, x3 = pose_derivatives(yumi, polynomial(q, qd, qdd))
        tj = task_jerk(yumi, q, qd, qdd)
        assert isinstance(tj, TaskJerk) and tj.acc.shape == tj.bias.shape == (6,)
        np.testing.assert_allclose(tj.acc, x2, rtol=0, atol=1e-8 * (1 + np.abs(x2).max()))
        np.testing.assert_allclose(tj.bias, x3, rtol=0, atol=1e-7 * (1 + np.abs(x3).max()))
        idx = np.array([0, 2, 3])
        np.testing.assert_array_equal(tj.acc_task(idx), tj.acc[idx])
        np.testing.assert_array_equal(tj.bias_task(idx), tj.bias[idx])


def test_acceleration_is_the_kinematics_and_special_cases(yumi, rng):
    """``acc = J qdd + Jd qd`` (position rows), ``J_A qdd + Jd_A qd`` (Euler rows); at rest
    the bias is zero; with ``qdd = 0`` it is ``Jdd qd`` (compared with the pose's FD)."""
    q, qd, qdd = rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7), rng.uniform(-2, 2, 7)
    kin = yumi.kinematics(q, qd)
    tj = task_jerk(yumi, q, qd, qdd)
    np.testing.assert_allclose(tj.acc[:3], kin.J[:3] @ qdd + kin.Jd_qd[:3], atol=1e-14)
    np.testing.assert_allclose(tj.acc[3:], kin.JA @ qdd + kin.JdA_qd, atol=1e-13)
    zero = task_jerk(yumi, q, np.zeros(7), np.zeros(7))
    np.testing.assert_array_equal(zero.bias, np.zeros(6))
    np.testing.assert_allclose(zero.acc, 0.0, atol=1e-15)
    if euler_ok(yumi, q):
        x3 = pose_derivatives(yumi, polynomial(q, qd, np.zeros(7)))[3]
        np.testing.assert_allclose(task_jerk(yumi, q, qd, np.zeros(7)).bias, x3,
                                   atol=1e-7 * (1 + np.abs(x3).max()))


def test_the_difference_is_second_order_and_the_default_step(planar):
    """Halving a (deliberately large) step divides the error by ~4 (O(h^2) truncation);
    the default step is 1e-5 s over the trajectory's rate, and an invalid one is refused."""
    q, qd, qdd = np.array([0.3, -0.8]), np.array([1.5, -2.0]), np.array([4.0, 3.0])
    _, bias = planar_reference(q, qd, qdd)
    e1 = np.abs(task_jerk(planar, q, qd, qdd, h=2e-3).bias[[0, 2]] - bias).max()
    e2 = np.abs(task_jerk(planar, q, qd, qdd, h=1e-3).bias[[0, 2]] - bias).max()
    assert 3.5 < e1 / e2 < 4.5, (e1, e2)
    assert default_step(qd, qdd) == pytest.approx(1e-5 / 2.0)
    assert default_step(np.zeros(2), np.zeros(2)) == pytest.approx(1e-5)
    assert default_step(np.zeros(2), np.array([0.0, 16.0])) == pytest.approx(1e-5 / 4.0)
    assert task_jerk(planar, q, qd, qdd).h == pytest.approx(1e-5 / 2.0)
    with pytest.raises(ValueError, match="step"):
        task_jerk(planar, q, qd, qdd, h=0.0)


def test_precomputed_kinematics_give_the_same_result(yumi, rng):
    q, qd, qdd = rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7), rng.uniform(-2, 2, 7)
    a = task_jerk(yumi, q, qd, qdd)
    b = task_jerk(yumi, q, qd, qdd, kin=yumi.kinematics(q, qd))
    np.testing.assert_array_equal(a.acc, b.acc)
    np.testing.assert_array_equal(a.bias, b.bias)
