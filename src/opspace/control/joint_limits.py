"""Joint limits as bounds on the commanded acceleration (SPEC 4.5; thesis 3.7b, fig. 5.12).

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
"""

from __future__ import annotations

import numpy as np


class JointLimits:
    """Acceleration bounds [rad/s^2] from position [rad], velocity [rad/s] and acceleration
    limits, all (n,). ``margin`` [rad] shrinks the position range on each side."""

    def __init__(self, q_min, q_max, qd_max, qdd_max, Ts: float, margin: float = 0.0):
        self.q_min = np.asarray(q_min, dtype=float) + margin
        self.q_max = np.asarray(q_max, dtype=float) - margin
        self.qd_max = np.asarray(qd_max, dtype=float)
        self.qdd_max = np.broadcast_to(np.asarray(qdd_max, dtype=float),
                                       self.q_min.shape).copy()
        self.Ts = float(Ts)
        self._A2 = np.concatenate((self.qdd_max, self.qdd_max))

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

    def bounds(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lb, ub) on qdd, each (n,)."""
        Ts, A, n = self.Ts, self.qdd_max, q.shape[0]
        both = self._position_upper2(np.concatenate((self.q_max - q, q - self.q_min)),
                                     np.concatenate((qd, -qd)))
        ub_pos, lb_pos = both[:n], -both[n:]
        ub = np.minimum(np.minimum(A, (self.qd_max - qd) / Ts), ub_pos)
        lb = np.maximum(np.maximum(-A, (-self.qd_max - qd) / Ts), lb_pos)
        bad = lb > ub
        if bad.any():
            brake = np.clip(np.where(qd > 0, ub_pos, lb_pos), -A, A)
            lb = np.where(bad, brake, lb)
            ub = np.where(bad, brake, ub)
        return lb, ub
