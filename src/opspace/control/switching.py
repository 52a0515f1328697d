"""Switching functions of sliding-mode control (docs/equations.md §5; thesis eqs. 2.10-2.13, 4.21).

Each object maps the sliding variable ``sigma`` (n,) to the SMC correction
``v_smc`` (n,) with the sign that makes ``sigma sigma' < 0``; those with state (the
super-twisting integral) keep it and are reset with :meth:`reset`.

``f(sigma, dt)``: ``dt`` [s] is the measured time since the previous call (None: the
nominal period ``Ts``); only the super-twisting integral uses it.

The six laws of this module are evaluated by one compiled function
(``opspace._native.switching_law``, src/native/switching_core.hpp), the one the compiled
controllers run inside their steps; each declares its :attr:`~SwitchingFunction.code` and
:meth:`~SwitchingFunction.gains`, which is how a compiled controller takes it in. A
switching function of the user's (another subclass of :class:`SwitchingFunction`) has no
code and is called from Python.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..core import native
from ..core.declared import Structure
from ..core.errors import UnknownNameError

#: the switching laws by name, in the order of their compiled codes
SWITCHING_NAMES = ("none", "sign", "saturation", "sigmoid", "sta", "smooth_sta")



class SwitchingFunction(ABC):
    """``v_smc = -K f(sigma)`` for first-order SMC; the STA has its own law."""

    name = "switching"
    #: the compiled law's index in :data:`SWITCHING_NAMES`; None for a switching function
    #: that only Python evaluates (a compiled controller then calls it between its halves)
    code: int | None = None
    #: the gains, declared (:mod:`opspace.core.declared`): a compiled controller copies them
    K, delta, k1, k2, Ts, smooth = (Structure() for _ in range(6))

    @abstractmethod
    def __call__(self, sigma: np.ndarray, dt: float | None = None) -> np.ndarray:
        """The SMC correction for this step (n,); advances any internal state. ``dt``: the
        measured time since the previous call [s] (None: the nominal period)."""

    def reset(self) -> None:  # noqa: B027 - a no-op by default, not abstract
        """Clear the internal state (none for first-order functions)."""


@dataclass(frozen=True)
class SwitchingGains:
    """The compiled law's parameters for n joints/axes: ``K``, ``delta`` (first-order laws),
    ``k1``, ``k2`` (super-twisting), each (n,); ``sta_delta`` the smoothed STA's sigmoid
    width; ``Ts`` [s] the nominal period the STA integral advances by."""

    K: np.ndarray
    delta: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    sta_delta: float = 0.0
    Ts: float = 0.0


def _per_axis(a, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(a, dtype=float), (n,))


class _CompiledLaw(SwitchingFunction):
    """A law of :data:`SWITCHING_NAMES`, evaluated by ``opspace._native.switching_law``."""

    code = law = 0  # ``law``: the code this class's own evaluation runs

    def __init_subclass__(cls, **kwargs):
        """A subclass that brings its own ``__call__`` without declaring a ``code`` is a law
        of its own: Python evaluates it (``code`` None), its ``super().__call__`` still the
        parent's law."""
        super().__init_subclass__(**kwargs)
        if "code" in vars(cls):
            cls.law = cls.code
        elif "__call__" in vars(cls):
            cls.code = None

    def gains(self, n: int) -> SwitchingGains:
        """The law's parameters broadcast to ``n`` joints/axes."""
        zero = np.zeros(n)
        return SwitchingGains(zero, zero, zero, zero)

    def state(self, n: int) -> tuple[np.ndarray, np.ndarray, bool]:
        """``(w, f_prev, has_f_prev)``: the super-twisting's integral and last ``f(s)`` (n,),
        advanced in place by the compiled law (scratch arrays for the first-order laws)."""
        scratch = getattr(self, "_scratch", None)
        if scratch is None or scratch.shape != (n,):
            scratch = self._scratch = np.zeros(n)
        return scratch, scratch, False

    def stepped(self) -> None:
        """Book an evaluation that advanced :meth:`state` in place (this object's own call,
        or a compiled controller's step)."""

    def __call__(self, sigma, dt=None):
        sigma = np.asarray(sigma, dtype=float)
        s = sigma.reshape(-1)
        n = s.shape[0]
        g = self.gains(n)
        w, f_prev, has_f_prev = self.state(n)
        v = native._native.switching_law(self.law, g.K, g.delta, g.k1, g.k2, g.sta_delta,
                                         g.Ts, s, g.Ts if dt is None else float(dt), w,
                                         f_prev, has_f_prev)
        self.stepped()
        return v.reshape(sigma.shape)


