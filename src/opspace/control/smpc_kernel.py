"""The op-space SMPC's compiled core: which controllers it takes, building it from one, and
building it again when a part it copied changes (a declared change,
:mod:`opspace.core.declared`) (``_native.SMPCCore``,
src/native/smpc_core.hpp). The controller (:mod:`opspace.control.opspace_smpc`) holds an
:class:`SMPCKernel` and asks it for the core at each step; every "no" states its reason, which
the run reports (``Result.meta["python_part"]``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..core import declared, native
from . import jerk_kinematics
from .constraints import LockedJoints, OrientationHold
from .tasks import ImpedanceTask, ImpedanceTask3, JointVelocityTask
from .tasks.posture import PostureTask

if TYPE_CHECKING:
    from .opspace_smpc import OpSpaceSMPC

#: the null-space surfaces by name, in the compiled core's order (smpc_core.hpp's NullSpace)
NULL_SPACE_SURFACES = ("velocity", "one_step", "simplified", "none")


class SMPCKernel:
    """The compiled core of one :class:`~opspace.control.opspace_smpc.OpSpaceSMPC`: built on
    first use (:meth:`core_for`), rebuilt after a declared change, None with a
    :attr:`reason` where the controller has a part the core does not take."""

    def __init__(self, served: type, order: int = 2):
        #: the controller class whose law the core computes (a subclass has its own law)
        self.served = served
        #: the law's order: 2 (``SMPCCore.step``) or 3 (``step3``, OpSpaceSMPC3's)
        self.order = order
        self.core = None    # the _native.SMPCCore, or None
        self.key = None     # the declared revision it was built at
        self.builds = 0     # cores built (or found ineligible) since construction
        #: why the last step (or run of periods) was not the compiled one, in a few words;
        #: None where it was
        self.reason: str | None = None

    def __getstate__(self):
        # (the compiled core does not pickle: built again on first use)
        return {"served": self.served, "order": self.order, "core": None, "key": None,
                "builds": 0, "reason": self.reason}

    def refuses_periods(self, ctrl: OpSpaceSMPC, Ts: float) -> bool:
        """Whether ``ctrl`` cannot run compiled periods with a plant of period ``Ts`` [s]
        (besides its step's own conditions, :meth:`core_for`); the reason recorded."""
        if type(ctrl) is not self.served:
            reason = f"{type(ctrl).__name__} has no compiled period of its own"
        elif not ctrl.native_step:
            reason = "the compiled step is off (native_step)"
        elif ctrl._varying or not self.gains_compiled(ctrl) \
                or tuple(ctrl.signal_shapes()) != ctrl.FUSED_SIGNALS:
            reason = ("its gains or target vary during the run (a schedule, a target limiter "
                      "or a step-API change)")
        elif ctrl.Ts != Ts:
            reason = f"its period {ctrl.Ts:g} s is not the plant's {Ts:g} s"
        else:
            return False
        self.reason = reason
        return True

    def core_for(self, ctrl: OpSpaceSMPC):
        """The compiled core for ``ctrl``'s step, or None where it does not apply (the
        reason in :attr:`reason`): it takes the op-space SMPC's order-2 law with constant
        gains and target, the impedance and joint-velocity tasks with any posture tasks below
        the impedance, locked joints and the orientation hold, joint-limit bounds, the
        lexicographic closed-form step 1 (and step 2 where step 1 is proved infeasible), the
        six switching functions, and the torque by inverse dynamics (with friction at the
        predicted velocity) or the filtered channel's compiled step; with every compiled
        part it uses switched on. Built on first use and again after any declared change
        (:mod:`opspace.core.declared`: the parts' attributes it copies are declared, so one
        integer compared per step tells whether the core is up to date)."""
        if not native.enabled():
            return self._python("the reference path is on")
        rev = declared.revision()
        if self.key != rev:  # first use, or a declared part changed
            self.reason = None
            self.core = self._eligible_build(ctrl)
            self.key = rev  # (the revision the build read: a change during it rebuilds)
            self.builds += 1
        return self.core

    def _eligible_build(self, ctrl: OpSpaceSMPC):
        """:meth:`build` where every compiled part the core uses is on, else None with the
        reason recorded."""
        st = ctrl.stack
        if not (st.closed_form and st.native and st.lexicographic):
            return self._python("the task stack's closed forms are off")
        ch = ctrl.channel
        ch_core = None
        if ch is not None:
            ch_core = ch.step_core()
            if ch_core is None:
                return self._python("the filtered channel's options have no compiled step "
                                    "(the numerical rate terms or the integrated reference)")
        elif self.order == 3:
            return self._python("the 3rd-order law needs the filtered channel")
        return self.build(ctrl, ctrl.model.twin, ch_core)

    def _python(self, reason: str | None):
        """Record why the controller's step is the Python one (:attr:`reason`); returns
        None."""
        self.reason = reason
        return None

    def build(self, ctrl: OpSpaceSMPC, twin, ch_core):
        """A ``_native.SMPCCore`` for this controller's structure, or None if it has a part
        the compiled step does not take (then every step is the Python one)."""
        n, st = ctrl.n, ctrl.stack
        if type(ctrl) is not self.served:
            return self._python(f"{type(ctrl).__name__} has no compiled step of its own")
        reason = self._tasks_reason(ctrl) if self.order == 2 else self._tasks3_reason(ctrl)
        if reason is not None:
            return self._python(reason)
        imp, vel, *postures = st.tasks
        if tuple(st.constraints) != ctrl._own_constraints:  # the Python step composes them
            return self._python("the stack has constraints of its own")
        for c in st.constraints:  # (its own LockedJoints, OrientationHold: changed since?)
            mine = c.joints if type(c) is LockedJoints else c.angles
            if not np.array_equal(mine, ctrl.locked if type(c) is LockedJoints else ctrl.hold_idx):
                return self._python("a constraint's joints or angles were changed")
        if not (np.all((ctrl.idx >= 0) & (ctrl.idx < 6)) and np.all(ctrl.locked >= 0)
                and np.all(ctrl.locked < n) and np.all(ctrl.hold_idx >= 0)
                and np.all(ctrl.hold_idx < 3)):
            return self._python("a negative task, locked-joint or held-angle index")
        poles = (ctrl.l1, ctrl.l2) + ((ctrl.l3,) if self.order == 3 else ())
        if any((c.l1, c.l2, c.l3)[:len(poles)] != poles for c in st.constraints):
            return self._python("a constraint's gains differ from the controller's")
        if any(c.priority != imp.priority for c in st.constraints if type(c) is OrientationHold):
            return self._python("the orientation hold is not at the impedance's priority")
        if len(st.bounds) > 1 or (st.bounds and st.bounds[0].limits is not ctrl.limits):
            return self._python("the stack has bounds of its own")
        sw = ctrl.switching
        if sw.code is None:
            return self._python(f"the switching function {type(sw).__name__} is the user's "
                                "(Python)")
        fc = ctrl.friction_compensation
        if ch_core is None and fc is not None and (fc.velocity != "model" or fc.params is None):
            return self._python("friction compensation other than the model's at the "
                                "predicted velocity")
        c = native._native.SMPCCore(twin)
        c.m, c.d, c.Ts = ctrl.m, ctrl.d, ctrl.Ts
        c.idx = ctrl.idx.astype(np.int32)
        c.position_only = ctrl._position_only
        c.Rref = np.asarray(ctrl.model.R_ref, dtype=float)
        c.Q1 = float(imp.weight)
        c.add_velocity_task(float(vel.weight))
        for p in postures:
            c.add_posture_task(np.asarray(p.q_p, dtype=float), p.kp, p.kd, float(p.weight))
        c.pA, c.pBv = ctrl.predictor.A, ctrl.predictor.Bv
        c.locked = ctrl.locked.astype(np.int32)
        c.hold = ctrl.hold_idx.astype(np.int32)
        c.l1, c.l2 = ctrl.l1, ctrl.l2
        if ctrl.limits is not None:
            lim = ctrl.limits
            c.has_limits = True
            c.q_min, c.q_max, c.qd_max = lim.q_min, lim.q_max, lim.qd_max
            c.qdd_max, c.lim_Ts = lim.qdd_max, lim.Ts
        c.passes, c.kkt_tol = st.ACTIVE_SET_PASSES, st.KKT_TOL
        c.infeasible_margin = st.INFEASIBLE_MARGIN
        c.null_space = NULL_SPACE_SURFACES.index(ctrl.null_space)
        c.ismc, c.use_wrench = ctrl.ismc, ctrl.use_wrench
        g = sw.gains(n)
        c.switching, c.sta_delta, c.sta_Ts = sw.code, g.sta_delta, g.Ts
        c.sw_K, c.sw_delta, c.sw_k1, c.sw_k2 = (np.array(a) for a in (g.K, g.delta, g.k1, g.k2))
        c.n_scale = float(ctrl.model.n_scale)
        if ch_core is not None:
            c.set_channel(ch_core)
        elif fc is not None:
            c.friction_comp, c.fc = True, native.friction(fc.model)
        if self.order == 3:
            c.P3, c.Q3, c.R3, c.T3 = (np.asarray(a, dtype=float) for a in (ctrl.P, ctrl.Q,
                                                                           ctrl.R, ctrl.T))
            c.l3, c.jerk_step_scale = float(ctrl.l3), float(jerk_kinematics.STEP_SCALE)
            if ctrl.limits is not None:
                c.qddd_max = ctrl.limits.qddd_max
        return c

    @staticmethod
    def _tasks_reason(ctrl: OpSpaceSMPC) -> str | None:
        """Why the order-2 core cannot take the stack's tasks (None: it can): the impedance,
        the joint-velocity task, then posture tasks below the impedance."""
        st = ctrl.stack
        if len(st.tasks) < 2:
            return "the task stack has no joint-velocity task"
        imp, vel = st.tasks[:2]
        for i, t in enumerate(st.tasks[1:], 1):
            if not (type(t) is JointVelocityTask if i == 1 else (
                    type(t) is PostureTask and t.priority > imp.priority
                    and np.ndim(t.weight) == 0 and t.q_p is not None)):
                return (f"the task stack's {t.name} task at priority {t.priority} (the "
                        "compiled step takes the impedance, then the joint-velocity task, "
                        "then posture tasks below the impedance)")
        if not (type(imp) is ImpedanceTask and type(vel) is JointVelocityTask
                and imp.priority < vel.priority and np.ndim(vel.weight) == 0
                and np.ndim(imp.weight) == 0 and vel.Ts == ctrl.Ts
                and imp.M is ctrl.M and imp.D is ctrl.D and imp.K is ctrl.K):
            return ("the stack's tasks are not this controller's impedance and "
                    "joint-velocity task")
        return None

    @staticmethod
    def _tasks3_reason(ctrl: OpSpaceSMPC) -> str | None:
        """Why the order-3 core cannot take the stack's tasks (None: it can): the 3rd-order
        impedance, then the joint-velocity task."""
        st = ctrl.stack
        if len(st.tasks) != 2:
            return ("the task stack's tasks are not the 3rd-order impedance and the "
                    "joint-velocity task alone (the compiled 3rd-order step takes those)")
        imp, vel = st.tasks
        if not (type(imp) is ImpedanceTask3 and type(vel) is JointVelocityTask
                and imp.priority < vel.priority and np.ndim(vel.weight) == 0
                and np.ndim(imp.weight) == 0 and vel.Ts == ctrl.Ts
                and all(getattr(imp, k) is getattr(ctrl, k) for k in "PQRT")):
            return ("the stack's tasks are not this controller's 3rd-order impedance and "
                    "joint-velocity task")
        return None

    @staticmethod
    def gains_compiled(ctrl: OpSpaceSMPC) -> bool:
        """The target and gains are what the compiled step reads: (m,) float arrays (else
        the Python step broadcasts them)."""
        m = ctrl.m
        return all(type(a) is np.ndarray and a.shape == (m,) and a.dtype == np.float64
                   for a in (ctrl.x_d, ctrl.M, ctrl.D, ctrl.K))

