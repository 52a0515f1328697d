"""Joint limits as acceleration bounds: each bound's closed form and its promise."""

import numpy as np

from opspace.control.joint_limits import JointLimits

Ts = 0.001


def _lim():
    return JointLimits([-1.0], [1.0], [2.0], [10.0], Ts)


def test_far_from_limits_the_acceleration_bound_is_active():
    lb, ub = _lim().bounds(np.zeros(1), np.zeros(1))
    np.testing.assert_allclose([lb[0], ub[0]], [-10.0, 10.0])


def test_velocity_bound_over_one_step():
    lb, ub = _lim().bounds(np.zeros(1), np.array([1.995]))
    np.testing.assert_allclose(ub, (2.0 - 1.995) / Ts)


def test_position_bound_solves_the_stopping_relation():
    lim = _lim()
    q, qd = np.array([0.885]), np.array([1.5])  # stopping distance ~ 1 - q
    lb, ub = lim.bounds(q, qd)
    x = ub[0]
    q1, qd1 = q[0] + Ts * qd[0] + 0.5 * Ts**2 * x, qd[0] + Ts * x
    # on the boundary: exactly able to stop at the limit with max deceleration
    assert abs(qd1**2 - 2 * 10.0 * (1.0 - q1)) < 1e-9
    assert x < 10.0


def test_braking_with_the_bounds_never_crosses_the_limit():
    """Always commanding the upper bound (the worst case toward the limit) from 1.9 rad/s,
    the joint stops inside q_max, and velocity/acceleration bounds hold throughout."""
    lim = _lim()
    q, qd = np.array([0.0]), np.array([1.9])
    for _ in range(5000):
        lb, ub = lim.bounds(q, qd)
        assert lb[0] <= ub[0] + 1e-12
        a = ub
        assert abs(a[0]) <= 10.0 + 1e-9
        q = q + Ts * qd + 0.5 * Ts**2 * a
        qd = qd + Ts * a
        assert abs(qd[0]) <= 2.0 + 1e-9
        assert q[0] <= 1.0 + 1e-9
    assert abs(qd[0]) < 1e-2 and q[0] > 0.95


def test_beyond_rescue_brakes_at_maximum():
    lb, ub = _lim().bounds(np.array([0.99]), np.array([1.9]))
    np.testing.assert_allclose([lb[0], ub[0]], [-10.0, -10.0])
