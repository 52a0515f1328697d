"""The robot's own joint controller (thesis chapter 6, figure 6.2; docs/equations.md §3.8).

Independent joint PID loops inside the robot, on the true state with no external delay. Its
torque adds to the motor torque *after* the torque filter (the filter is on the external
feed-forward channel ``tau_fw``). Modes:

* ``position``: ``kp (q_ref - q) + kd (qd_ref - qd) + ki z (+ g(q))``, ``z`` the integral of
  the position error, clamped so that ``|ki z| <= i_limit`` (anti-windup);
* ``torque``: zero (gains at zero: only ``tau_fw`` acts, the "closed loop" of figure 6.3);
* ``damped``: ``-kd qd (+ g(q))``, the damped stop when the external link is gone.

The hand-over between ``position`` and ``torque`` is bumpless through a linear ramp of the
weight ``w`` of the whole position-mode torque (:meth:`RobotSideController.ramp_to`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from ..core.joint_gains import per_joint

if TYPE_CHECKING:
    pass


class RobotSideController:
    """Joint PID of the robot's own controller, with modes and a bumpless gain ramp.

    Parameters
    ----------
    n : number of joints.
    kp [N m/rad], kd [N m s/rad], ki [N m/(rad s)] : gains, scalar or (n,), >= 0.
    i_limit : anti-windup clamp of the integral's torque ``|ki z|`` [N m], scalar or (n,),
        > 0; None: no clamp.
    gravity : callable ``q -> (n,)`` [N m], the robot's own gravity model added in the
        ``position`` and ``damped`` modes; None: none. :attr:`gravity_scale` (0..1, default
        1) scales it: the share of the arm's weight this controller carries while an
        external controller takes the rest over through ``tau_fw`` (the hand-over).

    It starts in ``position`` mode at weight 1 with no setpoint: the first
    :meth:`torque` call then holds the position it is given (``q_ref = q``, ``qd_ref = 0``).
    """

    MODES = ("position", "torque", "damped")

    def __init__(self, n: int, kp, kd, ki=0.0, i_limit=None,
                 gravity: Callable[[np.ndarray], np.ndarray] | None = None):
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n = {n!r}: the number of joints must be an integer >= 1")
        self.n = int(n)
        self.kp = per_joint("kp", kp, self.n)
        self.kd = per_joint("kd", kd, self.n)
        self.ki = per_joint("ki", ki, self.n)
        self.i_limit = None if i_limit is None else per_joint("i_limit", i_limit, self.n,
                                                                strict=True)
        if gravity is not None and not callable(gravity):
            raise ValueError(f"gravity = {gravity!r}: expected a callable q -> (n,) or None")
        self.gravity = gravity
        self.gravity_scale = 1.0
        self.reset()

    def reset(self) -> None:
        """Back to ``position`` mode at weight 1, no setpoint, zero integral."""
        self.mode = "position"
        self.gravity_scale = 1.0
        self.t_mode = 0.0  # when the present mode was entered [s]
        self.q_ref: np.ndarray | None = None
        self.qd_ref = np.zeros(self.n)
        self.z = np.zeros(self.n)  # integral of q_ref - q [rad s]
        self._t_last: float | None = None
        self._ramp = (0.0, 1.0, 0.0, 1.0)  # (t0, w0, t1, w1): constant weight 1

    # -- commands --------------------------------------------------------------------------
    def set_mode(self, mode: str, t: float) -> None:
        """Switch to ``mode`` at time ``t`` [s] at once (no ramp; cancels a running one).
        Entering ``position`` from another mode clears the integral."""
        self._check_mode(mode)
        if mode == "position" and (self.mode != "position" or self.blend(t) < 1.0):
            self._clear_integral()
        w = 1.0 if mode == "position" else 0.0
        self._ramp = (t, w, t, w)
        self.mode, self.t_mode = mode, float(t)

    def ramp_to(self, mode: str, t: float, duration: float) -> None:
        """Hand over linearly over ``duration`` [s] from time ``t``: to ``torque`` (the
        position-mode weight falls to 0) or to ``position`` (it rises to 1), starting from
        the present weight, so the torque is continuous. ``mode`` is the target at once."""
        if mode not in ("position", "torque"):
            raise ValueError(f"mode = {mode!r}: ramp_to goes to 'position' or 'torque'; "
                             "use set_mode for 'damped'")
        if not (np.isfinite(duration) and duration >= 0):
            raise ValueError(f"duration = {duration!r}: must be finite and >= 0 [s]")
        if self.mode == "damped":
            raise ValueError("ramp_to from 'damped': no position-mode torque to blend; "
                             "use set_mode")
        w0 = self.blend(t)
        if mode == "position" and w0 == 0.0:
            self._clear_integral()
        w1 = 1.0 if mode == "position" else 0.0
        self._ramp = (float(t), w0, float(t) + float(duration), w1)
        self.mode, self.t_mode = mode, float(t)

    def set_setpoint(self, q_ref, qd_ref=None) -> None:
        """Position-mode setpoint ``q_ref`` [rad] (n,), ``qd_ref`` [rad/s] (n,) (None: 0)."""
        q_ref = np.array(q_ref, dtype=float)
        qd_ref = np.zeros(self.n) if qd_ref is None else np.array(qd_ref, dtype=float)
        for name, v in (("q_ref", q_ref), ("qd_ref", qd_ref)):
            if v.shape != (self.n,) or not np.all(np.isfinite(v)):
                raise ValueError(f"{name}: shape {v.shape}, expected finite ({self.n},)")
        self.q_ref, self.qd_ref = q_ref, qd_ref

    # -- output ----------------------------------------------------------------------------
    def blend(self, t: float) -> float:
        """Weight in [0, 1] of the position-mode torque at time ``t`` [s]."""
        t0, w0, t1, w1 = self._ramp
        if t >= t1:
            return w1
        if t <= t0:
            return w0
        return w0 + (w1 - w0) * (t - t0) / (t1 - t0)

    def ramping(self, t: float) -> bool:
        """True while a ramp runs at time ``t`` [s]."""
        t0, _, t1, _ = self._ramp
        return t0 <= t < t1

    def torque(self, t: float, q, qd) -> np.ndarray:
        """The controller's joint torque [N m] (n,) at time ``t`` [s] for the true state
        ``q`` [rad], ``qd`` [rad/s] (n,).

        The integral advances by ``(q_ref - q) (t - t_prev)`` (``t_prev`` the previous call;
        nothing on the first call or for ``t <= t_prev``) while the position law has weight
        > 0, then is clamped (anti-windup).
        """
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        dt = 0.0 if self._t_last is None else max(t - self._t_last, 0.0)
        self._t_last = t if self._t_last is None else max(t, self._t_last)
        if self.mode == "damped":
            tau = -self.kd * qd
            return tau + self._g(q) if self.gravity is not None else tau
        w = self.blend(t)
        if w == 0.0:
            return np.zeros(self.n)
        if self.q_ref is None:  # enabled without a setpoint: hold where it is
            self.q_ref, self.qd_ref = q.copy(), np.zeros(self.n)
        e = self.q_ref - q
        self.z = self.z + e * dt
        if self.i_limit is not None:
            with np.errstate(divide="ignore"):
                zmax = np.where(self.ki > 0, self.i_limit / self.ki, np.inf)
            self.z = np.clip(self.z, -zmax, zmax)
        tau = self.kp * e + self.kd * (self.qd_ref - qd) + self.ki * self.z
        if self.gravity is not None:
            tau = tau + self._g(q)
        return w * tau

    def _g(self, q: np.ndarray) -> np.ndarray:
        g = self.gravity(q)
        return g if self.gravity_scale == 1.0 else self.gravity_scale * g

    # -- internals -------------------------------------------------------------------------
    def _clear_integral(self) -> None:
        self.z = np.zeros(self.n)

    def _check_mode(self, mode: str) -> None:
        if mode not in self.MODES:
            raise ValueError(f"mode = {mode!r}: choose one of {self.MODES}")
