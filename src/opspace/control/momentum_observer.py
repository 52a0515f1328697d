"""Generalised-momentum observer of the external joint torque (De Luca and Mattone 2003;
Haddadin, De Luca and Albu-Schaeffer 2017, section 4): :class:`MomentumObserver`.

With the momentum ``p = B(q) qd`` of a model ``B qdd + rho (C qd + g) + tau_f = tau +
tau_ext`` (``rho`` its ``n_scale``; ``Bd = C + C^T``),

    pd = tau + tau_ext - tau_f - beta,     beta = rho g - (1 - rho) C qd - C^T qd,

and the residual

    r(t) = K_O ( p(t) - p(0) - int_0^t (tau - tau_f - beta + r) ds )

obeys ``rd = K_O (tau_ext - r)`` when the model is exact: each joint's residual follows the
external joint torque through the first-order lag ``K_O / (s + K_O)``, from ``r(0) = 0``
(the bias reset at the start: whatever acts before the start is taken as known). With model
error the residual also carries the model's error along the motion (its bias).

Discrete form, per period ``dt``: the integral advances by the rectangle rule with the
period's mean applied torque ``tau`` (exact for a zero-order-held torque) and ``beta``,
``tau_f`` and ``r`` at the period's start; ``p`` is exact at every sample. The task wrench
follows from ``tau_ext = J^T h`` by the damped least squares ``h = (J J^T + lambda^2 I)^-1 J
r`` (:meth:`MomentumObserver.wrench`).
Equations: docs/equations.md §13.1.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..core.model import RobotModel


class MomentumObserver:
    """The residual ``r`` [N m] (n,) of ``model`` (its own ``B``, ``C``, ``g``, ``n_scale``
    and, with ``friction``, its friction model), gain ``K_O`` [1/s] (scalar or (n,), > 0).
    """

    def __init__(self, model: RobotModel, K_O=50.0, friction: bool = True):
        self.model, self.n = model, model.n
        K = np.broadcast_to(np.asarray(K_O, dtype=float), (self.n,)).copy()
        if not (np.all(np.isfinite(K)) and np.all(K > 0)):
            raise ValueError(f"K_O = {K_O!r}: finite and > 0 [1/s] for every joint")
        self.K_O = K
        self.friction = bool(friction) and model.friction is not None
        self.r = np.zeros(self.n)
        self._p0 = np.zeros(self.n)
        self._integral = np.zeros(self.n)
        self._rate = np.zeros(self.n)  # the integrand at the last sample, without tau
        self._started = False

    def momentum(self, q, qd) -> np.ndarray:
        """``p = B(q) qd`` [N m s] (n,)."""
        return self.model.mass_matrix(q) @ qd

    def _drift(self, q, qd) -> np.ndarray:
        """``- tau_f - beta`` at ``(q, qd)``: what ``pd`` is besides the torques."""
        m = self.model
        C = pin.computeCoriolisMatrix(m.model, m.data, q, qd)
        rho = m.n_scale
        out = -m.gravity(q) + C.T @ qd  # (the belief's g: rho g)
        if rho != 1.0:
            out = out + (1.0 - rho) * (C @ qd)
        if self.friction:
            out = out - m.friction_torque(q, qd)
        return out

    def reset(self, q, qd) -> None:
        """Start at ``(q, qd)`` with ``r = 0``."""
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        self._p0 = self.momentum(q, qd)
        self._integral = np.zeros(self.n)
        self.r = np.zeros(self.n)
        self._rate = self._drift(q, qd)
        self._started = True

    def update(self, q, qd, tau, dt: float) -> np.ndarray:
        """The residual at the new sample ``(q, qd)``, ``tau`` [N m] (n,) the torque applied
        over the ``dt`` [s] since the last sample (its mean)."""
        if not self._started:
            raise RuntimeError("MomentumObserver.update() before reset()")
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        self._integral = self._integral + dt * (np.asarray(tau, dtype=float) + self._rate
                                                + self.r)
        self.r = self.K_O * (self.momentum(q, qd) - self._p0 - self._integral)
        self._rate = self._drift(q, qd)
        return self.r

    def wrench(self, q, damping: float = 1e-3) -> np.ndarray:
        """The end-effector wrench [N, N m] (6,), world-aligned, that ``J^T h = r`` gives by
        damped least squares (``damping`` lambda [m or rad])."""
        J = self.model.kinematics(np.asarray(q, dtype=float)).J
        A = J @ J.T + damping**2 * np.eye(6)
        return np.linalg.solve(A, J @ self.r)
