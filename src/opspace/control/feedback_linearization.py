"""Feedback linearisation of robot + first-order torque filter, simplified method (thesis
section 5.3, eqs. 5.11-5.14).

The plant, per joint a filter ``alpha / (s + beta)`` on the commanded torque ``tau``::

    x1' = x2                                   (q)
    x2' = B(x1)^-1 (x3 - N(x1, x2) - tau_f)    (qd' = qdd)
    x3' = alpha tau - beta x3                  (x3: the filtered torque)

**Erratum** (thesis 5.2b): the thesis prints ``x2' = -B^-1 (N + tau_f + x3)``; the filtered
torque drives the arm, ``B qdd + N + tau_f = x3`` (its own eq. 5.11 and the vector field of
5.3), so the sign of ``x3`` is ``+``: ``x2' = B^-1 (x3 - N - tau_f)``.

Differentiating ``B qdd + N + tau_f = x3`` once along the motion (5.12) and substituting
``x3'`` (5.13), the law (5.14)::

    tau = (1/alpha) [B v + Bd qdd + Nd + tau_fd + beta x3]

gives ``qddd = v`` (a chain of three integrators per joint, relative degree 3), to be closed
by a linear outer loop (:mod:`opspace.control.outer_loop`). Here ``B``, ``N = n_scale (C qd +
g)`` and ``tau_f`` are the controller's belief (its :class:`~opspace.core.model.RobotModel`),
``alpha``, ``beta`` its filter model, ``Bd qdd + Nd`` is ``d/dt (B qdd + N)`` at constant
``qdd`` and ``tau_fd = d/dt tau_f``.

Exact vs approximated:

* ``method="analytic"`` (default): ``Bd qdd + Nd`` from Pinocchio's analytic RNEA
  derivatives (:meth:`RobotModel.dynamics_rate`), ``tau_fd`` from the friction model's
  derivative (:meth:`RobotModel.friction_rate`). Exact up to rounding.
* ``method="numerical"`` (the thesis's way): central differences along the current motion,
  step ``h = eps`` [s]: ``[B(q+) qdd + N(q+, qd+) - B(q-) qdd - N(q-, qd-)] / 2h`` with
  ``q+- = q +- h qd``, ``qd+- = qd +- h qdd`` (and the same difference of ``tau_f``).
  Truncation error ``O(h^2)``, rounding error ``O(macheps |tau| / h)``: a few 1e-9 of the
  rate terms with the default ``eps = 1e-6`` on the YuMi (measured, tests); the largest
  truncation is on the friction's Stribeck curve, where ``B^-1`` of a light wrist link can
  make it ~1e-5 of the jerk. Across a kink of the friction model (``|qd| = qd_th``) the
  difference averages the two sides. Evaluated as two inverse-dynamics calls of the belief
  at the shifted states (the same expression, with ``n_scale``), not two CRBA + NLE pairs.
* In both, the law is exact only if the belief is the truth: with ``n_scale != 1``, a mass
  error or a friction error, ``qddd = v`` holds only approximately (the outer loop's
  robustness covers the rest). ``qdd`` and ``x3`` are inputs: the controller gets ``x3`` by
  running its filter model on its own past commands and ``qdd`` from the model
  (:meth:`FeedbackLinearization.acceleration`) or by differentiating measured velocities.

The law, the acceleration and the analytic rate terms are the compiled kernel's
(``opspace._native.Linearization``, src/native/channel_core.hpp), on the belief's compiled
twin; the numerical method's differences are computed here and handed to it.
Equations: docs/equations.md §11.2.
"""

from __future__ import annotations

import numpy as np

from ..core import declared, native
from ..core.declared import Structure
from ..core.model import RobotModel

METHODS = ("analytic", "numerical")


def _per_joint(name: str, value, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim > 1 or (arr.ndim == 1 and arr.shape != (n,)):
        raise ValueError(f"{name}: expected a scalar or shape ({n},), got shape {arr.shape}")
    arr = np.broadcast_to(arr, (n,)).copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} = {arr.tolist()}: must be finite")
    return arr


