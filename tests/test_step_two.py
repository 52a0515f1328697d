"""Step 2 of the task stack in closed form (``TaskStack._step_two``: the weighted problem
``min sum_t w_t ||A_t v - b_t||^2`` under the constraints and bounds, with the thesis's
1e10 : Ts^2 spread of weights; the compiled dual active-set method) against the same problem
solved in exact rational arithmetic (``conftest.exact_weighted_optimum``) on the active set it
found, and certified there as the optimum by its KKT conditions. On the scenario states
against daqp: tests/test_step_reference.py."""

import numpy as np
from conftest import exact_weighted_optimum, stacked_rows, weighted_factor

from opspace.control.stack import TaskStack
from opspace.control.tasks import ImpedanceTask, JointVelocityTask

N, TS = 7, 1e-3


def _stack(native=True):
    tasks = [ImpedanceTask(np.ones(3), np.ones(3), np.ones(3), priority=1, weight=1e10),
             JointVelocityTask(N, TS, priority=2, weight=1.0)]
    st = TaskStack(N, tasks, lexicographic=True)
    st.native = native
    return st


class _Row:
    def __init__(self, weight, name="t"):
        self.weight, self.name = weight, name


def weighted_problem(rng, m, kc, bounded):
    """Random step-2 rows: a top task (m rows, weight 1e10), the velocity task (Ts I, -qd,
    weight 1), ``kc`` constraint rows that a point inside the bounds meets, bounds narrow
    enough that the top task often cannot hold (zero to several bounds active)."""
    A = rng.normal(size=(m, N)) * rng.choice([0.3, 1.0, 3.0])
    b = rng.normal(size=m) * rng.choice([0.1, 1.0, 10.0])
    rows = [(_Row(1e10, "impedance"), A, b), (_Row(1.0, "velocity"), TS * np.eye(N),
                                              -rng.normal(size=N))]
    width = rng.choice([0.5, 5.0, 50.0])
    lb = -width * rng.uniform(0.2, 1.0, N)
    ub = lb + width * rng.uniform(0.2, 2.0, N)
    E = rng.normal(size=(kc, N))
    cons = [(_Row(0.0, "c"), E, E @ rng.uniform(lb, ub))] if kc else []
    if not bounded:
        return rows, cons, None, None
    return rows, cons, lb, ub


def test_step_two_is_the_exact_optimum():
    """On 300 random problems (3 to 6 top rows, 0 to 3 constraint rows that a point inside
    the bounds meets, bounded or not: each one feasible) the closed form answers every one,
    with the exact optimum: its active set certified by KKT in exact arithmetic, v to 1e-10
    relative to max(1, |v|). (The dual method ends at the optimum of every strictly convex
    feasible problem; the ones with bounds active are coverage, measured: 237 of 300.)"""
    st, rng = _stack(), np.random.default_rng(17)
    active = 0
    for trial in range(300):
        m, kc = int(rng.integers(3, 7)), int(rng.integers(0, 4))
        rows, cons, lb, ub = weighted_problem(rng, m, kc, trial % 5 != 0)
        st.active = ("stale",)
        x = st._step_two(rows, cons, lb, ub)
        assert x is not None, trial
        active += bool(st.active)
        F, f = weighted_factor(rows)
        E, e = stacked_rows(cons, N)
        v, certified = exact_weighted_optimum(F, f, E, e, st.active, lb, ub)
        assert certified, (trial, st.active)
        scale = max(1.0, float(np.abs(v).max()))
        assert np.abs(x - v).max() <= 1e-10 * scale, (trial, np.abs(x - v).max() / scale)
    assert active >= 150, active


def test_step_two_refuses_what_it_cannot_answer():
    """Dependent constraint rows, rows not finite, lb > ub, constraints the bounds cannot
    meet and a matrix weight: None (the QP chain decides), both ways."""
    rng = np.random.default_rng(4)
    rows, cons, lb, ub = weighted_problem(rng, 3, 2, True)
    E = cons[0][1].copy()
    E[1] = E[0]
    cases = [(rows, [(cons[0][0], E, np.array([1.0, 2.0]))], lb, ub)]
    bad = [(t, A.copy(), b) for t, A, b in rows]
    bad[0][1][0, 0] = np.nan
    cases.append((bad, cons, lb, ub))
    lb2 = lb.copy()
    lb2[2] = ub[2] + 1.0
    cases.append((rows, cons, lb2, ub))
    # v_0 = 10 with |v| <= 1: the constraint and the bounds contradict
    cases.append((rows, [(cons[0][0], np.eye(N)[:1], np.array([10.0]))], -np.ones(N),
                  np.ones(N)))
    # a task weighted by a full matrix (the QP's add_task takes one): the QP's
    t, A, b = rows[0]
    cases.append(([(_Row(np.eye(len(b)) * 1e10), A, b), rows[1]], cons, lb, ub))
    st = _stack()
    for c in cases:
        assert st._step_two(*c) is None
    st.native = False  # the reference path: the QP chain decides
    assert st._step_two(*weighted_problem(rng, 3, 1, True)) is None
