"""The task stack's compiled closed forms (``opspace._native.step_one``,
``joint_limit_bounds``) against their readable references (tests/stack_reference.py's
step 1, ``tests/joint_limits_reference.py``). Scenario states are covered by
``tests/test_step_reference.py`` (the compiled step 1 against SciPy's SVD solution) and
``tests/test_native_step.py`` (the whole step)."""

import joint_limits_reference as limits_ref
import numpy as np
import pytest
from conftest import joint_limit_states
from stack_reference import StepOneReference

from opspace.control.joint_limits import JointLimits
from opspace.control.stack import TaskStack
from opspace.control.tasks import ImpedanceTask, JointVelocityTask

N = 7


def _stack():
    tasks = [ImpedanceTask(np.ones(3), np.ones(3), np.ones(3), priority=1, weight=1e10),
             JointVelocityTask(N, 1e-3, priority=2, weight=1.0)]
    return TaskStack(N, tasks, lexicographic=True)


class _Rows:
    """A stand-in task for the lower level: its rows and weight."""

    def __init__(self, weight):
        self.weight = weight


def _both(st, lower, eq, lb, ub):
    st.active = ()
    ref = StepOneReference(st).step_one(lower, eq, lb, ub)
    ref_active = st.active
    st.active = ("stale",)
    fast = st._step_one(lower, eq, lb, ub)
    return ref, ref_active, fast, st.active


def _problem(rng, k, bounded, cost_kind):
    E = rng.normal(size=(k, N))
    e = rng.normal(size=k) * rng.choice([0.1, 1.0, 10.0])
    eq = [(None, E[:3], e[:3]), (None, E[3:], e[3:])] if k > 3 else [(None, E, e)]
    if cost_kind == "none":
        lower = []
    elif cost_kind == "velocity":  # the joint-velocity task: Ts I, -qd
        lower = [(_Rows(1.0), 1e-3 * np.eye(N), -rng.normal(size=N))]
    else:  # two general tasks, per-row and scalar weights
        lower = [(_Rows(rng.uniform(0.5, 2.0, 4)), rng.normal(size=(4, N)), rng.normal(size=4)),
                 (_Rows(3.0), rng.normal(size=(N, N)), rng.normal(size=N))]
    if not bounded:
        return lower, eq, None, None
    width = rng.choice([0.05, 0.5, 5.0])
    lb = -width * rng.uniform(0.2, 1.0, N)
    return lower, eq, lb, lb + width * rng.uniform(0.2, 2.0, N)


@pytest.mark.parametrize("cost_kind", ["none", "velocity", "general"])
def test_step_one_matches_the_readable_reference(cost_kind):
    """Random step-1 problems (3 to 7 equality rows, with and without bounds, widths that
    make zero to several bounds active): the same outcome (solved / QP / infeasible), the
    same active set and v to 1e-10 relative; each outcome occurs."""
    st, rng = _stack(), np.random.default_rng(7)
    seen = {"solved": 0, "qp": 0, "infeasible": 0, "active": 0}
    for trial in range(1500):
        k = int(rng.integers(3, N + 1))
        lower, eq, lb, ub = _problem(rng, k, trial % 4 != 0, cost_kind)
        ref, ref_active, fast, fast_active = _both(st, lower, eq, lb, ub)
        if isinstance(ref, np.ndarray):
            assert isinstance(fast, np.ndarray), (trial, fast)
            scale = max(1.0, float(np.abs(ref).max()))
            assert np.abs(fast - ref).max() <= 1e-10 * scale, trial
            assert fast_active == ref_active, trial
            seen["solved"] += 1
            seen["active"] += bool(ref_active)
        else:
            assert fast is ref or fast == ref, (trial, ref, fast)
            seen["qp" if ref is None else "infeasible"] += 1
    # each path exercised (coverage, not a claim)
    assert seen["solved"] > 200 and seen["active"] > 20 and seen["qp"] > 20, seen
    if cost_kind != "general":  # one degree of freedom left: the line test
        assert seen["infeasible"] > 5, seen


def test_step_one_refuses_what_the_python_form_refuses():
    """Rank-deficient rows, rows not finite, lb > ub, NaN bounds and a lower level without
    rows: the QP decides (None) both ways."""
    st, rng = _stack(), np.random.default_rng(3)
    E = rng.normal(size=(4, N))
    E[3] = E[0]  # dependent rows
    lower = [(_Rows(1.0), 1e-3 * np.eye(N), np.zeros(N))]
    cases = [([(None, E, np.arange(4.0))], None, None)]
    Ef = rng.normal(size=(3, N))
    Ef[1, 2] = np.nan
    cases.append(([(None, Ef, np.ones(3))], None, None))
    lb, ub = -np.ones(N), np.ones(N)
    lb[4] = 2.0
    cases.append(([(None, rng.normal(size=(3, N)), np.ones(3))], lb, ub))
    lb = -np.ones(N)
    lb[1] = np.nan
    cases.append(([(None, rng.normal(size=(3, N)), np.ones(3))], lb, ub))
    for eq, lb, ub in cases:
        ref, _, fast, _ = _both(st, lower, eq, lb, ub)
        assert ref is None and fast is None
    # a lower level without rows: a zero cost, which both refuse (the QP decides)
    empty = [(_Rows(1.0), np.zeros((0, N)), np.zeros(0))]
    ref, _, fast, _ = _both(st, empty, [(None, rng.normal(size=(3, N)), np.ones(3))], None, None)
    assert ref is None and fast is None


