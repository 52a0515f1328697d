"""A collision reflex around any controller: :class:`CollisionReflex` (scenario section
``[collision]``).

Each control step the :class:`~opspace.control.collision_detector.CollisionDetector` on the
controller's own model is given the torque the controller believes reached the joints over
the last period (:class:`~opspace.control.applied_torque.AppliedTorque`: its commands
through its model of the delay and the torque filter). Its residual is the external joint
torque the momentum observer sees; when, bias-free, it exceeds ``threshold`` [N m] on any
joint for ``dwell`` samples a collision is declared (an event ``kind = "collision"``) and,
from that same step on, the controller's command is replaced by the reaction:

* ``"hold"``: the arm stopped where it is, ``tau = tau_hold(q_c) + kp (q_c - q) - kd qd``
  about the pose ``q_c`` at the detection (:class:`~opspace.control.hold.HoldLaw`, the
  runtime's safe hold: its weight carried, a critically damped joint PD at ``hold_omega``);
* ``"compliant"``: the arm yields, ``tau = tau_hold(q) - kd qd``: its weight carried, only
  damping, so the obstacle pushes it back to where it no longer presses.

The reaction latches until :meth:`reset`. The detection needs the residual to rise through
``K_O / (s + K_O)``: a torque step ``F`` crosses the threshold after ``-ln(1 - threshold /
F) / K_O`` (the time to expect on an exact model), and the reaction acts at that step.
Equations: docs/equations.md §13.3.
"""

from __future__ import annotations

import numpy as np

from ..core.measurement import Measurement
from .applied_torque import AppliedTorque
from .base import Controller, EventLog
from .collision_detector import CollisionDetector
from .hold import HoldLaw, hold_command

#: the reactions to a detected collision
REACTIONS = ("hold", "compliant")


class CollisionReflex(Controller):
    """``inner`` with a collision reflex (module docstring).

    threshold : [N m] scalar or (n,), the bias-free residual that declares a collision;
    reaction : one of :data:`REACTIONS`; K_O : the observer's gain [1/s]; bias_time : the
    contact-free start [s]; dwell : samples over the threshold; delay : the torque delay
    the controller knows [periods]; filter_model : ``(num, den)`` of its torque-filter model
    or None; hold_omega : the hold's joint bandwidth [rad/s] (``"hold"``; ``"compliant"``
    takes its damping).
    """

    name = "collision_reflex"

    def __init__(self, inner: Controller, threshold, reaction: str = "hold",
                 K_O: float = 50.0, bias_time: float = 0.1, dwell: int = 2, delay: int = 0,
                 filter_model=None, hold_omega: float = 10.0):
        if reaction not in REACTIONS:
            raise ValueError(f"reaction = {reaction!r}: one of {', '.join(REACTIONS)}")
        super().__init__(inner.model, inner.Ts)
        self.inner, self.reaction = inner, reaction
        self.detector = CollisionDetector(inner.model, K_O=K_O, bias_time=bias_time,
                                          dwell=dwell, joint_threshold=threshold)
        self.applied = AppliedTorque(inner.n, inner.Ts, delay, filter_model)
        self.hold = HoldLaw(inner, hold_omega, inner.Ts)

    # the inner controller's events and signals, and what a task-space tool looks for
    @property
    def events(self) -> EventLog:
        return self.inner.events

    @events.setter
    def events(self, log: EventLog) -> None:
        pass  # the inner controller keeps its own

    def signal_shapes(self) -> dict[str, tuple[int, ...]]:
        return {**self.inner.signal_shapes(), "tau_ext": (self.n,), "reacting": (1,)}

    def __getattr__(self, name):  # x_d, idx, d, constraint_info, config ...
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    @property
    def reacted(self) -> float | None:
        """When the reaction took over [s] (None: no collision yet)."""
        return self.detector.detected

    # -- the step contract --------------------------------------------------------------------
    def _reset(self, meas: Measurement) -> None:
        q, qd = np.asarray(meas.q, dtype=float), np.asarray(meas.qd, dtype=float)
        self.inner.reset(meas)
        self.applied.reset(hold_command(self.inner, q))
        self.detector.reset(meas.t, q, qd)
        self.signals = self.inner.signals

    def _step(self, meas: Measurement, dt: float) -> np.ndarray:
        q, qd = np.asarray(meas.q, dtype=float), np.asarray(meas.qd, dtype=float)
        was = self.detector.detected is not None
        now = self.detector.update(meas.t, q, qd, self.applied.last, dt)
        if now and not was:
            self.inner.events.append({**self.detector.events[-1],
                                      "reaction": self.reaction})
            self.hold.set(q)
        if now:
            if self.reaction == "hold":
                tau = self.hold.torque(q, qd)
            else:
                tau = hold_command(self.inner, q) - self.hold.kd * qd
            self.signals = {k: np.zeros(shape) for k, shape in
                            self.inner.signal_shapes().items()}
        else:
            tau = self.inner.step(meas)
            self.signals = dict(self.inner.signals)
        self.applied.push(tau)
        self.signals["tau_ext"] = self.detector.torque.copy()
        self.signals["reacting"] = np.array([1.0 if now else 0.0])
        return tau
