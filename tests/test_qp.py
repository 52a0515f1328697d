"""QP layer: problem building, backends against closed forms and each other, fallbacks.

What a test may assert depends on the backend:

- exact active-set backends (daqp, quadprog: finite termination) must solve a well-posed problem
  (``ok``), to the accuracy that rounding allows: ``c * kappa * eps`` with the condition number
  ``kappa`` of the system they solve, computed per problem (never a value measured here);
- an iterative backend (proxsuite) may stop at its iteration limit or misreport a status; the
  contract is then the layer's (:func:`assert_solved_or_handled`): either ``ok`` and within
  the backend's stopping tolerance of the reference (``PROX_EPS`` mapped to x through the
  inverse KKT matrix), or the failure noticed, recorded as events and answered by a finite,
  bounds-feasible fallback.

Every tolerance stays far below the error of a wrong answer (a wrong active set, a lost cost
term: >= 1e-3 relative), so each test still detects one.
"""

from __future__ import annotations

import numpy as np
import pytest

from opspace.control.qp import (
    FALLBACK_STAGES,
    QP,
    SOLVERS,
    ProxsuiteSolver,
    QPResult,
    QPSolver,
    SafeQPSolver,
    get_solver,
)
from opspace.core.errors import QPError, UnknownNameError

NAMES = sorted(SOLVERS)
#: finite termination: solving a well-posed problem is part of their contract
EXACT = ("daqp", "quadprog")
#: may stop at an iteration limit: only the layer's contract is asserted
ITERATIVE = ("proxsuite",)
N = 7
EPS = float(np.finfo(float).eps)
#: ProxsuiteSolver's stopping tolerance: primal and dual residuals (inf-norm) and duality gap
PROX_EPS = 1e-9


def random_problem(seed: int, n_eq: int, n_in: int = 4, n: int = N) -> QP:
    """PD H (smallest eigenvalue >= 0.1), random g; rows and bounds around a feasible ``x0``."""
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


def kkt_norms(qp: QP, x, active_tol: float = 1e-9) -> tuple[float, float]:
    """``||K||_inf`` and ``||K^-1||_inf`` of the KKT matrix ``[[H, C^T], [C, 0]]`` at ``x``'s
    active set (equalities and the sides within ``active_tol (1 + |x|)`` of ``x``)."""
    eye = np.eye(qp.n)
    rows = []
    for C, val, lo, hi in ((eye, x, qp.lb, qp.ub), (qp.A, qp.A @ x, qp.lbA, qp.ubA)):
        for i in range(val.size):
            dist = min(abs(val[i] - lo[i]), abs(hi[i] - val[i]))
            if lo[i] == hi[i] or dist <= active_tol * (1.0 + abs(val[i])):
                rows.append(C[i])
    C = np.array(rows).reshape(-1, qp.n)
    k = C.shape[0]
    K = np.block([[qp.H, C.T], [C, np.zeros((k, k))]])
    return float(np.linalg.norm(K, np.inf)), float(np.linalg.norm(np.linalg.inv(K), np.inf))


def solver_tol(name: str, qp: QP, ref) -> float:
    """Relative tolerance (as :func:`close`) of backend ``name`` against the exact ``ref``.

    Exact backends: a backward-stable solve of the KKT system at the active set errs by
    ``<~ kappa(K) eps`` times dimension factors; ``100 kappa(K) eps`` covers them (n + active
    <= 14) and the two solutions compared. proxsuite adds its stopping tolerance: residuals
    ``<= PROX_EPS`` put x within ``||K^-1||_inf PROX_EPS`` of x* at a non-degenerate solution;
    x10 for the two residuals and the duality-gap slack."""
    nK, nKinv = kkt_norms(qp, ref)
    tol = 100.0 * nK * nKinv * EPS
    if name in ITERATIVE:
        tol += 10.0 * PROX_EPS * nKinv
    return tol


