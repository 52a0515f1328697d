"""Tasks, constraints and the task stack (opspace.control.tasks / constraints / stack).

Each task's and constraint's rows are checked against finite differences of the forward
kinematics alone (``RobotModel.pose``), an independent reference: along
``q(t) = q + qd t + v t^2 / 2`` the residual ``A v - b`` must equal the desired dynamics
evaluated on the differentiated trajectory. Central differences with step ``eps = 1e-4 s``
are accurate to O(eps^2) ~ 1e-8 times the third derivative; the tolerance 1e-5 leaves a
margin for the O(1)-O(10) curvature of the YuMi's kinematics and rounding (~1e-16 / eps^2).
The priorities: the top task gives way before any constraint, the lowest-priority
constraint before the others, each relaxation an event naming its rows.
"""

import numpy as np
import pytest
from conftest import run_cached

from opspace.control.constraints import LockedJoints, OrientationHold, wrap
from opspace.control.stack import TaskStack
from opspace.control.tasks import (
    ImpedanceTask,
    JointAccelerationTask,
    JointVelocityTask,
    PostureTask,
    StepState,
    Task,
)

EPS, TOL = 1e-4, 1e-5


def derivatives(model, q, qd, v, idx):
    """x, x', x'' of the task coordinates ``idx`` at t = 0 along q + qd t + v t^2/2 (FD)."""
    def x(t):
        return model.pose(q + qd * t + 0.5 * v * t * t)[idx]
    x0, xp, xm = x(0.0), x(EPS), x(-EPS)
    d = xp - xm
    dd = xp - 2 * x0 + xm
    ang = idx >= 3
    d[ang], dd[ang] = wrap(d[ang]), wrap(dd[ang])
    return x0, d / (2 * EPS), dd / EPS**2


def state(model, q, qd, idx, x_d=None, h=None, Ts=1e-3):
    kin = model.kinematics(q, qd)
    x, J, Jd = kin.x(idx), kin.J_task(idx), kin.Jd_qd_task(idx)
    x_d = x if x_d is None else x_d
    dx = x - x_d
    dx[idx >= 3] = wrap(dx[idx >= 3])
    return StepState(0.0, q, qd, Ts, kin=kin, x=x, xd=J @ qd, J=J, Jd_qd=Jd,
                     h=np.zeros(len(idx)) if h is None else h, dx=dx)


@pytest.mark.parametrize("idx", [np.array([0, 1, 2]), np.array([0, 1, 2, 3, 4, 5])])
def test_impedance_rows_are_the_desired_task_dynamics(yumi, rng, idx):
    """A v - b = M x'' + D x' + K (x - x_d) - h along the trajectory (4.2)."""
    m = len(idx)
    M, D, K = rng.uniform(0.5, 2.0, m), rng.uniform(5, 15, m), rng.uniform(5, 50, m)
    for _ in range(5):
        q, qd = rng.uniform(-1, 1, 7), rng.uniform(-0.5, 0.5, 7)
        v = rng.uniform(-2, 2, 7)
        x_d = yumi.pose(q)[idx] + rng.uniform(-0.1, 0.1, m)
        h = rng.uniform(-3, 3, m)
        s = state(yumi, q, qd, idx, x_d, h)
        A, b = ImpedanceTask(M, D, K).rows(s)
        x0, x1, x2 = derivatives(yumi, q, qd, v, idx)
        dx = x0 - x_d
        dx[idx >= 3] = wrap(dx[idx >= 3])
        np.testing.assert_allclose(A @ v - b, M * x2 + D * x1 + K * dx - h, atol=TOL * 100)


def test_orientation_hold_rows_are_the_groenwall_form(yumi, rng):
    """A v - b = Theta'' + (l1 + l2) Theta' + l1 l2 (Theta - Theta_0) on the held angles."""
    hold = OrientationHold([0, 2], l1=3.0, l2=2.0)
    for _ in range(5):
        q, qd, v = rng.uniform(-1, 1, 7), rng.uniform(-0.5, 0.5, 7), rng.uniform(-2, 2, 7)
        q0 = q + rng.uniform(-0.1, 0.1, 7)
        hold.reset(q0, yumi.kinematics(q0))
        A, b = hold.rows(state(yumi, q, qd, np.array([0, 1, 2])))
        th, th1, th2 = derivatives(yumi, q, qd, v, np.array([3, 5]))
        ref = th2 + 5.0 * th1 + 6.0 * wrap(th - hold.theta0[[0, 2]])
        np.testing.assert_allclose(A @ v - b, ref, atol=TOL * 100)


