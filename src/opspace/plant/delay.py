"""Torque-channel delay line: what goes in at control step k comes out at step k + d.
Equations: docs/equations.md §3.2."""

from __future__ import annotations

import numpy as np


class DelayLine:
    """Fixed delay of ``d`` control steps on an (n,) signal; ring buffer, no allocation.

    The line starts filled with ``initial`` (zeros by default): the first ``d`` outputs are
    that value.
    """

    def __init__(self, n: int, d: int, initial: np.ndarray | None = None):
        if d < 0:
            raise ValueError(f"delay d = {d}: must be >= 0")
        self.n, self.d = n, d
        self.buffer = np.zeros((max(d, 1), n))
        self.index = 0  # the ring's slot the next push replaces (its oldest command)
        self.reset(initial)

    def reset(self, initial: np.ndarray | None = None) -> None:
        self.buffer[:] = 0.0 if initial is None else np.asarray(initial, dtype=float)
        self.index = 0

    def push(self, u: np.ndarray) -> np.ndarray:
        """Insert this step's command; return the one that reaches the robot now, shape (n,)."""
        if self.d == 0:
            return np.array(u, dtype=float)
        out = self.buffer[self.index].copy()
        self.buffer[self.index] = u
        self.index = (self.index + 1) % self.d
        return out