def assert_solved_or_handled(res: QPResult, layer: SafeQPSolver, qp: QP, ref, tol: float,
                             n_before: int = 0) -> bool:
    """The contract of :class:`SafeQPSolver` for any backend; True if it solved ``qp``.

    Either ``ok``, with ``x`` within ``tol`` of ``ref`` (as :func:`close`), within the layer's
    primal tolerance and no event; or the failure noticed: a non-optimal status, a fallback
    stage, one ``qp_fallback`` event per stage entered (in :data:`FALLBACK_STAGES` order, the
    last one the stage that produced ``x``), the first reason being a status the backend
    reported (a wrapper bug that raises would show as an exception message instead), and a
    finite ``x`` within the bounds to the layer's primal tolerance. ``n_before``: events of
    ``layer`` before this solve."""
    x = res.x
    assert x.shape == (qp.n,) and np.all(np.isfinite(x)), res
    new = layer.events[n_before:]
    xn = float(np.max(np.abs(x)))
    vb, vr = qp.primal_violation(x)
    assert vb <= layer.primal_tol * (1.0 + xn), (vb, res.message)
    if res.ok:
        assert res.status == "optimal" and res.fallback is None and not new, new
        axn = float(np.max(np.abs(qp.A)) * xn) if qp.m else 0.0
        assert vr <= layer.primal_tol * (1.0 + axn), (vr, res.message)
        assert close(x, ref, tol), (layer.name, np.max(np.abs(x - ref)), tol, res.message)
        return True
    assert res.status in ("infeasible", "failed"), res.status
    assert res.fallback in FALLBACK_STAGES, res.fallback
    stages = [ev["stage"] for ev in new]
    first = FALLBACK_STAGES.index("drop_rows" if qp.m else "clipped_unconstrained")
    assert stages == list(FALLBACK_STAGES[first : first + len(stages)]), stages
    assert stages[-1] == res.fallback, (stages, res.fallback)
    for ev in new:
        assert set(ev) == {"t", "kind", "stage", "solver", "reason"}, ev
        assert ev["kind"] == "qp_fallback" and ev["solver"] == layer.name, ev
    assert new[0]["reason"].startswith(f"{layer.name}: "), new[0]["reason"]
    assert res.message.startswith(new[0]["reason"]), (res.message, new[0]["reason"])
    assert res.primal_violation == max(vb, vr)
    return False


def test_every_backend_is_classified():
    assert sorted(EXACT + ITERATIVE) == NAMES


# ---------------------------------------------------------------- building
def test_add_task_weight_forms_match_definition():
    rng = np.random.default_rng(1)
    A, b = rng.standard_normal((3, N)), rng.standard_normal(3)
    w = rng.uniform(0.5, 2.0, 3)
    Q = np.diag(w)
    ref_H, ref_g = A.T @ Q @ A, -A.T @ Q @ b
    # tolerances: the two forms of H, g differ by rounding, <= 4 eps (|A|^T Q |A|)_ij <= 1.5e-14
    # relative to each entry for this data (smallest entry 0.07), and the cost by ~eps |f|^2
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
    """Exact backends: solved, a KKT point (their own duals too), the bare backend gives the same
    answer, and daqp and quadprog agree to ``solver_tol``. proxsuite: solved or handled; when
    solved, within its stopping tolerance of the exact answer, and its duals satisfy the KKT
    conditions to that tolerance. (proxsuite reports a false "infeasible" on about 1 in 1200 of
    these problems; its answer is then a fallback, which the contract allows.)

    Thresholds on the exact backends' KKT residuals (1e-7 primal, 1e-7 scale stationarity, 1e-6
    with their duals) are >= 1e5 above their rounding (kappa(K) <= ~1e5 here: ~1e-11) and below
    the layer's own acceptance (``primal_tol = 1e-6``)."""
    qp = random_problem(100 * n_eq + seed, n_eq)
    xs = {}
    for name in EXACT:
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
        assert bare.status == "optimal", (name, bare.message)
        assert close(bare.x, res.x, solver_tol(name, qp, res.x)), name
    ref = xs["daqp"]
    assert close(xs["quadprog"], ref, solver_tol("quadprog", qp, ref)), xs["quadprog"] - ref
    for name in ITERATIVE:
        layer = SafeQPSolver(name)
        res = layer.solve(qp)
        if assert_solved_or_handled(res, layer, qp, ref, solver_tol(name, qp, ref)):
            # ProxQP stops at primal and dual residuals <= PROX_EPS (x10: recomputed here in
            # another order) and a duality gap <= PROX_EPS; with those residuals the gap is
            # sum_i |y_i| dist_i up to (|x|_1 + |y|_1) PROX_EPS, which bounds complementarity.
            k = qp.kkt(res.x, res.y_bounds, res.y_rows)
            assert k["primal_violation"] <= 10 * PROX_EPS, (name, k)
            assert k["stationarity"] <= 10 * PROX_EPS, (name, k)
            assert k["dual_sign_violation"] <= 10 * PROX_EPS, (name, k)
            y = np.concatenate((res.y_bounds, res.y_rows))
            prod = _complementarity_products(qp, res.x, res.y_bounds, res.y_rows)
            bound = PROX_EPS * (1.0 + np.sum(np.abs(res.x)) + np.sum(np.abs(y)))
            assert prod <= 10 * bound, (name, prod, bound)


