"""QP layer: problem building, backends against closed forms and each other, fallbacks.

Tolerances (absolute unless stated; problems have O(1)-O(10) data):
- primal violation of an accepted answer <= 1e-7;
- sign-constrained stationarity (``QP.check``) <= 1e-7 * scale (scale = 1 + |Hx| + |g|);
- KKT with the backend's own duals: relative stationarity, sign and complementarity <= 1e-6;
- backends agree with each other and with closed forms to 1e-6 * (1 + |x|).
"""

from __future__ import annotations

import numpy as np
import pytest

from opspace.control.qp import (
    FALLBACK_STAGES,
    QP,
    SOLVERS,
    QPResult,
    QPSolver,
    SafeQPSolver,
    get_solver,
)
from opspace.errors import QPError, UnknownNameError

NAMES = sorted(SOLVERS)
N = 7


def random_problem(seed: int, n_eq: int, n_in: int = 4, n: int = N) -> QP:
    """PD H, random g; rows and bounds built around a feasible point ``x0``."""
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    qp = QP(n, capacity=2)  # small capacity: exercises growth
    qp.add_cost(M @ M.T + 0.1 * np.eye(n), 5.0 * rng.standard_normal(n))
    x0 = rng.uniform(-1.0, 1.0, n)
    if n_eq:
        E = rng.standard_normal((n_eq, n))
        qp.add_equality(E, E @ x0)
    if n_in:
        C = rng.standard_normal((n_in, n))
        cx = C @ x0
        lo = cx - rng.uniform(0.0, 1.0, n_in)
        hi = cx + rng.uniform(0.0, 1.0, n_in)
        lo[rng.random(n_in) < 0.3] = -np.inf
        hi[rng.random(n_in) < 0.3] = np.inf
        qp.add_inequality(C, lo, hi)
    qp.set_bounds(x0 - rng.uniform(0.1, 1.0, n), x0 + rng.uniform(0.1, 1.0, n))
    return qp


def close(a, b, tol=1e-6) -> bool:
    return bool(np.max(np.abs(a - b)) <= tol * (1.0 + np.max(np.abs(b))))


