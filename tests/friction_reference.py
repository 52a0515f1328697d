"""A readable reference of the joint friction law, eq. (4.20) (docs/equations.md §3.3), as
numpy array expressions, for the tests of the compiled kernel (src/native/friction_core.hpp)
that :class:`opspace.core.friction.FrictionModel` calls."""

from __future__ import annotations

import numpy as np

from opspace.core.friction import FrictionParams


def _outer(p: FrictionParams, qd):
    return (p.tc + (p.ts - p.tc) * np.exp(-p.a * np.abs(qd))) * np.sign(qd) + p.kv * qd


def band_slope(p: FrictionParams) -> np.ndarray:
    """The slope of the band: the outer law's value at ``+qd_th`` over ``qd_th``."""
    return _outer(p, p.qd_th) / p.qd_th


def torque(p: FrictionParams, q, qd) -> np.ndarray:
    """tau_f [N m] for any broadcastable (..., n) states."""
    inside = np.abs(qd) < p.qd_th
    return np.where(inside, band_slope(p) * qd, _outer(p, qd)) + p.eta * (q + p.q0)


def dtorque_dqd(p: FrictionParams, qd) -> np.ndarray:
    """d tau_f / d qd [N m s/rad] (..., n)."""
    aqd = np.abs(qd)
    outer = -(p.ts - p.tc) * p.a * np.exp(-p.a * aqd) + p.kv
    return np.where(aqd < p.qd_th, band_slope(p), outer)
