"""The ideal impedance model and its response, the yardstick of every tracking metric.

    M x'' + D x' + K x = f(t)       (diagonal M, D, K; per coordinate)
    P x''' + M x'' + D x' + K x = f(t)   (3rd order, thesis 5.7 / 5.19: P, Q, R, T there)

For a task impedance about a target, ``f = K x_d + h``; for the joint-space inverse-dynamics
baseline, ``f = qdd_d + Kv qd_d + Kp q_d`` with ``M = I``.

Gains and target that change during a run (a gain schedule, a rate-limited target) come as
a history (:meth:`ImpedanceModel.with_history`): the damping, stiffness and
target in force from each control step's stamp on; the response is then the exact solution
of the model with those values held over each interval (and ``h`` at the interval's start),
``M x'' + D(t) x' + K(t) x = K(t) x_d(t) + h(t)``.
Equations: docs/equations.md §16.1.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import expm


@dataclass
class ImpedanceModel:
    """Diagonal 2nd-order model on some coordinates.

    M, D, K: (m,) diagonals; forcing: t -> f(t) (m,); coordinate: "joint" or "task";
    idx: which joint (or task) coordinates of the logged arrays it applies to.
    P: (m,) leading coefficient of a 3rd-order model (then M, D, K are the thesis's Q, R, T),
    or None (2nd order).
    x_d: (m,) the constant target of a task impedance (``forcing = K x_d + h``), or None.
    history: ``(t (N,), D (N, m), K (N, m), x_d (N, m))`` of gains and target that vary, or
    None (constant).
    """

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    forcing: Callable[[float], np.ndarray]
    coordinate: str
    idx: np.ndarray
    P: np.ndarray | None = None
    x_d: np.ndarray | None = None
    history: tuple | None = None

    def with_history(self, t, D, K, x_d) -> ImpedanceModel:
        """This model with the gains ``D``, ``K`` (N, m) and target ``x_d`` (N, m) in force
        from the stamps ``t`` (N,) [s] on (before ``t[0]``: its own constants)."""
        if self.x_d is None:
            raise ValueError("a varying history needs the model's constant target x_d (to "
                             "separate the wrench from K x_d in the forcing)")
        return dataclasses.replace(self, history=(np.asarray(t, dtype=float),
                                                  np.asarray(D, dtype=float),
                                                  np.asarray(K, dtype=float),
                                                  np.asarray(x_d, dtype=float)))


def ideal_response(model: ImpedanceModel, x0: np.ndarray, xd0: np.ndarray,
                   t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Response (x_ref (K, m), xd_ref (K, m)) of the ideal model from (x0, xd0) on grid t.

    Integrated with an 8th-order adaptive method at tight tolerances (rtol 1e-10). A
    3rd-order model starts at zero acceleration (the arm at rest or in steady motion).
    """
    if model.history is not None:
        return _piecewise_response(model, x0, xd0, t)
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


def _piecewise_response(model: ImpedanceModel, x0, xd0, t) -> tuple[np.ndarray, np.ndarray]:
    """The response with the history's gains and target held over each interval of ``t``:
    per interval and coordinate the exact step ``z+ = e^(A dt) z + int e^(A s) ds B f`` of
    ``z' = A z + B f`` (companion form; ``f = K x_d + h`` at the interval's start)."""
    th, Dh, Kh, Xh = model.history
    M = np.asarray(model.M, dtype=float)
    D0, K0, xdn = (np.asarray(a, dtype=float) for a in (model.D, model.K, model.x_d))
    m = M.shape[0]
    P = None if model.P is None else np.asarray(model.P, dtype=float)
    order = 2 if P is None else 3
    z = np.zeros((m, order))
    z[:, 0], z[:, 1] = x0, xd0
    out_x, out_v = np.zeros((len(t), m)), np.zeros((len(t), m))
    out_x[0], out_v[0] = x0, xd0
    j = np.searchsorted(th, np.asarray(t) + 1e-12, side="right") - 1  # entry in force
    cache: dict = {}
    for k in range(len(t) - 1):
        if j[k] >= 0:
            Dk, Kk, xk = Dh[j[k]], Kh[j[k]], Xh[j[k]]
        else:
            Dk, Kk, xk = D0, K0, xdn
        h = np.asarray(model.forcing(t[k]), dtype=float) - K0 * xdn
        f = Kk * xk + h
        dt = t[k + 1] - t[k]
        key = (dt, Dk.tobytes(), Kk.tobytes())
        if key not in cache:
            cache[key] = _discretize(M, Dk, Kk, P, dt)
        Ad, Bd = cache[key]
        z = np.einsum("mij,mj->mi", Ad, z) + Bd * f[:, None]
        out_x[k + 1], out_v[k + 1] = z[:, 0], z[:, 1]
    return out_x, out_v


def _discretize(M, D, K, P, dt):
    """(m, L, L) transition matrices and (m, L) input columns of each coordinate's model."""
    m = M.shape[0]
    L = 2 if P is None else 3
    lead = M if P is None else P
    coef = [K, D] if P is None else [K, D, M]  # of x, x', (x'')
    aug = np.zeros((m, L + 1, L + 1))
    for i in range(L - 1):
        aug[:, i, i + 1] = 1.0
    for i, c in enumerate(coef):
        aug[:, L - 1, i] = -c / lead
    aug[:, L - 1, L] = 1.0 / lead
    E = expm(aug * dt)
    return E[:, :L, :L], E[:, :L, L]
