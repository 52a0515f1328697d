"""The generic chain predictor against the thesis's closed forms and true future states.

The true future states come from simulations written here, independent of the code under test:
the forward-Euler recursion of the delayed chain written out, and the continuous chain
integrated by ``scipy.integrate.solve_ivp`` with the held, delayed input; the ZOH matrices are
checked against ``scipy.linalg.expm`` of the augmented continuous matrix (Van Loan).
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from opspace.control.predictor import ChainPredictor

Ts = 0.004
#: closed forms vs the predictor: both are sums of <= d + 2 terms of size <= ~5 (standard normal
#: data) in different orders, so they differ by a few ulps (ulp(8) = 1.8e-15); the smallest
#: term checked (Ts^3 v ~ 6e-8 |v|) is ~3e6 times larger
ATOL_CLOSED = 2e-14


def _setup(r, d, integral, rng, n=3):
    p = ChainPredictor(n, r, d, Ts, integral=integral)
    vs = rng.standard_normal((d, n))  # v(k-d) ... v(k-1)
    for v in vs:
        p.push(v)
    z = rng.standard_normal((r + int(integral), n))
    return p, z, {-(d - i): vs[i] for i in range(d)}  # v[-j] = v(k-j)


def test_closed_forms_3_5_r2_d2_with_integral(rng):
    p, z, v = _setup(2, 2, True, rng)
    iq, q, qd = z
    out = p.predict(z)
    np.testing.assert_allclose(out[2], qd + Ts * v[-2] + Ts * v[-1], atol=ATOL_CLOSED)      # 3.5a
    np.testing.assert_allclose(out[1], q + 2 * Ts * qd + Ts**2 * v[-2], atol=ATOL_CLOSED)   # 3.5b
    np.testing.assert_allclose(out[0], iq + 2 * Ts * q + Ts**2 * qd, atol=ATOL_CLOSED)      # 3.5c


def test_closed_forms_5_18_r2_d4(rng):
    p, z, v = _setup(2, 4, False, rng)
    q, qd = z
    out = p.predict(z)
    np.testing.assert_allclose(out[1], qd + Ts * (v[-4] + v[-3] + v[-2] + v[-1]), atol=ATOL_CLOSED)
    np.testing.assert_allclose(out[0], q + 4 * Ts * qd + Ts**2 * (3 * v[-4] + 2 * v[-3] + v[-2]),
                               atol=ATOL_CLOSED)


def test_closed_forms_5_27_r3_d2(rng):
    p, z, v = _setup(3, 2, False, rng)
    q, qd, qdd = z
    out = p.predict(z)
    np.testing.assert_allclose(out[2], qdd + Ts * (v[-2] + v[-1]), atol=ATOL_CLOSED)
    np.testing.assert_allclose(out[1], qd + 2 * Ts * qdd + Ts**2 * v[-2], atol=ATOL_CLOSED)
    np.testing.assert_allclose(out[0], q + 2 * Ts * qd + Ts**2 * qdd, atol=ATOL_CLOSED)


def test_closed_forms_5_28_r3_d4(rng):
    p, z, v = _setup(3, 4, False, rng)
    q, qd, qdd = z
    out = p.predict(z)
    np.testing.assert_allclose(out[2], qdd + Ts * (v[-4] + v[-3] + v[-2] + v[-1]), atol=ATOL_CLOSED)
    np.testing.assert_allclose(out[1], qd + 4 * Ts * qdd
                               + Ts**2 * (3 * v[-4] + 2 * v[-3] + v[-2]), atol=ATOL_CLOSED)
    np.testing.assert_allclose(out[0], q + 4 * Ts * qd + 6 * Ts**2 * qdd
                               + Ts**3 * (3 * v[-4] + v[-3]), atol=ATOL_CLOSED)


def _euler_chain_truth(z0, cmds, delay, steps, Ts_):
    """Forward Euler of the chain x^(r) = v with the input ``delay`` steps late, written out:
    ``z_i(k+1) = z_i(k) + Ts z_{i+1}(k)``, top state ``+ Ts v(k - delay)`` (0 before k = delay).
    Returns the states z(0) ... z(steps)."""
    L = z0.shape[0]
    z = np.array(z0, dtype=float)
    hist = [z.copy()]
    for k in range(steps):
        u = cmds[k - delay] if k >= delay else np.zeros(z.shape[1])
        new = np.empty_like(z)
        for i in range(L - 1):
            new[i] = z[i] + Ts_ * z[i + 1]
        new[L - 1] = z[L - 1] + Ts_ * u
        z = new
        hist.append(z.copy())
    return hist


def _prediction_errors(p, hist, cmds, steps):
    """Max |prediction made at k - z(k + p.d)| over k, feeding ``p`` the true states."""
    errs = []
    for k in range(steps):
        pred = p.predict(hist[k])
        p.push(cmds[k])
        if k + p.d < len(hist):
            errs.append(np.abs(pred - hist[k + p.d]).max())
    return max(errs)


@pytest.mark.parametrize("r, d, integral", [(2, 2, True), (2, 5, False), (3, 4, True)])
def test_predicts_a_delayed_euler_chain_exactly(rng, r, d, integral):
    """Simulate z(k+1) = A z(k) + B v(k-d) by the Euler recursion written out: the prediction made
    at k equals z(k+d) up to rounding (same operations, possibly in another order: ~1e-15 on
    values O(1)-O(10) over 50 steps; 1e-12). A predictor assuming a delay off by one misses it
    (by ~1e-2 here: the wrong commands, ~Ts |v| per step), which this comparison detects."""
    n, steps = 2, 50
    L = r + int(integral)
    z0 = rng.standard_normal((L, n))
    cmds = rng.standard_normal((60, n))
    hist = _euler_chain_truth(z0, cmds, d, steps, Ts)
    p = ChainPredictor(n, r, d, Ts, integral=integral)
    assert p.L == L
    assert _prediction_errors(p, hist, cmds, steps) <= 1e-12
    for d_wrong in (d - 1, d + 1):  # the comparison fails for a wrong delay
        wrong = ChainPredictor(n, r, d_wrong, Ts, integral=integral)
        assert _prediction_errors(wrong, hist, cmds, steps) > 1e-5, d_wrong


def _augmented_chain(L):
    """The continuous chain z' = Ac z + Bc u (z_i' = z_{i+1}, top z' = u) as the Van Loan block
    matrix ``[[Ac, Bc], [0, 0]]``, whose exponential times Ts is ``[[Ad, Bd], [0, 1]]``."""
    M = np.zeros((L + 1, L + 1))
    M[np.arange(L), np.arange(1, L + 1)] = 1.0
    return M


@pytest.mark.parametrize("Ts_", [Ts, 0.01, 0.5])
@pytest.mark.parametrize("r, integral", [(1, False), (2, False), (2, True), (3, False), (3, True)])
def test_zoh_matrices_are_the_exact_discretisation(r, integral, Ts_):
    """``A``, ``Bv`` of method "zoh" against ``expm`` of the augmented matrix. M is nilpotent
    (M^(L+1) = 0), so expm's Pade approximant (degree >= 3, error O(M^7)) is exact in exact
    arithmetic and the entries (all >= 0, no cancellation) carry a few ulps of rounding:
    rtol 1e-13 (~450 eps), no atol, so that even Ts^4/24 ~ 1e-11 is checked to 13 digits."""
    p = ChainPredictor(2, r, 3, Ts_, integral=integral, method="zoh")
    L = p.L
    E = expm(_augmented_chain(L) * Ts_)
    np.testing.assert_array_equal(p.A == 0.0, E[:L, :L] == 0.0)  # same zero pattern
    np.testing.assert_allclose(p.A, E[:L, :L], rtol=1e-13, atol=0.0)
    np.testing.assert_allclose(p.Bv, E[:L, L], rtol=1e-13, atol=0.0)
    np.testing.assert_allclose(E[L], np.eye(L + 1)[L], rtol=0.0, atol=1e-15)  # [0, 1] row


def _continuous_chain_truth(z0, cmds, delay, steps, Ts_):
    """The continuous chain (``_augmented_chain``) integrated by solve_ivp (DOP853), the input
    ``cmds[k - delay]`` held on [k Ts, (k+1) Ts) (0 before k = delay). On each interval the
    solution is a polynomial of degree <= L <= 3 in t and DOP853 (order 8) reproduces it: for
    this linear ODE one step maps y to R(hM) y with R the Taylor polynomial of exp to degree
    >= 8, equal to exp(hM) as M^(L+1) = 0; so only rounding remains (~eps per step)."""
    L, n = z0.shape
    M = _augmented_chain(L)

    def rhs(t, y):
        return (M @ y.reshape(L + 1, n)).ravel()

    z = np.array(z0, dtype=float)
    hist = [z.copy()]
    for k in range(steps):
        u = cmds[k - delay] if k >= delay else np.zeros(n)
        y0 = np.vstack((z, u[None, :])).ravel()  # augmented state [z; u], u' = 0
        sol = solve_ivp(rhs, (0.0, Ts_), y0, method="DOP853", rtol=1e-13, atol=1e-15)
        assert sol.success
        z = sol.y[:, -1].reshape(L + 1, n)[:L]
        hist.append(z.copy())
    return hist


def test_continuous_chain_zoh_exact_and_euler_first_order():
    """A continuous double integrator with a zero-order-held, d-step-delayed input, integrated
    independently (solve_ivp): 'zoh' predicts it to rounding (150 steps of values O(1): ~1e-14;
    1e-12), a delay off by one misses it (by ~1e-3 here); 'euler' errs by the
    discretisation: over the d-step horizon its error is O(Ts^2) for fixed d (halving Ts
    quarters it)."""
    d, steps = 3, 150
    z0 = np.array([[0.1], [0.2], [-0.3]])
    cmds = np.sin(np.arange(200) * 0.05)[:, None]
    truth = {T: _continuous_chain_truth(z0, cmds, d, steps, T) for T in (0.01, 0.005)}

    def err(method, Ts_, d_model=d):
        p = ChainPredictor(1, 2, d_model, Ts_, integral=True, method=method)
        return _prediction_errors(p, truth[Ts_], cmds, steps)

    assert err("zoh", 0.01) < 1e-12
    assert err("zoh", 0.005) < 1e-12
    for d_wrong in (d - 1, d + 1):
        assert err("zoh", 0.01, d_wrong) > 1e-6, d_wrong
    e1, e2 = err("euler", 0.01), err("euler", 0.005)
    assert e1 > 1e-6 and 3.0 < e1 / e2 < 5.0


def test_no_delay_is_identity(rng):
    p = ChainPredictor(3, 2, 0, Ts)
    z = rng.standard_normal((2, 3))
    p.push(np.ones(3))
    np.testing.assert_array_equal(p.predict(z), z)
