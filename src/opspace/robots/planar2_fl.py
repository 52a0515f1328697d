# GENERATED FILE -- DO NOT EDIT.
# Written by tools/generate_planar2_fl.py (SymPy); regenerate with
#     python tools/generate_planar2_fl.py
# tests/test_planar2_fl.py checks that this file equals the tool's output.
"""Classical feedback linearisation of the 2-DOF planar arm with a first-order torque filter
(thesis section 5.2, eqs. 5.2-5.6), from symbolic computation.

Robot + filter, state ``(x1, x2, x3) = (q, qd, filtered torque)``, no friction::

    x1' = x2
    x2' = zeta(x1, x2, x3) = B(x1)^-1 (x3 - C(x1, x2) x2 - g(x1))
    x3' = alpha tau - beta x3

with ``B``, ``C``, ``g`` the closed forms of :mod:`opspace.robots.planar2` (thesis 5.2.1) and
``alpha``, ``beta`` per joint (diagonal) or scalar. The thesis's 5.2b prints the sign of ``x3``
wrongly; its 5.3 and 5.6 use the sign above. With output ``y = q`` the relative degree is 3
and the law (5.6)::

    tau = diag(alpha)^-1 B (v - dzeta/dx1 x2 - dzeta/dx2 zeta - dzeta/dx3 (-beta x3))

makes ``qddd = v``. ``zeta`` and its Jacobians were computed symbolically (every arm parameter
a symbol), the expressions emitted after common-subexpression elimination only; the code is
long and not meant to be read. It validates the simplified method (thesis 5.3,
:mod:`opspace.control.feedback_linearization`), which must give the same torque on this exact
model. ``Planar2Params.a2`` does not enter the dynamics.
Equations: docs/equations.md §11.3.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .planar2 import DEFAULT, Planar2Params

__all__ = ["classical_fl_torque", "zeta"]


def _per_joint(x: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=float)
    if a.ndim > 1 or a.size not in (1, 2):
        raise ValueError(f"{name} must be a scalar or have shape (2,), got shape {a.shape}")
    return np.broadcast_to(a.reshape(-1), (2,)).astype(float)


def _vec2(x: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=float)
    if a.shape != (2,):
        raise ValueError(f"{name} must have shape (2,), got shape {a.shape}")
    return a



def zeta(q: ArrayLike, qd: ArrayLike, x3: ArrayLike,
         p: Planar2Params = DEFAULT) -> NDArray[np.float64]:
    """Joint acceleration ``zeta = B(q)^-1 (x3 - C(q, qd) qd - g(q))`` (eq. 5.5b).

    Parameters
    ----------
    q, qd : array_like, shape (2,)
        Joint positions [rad] and velocities [rad/s].
    x3 : array_like, shape (2,)
        Filtered torque acting on the joints [N m].
    p : Planar2Params, optional
        Arm parameters.

    Returns
    -------
    ndarray, shape (2,)
        Joint acceleration [rad/s^2].
    """
    q1, q2 = _vec2(q, "q")
    qd1, qd2 = _vec2(qd, "qd")
    f1, f2 = _vec2(x3, "x3")
    a1, l1, l2, m1, m2, I1, I2, g0 = p.a1, p.l1, p.l2, p.m1, p.m2, p.I1, p.I2, p.g0
    t0 = l2**2
    t1 = np.cos(q2)
    t2 = a1*l2*t1
    t3 = -I2 - m2*(t0 + t2)
    t4 = m2*t0
    t5 = a1**2
    t6 = l1**2*m1
    t7 = m2**2*t0*t5
    t8 = 1/(I1*I2 + I1*t4 + I2*m2*t5 + I2*t6 - t1**2*t7 + t4*t6 + t7)
    t9 = g0*l2*m2*np.cos(q1 + q2)
    t10 = a1*m2
    t11 = l2*t10*np.sin(q2)
    t12 = t8*(f2 - qd1**2*t11 - t9)
    t13 = t8*(f1 - g0*(l1*m1 + t10)*np.cos(q1) + 2*qd1*qd2*t11 + qd2**2*t11 - t9)
    zeta1 = t12*t3 + t13*(I2 + t4)
    zeta2 = t12*(I1 + I2 + m2*(t0 + 2*t2 + t5) + t6) + t13*t3
    return np.array([zeta1, zeta2])


def classical_fl_torque(q: ArrayLike, qd: ArrayLike, x3: ArrayLike, v: ArrayLike,
                        alpha: ArrayLike, beta: ArrayLike,
                        p: Planar2Params = DEFAULT) -> NDArray[np.float64]:
    """Torque command of the classical feedback linearisation (eq. 5.6), ``qddd = v``.

    ``tau = diag(alpha)^-1 B (v - dzeta/dx1 qd - dzeta/dx2 zeta - dzeta/dx3 (-beta x3))``.

    Parameters
    ----------
    q, qd : array_like, shape (2,)
        Joint positions [rad] and velocities [rad/s].
    x3 : array_like, shape (2,)
        Filtered torque (state of the filter ``x3' = alpha tau - beta x3``) [N m].
    v : array_like, shape (2,)
        Desired joint jerk [rad/s^3].
    alpha, beta : float or array_like, shape (2,)
        Filter gain and pole [1/s], per joint or one for both; ``alpha`` non-zero.
    p : Planar2Params, optional
        Arm parameters.

    Returns
    -------
    ndarray, shape (2,)
        Torque command ``tau`` entering the filter [N m].
    """
    q1, q2 = _vec2(q, "q")
    qd1, qd2 = _vec2(qd, "qd")
    f1, f2 = _vec2(x3, "x3")
    v1, v2 = _vec2(v, "v")
    alpha1, alpha2 = _per_joint(alpha, "alpha")
    beta1, beta2 = _per_joint(beta, "beta")
    if alpha1 == 0.0 or alpha2 == 0.0:
        raise ValueError("alpha must be non-zero")
    a1, l1, l2, m1, m2, I1, I2, g0 = p.a1, p.l1, p.l2, p.m1, p.m2, p.I1, p.I2, p.g0
    t0 = 1/alpha1
    t1 = l1**2*m1
    t2 = a1**2
    t3 = l2**2
    t4 = np.cos(q2)
    t5 = l2*t4
    t6 = a1*t5
    t7 = I1 + I2 + m2*(t2 + t3 + 2*t6) + t1
    t8 = m2*t3
    t9 = I2 + t8
    t10 = m2**2*t2*t3
    t11 = I1*I2 + I1*t8 + I2*m2*t2 + I2*t1 + t1*t8 - t10*t4**2 + t10
    t12 = 1/t11
    t13 = I2 + m2*(t3 + t6)
    t14 = -t13
    t15 = t12*t14
    t16 = q1 + q2
    t17 = np.sin(t16)
    t18 = g0*l2*m2
    t19 = t17*t18
    t20 = a1*m2
    t21 = g0*(l1*m1 + t20)
    t22 = t19 + t21*np.sin(q1)
    t23 = t12*t9
    t24 = t18*np.cos(t16)
    t25 = qd1**2
    t26 = np.sin(q2)
    t27 = l2*t20*t26
    t28 = f2 - t24 - t25*t27
    t29 = t12*t7
    t30 = qd2**2
    t31 = 2*t27
    t32 = qd1*t31
    t33 = f1 + qd2*t32 - t21*np.cos(q1) - t24 + t27*t30
    t34 = (qd2*t31 + t32)*(t15*t33 + t28*t29)
    t35 = t15*t28 + t23*t33
    t36 = t12*t27*t28
    t37 = t20*t5
    t38 = 2*qd1*qd2*t37 + t19 + t30*t37
    t39 = g0*l2*m2*t17 - t25*t37
    t40 = 2*t10*t26*t4/t11**2
    t41 = t28*t40
    t42 = t33*t40
    t43 = (
        beta1*f1*t12*t9 + beta2*f2*t12*t14 - qd1*(t15*t19 + t22*t23) - qd2*(-t14*t41 + t15*t39
        + t23*t38 + t36 - t42*t9) - t23*t34 - t35*(2*a1*l2*m2*qd2*t12*t26*t9 - t15*t32) + v1
    )
    t44 = (
        beta1*f1*t12*t14 + beta2*f2*t12*t7 - qd1*(t15*t22 + t19*t29) - qd2*(a1*l2*m2*t12*t26*t33
        + t12*t14*t38 + t12*t39*t7 - t14*t42 - 2*t36 - t41*t7) - t15*t34
        - t35*(2*a1*l2*m2*qd2*t12*t14*t26 - t29*t32) + v2
    )
    t45 = 1/alpha2
    tau1 = t0*t13*t44 + t0*t43*t7
    tau2 = t13*t43*t45 + t44*t45*t9
    return np.array([tau1, tau2])
