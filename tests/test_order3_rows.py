"""Rows of the tasks and constraints at controller order 3 (``v = qddd``, thesis 5.19-5.36).

References are independent of the rows' own kinematics: along the trajectory with jerk
``v``, ``q(t) = q + qd t + qdd t^2/2 + v t^3/6``, the pose (``RobotModel.pose`` alone) is
differentiated by the 9-point stencils of ``test_jerk_kinematics`` (step 3e-3 s; error
~1e-7 relative on the third derivative, see there), and the residual ``A v - b`` must equal
the desired dynamics evaluated on those derivatives, e.g. ``P x''' + Q x'' + R x' + T (x -
x_d) - h`` for the impedance; a ``v`` solving the rows exactly makes that zero. Tolerance:
1e-6 relative to ``1 + max |term|`` (the terms' FD errors, up to ~1e-7 relative, times
impedance coefficients up to ~20, with a margin). Joint-space rows are checked in closed
form (1e-12). Joint limits: the jerk bounds keep the acceleration within its order-2
bounds one step ahead; always commanding the upper bound, the overshoot of the velocity
and position limits is within the estimates of :mod:`opspace.control.joint_limits`.
"""

import numpy as np
import pytest
from test_jerk_kinematics import euler_ok, polynomial, pose_derivatives

from opspace.control.constraints import JointLimitBounds, LockedJoints, OrientationHold, wrap
from opspace.control.jerk_kinematics import task_jerk
from opspace.control.joint_limits import JointLimits
from opspace.control.stack import TaskStack
from opspace.control.tasks import ImpedanceTask, JointVelocityTask, StepState
from opspace.control.tasks.impedance import ImpedanceTask3

TOL = 1e-6
L3 = (3.5, 2.5, 1.1)  # thesis 5.4.3
C2, C1, C0 = 7.1, 3.5 * 2.5 + 2.5 * 1.1 + 3.5 * 1.1, 3.5 * 2.5 * 1.1


def state3(model, q, qd, qdd, idx, x_d=None, h=None, Ts=1e-3) -> StepState:
    """The order-3 StepState a controller builds (kinematics + task_jerk)."""
    kin = model.kinematics(q, qd)
    tj = task_jerk(model, q, qd, qdd)
    x, J, Jd = kin.x(idx), kin.J_task(idx), kin.Jd_qd_task(idx)
    x_d = x if x_d is None else x_d
    dx = x - x_d
    dx[idx >= 3] = wrap(dx[idx >= 3])
    return StepState(0.0, q, qd, Ts, order=3, kin=kin, x=x, xd=J @ qd, J=J, Jd_qd=Jd,
                     h=np.zeros(len(idx)) if h is None else h, dx=dx, qdd=qdd,
                     xdd=tj.acc_task(idx), jerk_bias=tj.bias_task(idx), jerk=tj)


def random_states(model, rng, count, euler=True):
    out = []
    while len(out) < count:
        q = rng.uniform(-1.5, 1.5, 7)
        if euler and not euler_ok(model, q):
            continue
        out.append((q, rng.uniform(-0.8, 0.8, 7), rng.uniform(-2, 2, 7)))
    return out


def _close(lhs, rhs, terms):
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=TOL * (1 + max(np.abs(t).max()
                                                                      for t in terms)))


@pytest.mark.parametrize("idx", [np.array([0, 1, 2]), np.array([0, 1, 2, 3, 4, 5])])
def test_impedance3_rows_are_the_third_order_task_dynamics(yumi, rng, idx):
    """A v - b = P x''' + Q x'' + R x' + T (x - x_d) - h along the trajectory with jerk v
    (5.20, 5.25-5.26 with the erratum 2 Jd); the exact solution of the rows zeroes it."""
    m = len(idx)
    P, Q = rng.uniform(0.5, 2.0, m), rng.uniform(2, 6, m)
    R, T = rng.uniform(3, 8, m), rng.uniform(1, 20, m)
    task = ImpedanceTask3(P, Q, R, T)
    for q, qd, qdd in random_states(yumi, rng, 5, euler=m == 6):
        x_d = yumi.pose(q)[idx] + rng.uniform(-0.1, 0.1, m)
        h = rng.uniform(-3, 3, m)
        A, b = task.rows(state3(yumi, q, qd, qdd, idx, x_d, h))
        for v in (rng.uniform(-5, 5, 7), np.linalg.lstsq(A, b, rcond=None)[0]):
            x0, x1, x2, x3 = (d[idx] for d in pose_derivatives(yumi, polynomial(q, qd, qdd, v)))
            dx = x0 - x_d
            dx[idx >= 3] = wrap(dx[idx >= 3])
            terms = (P * x3, Q * x2, R * x1, T * dx, h)
            _close(A @ v - b, P * x3 + Q * x2 + R * x1 + T * dx - h, terms)
        _close(P * x3 + Q * x2 + R * x1 + T * dx - h, 0.0, terms)  # the exact solution


