"""Any controller with the end-effector wrench estimated instead of measured:
:class:`ObservedWrench` (``plant.measurement.wrench = "observer"``).

Each step the :class:`~opspace.control.momentum_observer.MomentumObserver` on the
controller's own model is given the torque the controller believes reached the joints over
the last period (:class:`~opspace.control.applied_torque.AppliedTorque`: its own commands
through its model of the delay line and, if it has one, the torque filter), starting, as
the plant's channel does, full of the torque that holds the start pose. The wrench from the residual
(damped least squares through ``J^T``) is handed to the controller as its measurement's
``h``.

Bias handling: the residual of an uncertain model is not zero even without contact (its
gravity error, for one). Over the first ``bias_time`` seconds, assumed free of contact, the
wrench is handed over as zero while its mean is taken; from then on that mean is subtracted
(a constant offset: right at the start pose, approximate as the arm moves away from it).

Rows (``rows``): "all" hands the controller the whole estimated wrench; "force" only its
force rows (the moments zero). What is left of the model's error in the residual after the
bias is a phantom wrench (:func:`opspace.studies.observer_study.phantom_stiffness`); a controller
that feeds ``J^T h`` forward (op-space SMPC without a filter model) takes its moment rows,
which a position-only task impedance does not need, as torque. Measured once by hand on
``impedance_wrench`` with ``N_hat = 0.9 N``: "all" ends in the end stops (the wrist's
joints 5 and 7 leave first, at ~1.1 s), "force" keeps the run (its stiffness still off by
the phantom force).

Beside a measured wrench (``use = "measured"``, ``plant.measurement.wrench = "robot"``: a
robot's own estimate, e.g. a Franka's ``O_F_ext_hat_K``): the observer runs on the same run
and its wrench is logged (``h_est``), but the controller is handed the measured one.

Filter gain (``filter_dc``): "model" feeds the observer the torque through the filter model
as it is; "unit" rescales the model's numerator to a unit DC gain (a torque channel that,
held, passes its command: the F2 the plant has does; the thesis's F1, ``74.93 / (s +
72.9)``, passes 1.028 times it, which the observer would read as an external torque of 2.8 %
of the holding torque).
Equations: docs/equations.md §13.2.
"""

from __future__ import annotations

import numpy as np

from ..core.measurement import Measurement
from .applied_torque import AppliedTorque
from .base import Controller, EventLog
from .momentum_observer import MomentumObserver


class ObservedWrench(Controller):
    """``inner`` given the observer's wrench (module docstring).

    K_O : observer gain [1/s]; delay : the torque delay the controller knows [steps];
    filter_model : ``(num, den)`` of its torque-filter model, or None; bias_time [s];
    hold : ``q -> (n,)``, the channel's torque holding a pose at the start (default: the
    model's gravity); rows : "all" or "force", the wrench rows handed over (module
    docstring); filter_dc : "model" or "unit" (module docstring); use : "observer" (the
    controller gets the observer's wrench) or "measured" (it gets the measurement's, the
    observer's beside it in ``h_est``).
    """

    ROWS = ("all", "force")
    FILTER_DC = ("model", "unit")
    USES = ("observer", "measured")

    name = "observed_wrench"

    def __init__(self, inner: Controller, K_O: float = 50.0, delay: int = 0,
                 filter_model=None, bias_time: float = 0.1, hold=None, rows: str = "all",
                 filter_dc: str = "model", use: str = "observer"):
        if use not in self.USES:
            raise ValueError(f"use = {use!r}: one of {', '.join(self.USES)}")
        self.use = use
        if rows not in self.ROWS:
            raise ValueError(f"rows = {rows!r}: one of {', '.join(self.ROWS)}")
        if filter_dc not in self.FILTER_DC:
            raise ValueError(f"filter_dc = {filter_dc!r}: one of {', '.join(self.FILTER_DC)}")
        self.filter_model = filter_model  # as given
        if filter_model is not None and filter_dc == "unit":
            if np.asarray(filter_model[0], dtype=float)[-1] == 0:
                raise ValueError("filter_dc = 'unit': the filter model has zero DC gain "
                                 "(num[-1] = 0)")
            num, den = (np.atleast_1d(np.asarray(c, dtype=float)) for c in filter_model)
            filter_model = (num * (den[-1] / num[-1]), den)  # DC gain num(0) / den(0) = 1
        super().__init__(inner.model, inner.Ts)
        self.rows, self.filter_dc = rows, filter_dc
        self.inner = inner
        self.observer = MomentumObserver(inner.model, K_O)
        self.delay = int(delay)
        self.applied = AppliedTorque(inner.n, inner.Ts, self.delay, filter_model)
        self.bias_time = float(bias_time)
        self._hold = hold or inner.model.gravity

    # the inner controller's events and signals, and what a task-space tool looks for
    @property
    def events(self) -> EventLog:
        return self.inner.events

    @events.setter
    def events(self, log: EventLog) -> None:
        pass  # the inner controller keeps its own

    def signal_shapes(self) -> dict[str, tuple[int, ...]]:
        return {**self.inner.signal_shapes(), "h_est": (6,)}

    def __getattr__(self, name):  # x_d, idx, d, constraint_info, config ...
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    # -- the step contract --------------------------------------------------------------------
    def _reset(self, meas: Measurement) -> None:
        q, qd = np.asarray(meas.q, dtype=float), np.asarray(meas.qd, dtype=float)
        self.applied.reset(np.asarray(self._hold(q), dtype=float))
        self.observer.reset(q, qd)
        self._t0 = float(meas.t)
        self._bias_sum, self._bias_n = np.zeros(6), 0
        self.bias: np.ndarray | None = None
        h0 = np.zeros(6) if self.use == "observer" or meas.h is None else meas.h
        self.inner.reset(Measurement(t=meas.t, q=q, qd=qd, h=h0, tau=meas.tau))
        self.signals = self.inner.signals

    def _step(self, meas: Measurement, dt: float) -> np.ndarray:
        q, qd = np.asarray(meas.q, dtype=float), np.asarray(meas.qd, dtype=float)
        self.observer.update(q, qd, self.applied.last, dt)  # the torque over the period just ended
        h = self.observer.wrench(q)
        if self.rows == "force":
            h[3:] = 0.0
        if self.bias is None:
            self._bias_sum += h
            self._bias_n += 1
            if meas.t - self._t0 >= self.bias_time - 1e-9 * self.Ts:
                self.bias = self._bias_sum / self._bias_n
            h_used = np.zeros(6)
        else:
            h_used = h - self.bias
        h_in = h_used
        if self.use == "measured":
            h_in = np.zeros(6) if meas.h is None else np.asarray(meas.h, dtype=float)
        tau = self.inner.step(Measurement(t=meas.t, q=q, qd=qd, h=h_in, tau=meas.tau))
        self.applied.push(tau)
        self.signals = self.inner.signals
        self.signals["h_est"] = h_used
        return tau
