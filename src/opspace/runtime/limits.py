"""The real-time runtime's own limits (:class:`RuntimeLimits`) and the two that act on every
command: the torque and torque-rate limit (:class:`TorqueLimiter`) and the task-error clip
(:class:`TaskErrorClip`). Equations: docs/equations.md §15.4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.base import Controller
from ..robots import FRANKA_TORQUE_RATE


@dataclass(frozen=True)
class RuntimeLimits:
    """The runtime's own limits (module docstring), each with its reason:

    torque_rate = 1000 N m/s per joint: the torque-rate limit torque-controlled arms
        enforce (e.g. Franka's libfranka rate limiter); a larger jump trips their reflexes.
    task_error = 0.3 m: the largest end-effector position error an op-space controller is
        given (its target clipped to that distance): past it the impedance spring pulls
        with ``K * 0.3`` at most; the thesis's moves are 0.1-0.2 m, so it is inactive in
        them. None: off.
    bad_packets = 10 in bad_window = 0.2 s: a lost or doubled packet is harmless, ten in
        200 periods (5 % at 1 kHz) is a link that no longer delivers the state in order.
    hold_time = 0.2 s: how long the runtime holds the arm after a fault before it ends the
        session and leaves the arm to the robot's own hold.
    hold_omega = 10 rad/s: the safe hold's joint PD bandwidth (critically damped on each
        joint's inertia); soft, because it acts through the link's delay and filter.
    deadline = None (the period): the compute budget of one period [s].
    """

    torque_rate: float = FRANKA_TORQUE_RATE
    task_error: float | None = 0.3
    bad_packets: int = 10
    bad_window: float = 0.2
    hold_time: float = 0.2
    hold_omega: float = 10.0
    deadline: float | None = None


class TorqueLimiter:
    """``|tau| <= effort_max`` and ``|tau - tau_prev| <= rate Ts`` per joint, in that
    order of priority (the rate limit acts on the clipped command and the result is clipped
    again, so both hold). A non-finite entry is replaced by the previous command's."""

    def __init__(self, effort_max, rate: float, Ts: float):
        self.effort_max = np.asarray(effort_max, dtype=float)
        self.step_max = float(rate) * float(Ts)
        self.clipped = np.zeros(self.effort_max.size, dtype=int)  # periods per joint
        self.rated = np.zeros(self.effort_max.size, dtype=int)
        self.acted_clip = self.acted_rate = 0  # periods in which it acted on any joint

    def apply(self, tau: np.ndarray, prev: np.ndarray) -> tuple[np.ndarray, bool, bool]:
        """The limited command and whether the clip / the rate limit acted."""
        tau = np.where(np.isfinite(tau), tau, prev)
        em = self.effort_max
        c = np.clip(tau, -em, em)
        clip = c != tau
        r = np.clip(c, prev - self.step_max, prev + self.step_max)
        rate = r != c
        out = np.clip(r, -em, em)
        self.clipped += clip
        self.rated += rate
        self.acted_clip += bool(clip.any())
        self.acted_rate += bool(rate.any())
        return out, bool(clip.any()), bool(rate.any())


class TaskErrorClip:
    """Keeps the target ``x_d`` of an op-space controller within ``e_max`` [m] of the
    end-effector's measured position (the translational task coordinates only): the
    controller sees ``x + e_max (x_d - x) / |x_d - x|`` while it is farther. Inactive for a
    controller without ``x_d`` and ``idx`` (its task coordinates). The controller's own
    target is kept as its ``x_d_target`` (and put back by :meth:`restore`). A controller
    with a target rate limiter (``limiter``, :meth:`set_target`) gets the clipped target as
    the limiter's goal: its ``x_d`` is the limiter's output, which the clip must not
    overwrite."""

    def __init__(self, controller: Controller, e_max: float | None):
        self.c = controller
        idx = getattr(controller, "idx", None)
        # the target as built: kept on the controller (``x_d_target``) the first time, so a
        # second clip on the same controller does not take a clipped target for the true one
        self.limited = getattr(controller, "limiter", None) is not None
        x_d = getattr(controller, "x_d_target", None)
        if x_d is None:
            x_d = getattr(controller, "x_target" if self.limited else "x_d", None)
        self.applies = e_max is not None and idx is not None and x_d is not None
        if self.applies:
            idx = np.asarray(idx, dtype=int)
            self.pos = np.flatnonzero(idx < 3)  # which entries of x_d are positions
            self.axes = idx[self.pos]
            self.applies = self.pos.size > 0
        self.e_max = e_max
        self.x_d = None if not self.applies else np.array(x_d, dtype=float)
        if self.applies:
            controller.x_d_target = self.x_d.copy()
        self.active_periods = 0

    def apply(self, q: np.ndarray) -> bool:
        """Set the controller's target for this period; True if it is clipped."""
        if not self.applies or not np.all(np.isfinite(q)):
            return False
        x = self.c.model.pose(q)[self.axes]
        e = self.x_d[self.pos] - x
        dist = float(np.linalg.norm(e))
        target = self.x_d.copy()
        clipped = dist > self.e_max
        if clipped:
            target[self.pos] = x + self.e_max * e / dist
            self.active_periods += 1
        self._set(target)
        return clipped

    def _set(self, target: np.ndarray) -> None:
        if self.limited:
            self.c.set_target(target)
        else:
            self.c.x_d = target

    def restore(self) -> None:
        """Give the controller its own target back."""
        if self.applies:
            self._set(self.x_d.copy())