def test_orientation_hold3_rows_are_the_groenwall_form(yumi, rng):
    """A v - b = Theta''' + c2 Theta'' + c1 Theta' + c0 (Theta - Theta_0) on the held angles
    (5.33-5.35), c = the symmetric functions of 3.5, 2.5, 1.1; the rows' exact solution
    zeroes it."""
    for angles in ([0, 2], [0, 1, 2]):
        hold = OrientationHold(angles, *L3[:2], l3=L3[2])
        assert hold.coefficients() == pytest.approx((C2, C1, C0))
        k = np.asarray(angles) + 3
        for q, qd, qdd in random_states(yumi, rng, 4):
            q0 = q + rng.uniform(-0.1, 0.1, 7)
            hold.reset(q0, yumi.kinematics(q0))
            A, b = hold.rows(state3(yumi, q, qd, qdd, np.array([0, 1, 2])))
            for v in (rng.uniform(-5, 5, 7), np.linalg.lstsq(A, b, rcond=None)[0]):
                th, th1, th2, th3 = (d[k] for d in
                                     pose_derivatives(yumi, polynomial(q, qd, qdd, v)))
                err = wrap(th - hold.theta0[k - 3])
                terms = (th3, C2 * th2, C1 * th1, C0 * err)
                _close(A @ v - b, th3 + C2 * th2 + C1 * th1 + C0 * err, terms)
            _close(th3 + C2 * th2 + C1 * th1 + C0 * err, 0.0, terms)


def test_order2_rows_are_unchanged_by_l3(yumi, rng):
    """The same objects at order 2 give the order-2 rows (poles l1, l2) whatever l3."""
    q, qd = rng.uniform(-1, 1, 7), rng.uniform(-0.5, 0.5, 7)
    kin = yumi.kinematics(q, qd)
    s2 = StepState(0.0, q, qd, 1e-3, kin=kin)
    for a, b in ((OrientationHold([0, 2], 3.0, 2.0), OrientationHold([0, 2], 3.0, 2.0, l3=1.1)),
                 (LockedJoints([1, 4], 7), LockedJoints([1, 4], 7, l3=1.1))):
        a.reset(q * 0.9, yumi.kinematics(q * 0.9))
        b.reset(q * 0.9, yumi.kinematics(q * 0.9))
        for x, y in zip(a.rows(s2), b.rows(s2), strict=True):
            np.testing.assert_array_equal(x, y)


def test_locked_joints3_closed_form(rng):
    q, qd, qdd, v = (rng.uniform(-1, 1, 7) for _ in range(4))
    lock = LockedJoints([4, 1], 7, *L3[:2], l3=L3[2])
    q0 = rng.uniform(-1, 1, 7)
    lock.reset(q0, None)
    A, b = lock.rows(StepState(0.0, q, qd, 1e-3, order=3, qdd=qdd))
    k = [1, 4]
    np.testing.assert_allclose(A @ v - b, v[k] + C2 * qdd[k] + C1 * qd[k] + C0 * (q[k] - q0[k]),
                               atol=1e-12)


def test_joint_velocity3_is_the_velocity_after_one_step(rng):
    """A v - b = qd(k+1) of (5.29) for any v; the unconstrained minimiser makes it zero;
    row_scale per order."""
    Ts = 2e-3
    q, qd, qdd, v = (rng.uniform(-1, 1, 7) for _ in range(4))
    task = JointVelocityTask(7, Ts)
    A, b = task.rows(StepState(0.0, q, qd, Ts, order=3, qdd=qdd))
    qd_next = qd + Ts * qdd + 0.5 * Ts**2 * v  # (5.29b)
    np.testing.assert_allclose(A @ v - b, qd_next, atol=1e-15)
    v_min = np.linalg.lstsq(A, b, rcond=None)[0]
    np.testing.assert_allclose(qd + Ts * qdd + 0.5 * Ts**2 * v_min, 0.0, atol=1e-12)
    assert task.row_scale(2) == Ts and task.row_scale(3) == 0.5 * Ts**2
    with pytest.raises(NotImplementedError, match="order 4"):
        task.row_scale(4)
    A2, b2 = task.rows(StepState(0.0, q, qd, Ts))  # order 2 as before
    np.testing.assert_array_equal(A2, Ts * np.eye(7))
    np.testing.assert_array_equal(b2, -qd)