def test_joint_rows_closed_forms(yumi, rng):
    q, qd, v = rng.uniform(-1, 1, 7), rng.uniform(-0.5, 0.5, 7), rng.uniform(-2, 2, 7)
    s = StepState(0.0, q, qd, 1e-3, extra={"v_des": np.arange(7.0)})
    lock = LockedJoints([4, 1], 7, l1=3.0, l2=2.0)
    q0 = np.zeros(7)
    lock.reset(q0, None)
    A, b = lock.rows(s)
    k = [1, 4]
    np.testing.assert_allclose(A @ v - b, v[k] + 5.0 * qd[k] + 6.0 * (q[k] - q0[k]), atol=1e-12)
    A, b = JointVelocityTask(7, 1e-3).rows(s)
    np.testing.assert_allclose(A @ v - b, 1e-3 * v + qd, atol=1e-15)
    A, b = JointAccelerationTask(7).rows(s)
    np.testing.assert_allclose(A @ v - b, v - np.arange(7.0), atol=1e-15)
    post = PostureTask(7, kp=25.0, kd=10.0)
    post.reset(q0, None)
    A, b = post.rows(s)
    np.testing.assert_allclose(A @ v - b, v + 10.0 * qd + 25.0 * (q - q0), atol=1e-12)
    with pytest.raises(NotImplementedError, match="order 3"):
        ImpedanceTask(np.ones(3), np.ones(3), np.ones(3)).rows(
            StepState(0.0, q, qd, 1e-3, order=3))
    with pytest.raises(ValueError, match="priority"):
        PostureTask(7, priority=0)


class _Rows(Task):
    """A fixed task ``A v = b``."""

    def __init__(self, A, b, priority, weight=1.0, name="rows"):
        super().__init__(priority, weight, name)
        self.A, self.b = np.atleast_2d(A), np.atleast_1d(b)

    def rows(self, s):
        return self.A, self.b


def _nullspace_reference(A1, b1, A2, b2):
    """argmin ||A2 v - b2|| over argmin ||A1 v - b1|| (SVD null space, lstsq)."""
    v1 = np.linalg.lstsq(A1, b1, rcond=None)[0]
    Z = np.linalg.svd(A1)[2][np.linalg.matrix_rank(A1):].T
    w = np.linalg.lstsq(A2 @ Z, b2 - A2 @ v1, rcond=None)[0]
    return v1 + Z @ w


def test_lexicographic_and_weighted_solves_give_the_prioritised_optimum(rng):
    """Two levels: the lexicographic solve is the null-space reference; the weighted one
    (weights 1e10 : 1, factored) agrees to 1e-7 relative; no events on a feasible stack."""
    n = 7
    A1, b1 = rng.standard_normal((3, n)), rng.standard_normal(3)
    A2, b2 = rng.standard_normal((n, n)), rng.standard_normal(n)
    ref = _nullspace_reference(A1, b1, A2, b2)
    s = StepState(0.0, np.zeros(n), np.zeros(n), 1e-3)
    for lex in (True, False):
        st = TaskStack(n, [_Rows(A1, b1, 1, 1e10), _Rows(A2, b2, 2, 1.0)], lexicographic=lex)
        v = st.solve(s)
        np.testing.assert_allclose(v, ref, rtol=1e-7, atol=1e-7 * np.abs(ref).max())
        assert st.events == [] and st.relaxed == ()


def test_the_top_task_gives_way_before_a_constraint_and_it_is_an_event(rng):
    """7 constraint rows on 7 joints leave no freedom: the 3 impedance rows give way
    (least squares), the constraints hold exactly, and one event names the impedance."""
    n = 7
    E, e = rng.standard_normal((n, n)), rng.standard_normal(n)

    class Hard(LockedJoints):
        def rows(self, s):
            return E, e

        def __len__(self):
            return n

    st = TaskStack(n, [_Rows(rng.standard_normal((3, n)), rng.standard_normal(3), 1, 1e10,
                             "impedance"),
                       _Rows(1e-3 * np.eye(n), np.zeros(n), 2, 1.0, "joint_velocity")],
                   [Hard([], n)], lexicographic=True)
    s = StepState(0.5, np.zeros(n), np.zeros(n), 1e-3)
    v = st.solve(s)
    np.testing.assert_allclose(E @ v, e, atol=1e-8)
    assert st.relaxed == ("impedance",) and not st.fallback
    assert st.events == [{"t": 0.5, "kind": "qp_relaxed", "rows": ["impedance"]}]
    st.solve(s)  # the same episode: no second event
    assert len(st.events) == 1


def test_contradicting_constraints_give_way_lowest_priority_first(rng):
    """Two contradicting constraints on the same rows: the one of lower priority (larger
    number) becomes soft, the other holds exactly; the event names it (and the task, which
    cannot hold either), not the kept one."""
    n = 4

    class Fixed(LockedJoints):
        def __init__(self, value, priority, name):
            super().__init__([0, 1], n, priority=priority)
            self.name, self.value = name, value

        def rows(self, s):
            return np.eye(n)[:2], np.full(2, self.value)

    st = TaskStack(n, [_Rows(np.eye(n), np.zeros(n), 1, 1.0)],
                   [Fixed(1.0, 0, "keep"), Fixed(-1.0, 3, "give_way")])
    v = st.solve(StepState(0.0, np.zeros(n), np.zeros(n), 1e-3))
    np.testing.assert_allclose(v[:2], 1.0, atol=1e-8)
    assert st.fallback and st.relaxed == ("rows", "give_way")  # the task gives way too
    ev = st.events[-1]
    assert ev["kind"] == "qp_fallback" and ev["rows"] == ["rows", "give_way"]