def _complementarity_products(qp: QP, x, y_bounds, y_rows) -> float:
    """``sum_i |y_i| * (distance of x to the side y_i's sign selects)`` over bounds and rows."""
    total = 0.0
    for y, val, lo, hi in ((y_bounds, x, qp.lb, qp.ub), (y_rows, qp.A @ x, qp.lbA, qp.ubA)):
        free = lo == hi
        with np.errstate(invalid="ignore"):
            d_hi = np.where(np.isinf(hi), 0.0, np.abs(hi - val))
            d_lo = np.where(np.isinf(lo), 0.0, np.abs(val - lo))
        c = np.maximum(y, 0.0) * d_hi + np.maximum(-y, 0.0) * d_lo
        total += float(np.sum(np.where(free, 0.0, c)))
    return total


@pytest.mark.parametrize("name", NAMES)
def test_bounds_only_is_clip(name):
    rng = np.random.default_rng(7)
    v_eq = 3.0 * rng.standard_normal(N)
    lb, ub = -np.ones(N), np.ones(N)
    lb[0], ub[1] = -np.inf, np.inf
    qp = QP(N)
    qp.add_task(np.eye(N), v_eq)  # H = I, g = -v_eq
    qp.set_bounds(lb, ub)
    ref = np.clip(v_eq, lb, ub)
    layer = SafeQPSolver(name)
    res = layer.solve(qp)
    solved = assert_solved_or_handled(res, layer, qp, ref, solver_tol(name, qp, ref))
    assert solved or name in ITERATIVE, res.message


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("scale", [True, False])
def test_equality_problem_matches_kkt_system(name, scale):
    """x and the row duals against a direct solve of the KKT system. Tolerances from the KKT
    matrix the backend sees (``H / s`` with ``scale``): ``100 kappa eps`` (exact) plus, for
    proxsuite, its residual tolerance through ``||K^-1||`` (x10), the duals' scaled back by s."""
    rng = np.random.default_rng(3)
    M = rng.standard_normal((N, N))
    H, g = M @ M.T + np.eye(N), rng.standard_normal(N)
    E, e = rng.standard_normal((3, N)), rng.standard_normal(3)
    K = np.block([[H, E.T], [E, np.zeros((3, 3))]])
    sol = np.linalg.solve(K, np.concatenate((-g, e)))  # H x + g + E^T y = 0, E x = e
    qp = QP(N)
    qp.add_cost(H, g)
    qp.add_equality(E, e)
    s = float(np.max(np.abs(np.diag(H)))) if scale else 1.0
    Ks = np.block([[H / s, E.T], [E, np.zeros((3, 3))]])
    nK, nKinv = np.linalg.norm(Ks, np.inf), np.linalg.norm(np.linalg.inv(Ks), np.inf)
    tol = 100.0 * nK * nKinv * EPS
    tol_y = tol
    if name in ITERATIVE:
        tol += 10.0 * PROX_EPS * nKinv
        tol_y += 10.0 * PROX_EPS * nKinv * s
    layer = SafeQPSolver(name, scale=scale)
    res = layer.solve(qp)
    if assert_solved_or_handled(res, layer, qp, sol[:N], tol):
        assert close(res.y_rows, sol[N:], tol_y), res.y_rows - sol[N:]
    else:
        assert name in ITERATIVE, res.message


