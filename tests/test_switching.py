"""Switching functions against their definitions (2.10)-(2.13), (4.21)."""

import numpy as np
import pytest

from opspace.control.switching import (
    SWITCHING_NAMES,
    Saturation,
    Sigmoid,
    Sign,
    SuperTwisting,
    make_switching,
)
from opspace.core.errors import UnknownNameError

S = np.array([-1.0, -0.1, 0.0, 0.05, 0.3, 2.0])


def test_sign():
    np.testing.assert_array_equal(Sign(2.0)(S), -2.0 * np.sign(S))


def test_saturation_is_linear_inside_the_band_and_sign_outside():
    f = Saturation(2.0, 0.2)
    u = f(S)
    inside = np.abs(S) < 0.2
    np.testing.assert_allclose(u[inside], -2.0 * S[inside] / 0.2)
    np.testing.assert_allclose(u[~inside], -2.0 * np.sign(S[~inside]))
    # continuity at the band edge (the erratum: not sgn inside the band)
    np.testing.assert_allclose(f(np.array([0.2 - 1e-12, 0.2 + 1e-12])), [-2.0, -2.0],
                               atol=1e-10)


def test_sigmoid():
    np.testing.assert_allclose(Sigmoid(3.0, 0.1)(S), -3.0 * S / (0.1 + np.abs(S)))


def test_orders_of_smoothness_toward_sign():
    """As delta -> 0 saturation and sigmoid tend to sign (away from 0)."""
    s = np.array([-0.5, 0.5])
    for f in (Saturation(1.0, 1e-9), Sigmoid(1.0, 1e-9)):
        np.testing.assert_allclose(f(s), -np.sign(s), atol=1e-8)


def test_super_twisting_law_and_state():
    k1, k2, Ts = np.array([2.0, 3.0]), np.array([1.5, 0.5]), 0.01
    sta = SuperTwisting(k1, k2, Ts)
    s1, s2 = np.array([0.25, -0.04]), np.array([-0.09, 0.16])
    u1 = sta(s1)
    np.testing.assert_allclose(u1, -k1 * np.sqrt(np.abs(s1)) * np.sign(s1))  # w0 = 0
    w1 = -Ts * k2 * np.sign(s1)
    u2 = sta(s2)
    np.testing.assert_allclose(u2, -k1 * np.sqrt(np.abs(s2)) * np.sign(s2) + w1)
    sta.reset()
    np.testing.assert_allclose(sta(s1), u1)


def test_smoothed_sta_uses_sigmoid_and_W_parametrisation():
    W = np.array([100.0, 20.0])
    sta = SuperTwisting.from_W(3.5, 2.5, W, 0.001, smooth=True, delta=0.1)
    np.testing.assert_allclose(sta.k1, 3.5 * np.sqrt(W))
    np.testing.assert_allclose(sta.k2, 2.5 * np.sqrt(W))
    s = np.array([0.3, -0.02])
    f = s / (0.1 + np.abs(s))
    np.testing.assert_allclose(sta(s), -sta.k1 * np.sqrt(np.abs(s)) * f)
    np.testing.assert_allclose(sta.w, -0.001 * sta.k2 * f)


def test_sta_converges_in_finite_time_on_a_perturbed_integrator():
    """sigma' = u + p(t), |p'| <= 1: the STA drives sigma to ~0 (|sigma| < 1e-4) in finite
    time despite the perturbation, where the integral term w learns -p."""
    Ts = 1e-4
    sta = SuperTwisting.from_W(1.5, 1.1, 4.0, Ts)  # k1 = 3, k2 = 2.2 > L = 1
    s, hist = np.array([1.0]), []
    for k in range(int(6.0 / Ts)):
        p = 0.5 * np.sin(k * Ts)  # |p'| <= 0.5
        s = s + Ts * (sta(s) + p)
        hist.append(abs(s[0]))
    hist = np.array(hist)
    t_conv = np.argmax(hist < 1e-4) * Ts
    assert 0 < t_conv < 4.0
    assert hist[int(4.5 / Ts):].max() < 1e-3


def test_unknown_name_lists_known():
    with pytest.raises(UnknownNameError, match="sigmoid"):
        make_switching("tanh", 2, 0.001)


def test_each_law_declares_its_compiled_code_and_a_users_own_law_has_none():
    for name in SWITCHING_NAMES:
        assert make_switching(name, 3, 0.001).code == SWITCHING_NAMES.index(name)

    class Half(Sign):  # its own __call__: Python evaluates it
        def __call__(self, sigma, dt=None):
            return 0.5 * super().__call__(sigma, dt)

    class Renamed(Sign):  # the sign law itself under another name: still compiled
        name = "renamed"

    assert Half(1.0).code is None and Renamed(1.0).code == SWITCHING_NAMES.index("sign")
    np.testing.assert_allclose(Half(2.0)(S), -np.sign(S))


def test_scalar_gains_broadcast_and_the_sta_state_takes_the_shape_of_sigma():
    sta = SuperTwisting(2.0, 1.0, 0.01)
    s = np.array([0.25, -0.04, 0.0])
    np.testing.assert_allclose(sta(s), -2.0 * np.sqrt(np.abs(s)) * np.sign(s))
    assert sta.w.shape == (3,) and sta.has_f_prev
    np.testing.assert_allclose(sta.w, -0.01 * np.sign(s))
    sta.reset()
    assert not sta.has_f_prev and not sta.w.any()
