"""Joint limits as bounds on the commanded acceleration (thesis 3.7b, fig. 5.12).

Three bounds per joint, intersected:

- acceleration: ``|qdd| <= qdd_max``;
- velocity over one step: ``(-qd_max - qd) / Ts <= qdd <= (qd_max - qd) / Ts``;
- position, through the quadratic position-velocity relation: after one step the joint
  must still be able to stop before its limit with its maximum deceleration,
  ``qd(k+1)^2 <= 2 qdd_max (q_max - q(k+1))`` with ``q(k+1) = q + Ts qd + Ts^2/2 qdd`` and
  ``qd(k+1) = qd + Ts qdd``; solved in closed form for the largest admissible ``qdd``.

If the state is already beyond what the bounds can save (``lb > ub``), the position bound
wins: the returned pair is ``lb = ub = `` the position-derived value, clipped to
``[-qdd_max, qdd_max]``, i.e. maximum braking.

At controller order 3 (``v = qddd``, thesis 5.36 last paragraph) :meth:`JointLimits.jerk_bounds`
applies the same one-step construction one derivative up: with ``(lb2, ub2)`` the
acceleration bounds above at ``(q, qd)`` (:meth:`JointLimits.acceleration_targets`), the jerk
must keep ``qdd(k+1) = qdd + Ts v`` inside them and respect ``|qddd| <= qddd_max``:

    lb3 = max(-qddd_max, (lb2 - qdd) / Ts),   ub3 = min(qddd_max, (ub2 - qdd) / Ts).

If that is empty (``qdd`` is further outside ``[lb2, ub2]`` than one step of ``qddd_max``
can mend), ``lb3 = ub3 = +-qddd_max`` toward the interval: maximum braking of the
acceleration. ``qddd_max`` (the thesis gives none) defaults to ``qdd_max / 0.02 s``
(1000 rad/s^3 for the default 20 rad/s^2): ``qdd_max`` is reached from rest in 20 ms,
far more than ordinary impedance motion asks for (the thesis's 3rd-order impedance
``P, Q, R, T = 1, 4, 5, 2`` on a 0.3 m step starts with ``x''' = T dx / P = 0.6 m/s^3``,
joint jerks of order 1 rad/s^3).

Where the acceleration bounds are empty, :meth:`JointLimits.acceleration_targets` brakes
with the violated side's bound (``qdd_max`` against the motion), not the position bound
alone as :meth:`JointLimits.bounds` does: at order 3 the velocity limit can be exceeded
far from the position limits, where the position bound alone would let the joint
accelerate on.

The jerk-level bounds keep the acceleration within the acceleration bounds one step ahead;
they do not plan the acceleration's ramp, which takes ``qdd_max / qddd_max`` (20 ms by
default) per ``qdd_max``. So a joint driven at its bounds overshoots: its velocity by about
``qdd_max^2 / (2 qddd_max)`` (0.1 rad/s for ``qdd_max = 10``, default ``qddd_max``), its
position limit by about ``qd_max qdd_max / qddd_max`` (0.04 rad for ``qd_max = 2``); a
larger ``qddd_max`` shrinks both (``tests/test_order3_rows.py`` measures them).
Equations: docs/equations.md §8.7.
"""

from __future__ import annotations

import numpy as np

from ..core import native
from ..core.declared import Structure