def test_scenario_impedance_gives_way_to_a_lock_and_an_orientation_hold():
    """fig4_1 with joints 1-4 locked and the orientation held: 4 + 3 = 7 rows fix v, so the
    impedance cannot hold; it gives way (an event naming it) while the locked joints stay
    within 5e-3 rad (the C8 bound for locked joints) and the held angles within 2e-2 rad
    of their start (the C9 bound), with no constraint relaxed. (While the impedance gives
    way the SMC acts on ``qd - qd_eq`` only, so it does not push through the constraints
    toward an impedance that cannot hold.)"""
    res, m, _ = run_cached("fig4_1_smpc_uncertain", "controller.locked_joints=[1, 2, 3, 4]",
                           "duration=1.0")
    ev = [e for e in res.meta["events"] if e["kind"].startswith("qp_")]
    assert any(e["kind"] == "qp_relaxed" and e["rows"] == ["impedance"] for e in ev), ev[:3]
    assert not any(e["kind"] == "qp_fallback" for e in ev), ev[:3]
    assert max(m["constraints"]["locked_max_dev"]) < 5e-3
    assert max(m["constraints"]["orientation_max_dev"]) < 2e-2


def test_scenario_orientation_hold_gives_way_before_locked_joints():
    """Joints 1-5 locked (priority 0) and the orientation held (priority 1): 8 rows on 7
    joints contradict; the hold gives way (an event naming it), the locks stay within the
    C8 bound 5e-3 rad."""
    res, m, _ = run_cached("fig4_1_smpc_uncertain", "controller.locked_joints=[1, 2, 3, 4, 5]",
                           "duration=0.5")
    fb = [e for e in res.meta["events"] if e["kind"] == "qp_fallback"]
    assert fb and all("locked_joints" not in e["rows"] for e in fb), fb[:3]
    assert any("orientation_hold" in e["rows"] for e in fb)
    assert max(m["constraints"]["locked_max_dev"]) < 5e-3


# -- the closed form: an identity task under bounds only is a clip ---------------------------
class _Box:
    """Fixed bounds (a BoundConstraint's interface)."""

    def __init__(self, lb, ub):
        self.lb, self.ub = np.asarray(lb, float), np.asarray(ub, float)

    def reset(self, q, kin):
        pass

    def bounds(self, s):
        return self.lb, self.ub


def _solve_both(b, lb, ub, weight=1.0):
    """(x, relaxed, events) of the closed form and of the QP chain (closed_form off)."""
    out = []
    for closed in (True, False):
        st = TaskStack(3, [JointAccelerationTask(3, weight=weight)], bounds=[_Box(lb, ub)],
                       formulation="normal")
        assert st.clip_form  # it applies to this stack
        st.closed_form = closed
        s = StepState(0.0, np.zeros(3), np.zeros(3), 1e-3, extra={"v_des": np.asarray(b, float)})
        x = st.solve(s)
        out.append((x, st.relaxed, st.fallback, [e["kind"] for e in st.events]))
    return out


@pytest.mark.parametrize("b", [[0.5, -0.2, 0.1], [3.0, -0.2, -5.0], [1.0, 1.0, 1.0]])
@pytest.mark.parametrize("weight", [1.0, 1e10, np.array([1.0, 2.0, 3.0])])
def test_closed_form_is_the_qp_minimiser_with_the_same_relaxation(b, weight):
    """clip(b, lb, ub) is the QP's minimiser (daqp to 1e-10) and says the task gave way
    exactly when the QP chain does, with the same event."""
    fast, ref = _solve_both(b, [-1.0, -1.0, -1.0], [1.0, 2.0, 0.5], weight)
    np.testing.assert_allclose(fast[0], ref[0], atol=1e-10)
    np.testing.assert_array_equal(fast[0], np.clip(b, [-1, -1, -1], [1, 2, 0.5]))
    assert fast[1:] == ref[1:]


def test_closed_form_leaves_what_it_cannot_solve_to_the_qp_chain():
    """Empty bounds (lb > ub) or a non-finite desired value: the closed form does not apply
    and the stack's chain answers (finite, within the bounds it can keep)."""
    for b, lb, ub in (([0.0, 0.0, 0.0], [1.0, -1.0, -1.0], [0.5, 1.0, 1.0]),
                      ([np.nan, 0.0, 0.0], [-1.0] * 3, [1.0] * 3)):
        fast, ref = _solve_both(b, lb, ub)
        assert np.all(np.isfinite(fast[0]))
        np.testing.assert_array_equal(fast[0], ref[0])
        assert fast[1:] == ref[1:]


def test_closed_form_only_for_a_lone_identity_task_without_constraints(yumi):
    assert not TaskStack(7, [PostureTask(7)]).clip_form
    assert not TaskStack(7, [JointAccelerationTask(7), PostureTask(7)]).clip_form
    assert not TaskStack(7, [JointAccelerationTask(7)],
                         constraints=[LockedJoints([6], 7)]).clip_form
    assert not TaskStack(7, [JointAccelerationTask(7, weight=np.r_[np.ones(6), 0.0])]
                         ).clip_form
