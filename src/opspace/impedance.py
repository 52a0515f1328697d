"""The ideal impedance model and its response, the yardstick of every tracking metric.

    M x'' + D x' + K x = f(t)       (diagonal M, D, K; per coordinate)
    P x''' + M x'' + D x' + K x = f(t)   (3rd order, thesis 5.7 / 5.19: P, Q, R, T there)

For a task impedance about a target, ``f = K x_d + h``; for the joint-space inverse-dynamics
baseline, ``f = qdd_d + Kv qd_d + Kp q_d`` with ``M = I``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp


@dataclass
class ImpedanceModel:
    """Diagonal 2nd-order model on some coordinates.

    M, D, K: (m,) diagonals; forcing: t -> f(t) (m,); coordinate: "joint" or "task";
    idx: which joint (or task) coordinates of the logged arrays it applies to.
    P: (m,) leading coefficient of a 3rd-order model (then M, D, K are the thesis's Q, R, T),
    or None (2nd order).
    """

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    forcing: Callable[[float], np.ndarray]
    coordinate: str
    idx: np.ndarray
    P: np.ndarray | None = None


def ideal_response(model: ImpedanceModel, x0: np.ndarray, xd0: np.ndarray,
                   t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Response (x_ref (K, m), xd_ref (K, m)) of the ideal model from (x0, xd0) on grid t.

    Integrated with an 8th-order adaptive method at tight tolerances (rtol 1e-10). A
    3rd-order model starts at zero acceleration (the arm at rest or in steady motion).
    """
    M, D, K = (np.asarray(a, dtype=float) for a in (model.M, model.D, model.K))
    m = M.shape[0]
    if model.P is not None:
        P = np.asarray(model.P, dtype=float)

        def rhs3(tt, z):
            x, v, a = z[:m], z[m:2 * m], z[2 * m:]
            return np.concatenate([v, a, (model.forcing(tt) - M * a - D * v - K * x) / P])

        sol = solve_ivp(rhs3, (t[0], t[-1]), np.concatenate([x0, xd0, np.zeros(m)]),
                        method="DOP853", t_eval=t, rtol=1e-10, atol=1e-12, max_step=0.05)
        if not sol.success:
            raise RuntimeError(f"ideal impedance response failed: {sol.message}")
        return sol.y[:m].T, sol.y[m:2 * m].T

    def rhs(tt, z):
        x, v = z[:m], z[m:]
        return np.concatenate([v, (model.forcing(tt) - D * v - K * x) / M])

    sol = solve_ivp(rhs, (t[0], t[-1]), np.concatenate([x0, xd0]), method="DOP853",
                    t_eval=t, rtol=1e-10, atol=1e-12, max_step=0.05)
    if not sol.success:
        raise RuntimeError(f"ideal impedance response failed: {sol.message}")
    return sol.y[:m].T, sol.y[m:].T
