"""Online trajectory generation (opspace.experiment.otg): goal, limits, duration, optimality,
retargeting, input validation."""

import numpy as np
import pytest
import ruckig

from opspace.experiment import JointTrajectory

# tolerance on the limits: relative, for round-off in Ruckig's profile and in the finite
# differences (the sampled qdd of a jerk-limited profile changes by at most j_max Ts)
REL = 1e-9
ABS = 1e-12


def _run(tr, max_steps=100_000):
    """Step until done; the samples (k+1, n) each of q, qd, qdd, including the start."""
    q, qd, qdd = tr.state
    Q, V, A = [q], [qd], [qdd]
    while not tr.done:
        q, qd, qdd = tr.step()
        Q.append(q), V.append(qd), A.append(qdd)
        assert len(Q) < max_steps
    return np.array(Q), np.array(V), np.array(A)


def _three_joint(**kw):
    args = dict(q0=[0.0, 0.5, -1.0], qd0=[0.0, 0.3, -0.2], q_goal=[1.2, -0.4, 0.3],
                v_max=[1.0, 0.8, 2.0], a_max=[2.0, 3.0, 1.5], j_max=[10.0, 30.0, 8.0],
                Ts=0.002)
    args.update(kw)
    return JointTrajectory(**args)


def test_reaches_goal_exactly_at_rest():
    tr = _three_joint()
    Q, V, A = _run(tr)
    np.testing.assert_array_equal(Q[-1], [1.2, -0.4, 0.3])
    np.testing.assert_array_equal(V[-1], 0.0)
    np.testing.assert_array_equal(A[-1], 0.0)
    # the last step is an ordinary step of the profile, not a jump to the goal
    assert np.all(np.abs(Q[-1] - Q[-2]) <= tr.v_max * tr.Ts)
    # and it stays there
    for _ in range(5):
        q, qd, qdd = tr.step()
        np.testing.assert_array_equal(q, Q[-1])
        assert not qd.any() and not qdd.any() and tr.done


@pytest.mark.parametrize("qdd0", [None, [0.5, -1.0, 0.2]])
def test_never_exceeds_limits(qdd0):
    tr = _three_joint(qdd0=qdd0)
    Q, V, A = _run(tr)
    Ts = tr.Ts
    assert np.all(np.abs(V) <= tr.v_max * (1 + REL) + ABS)
    assert np.all(np.abs(A) <= tr.a_max * (1 + REL) + ABS)
    jerk = np.diff(A, axis=0) / Ts  # finite differences of the sampled qdd
    assert np.all(np.abs(jerk) <= tr.j_max * (1 + 1e-6) + 1e-6)
    # position and velocity samples consistent with the sampled derivatives
    assert np.all(np.abs(np.diff(Q, axis=0)) <= tr.v_max * Ts * (1 + REL) + ABS)
    assert np.all(np.abs(np.diff(V, axis=0)) <= tr.a_max * Ts * (1 + REL) + ABS)
    # the limits are actually used (time-optimal): some joint touches each
    assert np.max(np.abs(V) / tr.v_max) > 0.999 or np.max(np.abs(A) / tr.a_max) > 0.999


def test_duration_agrees_with_steps():
    tr = _three_joint()
    T = tr.duration
    Q, _, _ = _run(tr)
    steps = len(Q) - 1
    assert abs(steps * tr.Ts - T) <= tr.Ts
    # the duration is discretised to the period: the goal is reached on a sample
    assert abs(steps * tr.Ts - T) < 1e-9
    assert tr.duration == T  # unchanged by stepping


def test_time_optimal_one_joint_long_move():
    d, v, a, j, Ts = 2.0, 1.0, 2.0, 100.0, 0.001
    # long move: the cruise velocity is reached (d >= v^2/a + v a/j) and so is a (v >= a^2/j)
    assert d >= v * v / a + v * a / j and v >= a * a / j
    T_exact = d / v + v / a + a / j  # closed-form jerk-limited rest-to-rest duration
    tr = JointTrajectory([0.0], [0.0], [d], [v], [a], [j], Ts)
    assert T_exact - 1e-9 <= tr.duration <= T_exact + Ts + 1e-9
    Q, V, A = _run(tr)
    assert abs((len(Q) - 1) * Ts - T_exact) <= Ts + 1e-9
    assert np.max(V) == pytest.approx(v, rel=1e-6)
    assert np.max(A) == pytest.approx(a, rel=1e-6)


