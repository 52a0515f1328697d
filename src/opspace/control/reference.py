"""Joint-space reference trajectories ``q_d(t)`` with derivatives.
Equations: docs/equations.md §4."""

from __future__ import annotations

import numpy as np

from ..core import native


class JointReference:
    """From the start configuration to ``q_final``: a step, or a quintic of ``duration`` [s]
    (zero velocity and acceleration at both ends). Its values are the compiled
    ``opspace._native.joint_reference`` (the one the joint-space SMC's kernel evaluates)."""

    #: the kinds, in the compiled reference's order
    KINDS = ("step", "quintic")

    def __init__(self, q_final: np.ndarray, kind: str = "step", duration: float = 1.0):
        if kind not in self.KINDS:
            raise ValueError(f"reference kind {kind!r}: one of 'step', 'quintic'")
        self.q_final = np.asarray(q_final, dtype=float)
        self.kind, self.duration = kind, float(duration)
        self.q_start = self.q_final.copy()

    def reset(self, q_start: np.ndarray) -> None:
        self.q_start = np.asarray(q_start, dtype=float).copy()

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_d [rad], qd_d [rad/s], qdd_d [rad/s^2]) at time t, each (n,)."""
        return native._native.joint_reference(self.KINDS.index(self.kind), self.q_start,
                                              self.q_final, self.duration, float(t))

    def jerk(self, t: float) -> np.ndarray:
        """``qddd_d`` [rad/s^3] (n,) at time t (zero for a step)."""
        return native._native.joint_reference_jerk(self.KINDS.index(self.kind), self.q_start,
                                                   self.q_final, self.duration, float(t))