def test_lower_cost_is_the_weighted_normal_equations_scaled():
    """The stack's lower-level cost (one kernel, ``_native.lower_cost``) against the closed
    form ``H = sum_k w_k A_k^T A_k``, ``g = -sum_k w_k A_k^T b_k`` over the rows, both divided
    by ``max diag H``: per-row and scalar weights, and a zero cost left unscaled."""
    rng = np.random.default_rng(5)
    st = _stack()
    for _ in range(50):
        rows = [(_Rows(rng.uniform(0.1, 3.0, 5)), rng.normal(size=(5, N)), rng.normal(size=5)),
                (_Rows(2.0), rng.normal(size=(2, N)), rng.normal(size=2))]
        H, g = st._lower_cost(rows)
        H_ref, g_ref = np.zeros((N, N)), np.zeros(N)
        for t, A, b in rows:
            for k in range(len(b)):
                wk = float(np.broadcast_to(t.weight, (len(b),))[k])
                H_ref += wk * np.outer(A[k], A[k])
                g_ref -= wk * A[k] * b[k]
        scale = np.max(np.diag(H_ref))
        np.testing.assert_allclose(H, H_ref / scale, rtol=0, atol=1e-13)
        g_tol = 1e-13 * max(1.0, np.abs(g_ref).max() / scale)
        np.testing.assert_allclose(g, g_ref / scale, rtol=0, atol=g_tol)
    H, g = st._lower_cost([(_Rows(1.0), np.zeros((2, N)), np.ones(2))])
    assert not H.any() and not g.any()


def test_compiled_joint_limit_bounds_are_bit_for_bit_the_array_expressions(yumi):
    """The kernels (``bounds``; at order 3 ``acceleration_targets`` and ``jerk_bounds``) do
    the IEEE operations of the readable reference (tests/joint_limits_reference.py) in their
    order, compiled without FMA contraction: equal to the last bit (signs of zero included)
    on random states inside and up to 0.2 rad beyond the limits, at the limits to 1e-12,
    speeds over three decades, NaN and infinities in q or qd
    (``conftest.joint_limit_states``), accelerations across and beyond qdd_max."""
    L = JointLimits(yumi.q_min, yumi.q_max, yumi.qd_max, 20.0, 1e-3, margin=0.05)
    rng = np.random.default_rng(3)
    with np.errstate(invalid="ignore"):
        for q, qd in joint_limit_states(L, yumi.q_min, yumi.q_max):
            qdd = rng.uniform(-30.0, 30.0, q.shape)
            pairs = [*zip(L.bounds(q, qd), limits_ref.bounds(L, q, qd), strict=True),
                     *zip(L.acceleration_targets(q, qd),
                          limits_ref.acceleration_targets(L, q, qd), strict=True),
                     *zip(L.jerk_bounds(q, qd, qdd), limits_ref.jerk_bounds(L, q, qd, qdd),
                          strict=True)]
            for fast, slow in pairs:
                np.testing.assert_array_equal(fast, slow)
                np.testing.assert_array_equal(np.signbit(fast), np.signbit(slow))


@pytest.mark.parametrize("compiled", [False, True])
def test_one_degree_of_freedom_holds_the_bound_that_ends_the_line(compiled):
    """min 1/2 |v|^2, v1 = 0, v2 = 3 v3, v2 >= 0.3, v3 >= 0.2: along the line v = t (0, 3, 1)
    the first bound asks t >= 0.1, the second t >= 0.2, so the optimum is t = 0.2, v = (0,
    0.6, 0.2) with the second bound active alone (closed form by hand), though the first
    is the one the unconstrained minimiser v = 0 violates most (0.3 against 0.2): holding
    it first left a second violated bound and no row to spare."""
    tasks = [ImpedanceTask(np.ones(3), np.ones(3), np.ones(3), priority=1, weight=1e10),
             JointVelocityTask(3, 1e-3, priority=2, weight=1.0)]
    st = TaskStack(3, tasks, lexicographic=True)
    E, e = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -3.0]]), np.zeros(2)
    lb, ub = np.array([-1.0, 0.3, 0.2]), np.full(3, 5.0)
    step_one = st._step_one if compiled else StepOneReference(st).step_one
    v = step_one([], [(None, E, e)], lb, ub)
    assert isinstance(v, np.ndarray), v
    np.testing.assert_allclose(v, [0.0, 0.6, 0.2], rtol=0, atol=1e-15)
    assert st.active == ((2, "lower"),)
