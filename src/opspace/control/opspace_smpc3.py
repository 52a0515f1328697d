"""Operational-space sliding-mode MPC of 3rd order, through a filtered torque channel
(docs/equations.md §12.3; thesis 5.19-5.36, figs. 5.13-5.16).

With feedback linearisation of robot + first-order filter (:mod:`.filtered_channel`) the
plant is ``qddd = v``, and the task impedance is of 3rd order about the target ``x_d``::

    I = P x''' + Q x'' + R x' + T (x - x_d) - h                                 (5.20)
    S = P x'' + Q x' + R (x - x_d) + T int(x - x_d) - int(h) + c,  S(0) = 0     (5.23)
    sigma = J^T S + P_N sigma_0,   sigma_0 = qdd - qdd_eq,  qdd_eq = int(v_eq)

(the null-space surfaces of :class:`OpSpaceSMPC` one derivative up: ``S`` is now at the
acceleration level, so the null-space variable is the joint acceleration).

Equivalent control by a QP at jerk level: the impedance task ``A = P J``,
``b = h - T (x - x_d) - R J qd - Q (J qdd + Jd qd) - P (2 Jd qdd + Jdd qd)`` (5.24-5.26 with
the erratum ``2 Jd``; the task jerk bias by :func:`~.jerk_kinematics.task_jerk`), the
joint-velocity task (5.30) ``A = Ts^2/2 I``, ``b = -(qd + Ts qdd)``, the orientation hold of
3rd order (5.35), locked joints of 3rd order and the jerk bounds of the joint limits (5.36).

``v = v_eq + v_smc(sigma)``, ``tau = FL(q, qd, qdd, x3, v)`` (5.14). With a known delay of
``d`` steps the chain ``(q, qd, qdd)`` is predicted ``d`` steps ahead (5.27, 5.28) from the
buffered jerks; ``qdd`` now is the measured acceleration (backward difference of the
measured velocity) or the model's (``fl_acceleration``), the filtered torque ``x3`` at
``k + d`` the channel model's.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..core.declared import Structure
from ..core.errors import ConfigError
from ..core.measurement import Measurement
from ..core.model import RobotModel
from .constraints import JointLimitBounds, LockedJoints, OrientationHold
from .filtered_channel import FilteredTorqueChannel
from .jerk_kinematics import task_jerk
from .joint_limits import JointLimits
from .opspace_smpc import CompiledStepState, OpSpaceSMPC
from .predictor import ChainPredictor
from .smpc_kernel import SMPCKernel
from .stack import TaskStack
from .switching import SwitchingFunction
from .tasks import ImpedanceTask3, JointVelocityTask, StepState


class OpSpaceSMPC3(OpSpaceSMPC):
    """Parameters as :class:`OpSpaceSMPC`, with the 3rd-order impedance ``P, Q, R, T``
    (m,) instead of ``M, D, K``, a third constraint pole ``l3`` [1/s] and the (required)
    filtered ``channel``. ``limits`` must carry the jerk limit (``JointLimits.qddd_max``).
    """

    name = "opspace_smpc3"
    #: the 3rd-order impedance and the third pole, declared (:mod:`opspace.core.declared`):
    #: the compiled core copies them
    P, Q, R, T, l3 = (Structure() for _ in range(5))

    def __init__(self, model: RobotModel, Ts: float, task_idx, P, Q, R, T, x_d,
                 switching: SwitchingFunction, channel: FilteredTorqueChannel,
                 null_space: str = "velocity", Q1: float = 1e10, Q2: float = 1.0,
                 hold_orientation: bool = True, l1: float = 3.5, l2: float = 2.5,
                 l3: float = 1.1, locked=(), limits: JointLimits | None = None,
                 delay: int = 0, prediction: str = "none", solver: str = "daqp",
                 formulation: str = "hierarchical", use_wrench: bool = True,
                 ismc: bool = True):
        super().__init__(model, Ts, task_idx, Q, R, T, x_d, switching, null_space=null_space,
                         Q1=Q1, Q2=Q2, hold_orientation=hold_orientation, l1=l1, l2=l2,
                         locked=locked, limits=limits, delay=delay, prediction=prediction,
                         solver=solver, formulation=formulation, use_wrench=use_wrench,
                         ismc=ismc, channel=channel)
        m, n = self.m, self.n
        self.P, self.Q, self.R, self.T = (np.broadcast_to(np.asarray(a, dtype=float),
                                                          (m,)).copy() for a in (P, Q, R, T))
        self.l3 = float(l3)
        self.predictor = ChainPredictor(n, 3, self.d, Ts,
                                        method="euler" if prediction == "none" else prediction)
        self._z = np.zeros((3, n))
        constraints = []
        if len(self.locked):
            constraints.append(LockedJoints(self.locked, n, self.l1, self.l2, priority=0,
                                            l3=self.l3))
        if len(self.hold_idx):
            constraints.append(OrientationHold(self.hold_idx, self.l1, self.l2, priority=1,
                                               l3=self.l3))
        self._own_constraints = tuple(constraints)  # (the compiled step takes these)
        self.stack = TaskStack(
            n, [ImpedanceTask3(self.P, self.Q, self.R, self.T, priority=1, weight=self.Q1),
                JointVelocityTask(n, Ts, priority=2, weight=self.Q2)],
            constraints, [JointLimitBounds(limits)] if limits is not None else [],
            solver=solver, formulation="normal" if formulation == "normal" else "factored",
            lexicographic=(formulation == "hierarchical"
                           and self.Q1 >= 1e12 * self.Q2 * (Ts * Ts / 2) ** 2))
        self._share_events(self.stack)
        self._x3 = np.zeros(n)
        self._kernel = SMPCKernel(OpSpaceSMPC3, order=3)  # the compiled 3rd-order step

    def signal_shapes(self):
        return {**super().signal_shapes(), "qdd_pred": (self.n,)}

    #: the signals the compiled period logs: the order-2 law's and the predicted acceleration
    FUSED_SIGNALS = (*OpSpaceSMPC.FUSED_SIGNALS, "qdd_pred")

    def _predict(self, meas: Measurement, dt: float) -> np.ndarray:
        ch = self.channel
        if ch.acceleration_source == "model":
            qdd_now = ch.fl.acceleration(meas.q, meas.qd, ch.estimate.x3_now)
        else:
            qdd_now = ch.measured_acceleration(meas.qd, dt)
        self._z[0], self._z[1], self._z[2] = meas.q, meas.qd, qdd_now
        self._x3 = ch.estimate.predict()
        return self.predictor.predict(self._z, trajectory=True)

    def _step_state(self, state: StepState, z: np.ndarray) -> StepState:
        qdd = z[2]
        jerk = task_jerk(self.model, state.q, state.qd, qdd, kin=state.kin)
        return dataclasses.replace(state, order=3, qdd=qdd, jerk=jerk,
                                   xdd=self._task_rows(jerk.acc),
                                   jerk_bias=self._task_rows(jerk.bias))

    def _task_rows(self, full: np.ndarray) -> np.ndarray:
        """The selected task coordinates of a (6,) pose-rate vector (x y z roll pitch yaw)."""
        return full[self.idx]

    def _surface(self, s: StepState, Ix: np.ndarray, Ih: np.ndarray) -> np.ndarray:
        """``S = P x'' + Q x' + R (x - x_d) + T int(x - x_d) - int(h)`` (5.23)."""
        return self.P * s.xdd + self.Q * s.xd + self.R * s.dx + self.T * Ix - Ih

    def _lead(self, s: StepState) -> np.ndarray:
        """The surface's terms above the damping's order: ``P x'' + Q x'``."""
        return self.P * s.xdd + self.Q * s.xd

    def set_impedance(self, K=None, D=None, ramp: float = 0.5, budget: float = 0.0) -> None:
        """Not at order 3: the energy rule (the tank of a 2nd-order spring) does not hold
        for the 3rd-order impedance; :meth:`set_target` works."""
        raise ConfigError(f"{self.name}.set_impedance", "K/D", "not supported by the "
                          "3rd-order controller (use opspace_smpc for online gain changes)")

    def _core_step(self, core, meas: Measurement, dt: float, state: CompiledStepState,
                   out: tuple) -> tuple[int, int]:
        """The compiled 3rd-order step (``SMPCCore.step3``): as the order-2 one, with the
        predicted acceleration logged (``qdd_pred``)."""
        h, qdd = meas.h, np.empty(self.n)
        ok, na = core.step3(meas.q, meas.qd, dt, h is not None,
                            self._no_h if h is None else h, self.x_d, *state, *out, qdd)
        if ok:
            self.signals["qdd_pred"] = qdd
        return ok, na

    def _torque(self, meas: Measurement, s: StepState, kin, v: np.ndarray,
                dt: float) -> np.ndarray:
        ch = self.channel
        tau = ch.torque_for_jerk(s.q, s.qd, s.qdd, self._x3, v)
        ch.push(tau)
        self.signals["qdd_pred"] = s.qdd
        return tau