def test_quadprog_regularises_semidefinite_hessian():
    qp = QP(2)
    qp.add_cost(np.diag([1.0, 0.0]), [-2.0, 1.0])  # x2 only pushed by g: LP direction
    qp.set_bounds(-1.0, 1.0)
    res = get_solver("quadprog").solve(qp)
    assert res.status == "optimal" and "not positive definite" in res.message
    # the regularisation 1e-10 moves x1 by ~1e-10; the bound on x2 is hit exactly
    np.testing.assert_allclose(res.x, [1.0, -1.0], atol=1e-8)
    np.testing.assert_allclose(SafeQPSolver("daqp").solve(qp).x, [1.0, -1.0], atol=1e-8)


@pytest.mark.parametrize("formulation", ["normal", "factored"])
@pytest.mark.parametrize("max_iter", [1, 2])
def test_forced_non_convergence_is_noticed_and_handled(max_iter, formulation):
    """ProxQP tests convergence at the top of each outer iteration, so with ``max_iter <= 2`` it
    judges its starting point and at most one iterate. Here the row ``x1 + x2 <= -0.25`` is
    active with multiplier 9.25 and two bounds are active: the starting point (bounds and rows
    ignored) violates them by 9, and one proximal step leaves a violation ~ mu_in * 9.25 ~ 0.9
    (mu_in = 0.1 to start), far above 1e-9. The layer must notice, record it and fall back:
    drop_rows (the bounds-only problem may or may not converge in those iterations) and then,
    if needed, clipped_unconstrained; with H = I both give clip(b) = [1, -1, 0.5]."""
    qp = QP(3)
    b = np.array([10.0, -10.0, 0.5])
    qp.add_task(np.eye(3), b)
    qp.set_bounds(-1.0, 1.0)
    qp.add_inequality([1.0, 1.0, 0.0], upper=-0.25)
    qp.add_equality([0.0, 0.0, 1.0], 0.5)
    ref = SafeQPSolver("daqp").solve(qp)
    assert ref.ok
    np.testing.assert_allclose(ref.x, [0.75, -1.0, 0.5], atol=1e-12)
    layer = SafeQPSolver(ProxsuiteSolver(max_iter=max_iter), formulation=formulation)
    res = layer.solve(qp, t=0.75)
    assert not assert_solved_or_handled(res, layer, qp, ref.x, 0.0)
    assert res.status == "failed" and not res.ok
    assert "PROXQP_MAX_ITER_REACHED" in layer.events[0]["reason"]
    assert layer.events[0]["stage"] == "drop_rows"
    assert all(ev["t"] == 0.75 for ev in layer.events)
    # the bounds-only optimum: exact from the clip, or proxsuite's to ||K^-1|| PROX_EPS (K ~ I)
    np.testing.assert_allclose(res.x, np.clip(b, -1.0, 1.0), atol=10 * PROX_EPS)
    assert np.all(res.x >= qp.lb) and np.all(res.x <= qp.ub)


def test_proxsuite_accepts_exact_answers_of_large_costs():
    """Regression: H = I, |g| ~ 1e4, bounds inactive, so x = -g. The duality gap's terms
    are ~|g|^2 ~ 1e9 and its rounding ~1e-7 > 1e-9: with only an absolute gap tolerance ProxQP
    ran to its iteration limit on an exact answer for 5 of these 40 seeds, which ones depending
    on the BLAS kernels. The stopping test must accept an answer exact to rounding (dual residual
    ~eps |g| ~ 1e-11 < PROX_EPS; gap relative to its largest term ~1e-16 < 1e-13)."""
    for seed in range(40):
        rng = np.random.default_rng(seed)
        target = 1e4 * rng.standard_normal(N)
        qp = QP(N)
        qp.add_task(np.eye(N), target)
        qp.set_bounds(-10.0 * np.abs(target) - 1.0, 10.0 * np.abs(target) + 1.0)
        res = SafeQPSolver("proxsuite").solve(qp)
        assert res.ok, (seed, res.message)
        assert close(res.x, target, solver_tol("proxsuite", qp, target)), seed