class FeedbackLinearization:
    """The simplified feedback-linearising law (thesis 5.14) for one robot belief.

    Parameters
    ----------
    model : the controller's belief of the robot (B, N with its n_scale, its friction).
    alpha : filter gain [1/s], scalar or (n,), non-zero (F1 of the thesis: 74.93).
    beta : filter pole [1/s], scalar or (n,) (F1 of the thesis: 72.9).
    method : ``"analytic"`` (RNEA derivatives) or ``"numerical"`` (central differences).
    friction : include the belief's friction (``tau_f_hat`` in :meth:`acceleration`,
        ``tau_fd`` in :meth:`rate_terms`); refused if the model has none.
    friction_rate : with ``friction``, keep ``tau_fd`` in :meth:`rate_terms` (the exact law,
        the default); False leaves the friction's rate to the outer loop (see
        :class:`~opspace.control.filtered_channel.FilteredTorqueChannel`).
    eps : time step ``h`` [s] of the numerical method's central differences.
    """

    def __init__(self, model: RobotModel, alpha, beta, method: str = "analytic",
                 friction: bool = False, eps: float = 1e-6, friction_rate: bool = True):
        if method not in METHODS:
            raise ValueError(f"method {method!r}: choose one of {', '.join(METHODS)}")
        n = model.n
        self.model = model
        self.n = n
        self.alpha = _per_joint("alpha", alpha, n)
        self.beta = _per_joint("beta", beta, n)
        if np.any(self.alpha == 0.0):
            raise ValueError(f"alpha = {self.alpha.tolist()}: must be non-zero")
        if friction and model.friction is None:
            raise ValueError(f"friction=True: model {model.name!r} has no friction model")
        if not (np.isfinite(eps) and eps > 0.0):
            raise ValueError(f"eps = {eps!r}: must be a finite step > 0 [s]")
        self.method = method
        self.friction = bool(friction)
        self._friction_rate = self.friction and bool(friction_rate)
        self.eps = float(eps)
        self._kernel_built = self._kernel_rev = None

    #: what the kernel copies, declared (:mod:`opspace.core.declared`): assign, do not
    #: change in place
    (model, alpha, beta, friction, _friction_rate) = (Structure() for _ in range(5))

    @property
    def kernel(self):
        """The compiled law (``_native.Linearization``) on the belief's twin as it is now:
        rebuilt after a declared change (the model's ``n_scale``, its twin, the filter's
        ``alpha``, ``beta``, the friction's use)."""
        rev = declared.revision()
        if self._kernel_built is None or self._kernel_rev != rev:
            m = self.model
            k = native._native.Linearization(m.twin)
            k.n_scale = float(m.n_scale)
            k.friction, k.friction_rate = self.friction, self._friction_rate
            if self.friction:
                k.fr = native.friction(m.friction)
            k.inv_alpha_v, k.beta_v = 1.0 / self.alpha, self.beta
            self._kernel_built, self._kernel_rev = k, rev
        return self._kernel_built

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_kernel_built"] = state["_kernel_rev"] = None  # compiled: rebuilt on use
        return state

    def rate_terms(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """``Bd qdd + Nd (+ tau_fd)`` [N m/s] (n,) at the state (q, qd) moving with
        acceleration qdd (n,) each, by this law's method."""
        q, qd, qdd = (np.asarray(a, dtype=float) for a in (q, qd, qdd))
        if self.method == "analytic":
            return self.kernel.rate_terms(q, qd, qdd)
        # numerical: B(q+-) qdd + n_scale N(q+-, qd+-) is the belief's inverse dynamics at
        # the shifted states with the same qdd, so two RNEA calls give the difference
        m, h = self.model, self.eps
        qp, qm = q + h * qd, q - h * qd
        vp, vm = qd + h * qdd, qd - h * qdd
        diff = m.inverse_dynamics(qp, vp, qdd) - m.inverse_dynamics(qm, vm, qdd)
        if self._friction_rate:
            diff = diff + m.friction_torque(qp, vp) - m.friction_torque(qm, vm)
        return diff / (2.0 * h)

    def torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, x3: np.ndarray,
               v: np.ndarray) -> np.ndarray:
        """Commanded torque ``(1/alpha) [B v + Bd qdd + Nd + tau_fd + beta x3]`` [N m] (n,).

        q [rad], qd [rad/s], qdd [rad/s^2], x3: the filter output (filtered torque) [N m],
        v: the desired joint jerk ``qddd`` [rad/s^3]; all (n,)."""
        q, x3, v = (np.asarray(a, dtype=float) for a in (q, x3, v))
        return self.kernel.torque_for_rate(q, v, self.rate_terms(q, qd, qdd), x3)

    def acceleration(self, q: np.ndarray, qd: np.ndarray, x3: np.ndarray) -> np.ndarray:
        """The belief's acceleration under the filtered torque x3 [N m] (n,):
        ``B^-1 (x3 - n_scale N - tau_f_hat)`` [rad/s^2] (n,), ``tau_f_hat`` only with
        ``friction``. With it, a consistent ``qdd`` for :meth:`torque`."""
        return self.kernel.acceleration(*(np.asarray(a, dtype=float) for a in (q, qd, x3)))
