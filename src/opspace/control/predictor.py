"""Predictor for a chain of integrators whose input arrives ``d`` control steps late
(docs/equations.md §7; thesis eqs. 3.4, 3.5, 5.18, 5.27, 5.28).

After cancellation the plant is ``x^(r) = v`` per joint (``r = 2``: ``qdd = v``; ``r = 3``:
``qddd = v``), optionally with the integral ``int x`` as one more state below ``x``. The
command computed at step k reaches the plant at step k + d, so the state at k + d follows
from the current state and the buffered commands ``v(k-d) ... v(k-1)``.
"""

from __future__ import annotations

from math import factorial

import numpy as np

from ..core.declared import Structure


class ChainPredictor:
    """d-step prediction of the chain state, for n independent channels.

    State layout ``z`` (L, n), lowest first: ``[int x,] x, x', ..., x^(r-1)`` with
    ``L = r (+1 with the integral)``. ``method``: "euler" (forward Euler, as the thesis) or
    "zoh" (exact for a zero-order-held input).
    """

    #: the chain's step, declared (:mod:`opspace.core.declared`): a compiled step copies it
    A, Bv = Structure(), Structure()

    def __init__(self, n: int, r: int, d: int, Ts: float, integral: bool = False,
                 method: str = "euler"):
        if r < 1 or d < 0:
            raise ValueError(f"chain order r = {r}, delay d = {d}: need r >= 1, d >= 0")
        if method not in ("euler", "zoh"):
            raise ValueError(f"predictor method {method!r}: one of 'euler', 'zoh'")
        self.n, self.r, self.d, self.Ts, self.method = n, r, d, float(Ts), method
        self.integral = integral
        L = r + int(integral)
        self.L = L
        A = np.zeros((L, L))
        Bv = np.zeros(L)
        if method == "euler":
            A += np.eye(L)
            for i in range(L - 1):
                A[i, i + 1] = Ts
            Bv[L - 1] = Ts
        else:
            for i in range(L):
                for j in range(i, L):
                    A[i, j] = Ts ** (j - i) / factorial(j - i)
                Bv[i] = Ts ** (L - i) / factorial(L - i)
        self.A, self.Bv = A, Bv
        self.buffer = np.zeros((max(d, 1), n))  # oldest first after reordering
        self.index = 0  # the ring's slot the next push fills (its oldest command)

    def reset(self) -> None:
        self.buffer[:] = 0.0
        self.index = 0

    def push(self, v: np.ndarray) -> None:
        """Record this step's command v(k) (n,), after computing it."""
        if self.d == 0:
            return
        self.buffer[self.index] = v
        self.index = (self.index + 1) % self.d

    def step(self, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        """One step of the chain: ``A z + Bv v`` for z (L, n), v (n,)."""
        return self.A @ z + np.outer(self.Bv, v)

    def predict(self, z: np.ndarray, trajectory: bool = False) -> np.ndarray:
        """State at k + d from the state ``z`` (L, n) at k and the buffered commands.

        With ``trajectory``, all states k, k+1, ..., k+d as (d + 1, L, n).
        """
        z = np.asarray(z, dtype=float)
        out = [z] if trajectory else None
        if self.d:
            A, Bv, buf, d, i = self.A, self.Bv[:, None], self.buffer, self.d, self.index
            for j in range(d):  # oldest first: the ring starts at the write index
                z = A @ z + Bv * buf[(i + j) % d]
                if trajectory:
                    out.append(z)
        return np.array(out) if trajectory else z