def test_proxsuite_options_override_its_settings():
    """Options reach the library and override the wrapper's settings (a repeated keyword used to
    raise inside every solve, turning each into a "failed" result)."""
    qp = random_problem(1, n_eq=1)
    res = ProxsuiteSolver(eps_rel=1e-12, check_duality_gap=True).solve(qp)
    assert res.message.startswith("proxsuite: PROXQP_"), res.message


# ---------------------------------------------------------------- bad scaling
def _weighted_reference(F, f, E, e):
    """Minimiser of ||F v - f||^2 s.t. E v = e by null space + lstsq on the square-root form;
    also ``F Z`` (its conditioning sets the tolerances)."""
    vp = np.linalg.lstsq(E, e, rcond=None)[0]
    Z = np.linalg.svd(E)[2][E.shape[0] :].T
    w = np.linalg.lstsq(F @ Z, f - F @ vp, rcond=None)[0]
    return vp + Z @ w, F @ Z


def _impedance_problem(seed: int, a_vel: float):
    """Thesis-like cost: impedance task (3 rows, Q1 = 1e10) + velocity task (a_vel I, Q2 = I),
    3 equality rows (orientation hold), loose bounds (inactive at the optimum). Returns the
    problem, the reference and ``F Z`` (the square-root cost on the equalities' null space)."""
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
    ref, FZ = _weighted_reference(F, f, E, e)
    qp.set_bounds(-10.0 * (1.0 + np.abs(ref)), 10.0 * (1.0 + np.abs(ref)))
    return qp, ref, FZ


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize(
    ("name", "scale"),
    [("daqp", False), ("quadprog", False), ("quadprog", True), ("proxsuite", False)],
)
def test_badly_scaled_weights_normal_formulation(name, scale, seed):
    """Weights 1e10 / 1 (velocity task A = I): kappa(H) ~ 1e10-1e11, and (H, g) as given solves
    to ``20 kappa(H) eps`` relative (~1e-5): a backward-stable (Cholesky / LDL based) solve errs
    by ``kappa eps`` times a constant, and forming ``H = F^T F`` adds about as much; the
    worst-case constants ((3n + 1) n for Cholesky, Higham Thm 10.4) are not approached (< 4 on
    these seeds, also under 4-eps perturbations of H and g), 20 leaves 5x. Losing the velocity
    task would be an O(1) error.

    Not covered, on purpose: daqp with ``scale=True`` (its singularity tolerance is absolute,
    and after dividing by max|diag H| the small pivots, ~1e-10, fall near it: up to 1e-1
    relative error, reported optimal), and seeds where daqp's dual iterations take another path
    (e.g. 108 and 137 of range(200): 3 iterations, errors ~1e3 kappa eps, reported optimal).
    These seeds keep their 1-iteration path under 4-eps perturbations of H and g, i.e. on any
    BLAS. proxsuite's absolute dual-residual tolerance 1e-9 is below the rounding of ``H x + g``
    here (~eps |g| ~ 1e-6): it meets it only by chance, otherwise it stops at its iteration
    limit, which the layer handles."""
    qp, ref, _ = _impedance_problem(seed, a_vel=1.0)
    tol = 20.0 * np.linalg.cond(qp.H) * EPS
    if name in ITERATIVE:
        tol += 10.0 * PROX_EPS * kkt_norms(qp, ref)[1]
    layer = SafeQPSolver(name, scale=scale)
    res = layer.solve(qp)
    solved = assert_solved_or_handled(res, layer, qp, ref, tol)
    assert solved or name in ITERATIVE, res.message


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("a_vel", [1.0, 1e-3])
@pytest.mark.parametrize("name", NAMES)
def test_badly_scaled_weights_factored_formulation(name, a_vel, seed):
    """Weights 1e10 / 1, velocity task ``a_vel I``. With the thesis's ``a_vel = Ts = 1e-3`` the
    velocity term (Ts^2 = 1e-6 against 1e10) is below the rounding of H (kappa ~ 1e16), so the
    normal formulation cannot represent it; the factored one solves a least-squares problem with
    ``kappa(F Z)`` ~ 2e5 (a_vel = 1) or ~3e8 (a_vel = 1e-3).

    Tolerance: ``10 kappa(F Z) eps`` relative, the first-order error of a backward-stable
    least-squares solve, once for the code (QR) and once for the reference (SVD). (The general
    bound's ``kappa^2 tan(theta)`` term, ~1e-4 here, is a worst case over all perturbations; for
    these row-graded matrices, large rows first, the rounding of Householder QR is small row by
    row (Higham sec. 19.4) and the term does not arise: errors < 1e-6 kappa eps.) proxsuite adds its
    dual-residual tolerance mapped to x: ``x = v_p + Z R^-1 w`` and ``|dw| <= PROX_EPS`` (H = I,
    rows inactive), so ``|dx|_inf <= sqrt(k) PROX_EPS / sigma_min(F Z)`` (x10)."""
    qp, ref, FZ = _impedance_problem(seed, a_vel=a_vel)
    sv = np.linalg.svd(FZ, compute_uv=False)
    tol = 10.0 * (sv[0] / sv[-1]) * EPS
    if name in ITERATIVE:
        tol += 10.0 * np.sqrt(FZ.shape[1]) * PROX_EPS / sv[-1]
    layer = SafeQPSolver(name, formulation="factored")
    res = layer.solve(qp)
    solved = assert_solved_or_handled(res, layer, qp, ref, tol)
    assert solved or name in ITERATIVE, res.message
    assert "factored" in res.message


