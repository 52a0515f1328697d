"""Operational-space sliding-mode MPC, 2nd order (docs/equations.md §9; thesis chapter 4).

Task impedance about the target ``x_d`` on the selected task coordinates::

    I = M x'' + D x' + K (x - x_d) - h                                          (4.2)
    S = M x' + D (x - x_d) + K int(x - x_d) - int(h) + c,   S(0) = 0 (ISMC)       (4.3)
    sigma = J^T S + P sigma_0,   P = I - J^T (J J^T)^-1 J                       (4.6, 4.17)

Null-space surfaces (``null_space``): "velocity" ``sigma_0 = qd - qd_eq`` with
``qd_eq = int(v_eq)`` (4.18); "one_step" ``sigma_0 = qd(k) - (qd(k-1) + Ts v_eq(k-1))``
(our dimensionally consistent reading of (4.19): the velocity the MPC law predicted one step
ago); "simplified" ``sigma = sigma_0 = qd - qd_eq`` alone (section 4.3.3, with the erratum:
``qd - v_eq`` mixes a velocity and an acceleration). "none": ``sigma = J^T S``.

Equivalent control by QP (4.8)-(4.13): impedance task ``A = M J``,
``b = h - M Jd qd - D J qd - K (x - x_d)`` (weight Q1), joint-velocity task ``A = Ts I``,
``b = -qd`` (weight Q2); constraints: orientation hold through the Euler angles not in the
task, ``J_A v = -Jd_A qd - (l1 + l2) J_A qd - l1 l2 (Theta - Theta_0)`` (4.16 with its
erratum), locked joints ``v_i = -(l1 + l2) qd_i - l1 l2 (q_i - q_i0)``, joint limits as bounds.

``v = v_eq + v_smc(sigma)``; ``tau = B_hat v + N_hat + tau_f_hat - J^T h``. With a known delay
of ``d`` steps (predictive SMPC), sigma, the QP and the torque use the state predicted ``d``
steps ahead.

Time: ``int(x - x_d)``, ``int(h)``, ``qd_eq = int(v_eq)`` and the one-step surface's
``Ts v_eq(k-1)`` use the measured intervals between the measurements' time stamps (forward
Euler: step k's integrand over ``t(k+1) - t(k)``, added at step k + 1); the prediction
horizon (the intermediate states of the integrals included) is ``d`` nominal periods ``Ts``.
See :mod:`opspace.control.base` for the step contract.

Online changes: a gain ``schedule`` and :meth:`OpSpaceSMPC.set_impedance`
move K and D by :class:`~.impedance_schedule.ImpedanceSchedule` (ramped, energy tank);
``target_v_max``/``target_a_max`` and :meth:`OpSpaceSMPC.set_target` move the target through
a :class:`~.target_limiter.TargetLimiter`. The impedance then acts about the limited
``x_d(t)`` without feed-forward of its rate, ``M x'' + D(t) x' + K(t) (x - x_d(t)) = h``, and
the surface is its integral, continuous through every change::

    S = M x' + int(D(t) x') + int(K(t) (x - x_d(t))) - int(h) + c

(seeded, when the first change comes, with the value of (4.3) then; with constant gains and
target it equals (4.3) up to a constant). Without a schedule, a limit or a call of the step
API the controller runs (4.3) exactly as before.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..core import native
from ..core.declared import Structure
from ..core.errors import ConfigError
from ..core.measurement import Measurement
from ..core.model import RobotModel
from .base import Controller
from .constraints import JointLimitBounds, LockedJoints, OrientationHold, wrap
from .friction_compensation import FrictionCompensation
from .impedance_schedule import ImpedanceSchedule
from .joint_limits import JointLimits
from .predictor import ChainPredictor
from .qp import get_solver
from .smpc_kernel import NULL_SPACE_SURFACES, SMPCKernel
from .stack import TaskStack
from .switching import SwitchingFunction
from .target_limiter import TargetLimiter
from .tasks import EqualityConstraint, ImpedanceTask, JointVelocityTask, StepState, Task

if TYPE_CHECKING:
    from .filtered_channel import FilteredTorqueChannel


class CompiledStepState(NamedTuple):
    """The compiled step's state arguments (``SMPCCore.step``'s, in its order); the arrays
    are the controller's own (and its parts'), advanced in place by the step."""

    theta0: np.ndarray      # the held angles' targets (3,)
    q_lock: np.ndarray      # the locked joints' positions (n,)
    first: bool             # no step yet this run
    Ix: np.ndarray          # the ISMC integrals
    Ih: np.ndarray
    c: np.ndarray           # the ISMC offset
    qd_eq: np.ndarray
    qd_prev: np.ndarray
    v_eq_prev: np.ndarray
    dx_prev: np.ndarray
    h_prev: np.ndarray
    buffer: np.ndarray      # the predictor's ring of commands
    p_i: int                # ... and its index
    sw_w: np.ndarray        # the switching function's state (SwitchingFunction.state)
    f_prev: np.ndarray
    has_f_prev: bool
    ch_x: np.ndarray        # the filtered channel's state (scratch arrays without one)
    ch_line: np.ndarray
    ch_u_last: np.ndarray
    ch_qd_prev: np.ndarray
    ch_first: bool


class FusedState(NamedTuple):
    """A run of compiled periods' state arguments (``run_periods``'s, in its order)."""

    Ix: np.ndarray
    Ih: np.ndarray
    c: np.ndarray
    qd_eq: np.ndarray
    qd_prev: np.ndarray
    v_eq_prev: np.ndarray   # a copy, read back at the commit
    dx_prev: np.ndarray
    h_prev: np.ndarray
    buffer: np.ndarray
    sw_w: np.ndarray
    f_prev: np.ndarray
    ch_x: np.ndarray
    ch_line: np.ndarray
    ch_u_last: np.ndarray
    ch_qd_prev: np.ndarray
    E: np.ndarray           # (3, 3) the last step's Euler-rate map, out
    active: np.ndarray      # the stack's active-bound codes, out
    a_prev: np.ndarray      # the channel's last acceleration, in and out
    flags: np.ndarray       # (p_i, has_f_prev, ch_first, first, the plant's delay index)

class OpSpaceSMPC(Controller):
    """Parameters
    ----------
    model : the controller's own belief model (its R_ref sets the Euler-angle reference).
    task_idx : selected task coordinates, indices into (x, y, z, roll, pitch, yaw).
    M, D, K : (m,) diagonal impedance; x_d : (m,) target.
    switching : SMC correction on sigma (n,).
    null_space : one of NULL_SPACE_SURFACES.
    Q1, Q2 : weights of the impedance and joint-velocity tasks.
    hold_orientation : hold the Euler angles that are not task coordinates at their
        initial values; lambdas (l1, l2) of the Groenwall form.
    locked : 0-based indices of joints held at their initial angle.
    limits : JointLimits or None. delay, prediction : the delay the controller knows and the
    predictor ("none", "euler", "zoh"). use_wrench : take the measured wrench into account.
    friction_compensation : False/None (none), True (the model's friction at the predicted
    velocity) or a :class:`~.friction_compensation.FrictionCompensation` (e.g. at the
    planned velocity ``qd_eq``); used without a filtered channel (the channel has its own).
    extra_tasks, extra_constraints : further :class:`Task` / :class:`EqualityConstraint`
    objects composed into the QP (e.g. a posture task at priority 3).
    schedule : gain changes ``(t [s], K (m,) or None, D (m,) or None, ramp [s], budget [J])``
    (see :class:`~.impedance_schedule.ImpedanceSchedule`).
    target_v_max, target_a_max : (m,) or scalar bounds of the target's rate [m/s, m/s^2;
    rad on angles], or None (no limiter: a new target is taken at once). With a limiter,
    ``x_d`` is its output at every step (it starts at the initial pose and moves to
    ``x_target``): give a new target by :meth:`set_target`, not by assigning ``x_d``.

    The QP is a :class:`TaskStack` of an :class:`ImpedanceTask` (priority 1, weight Q1), a
    :class:`JointVelocityTask` (priority 2, weight Q2), the :class:`LockedJoints` (priority 0)
    and :class:`OrientationHold` (priority 1) constraints and the :class:`JointLimitBounds`.

    The documented way to build one is :class:`opspace.control.config.OpSpaceSMPCConfig`
    (validated keywords; it resolves the target, the switching function and the limits);
    this constructor takes the built parts.
    """

    name = "opspace_smpc"
    #: the parts and choices the compiled core copies, declared
    #: (:mod:`opspace.core.declared`: assigning one rebuilds the core before the next step)
    (model, Ts, channel, idx, m, switching, null_space, hold_idx, l1, l2, locked, limits, d,
     predictor, stack, friction_compensation, use_wrench, ismc, _position_only,
     _own_constraints) = (Structure() for _ in range(20))

    def __init__(self, model: RobotModel, Ts: float, task_idx, M, D, K, x_d,
                 switching: SwitchingFunction, null_space: str = "velocity", Q1: float = 1e10,
                 Q2: float = 1.0, hold_orientation: bool = True, l1: float = 3.0,
                 l2: float = 2.0, locked=(), limits: JointLimits | None = None,
                 delay: int = 0, prediction: str = "none", solver: str = "daqp",
                 formulation: str = "hierarchical",
                 friction_compensation: bool | FrictionCompensation | None = False,
                 use_wrench: bool = True, ismc: bool = True,
                 extra_tasks: tuple[Task, ...] = (),
                 extra_constraints: tuple[EqualityConstraint, ...] = (),
                 channel: FilteredTorqueChannel | None = None, schedule=(),
                 target_v_max=None, target_a_max=None):
        super().__init__(model, Ts)
        #: torques through the controller's model of a filtered channel (section 5.3.1):
        #: the desired acceleration ``v`` is tracked by feedback linearisation; None: by
        #: inverse dynamics
        self.channel = channel
        self.idx = np.asarray(task_idx, dtype=int)
        m = len(self.idx)
        self.m = m
        self.M, self.D, self.K = (np.broadcast_to(np.asarray(a, dtype=float), (m,)).copy()
                                  for a in (M, D, K))
        self.x_d = np.asarray(x_d, dtype=float)
        self.switching = switching
        if null_space not in NULL_SPACE_SURFACES:
            raise ValueError(f"null_space {null_space!r}: one of {NULL_SPACE_SURFACES}")
        self.null_space, self.Q1, self.Q2 = null_space, float(Q1), float(Q2)
        # orientation hold on the Euler angles that are not task coordinates
        self.hold_idx = np.array([i for i in range(3) if 3 + i not in self.idx], dtype=int) \
            if hold_orientation else np.zeros(0, dtype=int)
        self.l1, self.l2 = float(l1), float(l2)
        self.locked = np.asarray(sorted(locked), dtype=int)
        self.limits = limits
        self.d = delay if prediction != "none" else 0
        self.predictor = ChainPredictor(self.n, 2, self.d, Ts,
                                        method="euler" if prediction == "none" else prediction)
        if formulation not in ("hierarchical", "factored", "normal"):
            raise ValueError(f"formulation {formulation!r}: one of hierarchical, factored, "
                             "normal")
        self.formulation = formulation
        get_solver(solver)  # an unknown name fails here, not at the first step
        tasks: list[Task] = [ImpedanceTask(self.M, self.D, self.K, priority=1, weight=self.Q1),
                             JointVelocityTask(self.n, Ts, priority=2, weight=self.Q2),
                             *extra_tasks]
        constraints: list[EqualityConstraint] = list(extra_constraints)
        if len(self.locked):
            constraints.append(LockedJoints(self.locked, self.n, self.l1, self.l2, priority=0))
        if len(self.hold_idx):
            constraints.append(OrientationHold(self.hold_idx, self.l1, self.l2, priority=1))
        #: the constraints this constructor made (the compiled step takes these alone)
        self._own_constraints = tuple(constraints[len(extra_constraints):])
        bounds = [JointLimitBounds(limits)] if limits is not None else []
        # the lexicographic shortcut is the weighted optimum only if Q1 dominates Q2 Ts^2 by
        # far; otherwise, and for "factored" / "normal", the thesis's weighted problem
        self.stack = TaskStack(
            self.n, tasks, constraints, bounds, solver=solver,
            formulation="normal" if formulation == "normal" else "factored",
            lexicographic=(formulation == "hierarchical"
                           and self.Q1 >= 1e12 * self.Q2 * Ts * Ts))
        self._share_events(self.stack)
        if isinstance(friction_compensation, bool):
            friction_compensation = (FrictionCompensation(model.friction_params)
                                     if friction_compensation else None)
        #: the friction torque added (None: none)
        self.friction_compensation = friction_compensation
        self.use_wrench, self.ismc = use_wrench, ismc
        self._position_only = bool(np.all(self.idx < 3))
        self._angle_rows = self.idx >= 3
        self._z = np.zeros((2, self.n))
        self._fallback = False
        # online changes: gains (in place, shared with the impedance task) and target
        #: the target the limiter moves x_d to (set_target sets it)
        self.x_target = self.x_d.copy()
        self.impedance_schedule = ImpedanceSchedule(self.K, self.D, schedule)
        self.limiter = None
        if (target_v_max is None) != (target_a_max is None):
            raise ValueError("target_v_max and target_a_max: give both or neither")
        if target_v_max is not None:
            self.limiter = TargetLimiter(target_v_max, target_a_max, m, self._angle_rows)
        #: the controller's gains or target change during a run (the generalized surface)
        self.configured_varying = bool(schedule) or self.limiter is not None
        self._kernel = SMPCKernel(OpSpaceSMPC)  # the compiled step's core (_step_core)
        #: steps answered by the compiled step (since construction)
        self.compiled_steps = 0
        self._zero_n, self._zero3 = np.zeros(self.n), np.zeros(3)
        self._no_h = np.zeros(6)
        self._scratch_channel = (np.zeros((self.n, 1)), np.zeros((1, self.n)),
                                 np.zeros(self.n), np.zeros(self.n), False)
        self._reset_state()

    @property
    def qp(self):
        """The QP of the last solve (for inspection)."""
        return self.stack.qp

    # -- interface ----------------------------------------------------------------------
    def constraint_info(self) -> dict:
        """Which constraints this controller keeps (for the constraint metrics)."""
        return {"held_angles": self.hold_idx.tolist(), "locked_joints": self.locked.tolist()}

    def signal_shapes(self):
        n, m = self.n, self.m
        shapes = {"sigma": (n,), "S": (m,), "v_eq": (n,), "v_smc": (n,), "x_pred": (m,),
                  "qp_fallback": (1,)}
        if self.configured_varying:  # the gains and target in force at each step
            shapes.update(imp_K=(m,), imp_D=(m,), x_d=(m,))
        return shapes

    # -- online changes (the step API) ----------------------------------------------------
    def set_impedance(self, K=None, D=None, ramp: float = 0.5, budget: float = 0.0) -> None:
        """Change the stiffness ``K`` and/or damping ``D`` ((m,) or a scalar, > 0; None:
        keep) from the next step on, over ``ramp`` [s] (>= 0) with the energy tank's
        ``budget`` [J] (>= 0): see :class:`~.impedance_schedule.ImpedanceSchedule`."""
        where = f"{self.name}.set_impedance"
        vals = {}
        for key, v in (("K", K), ("D", D)):
            if v is None:
                continue
            a = np.asarray(v, dtype=float) if _numeric(v) else None
            if a is None or a.shape not in ((), (1,), (self.m,)) or not np.all(a > 0) \
                    or not np.all(np.isfinite(a)):
                raise ConfigError(f"{where}: {key}", _show(v),
                                  f"{self.m} (or 1) finite numbers > 0, one per task "
                                  "coordinate")
            vals[key] = np.broadcast_to(a.reshape(-1) if a.ndim else a, (self.m,)).copy()
        for key, v in (("ramp", ramp), ("budget", budget)):
            if not _numeric(v) or np.ndim(v) or not np.isfinite(v) or v < 0:
                raise ConfigError(f"{where}: {key}", _show(v), "a finite number >= 0 [s]"
                                  if key == "ramp" else "a finite number >= 0 [J]")
        self._go_varying()
        self.impedance_schedule.start(vals.get("K"), vals.get("D"), float(ramp),
                                      float(budget))

    def set_target(self, x_d) -> None:
        """A new target (m,) (task coordinates): through the rate limiter when
        ``target_v_max``/``target_a_max`` are set, else taken at the next step at once."""
        a = np.asarray(x_d, dtype=float) if _numeric(x_d) else None
        if a is None or a.shape != (self.m,) or not np.all(np.isfinite(a)):
            raise ConfigError(f"{self.name}.set_target: x_d", _show(x_d),
                              f"{self.m} finite numbers (the task coordinates)")
        self._go_varying()
        self._goal = a.copy()
        self.x_target = a.copy()

    def _go_varying(self) -> None:
        if not self._varying:
            self._varying, self._seed = True, True

    def impedance_history(self):
        """``(t (N,), D (N, m), K (N, m), x_d (N, m))``: the gains and target in force from
        each step's stamp on (an entry only where one of them changed), since they first
        varied; None if they never did."""
        if not self._hist:
            return None
        t, D, K, x = zip(*self._hist, strict=True)
        return np.array(t), np.array(D), np.array(K), np.array(x)

    def _reset_state(self) -> None:
        m, n = self.m, self.n
        self.Ix = np.zeros(m)       # int (x - x_d) of the measured state  [m s]
        self.Ih = np.zeros(m)       # int h                                [N s]
        self.c = np.zeros(m)        # ISMC offset of S
        self.qd_eq = np.zeros(n)    # int v_eq, in predicted time          [rad/s]
        self.qd_prev = np.zeros(n)  # for the one-step surface
        self.v_eq_prev = np.zeros(n)
        self._first = True
        # online changes: Y = int(D x') + int(K (x - x_d)) - int(h) of the measured state
        self._varying = self._seed = self.configured_varying
        self.Y = np.zeros(m)
        self._x_prev = self._D_prev = self._K_prev = None
        self._goal = None   # a set_target not yet taken
        self._hist: list = []
        # this step's integrands, integrated over the interval to the next stamp (at the
        # next step, when that interval is measured)
        self._dx_prev = self._h_prev = None

    def _reset(self, meas: Measurement) -> None:
        self.switching.reset()
        self.predictor.reset()
        if self._goal is not None and self.limiter is None:
            # a set_target not yet taken is taken now (a target persists across a reset; the
            # gains restart from the built ones)
            self.x_d = self._goal.copy()
        self._reset_state()
        self.impedance_schedule.reset()
        if self.limiter is not None:  # from the initial pose, at rest, toward the target
            self.limiter.reset(self._x_of(meas.q), self.x_target)
            self.x_d = self.limiter.p.copy()
        self.stack.reset(meas.q, self.model.kinematics(meas.q))
        if self.channel is not None:
            self.channel.reset(meas.q, meas.qd)

    def _h(self, meas: Measurement) -> np.ndarray:
        """The known/measured wrench on the task coordinates (m,): forces on positions,
        ``E^T`` times the torque on Euler angles (their dual)."""
        if not self.use_wrench or meas.h is None:
            return np.zeros(self.m)
        return self._h_full(meas.h)[self.idx]

    def _h_full(self, w: np.ndarray) -> np.ndarray:
        """(6,) wrench -> its dual on (x, y, z, roll, pitch, yaw)."""
        return np.concatenate([w[:3], self._E.T @ self.model.R_ref.T @ w[3:]])

    # -- the control law ------------------------------------------------------------------
    #: the whole step compiled (``opspace._native.SMPCCore``) where it applies (see
    #: :meth:`_step_core`); False: the Python step below, the reference
    #: (``tests/test_native_step.py``)
    native_step = Structure(True)

    def _step(self, meas: Measurement, dt: float) -> np.ndarray:
        if self.native_step and not self._varying and native.enabled():
            core = self._step_core()
            if core is not None:
                tau = self._step_compiled(core, meas, dt)
                if tau is not None:
                    return tau
        return self._step_python(meas, dt)

    def _step_core(self):
        """The compiled core for this step (:class:`~opspace.control.smpc_kernel.SMPCKernel`
        decides and builds it), or None: the Python step."""
        return self._kernel.core_for(self)

    def compiled_reason(self) -> str | None:
        """Why the last step (or run of periods) was not the compiled one, in a few words;
        None where it was (a step the stack hands to the QP is counted, not named, by the
        simulation: ``meta["fused_handbacks"]``)."""
        return self._kernel.reason

    def _compiled_state(self) -> CompiledStepState:
        """The compiled step's arguments besides the measurement and the gains; the arrays
        are the controller's own, advanced in place."""
        n = self.n
        if self._dx_prev is None:
            self._dx_prev, self._h_prev = np.zeros(self.m), np.zeros(self.m)
        sw, ch, pred, st = self.switching, self.channel, self.predictor, self.stack
        sw_w, fprev, has_fprev = sw.state(n)
        if ch is not None:
            ch_state = (*ch.kernel_arrays(), ch.first)
        else:
            ch_state = self._scratch_channel
        hold = st.constraints[-1] if len(self.hold_idx) else None
        locked = st.constraints[0] if len(self.locked) else None
        return CompiledStepState(
            self._zero3 if hold is None else hold.theta0,
            self._zero_n if locked is None else locked.q_lock, self._first,
            self.Ix, self.Ih, self.c, self.qd_eq, self.qd_prev, self.v_eq_prev,
            self._dx_prev, self._h_prev, pred.buffer, pred.index, sw_w, fprev, has_fprev,
            *ch_state)

    def _step_compiled(self, core, meas: Measurement, dt: float) -> np.ndarray | None:
        """One step by the compiled core; None (nothing changed) where it hands the step
        back (step 1 or step 2 needs the QP, or ``J J^T`` is singular)."""
        n, m = self.n, self.m
        if not SMPCKernel.gains_compiled(self):
            return None
        state = self._compiled_state()
        st = self.stack
        sigma, S, v_eq, v_smc, x, tau = (np.empty(n), np.empty(m), np.empty(n), np.empty(n),
                                          np.empty(m), np.empty(n))
        E = np.empty((3, 3))
        ok, na = self._core_step(core, meas, dt, state, (sigma, S, v_eq, v_smc, x, tau, E,
                                                         st._active_out))
        if not ok:
            return None
        self.compiled_steps += 1
        if ok == 1:
            st.closed_form_answered(meas.t, v_eq, na)
        else:  # step 1 proved infeasible, step 2 answered
            st.step_two_answered(meas.t, v_eq, na, gave_way=ok == 2)
        self._compiled_done(v_eq + v_smc if self.channel is not None and
                            self._kernel.order == 2 else None,
                            (self.predictor.index + 1) % self.d if self.d else self.predictor.index,
                            E, v_eq)
        s = self.signals
        s["sigma"], s["S"], s["v_eq"], s["v_smc"], s["x_pred"] = sigma, S, v_eq, v_smc, x
        s["qp_fallback"] = np.zeros(1)
        return tau

    def _core_step(self, core, meas: Measurement, dt: float, state: CompiledStepState,
                   out: tuple) -> tuple[int, int]:
        """The compiled core's step on the controller's state, its outputs into ``out``
        (sigma, S, v_eq, v_smc, x, tau, E, the active bounds): ``(code, active bounds)``."""
        h = meas.h
        return core.step(meas.q, meas.qd, dt, h is not None, self._no_h if h is None else h,
                         self.x_d, self.M, self.D, self.K, *state, *out)

    def _compiled_done(self, a, pred_i: int, E, v_eq) -> None:
        """The state a compiled step (or a run of them) leaves besides its arrays in place:
        the switching function's, the channel's last acceleration ``a``, the predictor's
        index, ``E`` and ``v_eq``."""
        self._fallback = False
        sw, ch = self.switching, self.channel
        sw.stepped()
        if ch is not None:  # (the order-2 law's acceleration a; order 3 hands the jerk over)
            ch.pushed(a)
        self.predictor.index = pred_i
        self._E = E
        self._first = False
        self.v_eq_prev = v_eq

    # -- the compiled period (opspace.sim.fused) ----------------------------------------------
    #: the signals the compiled period logs: this class's without varying gains
    FUSED_SIGNALS = ("sigma", "S", "v_eq", "v_smc", "x_pred", "qp_fallback")

    def _fused_begin(self, Ts: float, signals: dict):
        """A run of compiled periods (``opspace.sim.fused``; ``Ts`` the plant's period,
        ``signals`` the run's signal logs), or None where this controller's step would not be
        the compiled one: ``(run, commit)``, ``run`` calling ``_native.run_periods`` with the
        loop's common arguments (:meth:`opspace.sim.fused.FusedPeriods.run`), ``commit``
        leaving this controller as its compiled steps would."""
        if self._kernel.refuses_periods(self, Ts) or self._t_last is None:
            return None
        core = self._step_core()
        if core is None:
            return None
        cs = self._compiled_state()
        ch = self.channel
        a_prev = np.array(ch.last_acceleration, dtype=float) if ch is not None \
            else np.zeros(self.n)
        flags = np.array([cs.p_i, cs.has_f_prev, cs.ch_first, cs.first, 0], dtype=np.int32)
        inputs = (self.x_d, self.M, self.D, self.K, cs.theta0, cs.q_lock)
        state = FusedState(cs.Ix, cs.Ih, cs.c, cs.qd_eq, cs.qd_prev, cs.v_eq_prev.copy(),
                           cs.dx_prev, cs.h_prev, cs.buffer, cs.sw_w, cs.f_prev, cs.ch_x,
                           cs.ch_line, cs.ch_u_last, cs.ch_qd_prev, np.empty((3, 3)),
                           self.stack._active_out, a_prev, flags)
        s = signals
        order3 = self._kernel.order == 3
        no_qdd = np.zeros((1, self.n))  # (unread at order 2)

        def run(pcore, twin, R_ref, k0, k1, plant_k, Ts_, dt_snap, t_last, dt, has_h, pstate,
                delay_i, h, substeps, logs, codes, na):
            q, qd, x, dbuf, delay_d, saturated, tau_m = pstate
            flags[4] = delay_i
            out = native._native.run_periods(
                core, pcore, twin, R_ref, k0, k1, plant_k, Ts_, dt_snap, t_last, dt, has_h,
                *inputs, *state, q, qd, x, dbuf, delay_d, saturated, tau_m, h, substeps,
                *logs, s["sigma"], s["S"], s["v_eq"], s["v_smc"], s["x_pred"],
                s["qp_fallback"], codes, na, order3, s["qdd_pred"] if order3 else no_qdd)
            return (*out, int(flags[4]))

        def commit(periods, ts, codes, na, t_last, dt, last):
            self._fused_commit(state, ts, codes, na, t_last, dt, last)

        return run, commit

    def _fused_commit(self, state: FusedState, ts: np.ndarray, codes: np.ndarray, na: np.ndarray,
                      t_last: float, dt: float, last: dict) -> None:
        """What ``len(ts)`` (> 0) compiled periods leave of this controller, as its
        compiled steps would: the stamps ``ts`` [s], each step's answer ``codes`` and number
        of active bounds ``na``, the last stamp and interval, ``last`` the last step's
        signals."""
        self._t_last, self._stepped, self.dt = float(t_last), True, float(dt)
        self.compiled_steps += len(ts)
        self.stack.answered_run(ts, codes, na)
        self._compiled_done(state.a_prev if self._kernel.order == 2 else None,
                            int(state.flags[0]), state.E, state.v_eq_prev)
        self.signals.update(last)

    def _step_python(self, meas: Measurement, dt: float) -> np.ndarray:
        Ts, d, idx = self.Ts, self.d, self.idx
        x_meas = self._x_of(meas.q)
        if not self._first:  # the integrals over the measured interval since the last step
            self.Ix += dt * self._dx_prev
            self.Ih += dt * self._h_prev
            self.qd_eq = self.qd_eq + dt * self.v_eq_prev
        if self._seed:  # the first change: Y continues (4.3) as it stands
            self.Y = self.D * self._dx(x_meas) + self.K * self.Ix - self.Ih
            self._seed = False
        elif self._varying and not self._first:
            self.Y += self._D_prev * self._wrapped(x_meas - self._x_prev) \
                + dt * (self._K_prev * self._dx_prev - self._h_prev)
        traj = self._predict(meas, dt)
        q, qd = traj[-1][0], traj[-1][1]
        kin = self.model.kinematics(q, qd)
        self._E = kin.E
        if self._position_only:
            x, J, Jd_qd = kin.p[idx], kin.J[idx], kin.Jd_qd[idx]
        else:
            x, J, Jd_qd = kin.x(idx), kin.J_task(idx), kin.Jd_qd_task(idx)
        xd = J @ qd
        h = self._h(meas)
        if self._varying:  # this step's target, then gains (the QP task shares K, D)
            self._advance_changes(meas.t, dt, x, xd)
        # integrals at the predicted time: measured part + predicted intermediate states
        Ix, Ih = self.Ix.copy(), self.Ih + d * Ts * h
        for j in range(d):
            Ix += Ts * self._dx(self._x_of(traj[j][0]) if j else x_meas)
        # equivalent control by QP
        state = self._step_state(StepState(meas.t, q, qd, Ts, kin=kin, x=x, xd=xd, J=J,
                                           Jd_qd=Jd_qd, h=h, dx=self._dx(x)), traj[-1])
        v_eq = self.stack.solve(state)
        self._fallback = self.stack.fallback
        # sliding variable; w: the joint rate the null-space surface compares
        if self._varying:
            S = self._lead(state) + self.Y + self.D * self._wrapped(x - x_meas) \
                + self.K * (Ix - self.Ix) - (Ih - self.Ih)
        else:
            S = self._surface(state, Ix, Ih)
        w = traj[-1][-1]
        if self._first:
            self.qd_eq = w.copy()
            self.qd_prev, self.v_eq_prev = w.copy(), np.zeros(self.n)
            if self.ismc:
                self.c = -S
        S = S + self.c
        sigma = self._sigma(J, S, w, dt)
        self._first = False
        v_smc = self.switching(sigma, dt)
        v = v_eq + v_smc
        tau = self._torque(meas, state, kin, v, dt)
        # state updates
        self.predictor.push(v)
        self._dx_prev, self._h_prev = self._dx(x_meas), h
        self.qd_prev, self.v_eq_prev = w.copy(), v_eq
        s = self.signals
        s["sigma"], s["S"], s["v_eq"], s["v_smc"], s["x_pred"] = sigma, S, v_eq, v_smc, x
        s["qp_fallback"] = np.array([float(self._fallback)])
        if self._varying:
            self._x_prev, self._D_prev, self._K_prev = x_meas, self.D.copy(), self.K.copy()
            last = self._hist[-1] if self._hist else None
            if last is None or not (np.array_equal(last[1], self._D_prev)
                                    and np.array_equal(last[2], self._K_prev)
                                    and np.array_equal(last[3], self.x_d)):
                # run-length: a step is kept only when something changed (a runtime that
                # re-sets the same target every period does not grow it)
                self._hist.append((meas.t, self._D_prev, self._K_prev, self.x_d.copy()))
            if self.configured_varying:
                s["imp_K"], s["imp_D"], s["x_d"] = self._K_prev, self._D_prev, self.x_d.copy()
        return tau

    def _advance_changes(self, t: float, dt: float, x: np.ndarray, xd: np.ndarray) -> None:
        """The target (a new goal, the limiter) and the gain schedule at the step at ``t``
        [s]; ``x``, ``xd``: the task state the step acts on."""
        if self._goal is not None:
            if self.limiter is not None:
                self.limiter.goal = self._goal
            else:
                self.x_d = self._goal
            self._goal = None
        if self.limiter is not None:
            self.x_d = self.limiter.step(dt).copy()
        self.impedance_schedule.step(t, dt, self._dx(x), xd)

    # -- the parts that depend on the controller's order ----------------------------------
    def _predict(self, meas: Measurement, dt: float) -> np.ndarray:
        """The chain's states k .. k + d (d + 1, L, n); the last one's rows are the state
        the command acts on, lowest derivative first (here ``q, qd``)."""
        self._z[0], self._z[1] = meas.q, meas.qd
        return self.predictor.predict(self._z, trajectory=True)

    def _step_state(self, state: StepState, z: np.ndarray) -> StepState:
        """The QP's view of the (predicted) state ``z``; order 2 needs nothing more."""
        return state

    def _surface(self, s: StepState, Ix: np.ndarray, Ih: np.ndarray) -> np.ndarray:
        """``S = M x' + D (x - x_d) + K int(x - x_d) - int(h)`` (4.3), before the offset."""
        return self.M * s.xd + self.D * s.dx + self.K * Ix - Ih

    def _lead(self, s: StepState) -> np.ndarray:
        """The surface's terms above the damping's order: ``M x'``."""
        return self.M * s.xd

    def _torque(self, meas: Measurement, s: StepState, kin, v: np.ndarray,
                dt: float) -> np.ndarray:
        """The torque that realises ``v`` at the (predicted) state: inverse dynamics, or
        the filtered channel's feedback linearisation (section 5.3.1)."""
        q, qd = s.q, s.qd
        ext = kin.J.T @ meas.h if self.use_wrench and meas.h is not None else None
        ch = self.channel
        if ch is None:
            tau = self.model.inverse_dynamics(q, qd, v)
            if self.friction_compensation is not None:
                tau = tau + self.friction_compensation.torque(q, qd, self.qd_eq)
            return tau if ext is None else tau - ext
        return ch.step(q, qd, meas.q, meas.qd, dt, v, ext=ext)

    def _dx(self, x: np.ndarray) -> np.ndarray:
        """``x - x_d`` (m,), with Euler-angle components wrapped to (-pi, pi]."""
        dx = x - self.x_d
        if not self._position_only:
            dx[self._angle_rows] = wrap(dx[self._angle_rows])
        return dx

    def _wrapped(self, dx: np.ndarray) -> np.ndarray:
        """A difference of task coordinates (m,) with its Euler-angle components wrapped."""
        if not self._position_only:
            dx = dx.copy()
            dx[self._angle_rows] = wrap(dx[self._angle_rows])
        return dx

    def _x_of(self, q: np.ndarray) -> np.ndarray:
        if self._position_only:
            return self.model.position(q)[self.idx]
        return self.model.pose(q)[self.idx]

    def _sigma(self, J, S, w, dt: float) -> np.ndarray:
        """``sigma`` (n,) from ``S`` and the joint rate ``w`` of the null-space surface (qd
        at order 2, whose ``qd_eq`` integrates v_eq)."""
        ns = self.null_space
        if ns == "one_step":  # dt: the measured interval since the last step
            sigma0 = w - (self.qd_prev + dt * self.v_eq_prev)
        else:
            sigma0 = w - self.qd_eq
        if ns == "simplified" or self.stack.relaxed:
            # the simplified surface, and while the impedance gives way to the constraints:
            # then J^T S would drive the SMC through the constraints toward an impedance
            # that cannot hold, while qd - qd_eq follows the QP's constrained motion
            return sigma0
        sigma = J.T @ S
        if ns == "none":
            return sigma
        # P sigma_0 with P = I - J^T (J J^T)^-1 J, without forming P; at a singular
        # configuration the least-squares solution gives the projector on the row space
        JJt, Js = J @ J.T, J @ sigma0
        try:
            y = np.linalg.solve(JJt, Js)
        except np.linalg.LinAlgError:
            y = np.linalg.lstsq(JJt, Js, rcond=1e-12)[0]
        return sigma + sigma0 - J.T @ y


def _numeric(v) -> bool:
    """A number or an array-like of numbers (not a bool, not a string)."""
    try:
        a = np.asarray(v)
    except Exception:  # noqa: BLE001 - a ragged list
        return False
    return a.dtype.kind in "iuf"


def _show(v):
    """A value as an error message shows it."""
    return v.tolist() if isinstance(v, np.ndarray) else v
