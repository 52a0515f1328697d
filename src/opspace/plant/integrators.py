"""Coefficients of the plant's integrators.

ROS34PW2 (Rang & Angermann, "New Rosenbrock W-methods of order 3 for partial differential
algebraic equations of index 1", BIT Numer. Math. 45, 2005): 4 stages, order 3 for *any*
approximation of the Jacobian (a W-method), L-stable and stiffly accurate. In the W form,
for ``y' = f(t, y)`` with the matrix ``J`` (an approximation of ``df/dy``)::

    (I - gamma h J) k_i = h f(t + alpha_i h, y + sum_j alpha_ij k_j) + h J sum_j gamma_ij k_j
    y_new = y + sum_i b_i k_i

The plant uses the equivalent transformed form (Hairer & Wanner, Solving ODEs II, IV.7),
which needs no product with ``J``::

    (I / (gamma h) - J) u_i = f(t + alpha_i h, y + sum_j a_ij u_j) + sum_j (c_ij / h) u_j
    y_new = y + sum_i m_i u_i

with ``u = Gamma k``, ``a = alpha Gamma^-1``, ``c = diag(1/gamma) - Gamma^-1``,
``m = b Gamma^-1`` (``Gamma`` = the lower-triangular ``gamma_ij`` with ``gamma`` on the
diagonal). The time-dependent inputs are taken at ``t + alpha_i h`` without a ``df/dt`` term:
applied to the autonomous system ``(y, t)`` with the approximate Jacobian ``[[J, 0], [0, 0]]``
that is still the W-method, so it keeps its order.
Equations: docs/equations.md §3.5.
"""

from __future__ import annotations

import numpy as np

# W-form coefficients of ROS34PW2 (Rang & Angermann 2005, table for ROS34PW2)
_GAMMA = 4.3586652150845900e-01
_ALPHA_W = np.array([
    [0.0, 0.0, 0.0, 0.0],
    [8.7173304301691801e-01, 0.0, 0.0, 0.0],
    [8.4457060015369423e-01, -1.1299064236484185e-01, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
])
_GAMMA_W = np.array([
    [_GAMMA, 0.0, 0.0, 0.0],
    [-8.7173304301691801e-01, _GAMMA, 0.0, 0.0],
    [-9.0338057013044082e-01, 5.4180672388095326e-02, _GAMMA, 0.0],
    [2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01, _GAMMA],
])
_B_W = np.array([2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00,
                 4.3586652150845900e-01])


class RosenbrockW:
    """A Rosenbrock-W tableau in the transformed form (see the module docstring)."""

    def __init__(self, name: str, gamma: float, alpha_w, gamma_w, b_w, order: int):
        alpha_w, gamma_w, b_w = (np.asarray(x, dtype=float) for x in (alpha_w, gamma_w, b_w))
        ginv = np.linalg.inv(gamma_w)
        self.name, self.gamma, self.order = name, float(gamma), order
        self.stages = b_w.shape[0]
        self.a = alpha_w @ ginv                       # stage arguments, strictly lower
        self.c = np.diag(1.0 / np.diag(gamma_w)) - ginv  # stage couplings, strictly lower
        self.m = b_w @ ginv                           # completion weights
        self.alpha = alpha_w.sum(axis=1)              # stage times / h
        # each stage row as a small array (the plant multiplies it with the stacked stages)
        self.a_rows = [self.a[i, :i].copy() for i in range(self.stages)]
        self.c_rows = [self.c[i, :i].copy() for i in range(self.stages)]


ROS34PW2 = RosenbrockW("ROS34PW2", _GAMMA, _ALPHA_W, _GAMMA_W, _B_W, order=3)

# ROS2 (Verwer, Spee, Blom & Hundsdorfer, SIAM J. Sci. Comput. 20, 1999): 2 stages, order 2
# for any Jacobian, L-stable, gamma = 1 + 1/sqrt(2); with W = I - gamma h J it reads
# W k1 = f(y), W k2 = f(y + h k1) - 2 k1, y_new = y + h (3 k1 + k2) / 2 (the plant's former
# integrator). Its stage stays between the start and the stiff limit (see plant.py).
_G2 = 1.0 + 1.0 / np.sqrt(2.0)
ROS2 = RosenbrockW("ROS2", _G2, [[0.0, 0.0], [1.0, 0.0]], [[_G2, 0.0], [-2.0 * _G2, _G2]],
                   [0.5, 0.5], order=2)

#: the stage times (fractions of the step) of classical RK4
RK4_NODES = (0.0, 0.5, 1.0)