def test_the_stack_solves_an_order3_problem(yumi, rng):
    """Impedance3 + orientation hold (6 rows, exact) + joint velocity in their null space +
    jerk bounds: both solves give the null-space reference."""
    Ts = 1e-3
    idx = np.array([0, 1, 2])
    # small qd, qdd: the velocity task asks for ~2 (qd + Ts qdd) / Ts^2 of jerk (~200 rad/s^3
    # here), which must stay inside the jerk bounds for the reference to be unbounded
    q = np.array([0.1, -0.6, 0.2, 0.5, 0.3, 0.4, -0.2])
    qd, qdd = 1e-4 * np.ones(7), 1e-2 * np.ones(7)
    q0 = q + 0.02
    imp = ImpedanceTask3(np.ones(3), 4 * np.ones(3), 5 * np.ones(3), 2 * np.ones(3))
    vel = JointVelocityTask(7, Ts)
    hold = OrientationHold([0, 1, 2], *L3[:2], l3=L3[2])
    hold.reset(q0, yumi.kinematics(q0))
    lim = JointLimitBounds(JointLimits(yumi.q_min, yumi.q_max, yumi.qd_max, 20.0, Ts))
    s = state3(yumi, q, qd, qdd, idx, x_d=yumi.pose(q)[idx] + 0.1, Ts=Ts)
    (A1, b1), (A2, b2), (Ac, bc) = imp.rows(s), vel.rows(s), hold.rows(s)
    E, e = np.vstack([A1, Ac]), np.concatenate([b1, bc])
    v1 = np.linalg.lstsq(E, e, rcond=None)[0]
    Z = np.linalg.svd(E)[2][6:].T
    ref = v1 + Z @ np.linalg.lstsq(A2 @ Z, b2 - A2 @ v1, rcond=None)[0]
    lb, ub = lim.bounds(s)
    assert np.all(lb < ref) and np.all(ref < ub)  # the bounds do not bind here
    for lex in (True, False):
        st = TaskStack(7, [imp, vel], [hold], [lim], lexicographic=lex)
        v = st.solve(s)
        np.testing.assert_allclose(v, ref, rtol=1e-6, atol=1e-6 * np.abs(ref).max())
        assert st.events == []


# -- joint limits at jerk level ------------------------------------------------------------
def _lim(qddd_max=None, Ts=1e-3):
    return JointLimits([-1.0], [1.0], [2.0], [10.0], Ts, qddd_max=qddd_max)


def test_jerk_bounds_far_from_limits_and_the_default():
    lim = _lim()
    assert lim.qddd_max[0] == pytest.approx(10.0 / 0.02)  # qdd_max reached in 20 ms
    lb, ub = lim.jerk_bounds(np.zeros(1), np.zeros(1), np.zeros(1))
    np.testing.assert_allclose([lb[0], ub[0]], [-500.0, 500.0])
    lb, ub = lim.jerk_bounds(np.zeros(1), np.zeros(1), np.array([9.9]))
    np.testing.assert_allclose([lb[0], ub[0]], [-500.0, (10.0 - 9.9) / 1e-3])
    lb, ub = JointLimitBounds(lim).bounds(StepState(0.0, np.zeros(1), np.zeros(1), 1e-3,
                                                    order=3, qdd=np.array([9.9])))
    np.testing.assert_allclose([lb[0], ub[0]], [-500.0, 100.0])


def test_one_step_of_the_jerk_bounds_keeps_the_acceleration_bounds(rng):
    """From states with qdd inside the order-2 bounds, one step of ub3 (or lb3) lands
    qdd(k+1) = qdd + Ts v inside the order-2 bounds at (q, qd), and |v| <= qddd_max."""
    Ts = 1e-3
    lim = JointLimits(-np.ones(7), np.ones(7), 2 * np.ones(7), 10.0, Ts, qddd_max=2000.0)
    for _ in range(200):
        q, qd = rng.uniform(-1, 1, 7), rng.uniform(-2, 2, 7)
        lb2, ub2 = lim.acceleration_targets(q, qd)
        qdd = lb2 + rng.uniform(0, 1, 7) * (ub2 - lb2)
        lb3, ub3 = lim.jerk_bounds(q, qd, qdd)
        assert np.all(lb3 <= ub3 + 1e-9) and np.all(np.abs([lb3, ub3]) <= 2000.0 + 1e-9)
        for v in (lb3, ub3):
            assert np.all(qdd + Ts * v <= ub2 + 1e-9) and np.all(qdd + Ts * v >= lb2 - 1e-9)
        lo2, hi2 = lim.bounds(q, qd)
        ok = lo2 < hi2  # where the order-2 bounds are not empty, the targets are them
        np.testing.assert_array_equal(lb2[ok], lo2[ok])
        np.testing.assert_array_equal(ub2[ok], hi2[ok])


