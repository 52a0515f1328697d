"""Joint friction model (thesis eq. 4.20), continuous through zero velocity.

For ``|qd| >= qd_th``::

    tau_f = [tc + (ts - tc) exp(-a |qd|)] sgn(qd) + kv qd + eta (q + q0)

and for ``|qd| < qd_th`` the straight line through the values at ``-qd_th`` and ``+qd_th``.
Equations: docs/equations.md §3.3.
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
    """Evaluates eq. (4.20) and its velocity derivative; no state.

    :meth:`torque` and :meth:`dtorque_dqd` take one state (shape (n,)) on a scalar path: the
    exponentials as one numpy call, the rest per joint on Python floats, in the same order
    of the same IEEE operations as the array expressions of :meth:`torque_array` and
    :meth:`dtorque_dqd_array` (the reference, used for any other shape), so the two agree
    bit for bit (``tests/test_plant.py``) at a third of the cost for a 7-joint arm (numpy's
    per-call overhead, ~1 us a call here, is most of an array expression on 7 numbers).
    """

    def __init__(self, params: FrictionParams):
        self.p = params
        p = params
        # values of the velocity-dependent part at +qd_th (the band's end points)
        self._tau_th = (p.tc + (p.ts - p.tc) * np.exp(-p.a * p.qd_th)) + p.kv * p.qd_th
        self._band_slope = self._tau_th / p.qd_th
        self._neg_a = -p.a  # as the array path computes it: -p.a, then times |qd|
        # per joint, as Python floats: (qd_th, band slope, tc, ts - tc, kv, eta, q0)
        self._rows = list(zip(p.qd_th.tolist(), self._band_slope.tolist(), p.tc.tolist(),
                              (p.ts - p.tc).tolist(), p.kv.tolist(), p.eta.tolist(),
                              p.q0.tolist(), strict=True))
        # for the derivative: (qd_th, band slope, -(ts - tc) * a, kv)
        self._drows = list(zip(p.qd_th.tolist(), self._band_slope.tolist(),
                               (-(p.ts - p.tc) * p.a).tolist(), p.kv.tolist(), strict=True))

    @property
    def band_slope(self) -> np.ndarray:
        """Slope of the linear band ``|qd| < qd_th`` [N m s/rad] (n,)."""
        return self._band_slope

    def _outer(self, qd: np.ndarray) -> np.ndarray:
        p = self.p
        aqd = np.abs(qd)
        return (p.tc + (p.ts - p.tc) * np.exp(-p.a * aqd)) * np.sign(qd) + p.kv * qd

    def _one_state(self, q, qd) -> bool:
        n = self.p.n
        return (type(qd) is np.ndarray and type(q) is np.ndarray and qd.shape == (n,)
                and q.shape == (n,) and qd.dtype == np.float64 and q.dtype == np.float64)

    def torque(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Friction torque [N m], shape (n,), opposing motion (enters the plant with + sign
        on the left-hand side of ``B qdd + n + tau_f = tau``)."""
        if not self._one_state(q, qd):
            return self.torque_array(q, qd)
        ex = np.exp(self._neg_a * np.abs(qd)).tolist()
        out = []
        for (th, slope, tc, dts, kv, eta, q0), v, x, e in zip(self._rows, qd.tolist(),
                                                               q.tolist(), ex, strict=True):
            if abs(v) < th:
                t = slope * v
            else:
                sgn = 1.0 if v > 0.0 else -1.0 if v < 0.0 else v  # np.sign (0 -> 0, nan -> nan)
                t = (tc + dts * e) * sgn + kv * v
            out.append(t + eta * (x + q0))
        return np.array(out)

    def torque_array(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """:meth:`torque` as array expressions, for any broadcastable shapes (the reference
        of the scalar path)."""
        p = self.p
        inside = np.abs(qd) < p.qd_th
        tau = np.where(inside, self._band_slope * qd, self._outer(qd))
        return tau + p.eta * (q + p.q0)

    def dtorque_dqd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Diagonal of d tau_f / d qd [N m s/rad], shape (n,)."""
        if not self._one_state(q, qd):
            return self.dtorque_dqd_array(q, qd)
        ex = np.exp(self._neg_a * np.abs(qd)).tolist()
        return np.array([slope if abs(v) < th else c * e + kv
                         for (th, slope, c, kv), v, e in zip(self._drows, qd.tolist(), ex,
                                                             strict=True)])

    def dtorque_dqd_array(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """:meth:`dtorque_dqd` as array expressions (the reference of the scalar path)."""
        p = self.p
        aqd = np.abs(qd)
        outer = -(p.ts - p.tc) * p.a * np.exp(-p.a * aqd) + p.kv
        return np.where(aqd < p.qd_th, self._band_slope, outer)