class Sign(_CompiledLaw):
    """``f = sgn(sigma)`` (2.10). K: gain per joint/axis (n,) or scalar."""

    name, code = "sign", SWITCHING_NAMES.index("sign")

    def __init__(self, K):
        self.K = np.asarray(K, dtype=float)

    def gains(self, n):
        zero = np.zeros(n)
        return SwitchingGains(_per_axis(self.K, n), np.ones(n), zero, zero)


class Saturation(_CompiledLaw):
    """``f = clip(sigma / delta, -1, 1)`` (2.11 with its erratum): linear in the boundary
    layer ``|sigma| < delta``."""

    name, code = "saturation", SWITCHING_NAMES.index("saturation")

    def __init__(self, K, delta):
        self.K, self.delta = np.asarray(K, dtype=float), np.asarray(delta, dtype=float)

    def gains(self, n):
        zero = np.zeros(n)
        return SwitchingGains(_per_axis(self.K, n), _per_axis(self.delta, n), zero, zero)


class Sigmoid(_CompiledLaw):
    """``f = sigma / (delta + |sigma|)`` (2.12)."""

    name, code = "sigmoid", SWITCHING_NAMES.index("sigmoid")
    __init__, gains = Saturation.__init__, Saturation.gains


class SuperTwisting(_CompiledLaw):
    """Super-twisting algorithm (2.13), discretised by forward Euler:

        u = -k1 sqrt(|s|) f(s) + w,     w_{k+1} = w_k - dt_{k+1} k2 f(s_k)

    with ``f = sgn`` or, for the *smoothed* STA (4.21), the sigmoid ``s / (delta + |s|)``.
    Gains from the thesis's parametrisation: ``k1 = u_g sqrt(W)``, ``k2 = v_g sqrt(W)``.

    ``dt_{k+1}`` is the measured interval to the next call, known only then: each call
    advances ``w`` by the nominal ``Ts`` (so :attr:`w` is the integral predicted for the
    next call) and the next call, given its measured ``dt``, corrects the step by
    ``-(dt - Ts) k2 f(s_k)``; with ``dt`` None or equal to ``Ts`` nothing changes.
    State: :attr:`w` and :attr:`f_prev` (the last call's ``f(s)``, meaningful where
    :attr:`has_f_prev`), (n,) each once called.
    """

    name = "sta"
    code = SWITCHING_NAMES.index("sta")

    def __init__(self, k1, k2, Ts: float, smooth: bool = False, delta: float = 0.1):
        self.k1, self.k2 = np.asarray(k1, dtype=float), np.asarray(k2, dtype=float)
        self.Ts, self.smooth, self.delta = float(Ts), smooth, float(delta)
        shape = np.broadcast(self.k1, self.k2).shape
        self.w, self.f_prev, self.has_f_prev = np.zeros(shape), np.zeros(shape), False
        if smooth:
            self.name = "smooth_sta"
            self.law = SWITCHING_NAMES.index("smooth_sta")
            if self.code is not None:
                self.code = self.law

    @classmethod
    def from_W(cls, u_g: float, v_g: float, W, Ts: float, smooth=False, delta=0.1):
        sW = np.sqrt(np.asarray(W, dtype=float))
        return cls(u_g * sW, v_g * sW, Ts, smooth, delta)

    def reset(self):
        self.w = np.zeros_like(self.w)
        self.f_prev, self.has_f_prev = np.zeros_like(self.f_prev), False

    def gains(self, n):
        zero = np.zeros(n)
        return SwitchingGains(zero, zero, _per_axis(self.k1, n), _per_axis(self.k2, n),
                              self.delta, self.Ts)

    def state(self, n):
        if self.w.shape != (n,):
            self.w = np.broadcast_to(self.w, (n,)).copy()
        if self.f_prev.shape != (n,):
            self.f_prev = np.broadcast_to(self.f_prev, (n,)).copy()
        return self.w, self.f_prev, self.has_f_prev

    def stepped(self):
        self.has_f_prev = True


class NoSwitching(_CompiledLaw):
    """``v_smc = 0``: the equivalent control alone (the 'without SMC' comparisons)."""

    name, code = "none", SWITCHING_NAMES.index("none")

    def __init__(self, n: int):
        self.n = n

    def __call__(self, sigma, dt=None):
        return np.zeros(np.shape(sigma))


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
