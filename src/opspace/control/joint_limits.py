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

    #: declared (:mod:`opspace.core.declared`): a compiled controller copies them
    q_min, q_max, qd_max, qdd_max, qddd_max, Ts = (Structure() for _ in range(6))

    def __init__(self, q_min, q_max, qd_max, qdd_max, Ts: float, margin: float = 0.0,
                 qddd_max=None):
        self.q_min = np.asarray(q_min, dtype=float) + margin
        self.q_max = np.asarray(q_max, dtype=float) - margin
        self.qd_max = np.asarray(qd_max, dtype=float)
        self.qdd_max = np.broadcast_to(np.asarray(qdd_max, dtype=float),
                                       self.q_min.shape).copy()
        self.Ts = float(Ts)
        self.qddd_max = (self.qdd_max / self.JERK_RAMP_TIME if qddd_max is None else
                         np.broadcast_to(np.asarray(qddd_max, dtype=float),
                                         self.q_min.shape).copy())

    def _state(self, q, qd) -> tuple[np.ndarray, np.ndarray]:
        """``q``, ``qd`` as the kernels take them: float (n,) arrays (a ValueError naming
        the shapes otherwise)."""
        n = self.q_min.shape[0]
        q = np.ascontiguousarray(q, dtype=float)
        qd = np.ascontiguousarray(qd, dtype=float)
        if q.shape != (n,) or qd.shape != (n,):
            raise ValueError(f"JointLimits: q and qd must be ({n},), got {q.shape} and "
                             f"{qd.shape}")
        return q, qd

    def bounds(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lb, ub) on qdd, each (n,), at ``(q, qd)`` (float (n,) arrays): by the compiled
        kernel the compiled steps run (``opspace._native.joint_limit_bounds``,
        src/native/stack_core.hpp; ``tests/test_joint_limits.py`` and its readable
        reference ``tests/joint_limits_reference.py``)."""
        q, qd = self._state(q, qd)
        n = q.shape[0]
        lb, ub = np.empty(n), np.empty(n)
        native._native.joint_limit_bounds(self.q_min, self.q_max, self.qd_max, self.qdd_max,
                                          self.Ts, q, qd, lb, ub)
        return lb, ub

    def acceleration_targets(self, q: np.ndarray,
                             qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lb2, ub2) on ``qdd(k+1)``, each (n,), for :meth:`jerk_bounds`: :meth:`bounds`,
        except where those are empty, where the braking value is the violated side's bound
        clipped to ``[-qdd_max, qdd_max]`` (``ub`` moving up, ``lb`` otherwise) rather than
        the position bound alone: when the velocity limit is exceeded far from the position
        limits (which at order 3 the jerk ramp allows), this brakes the velocity at
        ``qdd_max`` where :meth:`bounds` would allow accelerating on
        (``opspace._native.joint_limit_acceleration_targets``)."""
        q, qd = self._state(q, qd)
        n = q.shape[0]
        lb, ub = np.empty(n), np.empty(n)
        native._native.joint_limit_acceleration_targets(self.q_min, self.q_max, self.qd_max,
                                                        self.qdd_max, self.Ts, q, qd, lb, ub)
        return lb, ub

    def jerk_bounds(self, q: np.ndarray, qd: np.ndarray,
                    qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lb, ub) on the jerk qddd [rad/s^3], each (n,), at (q, qd, qdd) (see the module
        docstring): ``qdd + Ts v`` within :meth:`acceleration_targets` and
        ``|v| <= qddd_max``; where the two contradict, ``+-qddd_max`` toward the targets
        (``opspace._native.joint_limit_jerk_bounds``, the compiled 3rd-order step's)."""
        q, qd = self._state(q, qd)
        n = q.shape[0]
        qdd = np.ascontiguousarray(qdd, dtype=float)
        if qdd.shape != (n,):
            raise ValueError(f"JointLimits: qdd must be ({n},), got {qdd.shape}")
        lb, ub = np.empty(n), np.empty(n)
        native._native.joint_limit_jerk_bounds(self.q_min, self.q_max, self.qd_max,
                                               self.qdd_max, self.qddd_max, self.Ts, q, qd,
                                               qdd, lb, ub)
        return lb, ub