def test_retarget_midway():
    tr = _three_joint()
    first = tr.duration
    for _ in range(int(0.5 * first / tr.Ts)):
        tr.step()
    t_r = tr.t
    q, qd, qdd = tr.state
    assert np.any(qd != 0)
    new_goal = np.array([-0.5, 0.9, 0.0])
    tr.retarget(new_goal)
    assert not tr.done
    assert tr.duration > t_r
    np.testing.assert_array_equal(tr.q_goal, new_goal)
    planned = tr.duration
    Q, V, A = _run(tr)
    Q = np.vstack([q, Q[1:]])
    V = np.vstack([qd, V[1:]])
    A = np.vstack([qdd, A[1:]])
    # continuous across the retarget and within the limits after it
    assert np.all(np.abs(np.diff(Q, axis=0)) <= tr.v_max * tr.Ts * (1 + REL) + ABS)
    assert np.all(np.abs(np.diff(V, axis=0)) <= tr.a_max * tr.Ts * (1 + REL) + ABS)
    assert np.all(np.abs(np.diff(A, axis=0)) / tr.Ts <= tr.j_max * (1 + 1e-6) + 1e-6)
    assert np.all(np.abs(V) <= tr.v_max * (1 + REL) + ABS)
    np.testing.assert_array_equal(Q[-1], new_goal)
    np.testing.assert_array_equal(V[-1], 0.0)
    assert abs(tr.t - planned) < 1e-9
    # after the goal, a new one starts a new motion
    tr.retarget([0.0, 0.0, 0.0])
    assert not tr.done
    Q, _, _ = _run(tr)
    np.testing.assert_array_equal(Q[-1], 0.0)


def test_zero_move_is_done_on_first_step():
    tr = JointTrajectory([0.3, 0.1], [0, 0], [0.3, 0.1], [1, 1], [1, 1], [1, 1], 0.01)
    assert tr.duration == 0.0
    q, qd, _ = tr.step()
    assert tr.done
    np.testing.assert_array_equal(q, [0.3, 0.1])


GOOD = dict(q0=[0.0, 0.0], qd0=[0.0, 0.0], q_goal=[1.0, 1.0], v_max=[1.0, 1.0],
            a_max=[1.0, 1.0], j_max=[1.0, 1.0], Ts=0.01)


@pytest.mark.parametrize("field, value", [
    ("v_max", [1.0, -1.0]), ("a_max", [0.0, 1.0]), ("j_max", [1.0, np.inf]),
    ("v_max", [1.0]), ("qd0", [0.0, 0.0, 0.0]), ("q_goal", [np.nan, 1.0]),
    ("q0", [[0.0, 0.0]]), ("q0", []), ("Ts", 0.0), ("Ts", -1e-3), ("Ts", np.nan),
    ("Ts", "0.01"), ("qdd0", [1.0]),
])
def test_bad_inputs_name_the_field(field, value):
    with pytest.raises(ValueError, match=field) as err:
        JointTrajectory(**{**GOOD, field: value})
    assert "expected" in str(err.value) or "must" in str(err.value)


def test_bad_retarget_names_the_field():
    tr = JointTrajectory(**GOOD)
    with pytest.raises(ValueError, match="q_goal"):
        tr.retarget([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="q_goal"):
        tr.retarget([1.0, np.nan])


def test_ruckig_failure_raises_runtime_error_with_code():
    tr = JointTrajectory(**GOOD)

    class Failing:
        def update(self, inp, out):
            return ruckig.Result.ErrorSynchronizationCalculation

    tr._otg = Failing()
    with pytest.raises(RuntimeError, match=r"ErrorSynchronizationCalculation \(-111\)"):
        tr.step()
