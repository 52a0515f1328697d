"""Linear outer loop on the triple integrator (thesis 5.15-5.17) against closed
forms, scipy.signal.place_poles and numpy.roots, and a simulated closed loop.
Equations: docs/equations.md §11.5."""

import numpy as np
import pytest
from scipy.signal import place_poles

from opspace.control.outer_loop import (
    A_TRIPLE,
    B_TRIPLE,
    K_CARE_THESIS,
    Q_CARE_THESIS,
    R_CARE_THESIS,
    LinearOuterLoop,
    care_gains,
    closed_loop_poles,
    is_hurwitz,
    pole_gains,
)


@pytest.mark.parametrize("q_weights, r", [((1.0, 0.0, 0.0), 1.0), ((1.6e7, 0.0, 4800.0), 1.0),
                                          ((100.0, 10.0, 1.0), 0.5), ((3.0, 7.0, 2.0), 4.0),
                                          ((1e4, 0.0, 0.0), 1e-2)])
def test_care_gains_satisfy_the_closed_form_lqr_relations(q_weights, r):
    """For a chain of integrators: k0^2 = q0/r, k1^2 = q1/r + 2 k0 k2, k2^2 = q2/r + 2 k1
    (the diagonal entries of the Riccati equation), and the closed loop is stable."""
    k0, k1, k2 = care_gains(q_weights, r)
    q0, q1, q2 = q_weights
    np.testing.assert_allclose(k0**2, q0 / r, rtol=1e-9)
    np.testing.assert_allclose(k1**2, q1 / r + 2 * k0 * k2, rtol=1e-9)
    np.testing.assert_allclose(k2**2, q2 / r + 2 * k1, rtol=1e-9)
    assert is_hurwitz(k0, k1, k2)
    # A - B K has the roots of s^3 + k2 s^2 + k1 s + k0 as eigenvalues
    eig = np.linalg.eigvals(A_TRIPLE - B_TRIPLE @ np.array([[k0, k1, k2]]))
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(
        np.roots([1.0, k2, k1, k0])), rtol=1e-6)
    assert np.all(closed_loop_poles((k0, k1, k2)).real < 0)


def test_output_weight_gives_butterworth_not_the_thesis_gains():
    """Q = C^T C, C = [1, 0, 0]: the Butterworth polynomial (s + 1)(s^2 + s + 1); scaled,
    (w^3, 2 w^2, 2 w): never (4000, 800, 80)."""
    np.testing.assert_allclose(care_gains((1.0, 0.0, 0.0)), (1.0, 2.0, 2.0), rtol=1e-9)
    rho = 4000.0**2
    w = rho ** (1 / 6)
    k = care_gains((rho, 0.0, 0.0))
    np.testing.assert_allclose(k, (w**3, 2 * w**2, 2 * w), rtol=1e-9)
    assert abs(k[1] - 800.0) > 200.0


def test_thesis_gains_reproduced_from_their_weights():
    k = care_gains(Q_CARE_THESIS, R_CARE_THESIS)
    np.testing.assert_allclose(k, K_CARE_THESIS, rtol=1e-9)
    # the same with Q and R scaled together
    np.testing.assert_allclose(care_gains(np.multiply(Q_CARE_THESIS, 3.0), 3.0),
                               K_CARE_THESIS, rtol=1e-9)
    p = closed_loop_poles(K_CARE_THESIS)
    np.testing.assert_allclose(np.prod(-p).real, 4000.0, rtol=1e-12)
    fast, pair = p[2], p[:2]
    np.testing.assert_allclose(fast, -69.28704239, rtol=1e-8)
    np.testing.assert_allclose(pair, [-5.3564788 - 5.38878344j, -5.3564788 + 5.38878344j],
                               rtol=1e-8)
    wn = abs(pair[0])
    np.testing.assert_allclose([wn, -pair[0].real / wn], [7.598, 0.705], atol=1e-3)


@pytest.mark.parametrize("poles", [(-1.0, -2.0, -3.0), (-69.28704239, -5.3564788 + 5.38878344j,
                                                        -5.3564788 - 5.38878344j),
                                   (-5.0, -5.0, -50.0), (-0.1, -4 + 3j, -4 - 3j)])
