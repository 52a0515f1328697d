"""Per-joint gains from a robot model: :func:`default_gains` (a critically damped joint PD, an
optional integral, at a frequency per joint), and :func:`per_joint` (a scalar or per-joint
value, checked). The robot's own joint controller, the runtime's safe hold and a
controller's collision reaction design their joint loops with them.
Equations: docs/equations.md §3.8.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .model import RobotModel


def per_joint(name: str, value, n: int, minimum: float = 0.0,
               strict: bool = False) -> np.ndarray:
    """A scalar or (n,) value as a finite float array (n,), every entry ``>= minimum``
    (``> minimum`` if ``strict``); ValueError naming ``name`` otherwise."""
    a = np.array(value, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"{name} = {value!r}: shape {a.shape}, expected a scalar or ({n},)")
    bad = ~np.isfinite(a) | ((a <= minimum) if strict else (a < minimum))
    if bad.any():
        rel = ">" if strict else ">="
        raise ValueError(f"{name} = {value!r}: every entry must be finite and {rel} {minimum}")
    return a


def default_gains(model: RobotModel, q=None, omega=25.0, integral_ratio: float = 0.1,
                  Ts: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-joint PID gains ``(kp, kd, ki)`` (n,) each for ``model`` at ``q`` [rad] (None:
    zeros clipped to the limits).

    Each joint is treated as a decoupled inertia ``b = B_ii(q)`` [kg m^2] closed by a
    critically damped PD at ``omega`` [rad/s] (scalar or (n,)): ``kp = b omega^2``, ``kd = 2
    b omega`` (a double pole at ``-omega`` whatever the joint's inertia). The integral ``ki
    = integral_ratio b omega^3`` adds a slow real pole: at the default 0.1 the loop ``b s^3 +
    kd s^2 + kp s + ki`` has real poles at ``-0.13, -0.59, -1.28 omega`` (no oscillation),
    so a constant disturbance (friction, gravity model error) decays with a time constant of
    ~ ``8 / omega``. The default 25 rad/s is a stiff but not aggressive joint loop.

    ``Ts`` [s]: the period at which the loop is sampled (torque held in between); if given,
    a joint's ``omega`` is capped at ``b_eff / (4 b Ts)``, ``b_eff = 1 / (B^-1)_ii`` its
    inertia with the other joints free, so that its velocity loop alone has ``kd Ts / b_eff
    <= 1/2``: room for two joints sharing one light mode. That matters for the YuMi near
    ``q2 = 0`` (joints 1 and 3 coaxial: ``b_eff ~ 7e-3`` against ``B_11 ~ 0.16 kg m^2``), where
    the uncapped decoupled design is unstable when sampled at 1 ms (at ``q_start``: the
    linearised sampled loop's spectral radius is 1.25 without the cap, 0.995 with it, joints
    1 and 3 then at ~11 rad/s). Without ``Ts`` no cap (a continuous loop).

    On the light YuMi wrist (``B_77 ~ 2e-4 kg m^2``) the default gives small gains (``kp
    ~ 0.1 N m/rad``): against the wrist's breakaway friction (~0.9 N m) such a joint lags
    until the integral builds up; raise ``omega`` for those joints if that matters.
    """
    n = model.n
    if q is None:
        q = np.clip(np.zeros(n), model.q_min, model.q_max)
    B = model.mass_matrix(np.asarray(q, dtype=float))
    b = np.diag(B).copy()
    w = per_joint("omega", omega, n, strict=True)
    if not (np.isfinite(integral_ratio) and integral_ratio >= 0):
        raise ValueError(f"integral_ratio = {integral_ratio!r}: must be finite and >= 0")
    if Ts is not None:
        if not (np.isfinite(Ts) and Ts > 0):
            raise ValueError(f"Ts = {Ts!r}: the sampling period must be finite and > 0 [s]")
        b_eff = 1.0 / np.diag(np.linalg.inv(B))
        w = np.minimum(w, b_eff / (4.0 * b * Ts))
    return b * w**2, 2.0 * b * w, integral_ratio * b * w**3
