"""The filtered torque ``x3`` as the controller knows it (thesis 5.2c, 5.11).

The robot's torque channel delays each command by ``d`` control steps and passes it through
a filter ``F(s)`` before it reaches the motors (:mod:`opspace.plant.plant`). No sensor gives
the filtered torque, so a filter-aware controller runs *its own* model of the channel (its
delay estimate and its filter model, which may differ from the plant's: a design on F1 for
a plant with F2, or scaled coefficients) on *its own* past commands:

- ``x3_now``: the filtered torque at the present step;
- ``predict()``: the filtered torque ``d`` steps ahead, when the command computed now
  reaches the filter; it depends only on commands already sent (the ``d`` in the delay
  line), so it is known exactly for the model.

Timing (the plant's): the command of step k enters the filter during ``[k + d, k + d + 1)``
Ts, held constant; the filter is advanced exactly (zero-order hold, matrix exponential).

At the start the channel is taken to be in steady state holding ``tau_hold`` (the robot's
own controller held the arm before the run, as the plant assumes): the filter's output is
``tau_hold`` and every command in the delay line is ``tau_hold / dc_gain``.

The prediction, the present output and the push are the compiled kernel's
(``opspace._native.FilterModel``, src/native/channel_core.hpp), on this object's state
arrays; the filtered channel's compiled step holds a copy of the same kernel.
Equations: docs/equations.md §11.4.
"""

from __future__ import annotations

import numpy as np

from ..core import native
from ..core.torque_filter import TorqueFilter


class FilterEstimate:
    """The controller's model of delay + filter, per joint.

    num, den : the filter model's polynomial coefficients in s, highest power first.
    n : joints; Ts : control period [s]; delay : the controller's delay estimate [steps].
    """

    def __init__(self, num, den, n: int, Ts: float, delay: int = 0):
        if delay < 0:
            raise ValueError(f"delay = {delay}: must be >= 0")
        self.filter = TorqueFilter(num, den, n)
        self.n, self.Ts, self.d = n, float(Ts), int(delay)
        self.line = np.zeros((max(self.d, 1), n))  # commands in the delay line, oldest first
        self.u_last = np.zeros(n)  # the last command (the input it holds, without a delay)
        self.kernel = self._kernel()

    def _kernel(self):
        """The compiled filter model on this estimate's filter and delay."""
        f, k = self.filter, native._native.FilterModel()
        Ad, Bd = f.discrete(self.Ts)
        k.d, k.Ad, k.Bd = self.d, np.asarray(Ad, dtype=float), np.asarray(Bd, dtype=float)
        k.C, k.D = np.asarray(f.C, dtype=float), float(f.D)
        return k

    def __getstate__(self):
        state = self.__dict__.copy()
        state["kernel"] = None  # a compiled object does not pickle: rebuilt
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.kernel = self._kernel()

    # -- the first-order form the feedback linearisation needs ------------------------------
    @property
    def first_order(self) -> tuple[float, float] | None:
        """``(alpha, beta)`` of ``alpha / (s + beta)``, or None if the model is not of that
        form (then ``x3' = alpha tau - beta x3``, thesis 5.2c)."""
        num, den = self.filter.num, self.filter.den
        num = np.trim_zeros(num, "f")
        if len(den) != 2 or len(num) != 1:
            return None
        return float(num[0] / den[0]), float(den[1] / den[0])

    @property
    def dc_gain(self) -> float:
        return self.filter.dc_gain

    def reset(self, tau_hold: np.ndarray) -> None:
        """Steady state holding ``tau_hold`` (n,) [N m] at the filter's output."""
        u = np.asarray(tau_hold, dtype=float) / self.filter.dc_gain
        self.filter.reset(u)
        self.line[:] = u
        self.u_last = u.copy()

    def state_arrays(self):
        """The state arrays as the kernel takes them (float, C order), advanced in place by
        it: the filter's ``x`` (n, k), the delay ``line`` (max(d, 1), n), ``u_last`` (n,)."""
        f = self.filter
        if f.x.dtype != np.float64 or not f.x.flags.c_contiguous:
            f.x = np.ascontiguousarray(f.x, dtype=float)
        return f.x, self.line, self.u_last

    @property
    def x3_now(self) -> np.ndarray:
        """The filtered torque at the present step [N m] (n,) (for a filter with a direct
        feed-through, with the input of the last period)."""
        return self.kernel.x3_now(*self.state_arrays())

    def predict(self) -> np.ndarray:
        """The filtered torque ``d`` steps ahead [N m] (n,): the present state advanced over
        the ``d`` periods whose inputs (``tau(k-d) ... tau(k-1)``) are in the delay line.
        At ``k + d`` the input is this step's command, not known yet: for a filter with a
        direct feed-through the last known input stands in for it."""
        return self.kernel.predict_x3(*self.state_arrays())

    def push(self, tau_cmd: np.ndarray) -> None:
        """Record this step's command ``tau(k)`` and advance the model over ``[k, k+1)``,
        whose input is ``tau(k - d)``."""
        self.kernel.push(np.asarray(tau_cmd, dtype=float), *self.state_arrays())
