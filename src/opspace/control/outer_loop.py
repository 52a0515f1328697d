"""Linear outer loop on the feedback-linearised robot (thesis eqs. 5.15-5.17).

After :class:`~opspace.control.feedback_linearization.FeedbackLinearization` each joint is a
chain of three integrators, ``z = (q, qd, qdd)``, ``qddd = v``::

    z' = A z + B v,   A = [[0, 1, 0], [0, 0, 1], [0, 0, 0]],   B = [0, 0, 1]^T      (5.17)

closed by (5.15)::

    v = qddd_ref + k0 (q_ref - q) + k1 (qd_ref - qd) + k2 (qdd_ref - qdd)

so that the error ``e = q_ref - q`` obeys ``e''' + k2 e'' + k1 e' + k0 e = 0``: the gains
must make ``s^3 + k2 s^2 + k1 s + k0`` Hurwitz (5.16), i.e. ``k0 > 0``, ``k2 > 0`` and
``k1 k2 > k0``. They come from the continuous algebraic Riccati equation
(:func:`care_gains`, the thesis's way, MATLAB ``care``) or from pole placement
(:func:`pole_gains`).

LQR of a chain of integrators with ``Q = diag(q0, q1, q2)``, ``R = r``: the Riccati
equation reduces to ``k0^2 = q0/r``, ``k1^2 = q1/r + 2 k0 k2``, ``k2^2 = q2/r + 2 k1``.

The thesis's gains (table 6.1), ``k_CARE = [4000, 800, 80]``: by those relations they are
the LQR gains of exactly ``Q = diag(1.6e7, 0, 4800)``, ``R = 1`` (:data:`Q_CARE_THESIS`; any
``(Q, R)`` scaled by the same factor gives them too). They are *not* the gains of the
output weight ``Q = C^T C``, ``C = [1, 0, 0]`` that 5.17b suggests: with ``R = 1`` that gives
``(1, 2, 2)``, the third-order Butterworth polynomial ``(s + 1)(s^2 + s + 1)``, and with
``Q = rho C^T C`` the Butterworth gains ``(w^3, 2 w^2, 2 w)``, ``w = rho^(1/6)``, whose
``k1 = 2 k0^(2/3)`` is 504 at ``k0 = 4000``, not 800. The poles of
``s^3 + 80 s^2 + 800 s + 4000`` are one fast real pole ``-69.287`` and a slow pair
``-5.356 +- 5.389j`` (natural frequency 7.598 rad/s, damping ratio 0.705): the "one very fast
pole while the other two of comparable magnitudes" of thesis section 5.2.1. (The "2 stable
poles in -5" of section 6 are the impedance's, ``[M D K] = [1 10 25]``: ``(s + 5)^2``.)
Equations: docs/equations.md §11.5.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_continuous_are

#: the thesis's outer-loop gains (table 6.1), ``(k0, k1, k2)``
K_CARE_THESIS = (4000.0, 800.0, 80.0)
#: diagonal LQR weights ``(q0, q1, q2)`` that give :data:`K_CARE_THESIS` with ``R = 1``
Q_CARE_THESIS = (1.6e7, 0.0, 4800.0)
#: the input weight that goes with :data:`Q_CARE_THESIS`
R_CARE_THESIS = 1.0

#: the triple integrator (5.17a)
A_TRIPLE = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
B_TRIPLE = np.array([[0.0], [0.0], [1.0]])


def care_gains(q_weights, r: float = 1.0) -> tuple[float, float, float]:
    """LQR gains ``(k0, k1, k2)`` of the triple integrator for ``Q = diag(q_weights)``
    (3,), ``R = r`` (> 0): ``K = R^-1 B^T P`` with ``P`` the stabilising solution of the
    continuous algebraic Riccati equation (``scipy.linalg.solve_continuous_are``).

    Units: ``k0`` [1/s^3], ``k1`` [1/s^2], ``k2`` [1/s] when ``q_weights`` and ``r`` are in
    consistent units. ``q0 > 0`` is required (otherwise the position is not observed in the
    cost and no stabilising gain is optimal); ``q1``, ``q2 >= 0``.
    """
    qw = np.asarray(q_weights, dtype=float)
    if qw.shape != (3,) or not np.all(np.isfinite(qw)):
        raise ValueError(f"q_weights {np.asarray(q_weights).tolist()}: expected 3 finite "
                         "weights (q0, q1, q2) on (q, qd, qdd)")
    if qw[0] <= 0.0 or np.any(qw[1:] < 0.0):
        raise ValueError(f"q_weights {qw.tolist()}: need q0 > 0 (position weight) and "
                         "q1, q2 >= 0")
    if not (np.isfinite(r) and r > 0.0):
        raise ValueError(f"r = {r!r}: must be a finite weight > 0")
    P = solve_continuous_are(A_TRIPLE, B_TRIPLE, np.diag(qw), np.array([[float(r)]]))
    K = (B_TRIPLE.T @ P)[0] / float(r)
    return float(K[0]), float(K[1]), float(K[2])


def pole_gains(poles) -> tuple[float, float, float]:
    """Gains ``(k0, k1, k2)`` placing the closed-loop poles at ``poles`` (3 values, real
    or complex-conjugate pairs, every one with a negative real part) [1/s]:
    ``s^3 + k2 s^2 + k1 s + k0 = prod (s - p_i)``."""
    p = np.asarray(poles, dtype=complex)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"poles {list(np.atleast_1d(poles))}: expected 3 finite poles")
    if np.any(p.real >= 0.0):
        raise ValueError(f"poles {p.tolist()}: every pole needs a negative real part "
                         "(stable closed loop)")
    c = np.poly(p)
    scale = np.max(np.abs(c))
    if np.max(np.abs(c.imag)) > 1e-9 * scale:
        raise ValueError(f"poles {p.tolist()}: complex poles must come in conjugate pairs")
    c = c.real
    return float(c[3]), float(c[2]), float(c[1])


def closed_loop_poles(k) -> np.ndarray:
    """Roots of ``s^3 + k2 s^2 + k1 s + k0`` for ``k = (k0, k1, k2)`` (scalars), (3,)
    complex, sorted by real part, slowest (closest to the imaginary axis) first."""
    k0, k1, k2 = (float(x) for x in k)
    r = np.roots([1.0, k2, k1, k0]).astype(complex)
    return r[np.lexsort((r.imag, -r.real))]


def is_hurwitz(k0, k1, k2) -> np.ndarray:
    """Routh-Hurwitz test of ``s^3 + k2 s^2 + k1 s + k0``: ``k0 > 0``, ``k2 > 0``,
    ``k1 k2 > k0`` (elementwise, bool array)."""
    k0, k1, k2 = (np.asarray(x, dtype=float) for x in (k0, k1, k2))
    return (k0 > 0) & (k2 > 0) & (k1 * k2 > k0)


class LinearOuterLoop:
    """``v = jerk_ff + k0 (q_ref - q) + k1 (qd_ref - qd) + k2 (qdd_ref - qdd)`` (5.15).

    k0 [1/s^3], k1 [1/s^2], k2 [1/s]: scalars (every joint) or (n,) each; the polynomial
    ``s^3 + k2 s^2 + k1 s + k0`` of every joint must be Hurwitz (ValueError otherwise).
    """

    def __init__(self, k0, k1, k2):
        gains = [np.array(k, dtype=float) for k in (k0, k1, k2)]
        if any(g.ndim > 1 for g in gains) or not all(np.all(np.isfinite(g)) for g in gains):
            raise ValueError("k0, k1, k2: expected finite scalars or (n,) arrays")
        try:
            np.broadcast_shapes(*(g.shape for g in gains))
        except ValueError:
            raise ValueError(f"k0, k1, k2: shapes {[g.shape for g in gains]} differ") from None
        if not np.all(is_hurwitz(*gains)):
            raise ValueError(f"gains k0={gains[0].tolist()}, k1={gains[1].tolist()}, "
                             f"k2={gains[2].tolist()}: s^3 + k2 s^2 + k1 s + k0 is not "
                             "Hurwitz (need k0 > 0, k2 > 0, k1 k2 > k0)")
        self.k0, self.k1, self.k2 = gains

    @classmethod
    def from_care(cls, q_weights, r: float = 1.0) -> LinearOuterLoop:
        """The same LQR gains on every joint (:func:`care_gains`)."""
        return cls(*care_gains(q_weights, r))

    @classmethod
    def from_poles(cls, poles) -> LinearOuterLoop:
        """The same pole placement on every joint (:func:`pole_gains`)."""
        return cls(*pole_gains(poles))

    def jerk(self, z_ref: np.ndarray, z: np.ndarray, jerk_ff: np.ndarray | None = None
             ) -> np.ndarray:
        """Desired jerk ``v`` [rad/s^3] (n,).

        z_ref, z: rows ``(q, qd, qdd)`` of the reference and of the state, (3, n) each;
        jerk_ff: the reference jerk ``qddd_ref`` (n,) (None: zero)."""
        e = np.asarray(z_ref, dtype=float) - np.asarray(z, dtype=float)
        if e.ndim != 2 or e.shape[0] != 3:
            raise ValueError(f"z_ref - z: expected shape (3, n) (rows q, qd, qdd), got "
                             f"{e.shape}")
        v = self.k0 * e[0] + self.k1 * e[1] + self.k2 * e[2]
        return v if jerk_ff is None else v + jerk_ff
