"""The generic chain predictor against the thesis's closed forms and true future states."""

import numpy as np
import pytest

from opspace.control.predictor import ChainPredictor

Ts = 0.004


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
    np.testing.assert_allclose(out[2], qd + Ts * v[-2] + Ts * v[-1], atol=1e-15)      # 3.5a
    np.testing.assert_allclose(out[1], q + 2 * Ts * qd + Ts**2 * v[-2], atol=1e-15)   # 3.5b
    np.testing.assert_allclose(out[0], iq + 2 * Ts * q + Ts**2 * qd, atol=1e-15)      # 3.5c


def test_closed_forms_5_18_r2_d4(rng):
    p, z, v = _setup(2, 4, False, rng)
    q, qd = z
    out = p.predict(z)
    np.testing.assert_allclose(out[1], qd + Ts * (v[-4] + v[-3] + v[-2] + v[-1]), atol=1e-15)
    np.testing.assert_allclose(out[0], q + 4 * Ts * qd + Ts**2 * (3 * v[-4] + 2 * v[-3] + v[-2]),
                               atol=1e-15)


def test_closed_forms_5_27_r3_d2(rng):
    p, z, v = _setup(3, 2, False, rng)
    q, qd, qdd = z
    out = p.predict(z)
    np.testing.assert_allclose(out[2], qdd + Ts * (v[-2] + v[-1]), atol=1e-15)
    np.testing.assert_allclose(out[1], qd + 2 * Ts * qdd + Ts**2 * v[-2], atol=1e-15)
    np.testing.assert_allclose(out[0], q + 2 * Ts * qd + Ts**2 * qdd, atol=1e-15)


def test_closed_forms_5_28_r3_d4(rng):
    p, z, v = _setup(3, 4, False, rng)
    q, qd, qdd = z
    out = p.predict(z)
    np.testing.assert_allclose(out[2], qdd + Ts * (v[-4] + v[-3] + v[-2] + v[-1]), atol=1e-15)
    np.testing.assert_allclose(out[1], qd + 4 * Ts * qdd
                               + Ts**2 * (3 * v[-4] + 2 * v[-3] + v[-2]), atol=1e-15)
    np.testing.assert_allclose(out[0], q + 4 * Ts * qd + 6 * Ts**2 * qdd
                               + Ts**3 * (3 * v[-4] + v[-3]), atol=1e-15)


@pytest.mark.parametrize("r, d, integral", [(2, 2, True), (2, 5, False), (3, 4, True)])
def test_predicts_a_delayed_euler_chain_exactly(rng, r, d, integral):
    """Simulate z(k+1) = A z(k) + B v(k-d): the prediction made at k equals z(k+d)."""
    n = 2
    p = ChainPredictor(n, r, d, Ts, integral=integral)
    z = rng.standard_normal((p.L, n))
    cmds = rng.standard_normal((60, n))
    hist, preds = [z], {}
    for k in range(50):
        preds[k + d] = p.predict(hist[k])
        p.push(cmds[k])
        u = cmds[k - d] if k >= d else np.zeros(n)  # what reaches the chain now
        hist.append(p.step(hist[k], u))
    for k in range(d, 50):
        np.testing.assert_allclose(preds[k], hist[k], atol=1e-12)


def test_continuous_chain_zoh_exact_and_euler_first_order(rng):
    """A continuous double integrator with a zero-order-held, d-step-delayed input: 'zoh'
    predicts it to round-off; 'euler' errs by the discretisation: over the d-step horizon its
    error is O(Ts^2) for fixed d (halving Ts quarters it)."""
    d = 3

    def run(method, Ts_):
        p = ChainPredictor(1, 2, d, Ts_, integral=True, method=method)
        exact = ChainPredictor(1, 2, 0, Ts_, integral=True, method="zoh")  # true plant
        z = np.array([[0.1], [0.2], [-0.3]])
        hist, errs, buf = [z], [], []
        cmds = np.sin(np.arange(200) * 0.05)[:, None]
        for k in range(150):
            pred = p.predict(hist[k])
            buf.append((k + d, pred))
            p.push(cmds[k])
            u = cmds[k - d] if k >= d else np.zeros(1)
            hist.append(exact.step(hist[k], u))
        for kk, pred in buf:
            if kk < len(hist):
                errs.append(np.abs(pred - hist[kk]).max())
        return max(errs)

    assert run("zoh", 0.01) < 1e-13
    e1, e2 = run("euler", 0.01), run("euler", 0.005)
    assert e1 > 1e-6 and 3.0 < e1 / e2 < 5.0


def test_no_delay_is_identity(rng):
    p = ChainPredictor(3, 2, 0, Ts)
    z = rng.standard_normal((2, 3))
    p.push(np.ones(3))
    np.testing.assert_array_equal(p.predict(z), z)
