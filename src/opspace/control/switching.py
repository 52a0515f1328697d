"""Switching functions of sliding-mode control (docs/equations.md §5; thesis eqs. 2.10-2.13, 4.21).

Each object maps the sliding variable ``sigma`` (n,) to the SMC correction
``v_smc`` (n,) with the sign that makes ``sigma sigma' < 0``; those with state (the
super-twisting integral) keep it and are reset with :meth:`reset`.

``f(sigma, dt)``: ``dt`` [s] is the measured time since the previous call (None: the
nominal period ``Ts``); only the super-twisting integral uses it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..core.errors import UnknownNameError


class SwitchingFunction(ABC):
    """``v_smc = -K f(sigma)`` for first-order SMC; the STA has its own law."""

    name = "switching"

    @abstractmethod
    def __call__(self, sigma: np.ndarray, dt: float | None = None) -> np.ndarray:
        """The SMC correction for this step (n,); advances any internal state. ``dt``: the
        measured time since the previous call [s] (None: the nominal period)."""

    def reset(self) -> None:  # noqa: B027 - a no-op by default, not abstract
        """Clear the internal state (none for first-order functions)."""


class Sign(SwitchingFunction):
    """``f = sgn(sigma)`` (2.10). K: gain per joint/axis (n,) or scalar."""

    name = "sign"

    def __init__(self, K):
        self.K = np.asarray(K, dtype=float)

    def __call__(self, sigma, dt=None):
        return -self.K * np.sign(sigma)


class Saturation(SwitchingFunction):
    """``f = clip(sigma / delta, -1, 1)`` (2.11 with its erratum): linear in the boundary
    layer ``|sigma| < delta``."""

    name = "saturation"

    def __init__(self, K, delta):
        self.K, self.delta = np.asarray(K, dtype=float), np.asarray(delta, dtype=float)

    def __call__(self, sigma, dt=None):
        return -self.K * np.clip(sigma / self.delta, -1.0, 1.0)


class Sigmoid(SwitchingFunction):
    """``f = sigma / (delta + |sigma|)`` (2.12)."""

    name = "sigmoid"

    def __init__(self, K, delta):
        self.K, self.delta = np.asarray(K, dtype=float), np.asarray(delta, dtype=float)

    def __call__(self, sigma, dt=None):
        return -self.K * sigma / (self.delta + np.abs(sigma))


class SuperTwisting(SwitchingFunction):
    """Super-twisting algorithm (2.13), discretised by forward Euler:

        u = -k1 sqrt(|s|) f(s) + w,     w_{k+1} = w_k - dt_{k+1} k2 f(s_k)

    with ``f = sgn`` or, for the *smoothed* STA (4.21), the sigmoid ``s / (delta + |s|)``.
    Gains from the thesis's parametrisation: ``k1 = u_g sqrt(W)``, ``k2 = v_g sqrt(W)``.

    ``dt_{k+1}`` is the measured interval to the next call, known only then: each call
    advances ``w`` by the nominal ``Ts`` (so :attr:`w` is the integral predicted for the
    next call) and the next call, given its measured ``dt``, corrects the step by
    ``-(dt - Ts) k2 f(s_k)``; with ``dt`` None or equal to ``Ts`` nothing changes.
    """

    name = "sta"

    def __init__(self, k1, k2, Ts: float, smooth: bool = False, delta: float = 0.1):
        self.k1, self.k2 = np.asarray(k1, dtype=float), np.asarray(k2, dtype=float)
        self.Ts, self.smooth, self.delta = float(Ts), smooth, float(delta)
        self.w = np.zeros(np.broadcast(self.k1, self.k2).shape)
        self._f_prev: np.ndarray | None = None  # f(s) of the last call
        if smooth:
            self.name = "smooth_sta"

    @classmethod
    def from_W(cls, u_g: float, v_g: float, W, Ts: float, smooth=False, delta=0.1):
        sW = np.sqrt(np.asarray(W, dtype=float))
        return cls(u_g * sW, v_g * sW, Ts, smooth, delta)

    def reset(self):
        self.w = np.zeros_like(self.w)
        self._f_prev = None

    def _f(self, s):
        return s / (self.delta + np.abs(s)) if self.smooth else np.sign(s)

    def __call__(self, sigma, dt=None):
        if dt is not None and self._f_prev is not None and dt != self.Ts:
            self.w = self.w - (dt - self.Ts) * self.k2 * self._f_prev
        f = self._f(sigma)
        u = -self.k1 * np.sqrt(np.abs(sigma)) * f + self.w
        self.w = self.w - self.Ts * self.k2 * f
        self._f_prev = f
        return u


class NoSwitching(SwitchingFunction):
    """``v_smc = 0``: the equivalent control alone (the 'without SMC' comparisons)."""

    name = "none"

    def __init__(self, n: int):
        self.zero = np.zeros(n)

    def __call__(self, sigma, dt=None):
        return self.zero.copy()


SWITCHING_NAMES = ("none", "sign", "saturation", "sigmoid", "sta", "smooth_sta")


def make_switching(name: str, n: int, Ts: float, K=50.0, delta=0.2, u_g=1.1, v_g=1.5,
                   W=100.0) -> SwitchingFunction:
    """A switching function by name, with per-joint/axis gains broadcast to (n,)."""
    K = np.broadcast_to(np.asarray(K, dtype=float), (n,)).copy()
    W = np.broadcast_to(np.asarray(W, dtype=float), (n,)).copy()
    if name == "none":
        return NoSwitching(n)
    if name == "sign":
        return Sign(K)
    if name == "saturation":
        return Saturation(K, delta)
    if name == "sigmoid":
        return Sigmoid(K, delta)
    if name in ("sta", "smooth_sta"):
        return SuperTwisting.from_W(u_g, v_g, W, Ts, smooth=name == "smooth_sta", delta=delta)
    raise UnknownNameError("switching function", name, list(SWITCHING_NAMES))
