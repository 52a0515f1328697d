"""Joint friction model (thesis eq. 4.20), continuous through zero velocity.

For ``|qd| >= qd_th``::

    tau_f = [tc + (ts - tc) exp(-a |qd|)] sgn(qd) + kv qd + eta (q + q0)

and for ``|qd| < qd_th`` the straight line through the values at ``-qd_th`` and ``+qd_th``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


@dataclass(frozen=True)
class FrictionParams:
    """Per-joint friction parameters; every field is an array of shape (n,).

    tc: Coulomb level [N m]; ts: static (breakaway) level [N m]; a: Stribeck rate [s/rad];
    kv: viscous coefficient [N m s/rad]; eta: position-dependent slope [N m/rad];
    q0: position offset of that term [rad]; qd_th: half-width of the linear band [rad/s].
    """

    tc: np.ndarray
    ts: np.ndarray
    a: np.ndarray
    kv: np.ndarray
    eta: np.ndarray
    q0: np.ndarray
    qd_th: np.ndarray
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        n = None
        for name in ("tc", "ts", "a", "kv", "eta", "q0", "qd_th"):
            arr = np.atleast_1d(np.asarray(getattr(self, name), dtype=float))
            if n is None:
                n = arr.shape[0]
            if arr.shape != (n,):
                raise ValueError(f"friction.{name}: expected shape ({n},), got {arr.shape}")
            object.__setattr__(self, name, arr)
        if np.any(self.qd_th <= 0):
            raise ValueError(f"friction.qd_th = {self.qd_th.tolist()}: must be > 0")

    @property
    def n(self) -> int:
        return self.tc.shape[0]

    def scaled(self, factor: float) -> FrictionParams:
        """The same model with every torque level scaled by ``factor`` (a model error)."""
        return replace(self, tc=self.tc * factor, ts=self.ts * factor, kv=self.kv * factor,
                       eta=self.eta * factor)


class FrictionModel:
    """Evaluates eq. (4.20) and its velocity derivative; no state."""

    def __init__(self, params: FrictionParams):
        self.p = params
        p = params
        # values of the velocity-dependent part at +qd_th (the band's end points)
        self._tau_th = (p.tc + (p.ts - p.tc) * np.exp(-p.a * p.qd_th)) + p.kv * p.qd_th
        self._band_slope = self._tau_th / p.qd_th

    def _outer(self, qd: np.ndarray) -> np.ndarray:
        p = self.p
        aqd = np.abs(qd)
        return (p.tc + (p.ts - p.tc) * np.exp(-p.a * aqd)) * np.sign(qd) + p.kv * qd

    def torque(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Friction torque [N m], shape (n,), opposing motion (enters the plant with + sign
        on the left-hand side of ``B qdd + n + tau_f = tau``)."""
        p = self.p
        inside = np.abs(qd) < p.qd_th
        tau = np.where(inside, self._band_slope * qd, self._outer(qd))
        return tau + p.eta * (q + p.q0)

    def dtorque_dqd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Diagonal of d tau_f / d qd [N m s/rad], shape (n,)."""
        p = self.p
        aqd = np.abs(qd)
        outer = -(p.ts - p.tc) * p.a * np.exp(-p.a * aqd) + p.kv
        return np.where(aqd < p.qd_th, self._band_slope, outer)
