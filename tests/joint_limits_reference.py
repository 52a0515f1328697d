"""A readable reference of the joint limits' acceleration bounds (docs/equations.md §8.7;
opspace.control.joint_limits.JointLimits.bounds is the compiled kernel,
src/native/stack_core.hpp; the order-3 acceleration targets and jerk bounds with it): the same
IEEE operations as numpy array expressions, so the kernels (compiled without FMA
contraction) equal them to the last bit."""

from __future__ import annotations

import numpy as np

from opspace.control.joint_limits import JointLimits


def position_upper2(lim: JointLimits, dist: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Largest qdd keeping ``(qd + Ts x)^2 <= 2 A (dist - Ts qd - Ts^2/2 x)`` for motion
    toward a limit at distance ``dist`` (> 0 inside), ``qd`` positive toward it; both limits
    at once (arrays of length 2n: upper limits, then lower limits mirrored)."""
    Ts, A = lim.Ts, np.concatenate((lim.qdd_max, lim.qdd_max))
    a = Ts * Ts
    b = 2 * Ts * qd + A * a
    disc = b * b - 4 * a * (qd * qd - 2 * A * (dist - Ts * qd))
    root = (-b + np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
    return np.where(disc >= 0, root, -A)


def unresolved(lim: JointLimits, q: np.ndarray, qd: np.ndarray):
    """(lb, ub, lb_pos, ub_pos) on qdd, each (n,), before the ``lb > ub`` handling."""
    Ts, A, n = lim.Ts, lim.qdd_max, q.shape[0]
    both = position_upper2(lim, np.concatenate((lim.q_max - q, q - lim.q_min)),
                           np.concatenate((qd, -qd)))
    ub_pos, lb_pos = both[:n], -both[n:]
    ub = np.minimum(np.minimum(A, (lim.qd_max - qd) / Ts), ub_pos)
    lb = np.maximum(np.maximum(-A, (-lim.qd_max - qd) / Ts), lb_pos)
    return lb, ub, lb_pos, ub_pos


def bounds(lim: JointLimits, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lb, ub) on qdd: an empty interval becomes the braking value, the position bound of
    the side the joint moves toward clipped to ``[-qdd_max, qdd_max]``."""
    A = lim.qdd_max
    lb, ub, lb_pos, ub_pos = unresolved(lim, q, qd)
    bad = lb > ub
    if bad.any():
        brake = np.clip(np.where(qd > 0, ub_pos, lb_pos), -A, A)
        lb = np.where(bad, brake, lb)
        ub = np.where(bad, brake, ub)
    return lb, ub


def acceleration_targets(lim: JointLimits, q: np.ndarray,
                         qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lb2, ub2) on qdd(k+1): the unresolved bounds, an empty interval becoming the
    violated side's bound clipped to ``[-qdd_max, qdd_max]`` (``ub`` moving up, ``lb``
    otherwise)."""
    A = lim.qdd_max
    lb, ub, _, _ = unresolved(lim, q, qd)
    bad = lb > ub
    if bad.any():
        brake = np.clip(np.where(qd > 0, ub, lb), -A, A)
        lb = np.where(bad, brake, lb)
        ub = np.where(bad, brake, ub)
    return lb, ub


def jerk_bounds(lim: JointLimits, q: np.ndarray, qd: np.ndarray,
                qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lb, ub) on the jerk: ``qdd + Ts v`` within the acceleration targets and ``|v| <=
    qddd_max``; where they contradict, ``+-qddd_max`` toward the targets."""
    lb2, ub2 = acceleration_targets(lim, q, qd)
    Ts, Jm = lim.Ts, lim.qddd_max
    lo, hi = (lb2 - qdd) / Ts, (ub2 - qdd) / Ts
    lb = np.maximum(-Jm, lo)
    ub = np.minimum(Jm, hi)
    bad = lb > ub
    if bad.any():
        brake = np.where(lo > Jm, Jm, -Jm)
        lb = np.where(bad, brake, lb)
        ub = np.where(bad, brake, ub)
    return lb, ub
