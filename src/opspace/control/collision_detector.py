"""Collision detection on the momentum observer: :class:`CollisionDetector`.

The :class:`~opspace.control.momentum_observer.MomentumObserver` on the controller's own
model gives the end-effector force it sees (``J^T h = r`` by damped least squares). Its
bias (the model's error, e.g. gravity with ``N_hat = 0.9 N``) is taken as the mean over a
contact-free start of ``bias_time`` [s], as
:class:`~opspace.control.observed_wrench.ObservedWrench` does, and so is the residual's. A
collision is declared when the norm of the bias-free force exceeds ``threshold`` [N] for
``dwell`` consecutive samples, or, with ``joint_threshold`` [N m] (n,) given, when the
bias-free residual (the external joint torque the observer sees) exceeds it on any joint for
``dwell`` consecutive samples; the event is ``{"t", "kind": "collision", "force": [N] (3,),
"norm": [N], "torque": [N m] (n,), "joint": the first joint over (1-based, or None)}``, then
the detector stays latched until :meth:`reset`.

The residual follows the external torque through ``K_O / (s + K_O)``: a force step ``F``
crosses the threshold after ``-ln(1 - threshold / F) / K_O`` (14 ms for ``F = 3 threshold``
at ``K_O = 50`` 1/s), the detection time to expect on an exact model.

Runs standalone on a logged run (:func:`detect`) or sample by sample (:meth:`update`).
Equations: docs/equations.md §13.3.
"""

from __future__ import annotations

import numpy as np

from ..core.model import RobotModel
from .momentum_observer import MomentumObserver


class CollisionDetector:
    """Threshold ``threshold`` [N] on the observer's bias-free end-effector force; ``K_O``
    [1/s] the observer's gain; ``bias_time`` [s] the contact-free start; ``dwell`` samples
    above the threshold before the event."""

    def __init__(self, model: RobotModel, K_O: float = 50.0, threshold: float = 5.0,
                 bias_time: float = 0.1, dwell: int = 2, joint_threshold=None):
        if not threshold > 0:
            raise ValueError(f"threshold = {threshold}: must be > 0 [N]")
        self.joint_threshold = None
        if joint_threshold is not None:
            jt = np.broadcast_to(np.asarray(joint_threshold, dtype=float), (model.n,)).copy()
            if not np.all(np.isfinite(jt) & (jt > 0)):
                raise ValueError(f"joint_threshold = {np.asarray(joint_threshold).tolist()}: "
                                 f"every entry must be finite and > 0 [N m]")
            self.joint_threshold = jt
        if int(dwell) < 1:
            raise ValueError(f"dwell = {dwell}: at least 1 sample")
        self.observer = MomentumObserver(model, K_O)
        self.threshold, self.bias_time, self.dwell = float(threshold), float(bias_time), \
            int(dwell)
        self.events: list[dict] = []

    def reset(self, t: float, q, qd) -> None:
        """Start at time ``t`` [s], state ``(q, qd)``."""
        self.observer.reset(q, qd)
        self._t0 = float(t)
        self._sum, self._count = np.zeros(3), 0
        self._sum_r = np.zeros(self.observer.n)
        self.bias: np.ndarray | None = None
        self.bias_r: np.ndarray | None = None
        self._above = 0
        self.force = np.zeros(3)
        self.torque = np.zeros(self.observer.n)
        self.detected: float | None = None
        self.events = []

    def update(self, t: float, q, qd, tau, dt: float) -> bool:
        """A new sample (``tau`` the mean torque [N m] (n,) over the ``dt`` [s] before it);
        True once a collision has been detected."""
        r = self.observer.update(q, qd, tau, dt)
        f = self.observer.wrench(q)[:3]
        if self.bias is None:
            self._sum += f
            self._sum_r += r
            self._count += 1
            if t - self._t0 >= self.bias_time - 1e-9:
                self.bias = self._sum / self._count
                self.bias_r = self._sum_r / self._count
            self.force = np.zeros(3)
            return False
        self.force = f - self.bias
        self.torque = r - self.bias_r
        if self.detected is None:
            norm = float(np.linalg.norm(self.force))
            if self.joint_threshold is None:
                over = norm > self.threshold
                joint = None
            else:
                hit = np.flatnonzero(np.abs(self.torque) > self.joint_threshold)
                over = hit.size > 0
                joint = int(hit[0]) + 1 if over else None
            self._above = self._above + 1 if over else 0
            if self._above >= self.dwell:
                self.detected = float(t)
                self.events.append({"t": float(t), "kind": "collision",
                                    "force": self.force.tolist(), "norm": norm,
                                    "torque": self.torque.tolist(), "joint": joint})
        return self.detected is not None


def detect(model: RobotModel, t, q, qd, tau_m, **kw) -> tuple[CollisionDetector, np.ndarray]:
    """Run a :class:`CollisionDetector` (keyword arguments ``kw``) over a logged run: ``t``
    (K,) [s], ``q``, ``qd`` (K, n), ``tau_m`` (K, n) the mean torque over the period after
    each sample (:class:`~opspace.sim.result.Result`'s). Returns the detector (its ``events``,
    ``detected``) and the bias-free force estimate (K, 3) [N]."""
    det = CollisionDetector(model, **kw)
    det.reset(t[0], q[0], qd[0])
    force = np.zeros((len(t), 3))
    for k in range(1, len(t)):
        det.update(t[k], q[k], qd[k], tau_m[k - 1], t[k] - t[k - 1])
        force[k] = det.force
    return det, force
