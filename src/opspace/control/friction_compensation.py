"""Friction compensation: which friction torque a controller adds, evaluated at which velocity.

The belief's friction law (thesis 4.20, :mod:`opspace.core.friction`) has a linear band
``|qd| < qd_th`` (0.01 rad/s) whose slope is steep: ``ts / qd_th``, 80 N m s/rad on the
YuMi's wrist joint 7, whose inertia is about 2e-4 kg m^2. Added at the *predicted* velocity
(``"model"``, the thesis's choice and this project's default), the compensation is a positive
velocity feedback of that slope seen through the torque delay: near zero velocity it switches
bang-bang between ``+-ts`` (measured on the showcase's conditions: 75-78 % of the wrist
torques' power above 10 Hz). A loop ``I qdd = s qd(t - tau)`` is stable only for
``s tau / I`` below order one,
which on joint 7 with a 2 ms delay asks for a band of ~8 rad/s: a smooth sign at the
predicted velocity cannot both compensate and be stable. So:

* ``"model"``: ``tau_f_hat(q, qd)`` at the predicted (or measured) velocity, exactly as
  before.
* ``"desired"``: the same law with its sign smoothed, ``tanh(v / band)`` in place of the
  band, at the velocity the controller *plans* (``v = qd_eq``, the integral of the
  equivalent control: the QP's joint velocity in predicted time), i.e. a feed-forward of the
  friction the planned motion meets. It does not feed the measured velocity back through the
  steep band, so it cannot ring with the delay; what it misses (the friction of motion the
  plan does not contain, e.g. the stick-slip the SMC itself causes) is left to the SMC.

``band`` [rad/s] (n,) smooths the planned velocity's sign; the law is
``[tc + (ts - tc) exp(-a |v|)] tanh(v / band) + kv v + eta (q + q0)``, which equals 4.20
outside the band to within ``ts (1 - tanh(|v| / band))``.
Equations: docs/equations.md §10.
"""

from __future__ import annotations

import numpy as np

from ..core.declared import Structure
from ..core.friction import FrictionModel, FrictionParams

#: the friction compensation modes (controller field ``friction_velocity``)
FRICTION_VELOCITIES = ("model", "desired")


class FrictionCompensation:
    """The friction torque a controller adds [N m] (n,).

    params: the belief's friction (None: nothing to add); velocity: one of
    :data:`FRICTION_VELOCITIES`; band: (n,) or scalar smoothing width of the desired
    velocity's sign [rad/s] (> 0; used by ``"desired"``).
    """

    #: declared (:mod:`opspace.core.declared`): a compiled controller copies them
    params, velocity = Structure(), Structure()

    def __init__(self, params: FrictionParams | None, velocity: str = "model",
                 band: float | np.ndarray = 0.05):
        if velocity not in FRICTION_VELOCITIES:
            raise ValueError(f"friction velocity {velocity!r}: one of "
                             f"{', '.join(FRICTION_VELOCITIES)}")
        self.params, self.velocity = params, velocity
        n = params.n if params is not None else 1
        self.band = np.broadcast_to(np.asarray(band, dtype=float), (n,)).copy()
        if np.any(~np.isfinite(self.band)) or np.any(self.band <= 0):
            raise ValueError(f"friction band {self.band.tolist()}: every value must be > 0")
        self._model = self._model_params = None

    @property
    def model(self) -> FrictionModel | None:
        """The friction model of :attr:`params` (None without one), rebuilt after
        :attr:`params` is assigned."""
        if self.params is None:
            return None
        if self._model_params is not self.params:
            self._model, self._model_params = FrictionModel(self.params), self.params
        return self._model

    @property
    def uses_desired(self) -> bool:
        """Whether :meth:`torque` reads the planned velocity (else the predicted one)."""
        return self.velocity == "desired"

    def torque(self, q: np.ndarray, qd: np.ndarray, qd_desired: np.ndarray | None = None
               ) -> np.ndarray:
        """The compensation [N m] (n,) at the state ``(q, qd)`` (predicted) with the planned
        joint velocity ``qd_desired`` [rad/s] (n,) (needed by ``"desired"``)."""
        p = self.params
        if p is None:
            return np.zeros_like(np.asarray(q, dtype=float))
        if self.velocity == "model":
            return self.model.torque(q, qd)
        if qd_desired is None:
            raise ValueError("friction velocity 'desired' needs the planned velocity")
        return smooth_friction(p, q, qd_desired, self.band)


def smooth_friction(p: FrictionParams, q: np.ndarray, v: np.ndarray,
                    band: np.ndarray) -> np.ndarray:
    """``[tc + (ts - tc) exp(-a |v|)] tanh(v / band) + kv v + eta (q + q0)`` [N m] (n,)."""
    av = np.abs(v)
    return ((p.tc + (p.ts - p.tc) * np.exp(-p.a * av)) * np.tanh(v / band) + p.kv * v
            + p.eta * (q + p.q0))