def test_jerk_bounds_that_cannot_mend_brake_at_maximum_jerk():
    lim = _lim()
    for qdd, expect in ((np.array([20.0]), -500.0), (np.array([-20.0]), 500.0)):
        lb, ub = lim.jerk_bounds(np.zeros(1), np.zeros(1), qdd)
        np.testing.assert_allclose([lb[0], ub[0]], [expect, expect])
    # velocity beyond its limit far from the position limits: brake the velocity
    lb2, ub2 = lim.acceleration_targets(np.zeros(1), np.array([2.05]))
    np.testing.assert_allclose([lb2[0], ub2[0]], [-10.0, -10.0])
    lb, ub = lim.jerk_bounds(np.zeros(1), np.array([2.05]), np.array([10.0]))
    np.testing.assert_allclose([lb[0], ub[0]], [-500.0, -500.0])


@pytest.mark.parametrize("qddd_max", [None, 5000.0])
def test_driving_at_the_upper_jerk_bound_overshoots_within_the_estimates(qddd_max):
    """Always commanding ub3 (the worst case toward the upper limits) from 1.9 rad/s: the
    acceleration stays within qdd_max, the velocity within qd_max + qdd_max^2/(2 qddd_max)
    (+ one step), the position within q_max + qd_max qdd_max / qddd_max."""
    lim, Ts = _lim(qddd_max), 1e-3
    J, A = float(lim.qddd_max[0]), 10.0
    q, qd, qdd = np.array([0.0]), np.array([1.9]), np.array([0.0])
    q_hi = qd_hi = qdd_hi = 0.0
    for _ in range(5000):
        v = lim.jerk_bounds(q, qd, qdd)[1]
        q = q + Ts * qd + 0.5 * Ts**2 * qdd + Ts**3 / 6 * v
        qd = qd + Ts * qdd + 0.5 * Ts**2 * v
        qdd = qdd + Ts * v
        q_hi, qd_hi, qdd_hi = max(q_hi, q[0]), max(qd_hi, abs(qd[0])), max(qdd_hi, abs(qdd[0]))
    assert qdd_hi <= A + 1e-9
    assert qd_hi <= 2.0 + A * A / (2 * J) + Ts * A
    assert q_hi <= 1.0 + 2.0 * A / J


# -- orders --------------------------------------------------------------------------------
def test_objects_refuse_the_orders_they_do_not_have(yumi, rng):
    q, qd = rng.uniform(-1, 1, 7), rng.uniform(-0.5, 0.5, 7)
    s2 = StepState(0.0, q, qd, 1e-3)
    s3 = StepState(0.0, q, qd, 1e-3, order=3)
    s4 = StepState(0.0, q, qd, 1e-3, order=4)
    assert (s2.qdd, s2.xdd, s2.jerk_bias, s2.jerk) == (None, None, None, None)
    only2 = [ImpedanceTask(np.ones(3), np.ones(3), np.ones(3)), OrientationHold([0]),
             LockedJoints([0], 7)]
    only3 = [ImpedanceTask3(*(np.ones(3),) * 4)]
    both = [JointVelocityTask(7, 1e-3), OrientationHold([0], l3=1.1),
            LockedJoints([0], 7, l3=1.1)]
    for obj in only2:
        assert 3 not in obj.orders
        with pytest.raises(NotImplementedError, match="order 3"):
            obj.rows(s3)
    for obj in only3:
        assert obj.orders == (3,)
        with pytest.raises(NotImplementedError, match="order 2"):
            obj.rows(s2)
    for obj in (*only2, *only3, *both):
        with pytest.raises(NotImplementedError, match="order 4"):
            obj.rows(s4)
    lim = JointLimitBounds(JointLimits(-np.ones(7), np.ones(7), np.ones(7), 10.0, 1e-3))
    assert lim.orders == (2, 3)
    with pytest.raises(NotImplementedError, match="order 4"):
        lim.bounds(s4)
    # order 3 without the order-3 fields is refused by name
    for obj in both[:1] + both[2:]:
        with pytest.raises(ValueError, match="StepState.qdd"):
            obj.rows(s3)
    with pytest.raises(ValueError, match="StepState.kin, StepState.qdd, StepState.jerk"):
        both[1].rows(s3)
    with pytest.raises(ValueError, match="StepState.xdd, StepState.jerk_bias"):
        only3[0].rows(s3)
    with pytest.raises(ValueError, match="StepState.qdd"):
        lim.bounds(s3)
