"""Joint friction model (thesis eq. 4.20), continuous through zero velocity.

For ``|qd| >= qd_th``::

    tau_f = [tc + (ts - tc) exp(-a |qd|)] sgn(qd) + kv qd + eta (q + q0)

and for ``|qd| < qd_th`` the straight line through the values at ``-qd_th`` and ``+qd_th``.
The parameters live here; the formula is the compiled kernel's (:class:`FrictionModel`).
Equations: docs/equations.md §3.3.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from . import declared, native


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

    The formula is the compiled kernel's (``opspace._native.Friction``,
    src/native/friction_core.hpp), written there once: the plant's truth, the controllers'
    compensation and the compiled steps all evaluate it. :meth:`torque` and
    :meth:`dtorque_dqd` take one state, two (n,) arrays, or any broadcastable stack of
    states (..., n), evaluated row by row; :meth:`rate` one state.
    """

    def __init__(self, params: FrictionParams):
        self.p = params
        self.kernel = self._kernel_of(params)

    @staticmethod
    def _kernel_of(p: FrictionParams):
        return native._native.Friction(p.tc, p.ts, p.a, p.kv, p.eta, p.q0, p.qd_th)

    def __getstate__(self):
        return {"p": self.p}  # a compiled object does not pickle: rebuilt from the parameters

    def __setstate__(self, state):
        self.p = state["p"]
        self.kernel = self._kernel_of(self.p)

    def params_changed(self) -> None:
        """Call after changing :attr:`p`'s arrays in place: the kernel holds a copy of them
        (:meth:`opspace.core.model.RobotModel.model_changed` calls it for its friction); the
        compiled parts holding copies of it are rebuilt (a declared change)."""
        self.kernel = self._kernel_of(self.p)
        declared.changed()

    @property
    def band_slope(self) -> np.ndarray:
        """Slope of the linear band ``|qd| < qd_th`` [N m s/rad] (n,)."""
        return self.kernel.band_slope

    def _rows(self, *arrays: np.ndarray) -> tuple[tuple[int, ...], list[np.ndarray]]:
        """The common shape of ``arrays`` (..., n) and each as (m, n) rows."""
        n = self.p.n
        full = np.broadcast_arrays(*arrays)
        shape = full[0].shape
        if not shape or shape[-1] != n:
            raise ValueError(f"friction: states of shape {shape}: expected (..., {n})")
        return shape, [np.ascontiguousarray(a.reshape(-1, n)) for a in full]

    def torque(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Friction torque [N m], shape of the states (n,) or (..., n), opposing motion
        (enters the plant with + sign on the left-hand side of ``B qdd + n + tau_f = tau``)."""
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        if q.ndim == 1 and qd.ndim == 1:
            return self.kernel.torque(q, qd)
        shape, (Q, QD) = self._rows(q, qd)
        return self.kernel.torque_rows(Q, QD).reshape(shape)

    def dtorque_dqd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Diagonal of d tau_f / d qd [N m s/rad], the shape of the states (n,) or (..., n)."""
        qd = np.asarray(qd, dtype=float)
        if qd.ndim == 1 and np.ndim(q) <= 1:
            return self.kernel.dtorque_dqd(qd)
        shape, (_, QD) = self._rows(np.asarray(q, dtype=float), qd)
        return self.kernel.dtorque_rows(QD).reshape(shape)

    def rate(self, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """``d tau_f / dt = eta qd + (d tau_f / d qd) qdd`` along the motion ``q' = qd``,
        ``qd' = qdd`` [N m/s] (n,): at the band's edges, the derivative of the side ``qd`` is
        on."""
        return self.kernel.rate(np.asarray(qd, dtype=float), np.asarray(qdd, dtype=float))