# ---------------------------------------------------------------- fallbacks
@pytest.mark.parametrize("name", NAMES)
def test_contradictory_equalities_drop_rows(name):
    """Contradictory equalities: the exact backends report it and drop_rows solves the bounds-only
    problem; proxsuite may also stop early on that one, and then clipped_unconstrained gives the
    same point (H = I). Tolerance: rounding (exact), or proxsuite's 1e-9 residuals with
    ``||K^-1|| <= 1`` (H = I, bound rows), x10."""
    qp = QP(3)
    qp.add_task(np.eye(3), [1.0, 5.0, -3.0])
    qp.set_bounds(-2.0, 2.0)
    qp.add_equality([[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]], [1.0, 2.0])
    layer = SafeQPSolver(name)
    res = layer.solve(qp, t=0.25)
    assert not assert_solved_or_handled(res, layer, qp, np.full(3, np.nan), 0.0)
    assert res.status in ("infeasible", "failed")
    np.testing.assert_allclose(res.x, [1.0, 2.0, -2.0], atol=10 * PROX_EPS)  # bounds-only optimum
    stages = [ev["stage"] for ev in layer.events]
    if name in EXACT:
        assert res.fallback == "drop_rows" and stages == ["drop_rows"]
    else:
        assert stages in (["drop_rows"], ["drop_rows", "clipped_unconstrained"])
    assert layer.events[0] == {
        "t": 0.25,
        "kind": "qp_fallback",
        "stage": "drop_rows",
        "solver": name,
        "reason": layer.events[0]["reason"],
    }


@pytest.mark.parametrize("name", NAMES)
def test_crossed_bounds_give_clipped_unconstrained_with_midpoint(name):
    """Crossed bounds are "infeasible" before any library call (deterministic for every backend)."""
    qp = QP(3)
    qp.add_task(np.eye(3), [1.0, 5.0, -3.0])
    qp.set_bounds([-1.0, 3.0, -1.0], [1.0, 2.0, 1.0])  # lb > ub on the second variable
    qp.add_inequality([1.0, 0.0, 0.0], upper=0.5)
    layer = SafeQPSolver(name)
    res = layer.solve(qp, t=1.0)
    assert res.fallback == "clipped_unconstrained" and res.status == "infeasible"
    np.testing.assert_allclose(res.x, [1.0, 2.5, -1.0], atol=1e-12)  # lstsq with H = I, clipped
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