# ---------------------------------------------------------------- building
def test_add_task_weight_forms_match_definition():
    rng = np.random.default_rng(1)
    A, b = rng.standard_normal((3, N)), rng.standard_normal(3)
    w = rng.uniform(0.5, 2.0, 3)
    Q = np.diag(w)
    ref_H, ref_g = A.T @ Q @ A, -A.T @ Q @ b
    for weight in (w, Q):
        qp = QP(N)
        qp.add_task(A, b, weight)
        np.testing.assert_allclose(qp.H, ref_H, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(qp.g, ref_g, rtol=1e-13, atol=1e-13)
        assert np.array_equal(qp.H, qp.H.T)
        assert qp.has_factors
        x = rng.standard_normal(N)  # factors reproduce the cost up to a constant
        c0 = 0.5 * np.sum((qp.F @ np.zeros(N) - qp.f) ** 2)
        np.testing.assert_allclose(
            0.5 * np.sum((qp.F @ x - qp.f) ** 2) - c0, qp.objective(x), rtol=1e-12
        )
    qp = QP(N)
    qp.add_task(A, b, 3.0)
    np.testing.assert_allclose(qp.H, 3.0 * A.T @ A, rtol=1e-13)
    with pytest.raises(ValueError, match="weight"):
        qp.add_task(A, b, -1.0)
    with pytest.raises(ValueError, match="expected"):
        qp.add_task(np.ones((2, N + 1)), np.zeros(2))


def test_bounds_intersect_rows_grow_and_reset_reuses_storage():
    qp = QP(3, capacity=1)
    qp.set_bounds([-1.0, -2.0, -3.0], [1.0, 2.0, 3.0])
    qp.set_bounds([0.0, -5.0, -np.inf], 0.5)
    np.testing.assert_array_equal(qp.lb, [0.0, -2.0, -3.0])
    np.testing.assert_array_equal(qp.ub, [0.5, 0.5, 0.5])
    for k in range(5):
        qp.add_equality(np.eye(3)[k % 3], float(k))
    assert qp.m == 5 and qp.A.shape == (5, 3)
    np.testing.assert_array_equal(qp.lbA, np.arange(5.0))
    assert qp.is_equality.all()
    qp.add_inequality(np.ones(3), upper=1.0)
    assert qp.m == 6 and not qp.is_equality[-1] and qp.lbA[-1] == -np.inf
    ids = (id(qp.H), id(qp.g), id(qp._A))
    qp.add_regularisation(1e-3)
    qp.reset()
    assert (id(qp.H), id(qp.g), id(qp._A)) == ids
    assert qp.m == 0 and not qp.H.any() and not qp.g.any()
    assert np.all(qp.lb == -np.inf) and np.all(qp.ub == np.inf)


# ---------------------------------------------------------------- backends
@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("n_eq", [0, 1, 2, 3])
def test_random_problems_kkt_and_agreement(seed, n_eq):
    qp = random_problem(100 * n_eq + seed, n_eq)
    xs = {}
    for name in NAMES:
        res = SafeQPSolver(name).solve(qp)
        assert res.ok, (name, res.message)
        c = qp.check(res.x)
        assert c["primal_violation"] <= 1e-7, (name, c)
        assert c["stationarity_signed"] <= 1e-7 * c["scale"], (name, c)
        k = qp.kkt(res.x, res.y_bounds, res.y_rows)
        assert k["stationarity_rel"] <= 1e-6, (name, k)
        assert k["dual_sign_violation"] <= 1e-6 * c["scale"], (name, k)
        assert k["complementarity"] <= 1e-6, (name, k)
        xs[name] = res.x
        bare = get_solver(name).solve(qp)  # the backend alone gives the same answer
        assert bare.status == "optimal" and close(bare.x, res.x)
    for name in NAMES[1:]:
        assert close(xs[name], xs[NAMES[0]]), (name, xs[name] - xs[NAMES[0]])


@pytest.mark.parametrize("name", NAMES)
def test_bounds_only_is_clip(name):
    rng = np.random.default_rng(7)
    v_eq = 3.0 * rng.standard_normal(N)
    lb, ub = -np.ones(N), np.ones(N)
    lb[0], ub[1] = -np.inf, np.inf
    qp = QP(N)
    qp.add_task(np.eye(N), v_eq)  # H = I, g = -v_eq
    qp.set_bounds(lb, ub)
    res = SafeQPSolver(name).solve(qp)
    assert res.ok
    np.testing.assert_allclose(res.x, np.clip(v_eq, lb, ub), atol=1e-8)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("scale", [True, False])
def test_equality_problem_matches_kkt_system(name, scale):
    rng = np.random.default_rng(3)
    M = rng.standard_normal((N, N))
    H, g = M @ M.T + np.eye(N), rng.standard_normal(N)
    E, e = rng.standard_normal((3, N)), rng.standard_normal(3)
    K = np.block([[H, E.T], [E, np.zeros((3, 3))]])
    sol = np.linalg.solve(K, np.concatenate((-g, e)))  # H x + g + E^T y = 0, E x = e
    qp = QP(N)
    qp.add_cost(H, g)
    qp.add_equality(E, e)
    res = SafeQPSolver(name, scale=scale).solve(qp)
    assert res.ok
    assert close(res.x, sol[:N], 1e-7)
    assert close(res.y_rows, sol[N:], 1e-6)


def test_quadprog_regularises_semidefinite_hessian():
    qp = QP(2)
    qp.add_cost(np.diag([1.0, 0.0]), [-2.0, 1.0])  # x2 only pushed by g: LP direction
    qp.set_bounds(-1.0, 1.0)
    res = get_solver("quadprog").solve(qp)
    assert res.status == "optimal" and "not positive definite" in res.message
    np.testing.assert_allclose(res.x, [1.0, -1.0], atol=1e-8)
    np.testing.assert_allclose(SafeQPSolver("daqp").solve(qp).x, [1.0, -1.0], atol=1e-8)


# ---------------------------------------------------------------- bad scaling
def _weighted_reference(F, f, E, e):
    """Minimiser of ||F v - f||^2 s.t. E v = e by null space + lstsq on the square-root form."""
    vp = np.linalg.lstsq(E, e, rcond=None)[0]
    Z = np.linalg.svd(E)[2][E.shape[0] :].T
    w = np.linalg.lstsq(F @ Z, f - F @ vp, rcond=None)[0]
    return vp + Z @ w


def _impedance_problem(seed: int, a_vel: float):
    """Thesis-like cost: impedance task (3 rows, Q1 = 1e10) + velocity task (a_vel I, Q2 = I),
    3 equality rows (orientation hold), loose bounds (inactive at the optimum)."""
    rng = np.random.default_rng(seed)
    J, b1 = rng.standard_normal((3, N)), rng.standard_normal(3)
    qd = 0.5 * rng.standard_normal(N)
    E, e = rng.standard_normal((3, N)), rng.standard_normal(3)
    qp = QP(N)
    qp.add_task(J, b1, 1e10)
    qp.add_task(a_vel * np.eye(N), -qd, 1.0)
    qp.add_equality(E, e)
    F = np.vstack((1e5 * J, a_vel * np.eye(N)))
    f = np.concatenate((1e5 * b1, -qd))
    ref = _weighted_reference(F, f, E, e)
    qp.set_bounds(-10.0 * (1.0 + np.abs(ref)), 10.0 * (1.0 + np.abs(ref)))
    return qp, ref


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize(
    ("name", "scale"), [("daqp", False), ("quadprog", False), ("quadprog", True)]
)
def test_badly_scaled_weights_normal_formulation(name, scale, seed):
    """Weights 1e10 / 1 (velocity task A = I): cond(H) ~ 1e10; (H, g) as given is accurate to
    ~1e-5 relative. (daqp with ``scale=True`` is not: its singularity tolerance is absolute,
    and after dividing by max|diag H| the small pivots (~1e-10) fall near it.)"""
    qp, ref = _impedance_problem(seed, a_vel=1.0)
    res = SafeQPSolver(name, scale=scale).solve(qp)
    assert res.ok, res.message
    assert close(res.x, ref, 1e-4), np.max(np.abs(res.x - ref))


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize(
    ("name", "a_vel"), [(n, 1.0) for n in NAMES] + [("daqp", 1e-3), ("quadprog", 1e-3)]
)
def test_badly_scaled_weights_factored_formulation(name, a_vel, seed):
    """Weights 1e10 / 1, velocity task ``a_vel I``. With the thesis's ``a_vel = Ts = 1e-3`` the
    velocity term (Ts^2 = 1e-6 against 1e10) is below the rounding of H (cond ~ 1e16), so the
    normal formulation cannot represent it; the factored one (cond(R) ~ 1e8) matches the
    reference to 1e-7 relative, and to 1e-9 with ``a_vel = 1``. (proxsuite is excluded at
    ``a_vel = 1e-3``: on the transformed rows it often reaches its iteration limit, which the
    layer then handles as a failure.)"""
    qp, ref = _impedance_problem(seed, a_vel=a_vel)
    res = SafeQPSolver(name, formulation="factored").solve(qp)
    assert res.ok, res.message
    assert "factored" in res.message
    assert close(res.x, ref, 1e-9 if a_vel == 1.0 else 1e-7), np.max(np.abs(res.x - ref))


# ---------------------------------------------------------------- fallbacks
@pytest.mark.parametrize("name", NAMES)
def test_contradictory_equalities_drop_rows(name):
    qp = QP(3)
    qp.add_task(np.eye(3), [1.0, 5.0, -3.0])
    qp.set_bounds(-2.0, 2.0)
    qp.add_equality([[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]], [1.0, 2.0])
    layer = SafeQPSolver(name)
    res = layer.solve(qp, t=0.25)
    assert res.fallback == "drop_rows" and res.status in ("infeasible", "failed")
    assert not res.ok
    np.testing.assert_allclose(res.x, [1.0, 2.0, -2.0], atol=1e-7)  # bounds-only optimum
    assert layer.events == [
        {
            "t": 0.25,
            "kind": "qp_fallback",
            "stage": "drop_rows",
            "solver": name,
            "reason": layer.events[0]["reason"],
        }
    ]


@pytest.mark.parametrize("name", NAMES)
def test_crossed_bounds_give_clipped_unconstrained_with_midpoint(name):
    qp = QP(3)
    qp.add_task(np.eye(3), [1.0, 5.0, -3.0])
    qp.set_bounds([-1.0, 3.0, -1.0], [1.0, 2.0, 1.0])  # lb > ub on the second variable
    qp.add_inequality([1.0, 0.0, 0.0], upper=0.5)
    layer = SafeQPSolver(name)
    res = layer.solve(qp, t=1.0)
    assert res.fallback == "clipped_unconstrained" and res.status == "infeasible"
    np.testing.assert_allclose(res.x, [1.0, 2.5, -1.0], atol=1e-12)
    assert [ev["stage"] for ev in layer.events] == ["drop_rows", "clipped_unconstrained"]
    assert all(ev["t"] == 1.0 and ev["kind"] == "qp_fallback" for ev in layer.events)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("where", ["H", "g"])
def test_nan_in_cost_gives_finite_x_and_event(name, where):
    qp = random_problem(5, n_eq=2)
    getattr(qp, where)[2] = np.nan
    layer = SafeQPSolver(name)
    res = layer.solve(qp, t=0.5)
    assert np.all(np.isfinite(res.x)) and res.fallback == "zeros" and not res.ok
    assert np.all(res.x >= qp.lb) and np.all(res.x <= qp.ub)
    assert len(layer.events) == 1 and layer.events[0]["stage"] == "zeros"


def test_nan_in_rows_drops_them():
    qp = random_problem(6, n_eq=2)
    qp.A[0, 0] = np.nan
    res = SafeQPSolver("daqp").solve(qp)
    assert res.fallback == "drop_rows" and np.all(np.isfinite(res.x))


class _Liar(QPSolver):
    """Reports "optimal" for a point that violates the bounds."""

    name = "liar"

    def _solve(self, H, g, lb, ub, A, lbA, ubA):
        return QPResult(ub + 1.0, "optimal", self.name)


class _Raiser(QPSolver):
    name = "raiser"

    def _solve(self, H, g, lb, ub, A, lbA, ubA):
        raise ArithmeticError("boom")


def test_optimal_with_violation_is_not_trusted():
    qp = QP(2)
    qp.add_task(np.eye(2), [3.0, -3.0])
    qp.set_bounds(-1.0, 1.0)
    layer = SafeQPSolver(_Liar())
    res = layer.solve(qp)
    assert res.status == "failed" and res.fallback == "clipped_unconstrained"
    assert "primal violation" in res.message
    np.testing.assert_allclose(res.x, [1.0, -1.0])


def test_library_exception_becomes_failed_status():
    qp = QP(2)
    res = _Raiser().solve(qp)
    assert res.status == "failed" and "boom" in res.message
    res = SafeQPSolver(_Raiser()).solve(qp)
    assert res.fallback == "clipped_unconstrained" and np.all(np.isfinite(res.x))


def test_unknown_solver_name_lists_known():
    with pytest.raises(UnknownNameError) as info:
        get_solver("qpoases")
    for name in NAMES:
        assert name in str(info.value)
    assert info.value.known == list(SOLVERS)
    with pytest.raises(KeyError):
        SafeQPSolver("nope")
    assert issubclass(QPError, RuntimeError)
    assert FALLBACK_STAGES == ("drop_rows", "clipped_unconstrained", "zeros")
