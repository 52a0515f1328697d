"""What a controller gets to see each control step: :class:`Measurement`.

This is the step contract's input (``controller.reset(meas)``, ``controller.step(meas) ->
tau``, :class:`opspace.control.base.Controller`), independent of the simulator: a robot
driver fills one per period from its encoders and sensors. The time stamp ``t`` is the
measurement's own (monotonic clock, seconds): controllers integrate over the measured
intervals between stamps, not over the nominal period.

:class:`Sensor` and :class:`MeasurementOptions` are the simulated sensor of
:class:`opspace.plant.Plant` that produces them (also importable from
:mod:`opspace.plant.measurement`).
Equations: docs/equations.md §3.6.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Measurement:
    """One control step's measurement.

    t: time stamp [s] (strictly increasing from one step to the next); q: joint positions
    [rad] (n,); qd: joint velocities [rad/s] (n,); h: end-effector wrench [N, N m] (6,),
    world-aligned at the end-effector, or None if the controller is not given one; tau:
    measured joint torque [N m] (n,) or None (recorded, not used by the controllers yet).
    The arrays are converted to float arrays (no copy if they already are).
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    h: np.ndarray | None = None
    tau: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.q = np.asarray(self.q, dtype=float)
        self.qd = np.asarray(self.qd, dtype=float)
        if self.h is not None:
            self.h = np.asarray(self.h, dtype=float)
        if self.tau is not None:
            self.tau = np.asarray(self.tau, dtype=float)


@dataclass(frozen=True)
class MeasurementOptions:
    """Sensor model. Defaults: exact q, qd, no wrench measurement.

    noise_q: white-noise std on q [rad]; noise_qd: on qd [rad/s]; quantization: encoder
    resolution [rad] (0 = none); velocity: "exact" or "difference" (backward difference of
    the measured q over Ts, as on a robot with encoders only); wrench: "none", "exact" or
    "noisy" (the sensor's), "robot" (the robot's own estimate, e.g. a Franka's
    ``O_F_ext_hat_K``; in simulation the exact wrench), or "observer" (none from the sensor:
    the controller estimates it,
    :mod:`opspace.control.observed_wrench`, with ``observer_gain`` [1/s] and
    ``observer_bias_time`` [s], ``observer_rows``, ``observer_filter_dc``); noise_h: std of
    wrench noise [N]; seed: random seed.
    """

    noise_q: float = 0.0
    noise_qd: float = 0.0
    quantization: float = 0.0
    velocity: str = "exact"
    wrench: str = "exact"
    noise_h: float = 0.0
    seed: int = 0
    observer_gain: float = 50.0  # wrench = "observer": the controller's observer gain [1/s]
    observer_bias_time: float = 0.1  # and its contact-free start [s]
    observer_rows: str = "all"  # and which of its rows the controller gets (all, force)
    observer_filter_dc: str = "model"  # and its filter model's DC gain (model, unit)


class Sensor:
    """Turns the true state into a :class:`Measurement` according to the options."""

    def __init__(self, options: MeasurementOptions, Ts: float, n: int):
        self.o, self.Ts, self.n = options, Ts, n
        self.rng = np.random.default_rng(options.seed)
        self._q_prev: np.ndarray | None = None

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.o.seed)
        self._q_prev = None

    def read_elsewhere(self, q_read: np.ndarray) -> None:
        """A reading of ``q`` taken for this sensor by a compiled period (the last one's):
        the next :meth:`read` differences against it."""
        self._q_prev = q_read

    def read(self, t: float, q: np.ndarray, qd: np.ndarray, h: np.ndarray) -> Measurement:
        o = self.o
        qm = q.copy()
        if o.noise_q > 0:
            qm += o.noise_q * self.rng.standard_normal(self.n)
        if o.quantization > 0:
            qm = np.round(qm / o.quantization) * o.quantization
        if o.velocity == "difference":
            qdm = np.zeros(self.n) if self._q_prev is None else (qm - self._q_prev) / self.Ts
        else:
            qdm = qd.copy()
            if o.noise_qd > 0:
                qdm += o.noise_qd * self.rng.standard_normal(self.n)
        self._q_prev = qm
        hm = None
        if o.wrench in ("exact", "robot"):  # robot: the robot's own estimate, ideal here
            hm = h.copy()
        elif o.wrench == "noisy":
            hm = h + o.noise_h * self.rng.standard_normal(6)
        return Measurement(t=t, q=qm, qd=qdm, h=hm)