class JointLimits:
    """Acceleration bounds [rad/s^2] from position [rad], velocity [rad/s] and acceleration
    limits, all (n,). ``margin`` [rad] shrinks the position range on each side.
    ``qddd_max`` [rad/s^3] (scalar or (n,); None: ``qdd_max / JERK_RAMP_TIME``) for the
    jerk bounds of order 3 (:meth:`jerk_bounds`)."""

    #: the default ``qddd_max`` [rad/s^3] is ``qdd_max`` divided by this [s]
    JERK_RAMP_TIME = 0.02

    #: :meth:`bounds` compiled (False: :meth:`bounds_array`, the
    #: reference)
    native = Structure(True)
    #: declared (:mod:`opspace.core.declared`): a compiled controller copies them
    q_min, q_max, qd_max, qdd_max, Ts = (Structure() for _ in range(5))

    def __init__(self, q_min, q_max, qd_max, qdd_max, Ts: float, margin: float = 0.0,
                 qddd_max=None):
        self.q_min = np.asarray(q_min, dtype=float) + margin
        self.q_max = np.asarray(q_max, dtype=float) - margin
        self.qd_max = np.asarray(qd_max, dtype=float)
        self.qdd_max = np.broadcast_to(np.asarray(qdd_max, dtype=float),
                                       self.q_min.shape).copy()
        self.Ts = float(Ts)
        self._A2 = np.concatenate((self.qdd_max, self.qdd_max))
        self.qddd_max = (self.qdd_max / self.JERK_RAMP_TIME if qddd_max is None else
                         np.broadcast_to(np.asarray(qddd_max, dtype=float),
                                         self.q_min.shape).copy())

    def _position_upper2(self, dist: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Largest qdd keeping ``(qd + Ts x)^2 <= 2 A (dist - Ts qd - Ts^2/2 x)`` for motion
        toward a limit at distance ``dist`` (> 0 inside), ``qd`` positive toward it; both
        limits at once (arrays of length 2n: upper limits, then lower limits mirrored)."""
        Ts, A = self.Ts, self._A2
        a = Ts * Ts
        b = 2 * Ts * qd + A * a
        disc = b * b - 4 * a * (qd * qd - 2 * A * (dist - Ts * qd))
        root = (-b + np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
        return np.where(disc >= 0, root, -A)

    def _unresolved(self, q: np.ndarray, qd: np.ndarray):
        """(lb, ub, lb_pos, ub_pos) on qdd, each (n,), before the ``lb > ub`` handling."""
        Ts, A, n = self.Ts, self.qdd_max, q.shape[0]
        both = self._position_upper2(np.concatenate((self.q_max - q, q - self.q_min)),
                                     np.concatenate((qd, -qd)))
        ub_pos, lb_pos = both[:n], -both[n:]
        ub = np.minimum(np.minimum(A, (self.qd_max - qd) / Ts), ub_pos)
        lb = np.maximum(np.maximum(-A, (-self.qd_max - qd) / Ts), lb_pos)
        return lb, ub, lb_pos, ub_pos

    def bounds(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lb, ub) on qdd, each (n,). One state (float (n,) arrays) is compiled
        (``opspace._native.joint_limit_bounds``: the IEEE operations of :meth:`bounds_array`
        in their order, compiled without FMA contraction, so bit for bit the same,
        ``tests/test_native_stack.py``) when :attr:`native` is on; any
        other input, or the reference path, takes :meth:`bounds_array`."""
        n = self.q_min.shape[0]
        if (self.native and native.enabled() and type(q) is np.ndarray
                and type(qd) is np.ndarray and q.shape == (n,) and qd.shape == (n,)
                and q.dtype == np.float64 and qd.dtype == np.float64):
            lb, ub = np.empty(n), np.empty(n)
            native._native.joint_limit_bounds(self.q_min, self.q_max, self.qd_max,
                                              self.qdd_max, self.Ts, q, qd, lb, ub)
            return lb, ub
        return self.bounds_array(q, qd)

    def bounds_array(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`bounds` as array expressions, for any input (the reference of the compiled
        one)."""
        A = self.qdd_max
        lb, ub, lb_pos, ub_pos = self._unresolved(q, qd)
        bad = lb > ub
        if bad.any():
            brake = np.clip(np.where(qd > 0, ub_pos, lb_pos), -A, A)
            lb = np.where(bad, brake, lb)
            ub = np.where(bad, brake, ub)
        return lb, ub

    def acceleration_targets(self, q: np.ndarray,
                             qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lb2, ub2) on ``qdd(k+1)``, each (n,), for :meth:`jerk_bounds`: :meth:`bounds`,
        except where those are empty, where the braking value is the violated side's bound
        clipped to ``[-qdd_max, qdd_max]`` (``ub`` moving up, ``lb`` otherwise) rather than
        the position bound alone: when the velocity limit is exceeded far from the position
        limits (which at order 3 the jerk ramp allows), this brakes the velocity at
        ``qdd_max`` where :meth:`bounds` would allow accelerating on."""
        A = self.qdd_max
        lb, ub, _, _ = self._unresolved(q, qd)
        bad = lb > ub
        if bad.any():
            brake = np.clip(np.where(qd > 0, ub, lb), -A, A)
            lb = np.where(bad, brake, lb)
            ub = np.where(bad, brake, ub)
        return lb, ub

    def jerk_bounds(self, q: np.ndarray, qd: np.ndarray,
                    qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lb, ub) on the jerk qddd [rad/s^3], each (n,), at (q, qd, qdd) (see the module
        docstring): ``qdd + Ts v`` within :meth:`acceleration_targets` and
        ``|v| <= qddd_max``."""
        lb2, ub2 = self.acceleration_targets(q, qd)
        Ts, Jm = self.Ts, self.qddd_max
        lo, hi = (lb2 - qdd) / Ts, (ub2 - qdd) / Ts
        lb = np.maximum(-Jm, lo)
        ub = np.minimum(Jm, hi)
        bad = lb > ub
        if bad.any():  # lo > Jm (raise qdd at most) or hi < -Jm (lower it at most)
            brake = np.where(lo > Jm, Jm, -Jm)
            lb = np.where(bad, brake, lb)
            ub = np.where(bad, brake, ub)
        return lb, ub