def test_pole_gains_round_trip_and_match_place_poles(poles):
    k = pole_gains(poles)
    np.testing.assert_allclose(np.sort_complex(closed_loop_poles(k)),
                               np.sort_complex(np.array(poles, dtype=complex)),
                               rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(np.sort_complex(np.roots([1.0, k[2], k[1], k[0]])),
                               np.sort_complex(np.array(poles, dtype=complex)),
                               rtol=1e-6, atol=1e-9)
    if len(set(poles)) == 3:  # place_poles refuses a repeated pole beyond rank(B) = 1
        K = place_poles(A_TRIPLE, B_TRIPLE, np.array(poles)).gain_matrix[0]
        np.testing.assert_allclose(K, k, rtol=1e-8)


def test_thesis_gains_from_their_poles():
    np.testing.assert_allclose(pole_gains(closed_loop_poles(K_CARE_THESIS)), K_CARE_THESIS,
                               rtol=1e-12)


def test_bad_gains_and_poles_are_refused():
    with pytest.raises(ValueError, match="negative real part"):
        pole_gains((-1.0, -2.0, 0.5))
    with pytest.raises(ValueError, match="conjugate"):
        pole_gains((-1.0, -2.0 + 1j, -2.0 + 1j))
    with pytest.raises(ValueError, match="3"):
        pole_gains((-1.0, -2.0))
    with pytest.raises(ValueError, match="q0 > 0"):
        care_gains((0.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="r ="):
        care_gains((1.0, 0.0, 0.0), r=0.0)
    with pytest.raises(ValueError, match="Hurwitz"):
        LinearOuterLoop(4000.0, 10.0, 80.0)  # k1 k2 = 800 < k0
    with pytest.raises(ValueError, match=r"\(3, n\)"):
        LinearOuterLoop(*K_CARE_THESIS).jerk(np.zeros((2, 4)), np.zeros((2, 4)))


def test_jerk_is_the_linear_law():
    rng = np.random.default_rng(0)
    k0, k1, k2 = np.array([4000.0, 1.0]), np.array([800.0, 2.0]), np.array([80.0, 2.0])
    loop = LinearOuterLoop(k0, k1, k2)
    z_ref, z, ff = rng.standard_normal((3, 2)), rng.standard_normal((3, 2)), rng.standard_normal(2)
    e = z_ref - z
    np.testing.assert_allclose(loop.jerk(z_ref, z, ff), ff + k0 * e[0] + k1 * e[1] + k2 * e[2])
    np.testing.assert_allclose(loop.jerk(z_ref, z), k0 * e[0] + k1 * e[1] + k2 * e[2])


@pytest.mark.parametrize("loop", [LinearOuterLoop(*K_CARE_THESIS),
                                  LinearOuterLoop.from_care((1.0, 0.0, 0.0)),
                                  LinearOuterLoop.from_poles((-3.0, -4.0, -5.0))])
def test_closed_loop_converges_to_a_constant_reference(loop):
    """Forward-Euler triple integrator qddd = v from a random state: z -> (q_ref, 0, 0).
    Step ``0.05 / |fastest pole|`` (|1 + h p| < 1 for every pole: Euler is stable, and
    within 0.2% of exp(h p) per step), for 20 time constants of the slowest pole."""
    p = closed_loop_poles((loop.k0, loop.k1, loop.k2))
    h, T = 0.05 / np.abs(p).max(), 20.0 / np.abs(p.real).min()
    assert np.all(np.abs(1 + h * p) < 1)
    rng = np.random.default_rng(1)
    n = 4
    q_ref = rng.uniform(-1.0, 1.0, n)
    z_ref = np.vstack([q_ref, np.zeros(n), np.zeros(n)])
    z = rng.uniform(-1.0, 1.0, (3, n))
    e0 = np.abs(z - z_ref).max()
    for _ in range(int(T / h)):
        v = loop.jerk(z_ref, z, np.zeros(n))
        z = z + h * np.vstack([z[1], z[2], v])
    # exp(-20) = 2e-9, times the transient's polynomial and overshoot factors
    assert np.abs(z - z_ref).max() < 1e-5 * e0
