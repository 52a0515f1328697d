import importlib.util
from pathlib import Path

import numpy as np
import pytest

from opspace.robots import load_robot


@pytest.fixture(scope="session")
def yumi():
    return load_robot("yumi_left")


@pytest.fixture(scope="session")
def planar():
    return load_robot("planar2")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_state(model, rng, scale=1.0):
    lo, hi = model.q_min, model.q_max
    q = rng.uniform(np.maximum(lo, -2.0), np.minimum(hi, 2.0))
    qd = scale * rng.uniform(-1.0, 1.0, model.n)
    return q, qd


def run_cached(name, *overrides):
    """(result, metrics, built) of a scenario run, cached per session (shared with the
    claims, :func:`opspace.studies.claims.run`)."""
    from opspace.studies.claims import run

    return run(name, *overrides)


def joint_limit_states(L, q_min, q_max, seed: int = 11):
    """States (q, qd) for the joint-limit bounds' bit-for-bit tests: 3000 random ones inside
    and up to 0.2 rad beyond the limits, at the limits to 1e-12 every fifth, speeds over
    three decades; then nan and +-inf in q or qd (``L``: the JointLimits tested)."""
    rng = np.random.default_rng(seed)
    n = len(q_min)
    states = []
    for k in range(3000):
        q = rng.uniform(q_min - 0.2, q_max + 0.2)
        qd = rng.uniform(-1, 1, n) * rng.choice([0.01, 1.0, 3.0, 10.0])
        if k % 5 == 0:
            q = np.where(rng.random(n) < 0.5, L.q_max, L.q_min) + rng.choice(
                [0.0, 1e-12, -1e-12], n)
        states.append((q, qd))
    for v in (np.nan, np.inf, -np.inf):
        x = np.array([v, 0.0, 0.1, -0.1, v, 1.0, -1.0])[:n]
        states += [(np.zeros(n), x), (x, np.zeros(n))]
    return states


def weighted_factor(rows):
    """``(F, f)`` of weighted rows ``[(task, A, b), ...]``: ``sqrt(w) A`` and ``sqrt(w) b``
    stacked in their order (``task.weight`` scalar or per row), the weighted problem's cost
    ``||F v - f||^2``."""
    w = [np.sqrt(np.broadcast_to(np.asarray(t.weight, dtype=float), (len(b),)))
         for t, _, b in rows]
    return (np.vstack([wi[:, None] * A for wi, (_, A, _) in zip(w, rows, strict=True)]),
            np.concatenate([wi * b for wi, (_, _, b) in zip(w, rows, strict=True)]))


def stacked_rows(rows, n):
    """``(E, e)`` of rows ``[(obj, A, b), ...]`` stacked (none: ``(0, n)``, ``(0,)``)."""
    if not rows:
        return np.zeros((0, n)), np.zeros(0)
    return np.vstack([A for _, A, _ in rows]), np.concatenate([b for _, _, b in rows])


def exact_weighted_optimum(F, f, E, e, active, lb, ub):
    """The weighted problem's ``min 1/2 ||F v - f||^2, E v = e`` with the bounds ``active``
    (``((joint, "lower"|"upper"), ...)``) held as equalities, solved in exact rational
    arithmetic (:mod:`fractions`, Gauss-Jordan on the KKT system of the floats' exact
    values): the reference for the closed form of step 2, free of rounding, where any
    floating-point reference loses the light rows under the 1e16 spread of weights.
    Returns ``(v, certified)``: ``v`` (n,) rounded to floats; ``certified`` whether it is
    the bounded problem's optimum by its KKT conditions, exactly: every bound met and each
    active bound's multiplier of the right sign (a lower bound's ``<= 0``, an upper's
    ``>= 0`` for ``grad + Ea^T nu = 0``), each to 1e-12 of its scale."""
    from fractions import Fraction as Fr

    F, f, E, e = (np.asarray(a, dtype=float) for a in (F, f, E, e))
    n = F.shape[1]
    rows = [list(map(Fr, r)) for r in E.reshape(-1, n)] + [
        [Fr(1) if j == i else Fr(0) for j in range(n)] for i, _ in active]
    rhs = list(map(Fr, e.reshape(-1))) + [Fr(lb[i] if s == "lower" else ub[i]) for i, s in active]
    k = len(rows)
    Fq = [list(map(Fr, r)) for r in F]
    fq = list(map(Fr, f))
    H = [[sum(Fq[p][i] * Fq[p][j] for p in range(len(Fq))) for j in range(n)]
         for i in range(n)]
    g = [sum(Fq[p][i] * fq[p] for p in range(len(Fq))) for i in range(n)]
    N = n + k  # [H Ea^T; Ea 0] [v; nu] = [F^T f; ea]
    A = [H[i] + [rows[j][i] for j in range(k)] + [g[i]] for i in range(n)]
    A += [rows[j] + [Fr(0)] * k + [rhs[j]] for j in range(k)]
    for c in range(N):
        p = next((r for r in range(c, N) if A[r][c] != 0), None)
        if p is None:
            raise ValueError("singular KKT system: the active set is not independent")
        A[c], A[p] = A[p], A[c]
        piv = A[c][c]
        A[c] = [a / piv for a in A[c]]
        for r in range(N):
            if r != c and A[r][c] != 0:
                m = A[r][c]
                A[r] = [a - m * b for a, b in zip(A[r], A[c], strict=True)]
    sol = [A[i][N] for i in range(N)]
    v, nu = sol[:n], sol[n:]
    vf = np.array([float(x) for x in v])
    ok = True
    if lb is not None:  # to 1e-12 of the scale: a bound touched, a multiplier at zero
        tol_v = Fr(1e-12 * (1.0 + float(np.abs(vf).max())))
        ok = all(Fr(lb[i]) - tol_v <= v[i] <= Fr(ub[i]) + tol_v for i in range(n))
        k0 = k - len(active)
        tol_nu = Fr(1e-12 * (1.0 + max((abs(float(x)) for x in nu), default=0.0)))
        for j, (_, side) in enumerate(active):
            ok = ok and ((nu[k0 + j] <= tol_nu) if side == "lower" else (nu[k0 + j] >= -tol_nu))
    return vf, ok


def tool_module(name: str):
    """The module of ``tools/NAME.py`` (a script, not a package), loaded afresh."""
    path = Path(__file__).resolve().parents[1] / "tools" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
