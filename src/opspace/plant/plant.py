"""The plant: the true robot driven by a torque command (docs/equations.md §3).

    B(q) qdd + C(q, qd) qd + g(q) + tau_f(q, qd) + tau_stop(q, qd) = tau_m + J(q)^T h

``tau_m`` is the command, held over the control period, delayed by ``d`` steps, filtered
(optional) and saturated at the effort limits; ``tau_stop`` are the mechanical end stops
(:mod:`opspace.plant.end_stops`), a stiff damped stop 0.03 rad past each position limit.

Integration: ``substeps`` fixed steps per control period (default
:attr:`Plant.DEFAULT_SUBSTEPS` = 2), each

* without friction: one step of classical RK4 on ``qdd = aba(q, qd, tau + J^T h)``
  (Pinocchio's articulated-body algorithm). The ODE is not stiff there; RK4 is 4th order at
  4 dynamics evaluations per step. Against MuJoCo (RK4 at 2e-5 s, the same URDF,
  tests/test_plant_mujoco.py) the default plant is within 2.2e-9 rad after 0.5 s of free
  fall under gravity (3.5e-8 at 1 sub-step, 1.4e-10 at 4; the former ROS2 plant at 4
  sub-steps: 1.3e-4).
* with friction: one step of the Rosenbrock-W method ROS34PW2 (Rang & Angermann 2005; 3rd
  order for any approximation of the Jacobian, L-stable, stiffly accurate), whose linear
  solve holds the friction's velocity slope, so the steep linear band ``|qd| < qd_th`` is
  integrated implicitly where an explicit method would need micro-second steps. The band's
  edges are kinks of the right-hand side (the slope jumps from ``tau_th / qd_th`` to the
  Stribeck region's negative slope), and ROS34PW2's stages reach up to 3x past the step's
  stiff limit (its stage positions are ``y0 + (0, 2, 1.68, 2.91) (y* - y0)`` as ``h lambda ->
  -inf``): a joint creeping just inside the band would be thrown out of it and break away.
  A step in which some joint's velocity is inside the band at some stages and outside at
  others is therefore redone as two ROS2 steps of half the length (Verwer et al. 1999;
  2nd order, L-stable, stage at ``0.59 (y* - y0)``: it stays between start and limit). On the
  closed-loop fig. 2.4a move with friction the default (2 sub-steps) is 2.0e-7 rad from the
  converged trajectory over 1 s (ROS2 at 4 sub-steps: 1.0e-6), at lower cost.

A step in which a joint can reach its end stop is cut into steps that resolve the stop
(:meth:`Plant.advance`).

Fixed joints (``fixed_joints``, docs/equations.md §3.9): a joint held by its brake or
mechanically fixed is a rigid holonomic constraint ``q_j = q0_j``. Every dynamics evaluation
then solves the constrained equations of motion

    B qdd = tau - n + E lambda,   E^T qdd = 0,

i.e. ``qdd_f = B_ff^-1 (tau - n)_f`` on the free joints ``f`` (with the fixed ones at rest),
the forward dynamics of the reduced arm (:meth:`RobotModel.with_frozen_joints`), and
``qdd_F = 0``; the brake absorbs ``lambda = B_Ff qdd_f - (tau - n)_F``
(:attr:`Plant.brake_torque`). In a Rosenbrock step the matrix ``W`` is inverted on the free
joints only (zero rows and columns for the fixed ones), so every stage leaves a fixed joint's
position and velocity exactly as they are: the fixed joint does not move at all (the rigid
limit of a brake: no compliance, no slip). The compiled period has no constraint: a plant
with fixed joints runs every period in Python (:meth:`Plant._native_core` returns None).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin
from scipy.linalg import expm

from ..core.model import RobotModel
from ..core.torque_filter import TorqueFilter
from .delay import DelayLine
from .end_stops import EndStops
from .integrators import RK4_NODES, ROS2, ROS34PW2, RosenbrockW
from .measurement import MeasurementOptions, Sensor
from .native_plant import plant_core
from .outputs import PlantOutputs


class Wrench:
    """External wrench on the end-effector [N, N m] (6,), world-aligned at the frame.

    A constant ``value`` applied for ``t_on <= t < t_off``, or any function of time.
    """

    def __init__(self, value=None, t_on: float = 0.0, t_off: float = np.inf,
                 function: Callable[[float], np.ndarray] | None = None):
        self.value = np.zeros(6) if value is None else np.asarray(value, dtype=float)
        if self.value.shape != (6,):
            raise ValueError(f"wrench value: expected 6 components, got {self.value.shape}")
        self.t_on, self.t_off, self.function = t_on, t_off, function

    def __call__(self, t: float) -> np.ndarray:
        if self.function is not None:
            return np.asarray(self.function(t), dtype=float)
        return self.value if self.t_on <= t < self.t_off else np.zeros(6)

    @property
    def never_acts(self) -> bool:
        """True for the zero wrench (no function, zero value): the plant skips it."""
        return self.function is None and not self.value.any()


class _FilterNodes:
    """Output of a torque filter at fractions ``s`` of a sub-step ``h``, input held (ZOH).

    The filter ``x' = A x + B u``, ``y = C x + D u`` with ``u`` constant over the step has
    ``x(t + s h) = Ad(s h) x + Bd(s h) u`` exactly, so ``y(t + s h) = x . cA_s + gB_s u`` with
    ``cA_s = Ad(s h)^T C`` and ``gB_s = C . Bd(s h) + D`` (computed once per fraction). The
    filter's own state is still advanced by :meth:`TorqueFilter.advance` once per sub-step.
    """

    def __init__(self, filt: TorqueFilter, h: float):
        self.key = (id(filt), h)
        self.filt, self.h = filt, h
        self.rows: dict[float, tuple[np.ndarray, float]] = {}

    def _row(self, s: float) -> tuple[np.ndarray, float]:
        f, k = self.filt, self.filt.order
        if k == 0:
            return np.zeros(0), f.D
        M = np.zeros((k + 1, k + 1))
        M[:k, :k], M[:k, k] = f.A, f.B
        E = expm(M * (s * self.h))
        return E[:k, :k].T @ f.C, float(f.C @ E[:k, k]) + f.D

    def output(self, x: np.ndarray, u: np.ndarray, s: float) -> np.ndarray:
        """The output at ``t + s h`` from the state ``x`` (n, order) at ``t``."""
        row = self.rows.get(s)
        if row is None:
            if len(self.rows) > 4096:
                self.rows.clear()
            row = self.rows[s] = self._row(s)
        cA, gB = row
        return x @ cA + gB * u


class Plant(PlantOutputs):
    """The simulated robot. Only the simulation loop talks to it.

    Parameters
    ----------
    model : the true RobotModel (its friction is the true friction).
    Ts : control period [s]; substeps : integrator steps per period.
    delay : torque-channel delay [control steps].
    torque_filter : per-joint filter between delay and saturation, or None.
    saturate : clip the motor torque at the model's effort limits.
    wrench : external wrench on the end-effector.
    q0, qd0 : initial state [rad], [rad/s].
    hold_initial : start the torque channel holding q0 against gravity (the robot's own
        controller held the arm before the run); False: it starts at zero torque.
    end_stops : mechanical end stops past the position limits (True: sized for the model by
        :meth:`EndStops.for_model`; an :class:`EndStops` to choose them; False: none).
    native : run the period compiled (:mod:`opspace.plant.native_plant`, the same
        integration in C++) where it is on its quiet path (no wrench acting, no end stop
        within reach); False: always in Python (the reference). Ignored without the
        extension or for joint types it does not rebuild.
    robot_controller : the robot's own joint controller (chapter 6), or None: anything with
        ``torque(t, q, qd) -> (n,)`` [N m], evaluated on the true state once per period at
        its start (the robot's internal loop, no external delay); its torque adds to the
        motor torque after the delay line and the filter (which are on the ``tau_fw``
        channel the command goes through), before saturation.
    fixed_joints : 0-based indices of joints held rigidly at their start ``q0`` (a brake, or
        a joint mechanically fixed): the truth is the arm with those joints at rest (see the
        module docstring); their ``qd0`` must be zero. The controller is not told: it keeps
        its own model. Such a plant runs in Python only (no compiled period).

    Attributes
    ----------
    events : list of ``{"t", "kind": "end_stop", "joint", "side", "q"}``, one per contact
        episode with an end stop (on entering it); cleared by :meth:`reset`.
    end_stop_hits : number of such episodes.
    kink_steps : ROS34PW2 steps redone as ROS2 half-steps (a friction band edge crossed).
    fixed : the fixed joints (0-based, sorted; empty: none).
    """

    #: integrator steps per control period when not given (see the module docstring)
    DEFAULT_SUBSTEPS = 2

    def __init__(self, model: RobotModel, Ts: float, substeps: int = DEFAULT_SUBSTEPS,
                 delay: int = 0, torque_filter: TorqueFilter | None = None,
                 saturate: bool = True, wrench: Wrench | None = None,
                 sensor: MeasurementOptions | None = None, q0=None, qd0=None,
                 friction: bool = True, hold_initial: bool = True,
                 end_stops: bool | EndStops = True, robot_controller=None,
                 native: bool = True, fixed_joints=()):
        if Ts <= 0 or substeps < 1:
            raise ValueError(f"Ts = {Ts}, substeps = {substeps}: need Ts > 0, substeps >= 1")
        self.model, self.Ts, self.substeps = model, Ts, substeps
        self.h = Ts / substeps
        n = model.n
        self.n = n
        self.delay = DelayLine(n, delay)
        self.filter = torque_filter
        self.saturate = saturate
        self.effort_max = model.effort_max
        self.wrench = wrench if wrench is not None else Wrench()
        self.friction = model.friction if friction else None
        if isinstance(end_stops, EndStops):
            if end_stops.n != n:
                raise ValueError(f"end stops for {end_stops.n} joints, robot has {n}")
            self.end_stops = end_stops
        else:
            self.end_stops = EndStops.for_model(model) if end_stops else None
        self.sensor = Sensor(sensor or MeasurementOptions(), Ts, n)
        self.hold_initial = hold_initial
        self.q0 = np.zeros(n) if q0 is None else np.array(q0, dtype=float)
        self.qd0 = np.zeros(n) if qd0 is None else np.array(qd0, dtype=float)
        fixed = [int(j) for j in fixed_joints]
        if len(set(fixed)) != len(fixed) or any(j < 0 or j >= n for j in fixed) \
                or len(fixed) >= n:
            raise ValueError(f"fixed_joints {list(fixed_joints)}: distinct joint indices in "
                             f"0..{n - 1}, leaving at least one joint free")
        self.fixed = np.array(sorted(fixed), dtype=int)
        self._free = np.array([i for i in range(n) if i not in fixed], dtype=int)
        if np.any(self.qd0[self.fixed] != 0.0):
            raise ValueError(f"qd0 of the fixed joints {self.fixed.tolist()} must be zero")
        self._ff = np.ix_(self._free, self._free)
        self._m, self._d, self._f = model.model, model.data, model.frame_id
        self._nodes: _FilterNodes | None = None
        self._M = np.zeros((2 * n, 2 * n))  # ROS34PW2's stage matrix (scratch)
        self._eye = np.eye(n)
        self._ac_cache: dict[tuple[str, float], list[np.ndarray]] = {}
        # per period / sub-step scratch of advance(): is the wrench zero, the filter state at
        # the sub-step's start, (input, motor torque at the sub-step's start and end)
        self._no_wrench = True
        self._x0: np.ndarray | None = None
        self._sub: tuple | None = None
        self.robot_controller = robot_controller
        self._direct: np.ndarray | None = None  # the robot controller's torque this period
        self.native = native
        self._core = None          # the compiled period (built on first use)
        self._core_key = None      # what it was built for
        self.native_periods = 0    # periods run compiled since the last reset
        self._no_filter_state = np.zeros((n, 0))
        self._no_direct = np.zeros(0)
        self.reset()

    def reset(self) -> None:
        self.t, self.k = 0.0, 0
        self.q, self.qd = self.q0.copy(), self.qd0.copy()
        # before the run the robot's own controller held the arm: the torque channel (delay
        # line and filter) starts full of the torque that holds q0 against gravity, so the
        # first d steps do not drop the arm
        hold = self.model.gravity(self.q0) if self.hold_initial else None
        if hold is not None and self.filter is not None:
            hold = hold / self.filter.dc_gain  # the command whose filtered torque holds
        self.delay.reset(hold)
        if self.filter is not None:
            self.filter.reset(hold)
        self.sensor.reset()
        self.tau_m = np.zeros(self.n)  # mean motor torque over the last period
        self.saturated = np.zeros(self.n, dtype=bool)
        if self.end_stops is not None:
            self.end_stops.reset()
        self.kink_steps = 0  # ROS34PW2 steps redone with ROS2 (friction band edge crossed)
        self.native_periods = 0
        self._tau_end = np.zeros(self.n)  # the motor torque at the end of the last period

    def _held_aba(self, m, d, q, qd, tau) -> np.ndarray:
        """Forward dynamics with the fixed joints held (their ``qd`` is zero): the free
        joints' ``B_ff^-1 (tau - n)_f``, zero on the fixed ones (the module docstring)."""
        r = tau - pin.rnea(m, d, q, qd, np.zeros(self.n))
        a = np.zeros(self.n)
        a[self._free] = np.linalg.solve(self.model.mass_matrix(q)[self._ff], r[self._free])
        return a

    @property
    def brake_torque(self) -> np.ndarray:
        """The torque the brakes of the fixed joints exert now [N m] (n,), zero on free
        joints: ``lambda = B_Ff qdd_f - (tau - n)_F`` at the present state with the motor
        torque at the end of the last period (the friction, wrench and any stop force on
        the fixed joint included in ``tau``)."""
        out = np.zeros(self.n)
        if not self.fixed.size:
            return out
        q, qd, m, d = self.q, self.qd, self._m, self._d
        stops = self.end_stops is not None
        tau = self._generalised_force(q, qd, self._tau_end, self.t, stops)
        r = tau - pin.rnea(m, d, q, qd, np.zeros(self.n))
        a = self._held_aba(m, d, q, qd, tau)
        F = self.fixed
        out[F] = self.model.mass_matrix(q)[F] @ a - r[F]
        return out

    def _w_inverse(self, W: np.ndarray) -> np.ndarray:
        """``W^-1``, on the free joints only when some are fixed (zero rows and columns for
        the fixed ones: a Rosenbrock stage then leaves them where they are)."""
        if not self.fixed.size:
            return np.linalg.inv(W)
        Wi = np.zeros_like(W)
        Wi[self._ff] = np.linalg.inv(W[self._ff])
        return Wi


    def _motor_torque(self, u: np.ndarray, s: float | None = None) -> np.ndarray:
        """Motor torque for the held input ``u``: filtered (None: the filter's present
        output; ``s``: its output at the fraction ``s`` of the current sub-step, from the
        state at the sub-step's start) and saturated."""
        if self.filter is None:
            tau = u
        elif s is None:
            tau = self.filter.output(u)
        else:
            fn = self._nodes
            if fn is None or fn.key != (id(self.filter), self.h):
                fn = self._nodes = _FilterNodes(self.filter, self.h)
            tau = fn.output(self._x0, u, s)
        if self._direct is not None:
            tau = tau + self._direct
        if self.saturate:
            sat = np.abs(tau) > self.effort_max
            self.saturated |= sat
            tau = np.clip(tau, -self.effort_max, self.effort_max)
        return tau

    def _generalised_force(self, q, qd, tau_m, t, stops: bool = False) -> np.ndarray:
        """Everything but inertia on the right-hand side: ``tau_m + J^T h - tau_f
        - tau_stop`` (the stops only when ``stops``)."""
        tau = tau_m
        if not self._no_wrench:
            w = self.wrench(t)
            if w.any():
                J = pin.computeFrameJacobian(self._m, self._d, q, self._f,
                                             pin.LOCAL_WORLD_ALIGNED)
                tau = tau + J.T @ w
        if self.friction is not None:
            tau = tau - self.friction.torque(q, qd)
        if stops:
            tau = tau + self.end_stops.torque(q, qd)
        return tau

    def advance(self, tau_cmd: np.ndarray) -> None:
        """Apply this period's command and integrate the plant over one period ``Ts``.

        Each of the ``substeps`` steps of length ``h = Ts / substeps`` is one RK4 step
        without friction and one ROS34PW2 step with it, redone as two ROS2 half-steps when
        it crosses a friction band edge (see the module docstring). A step in which a joint
        may touch its stop (:meth:`EndStops.near`) is cut into ``m`` equal steps that
        resolve the stop (:meth:`EndStops.subcycles`), with the stop force in every stage.

        The motor torque enters each stage at its own time: with a torque filter it is the
        filter's exact zero-order-hold response at that instant (then saturated); the filter
        state itself is advanced exactly once per sub-step by :meth:`TorqueFilter.advance`.
        ``tau_m`` is the period's mean motor torque by the trapezoidal rule over the
        sub-steps.

        Stability. RK4 is used only where the ODE is not stiff: no friction, and a joint at
        its stop only in steps resolved to ``h max(sqrt(k / I), d / I) <= 1`` (``I`` the
        joint's inertia with the others free), inside RK4's stability region (which reaches
        |z| ~ 2.8 on both axes). In a Rosenbrock step the stiff terms (the friction's velocity
        slope where positive, the stops' ``k`` and ``d`` for joints in contact) are in the
        method's matrix, with ``B`` frozen at the step's start; on that linear stiff part the
        step is the method's stability function ``R(z)``, L-stable (``|R(z)| <= 1`` for
        ``Re z <= 0``, ``R(inf) = 0``): the friction band is stable at any ``h``. The stop
        is resolved in time in these steps too (with the size of the friction's negative
        slope, if any, added to ``d``), because its force is only piecewise linear (it
        switches on at contact and is clipped at zero): where it switches inside a step the
        matrix no longer matches the force, and an unresolved, mismatched step can feed
        energy into the stop's vibration. The Stribeck region's negative slope is left
        explicit: it is a physical instability (stick-slip), which no integrator should damp
        away.
        """
        u = self.delay.push(np.asarray(tau_cmd, dtype=float))
        rc = self.robot_controller
        self._direct = None if rc is None else np.asarray(rc.torque(self.t, self.q, self.qd),
                                                         dtype=float)
        h = self.h
        self._no_wrench = self.wrench.never_acts
        q, qd = self.q, self.qd
        stops = self.end_stops
        if self._no_wrench and self.native:
            core = self._native_core()
            # quiet: no stop touched and none within reach this period (near() compiled)
            if core is not None and (stops is None or
                                     stops.quiet(q, qd, self.Ts, core.stops_near)):
                self._advance_native(core, u)
                return
        # no joint can reach a stop this period and none is touching one: skip them
        if stops is not None and stops.quiet(q, qd, self.Ts):
            stops = None
        tau_sum = np.zeros(self.n)
        self.saturated[:] = False
        stiff = self.friction is not None
        tau_b = self._motor_torque(u)
        for _ in range(self.substeps):
            tau_a = tau_b
            if self.filter is not None:
                self._x0 = self.filter.x.copy()  # the state at the sub-step's start
                self.filter.advance(u, h)
                tau_b = self._motor_torque(u)
            self._sub = (u, tau_a, tau_b)
            tau_sum += 0.5 * (tau_a + tau_b)
            near = stops.near(q, qd, h) if stops is not None else None
            contact = near is not None and bool(near.any())
            m = 1
            if contact:
                slope = self.friction.dtorque_dqd(q, qd) if stiff else None
                m = stops.subcycles(self.model.mass_matrix(q), near, h, slope)
            t0 = self.t
            for i in range(m):
                s0, s1 = i / m, (i + 1) / m
                if stiff:
                    q, qd, touched = self._w_piece(q, qd, s0, s1, near)
                else:
                    q, qd, touched = self._rk4(q, qd, s0, s1, contact)
                if contact:
                    stops.update(t0 + s1 * h, q, touched)
            self.t = t0 + h
        self.q, self.qd = q, qd
        self.k += 1
        self.t = self.k * self.Ts  # no drift from summing sub-steps
        self.tau_m = tau_sum / self.substeps
        self._tau_end = tau_b

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_core"] = state["_core_key"] = None  # compiled: rebuilt on first use
        return state

    def _native_core(self):
        """The compiled period for this plant's present parts, or None (a
        joint type it does not rebuild, a filter of order 0, fixed joints: the compiled
        period integrates the whole arm and has no constraint to hold one)."""
        filt = self.filter
        if (filt is not None and filt.order == 0) or self.fixed.size:
            return None
        key = (id(filt), self.h, id(self.friction), self.saturate, id(self.end_stops),
               id(self.model), self.model.version)
        if self._core_key != key:
            nodes = _FilterNodes(filt, self.h) if filt is not None else None
            self._core = plant_core(self, nodes._row if nodes is not None else None)
            self._core_key = key
        return self._core

    # -- the compiled period (opspace.sim.fused) ----------------------------------------------
    def _fused_begin(self):
        """The compiled period and the state for a run of compiled periods
        (``opspace.sim.fused``), or None where a period would leave the compiled quiet path or
        the sensor is not exact (noise, quantisation, differenced velocity, a noisy wrench:
        they draw from NumPy's generator): ``(core, truth twin, has_h, state)``, with
        ``state`` the arrays the run advances in place (copies of those :meth:`advance`
        replaces). Whether an end stop is within reach is checked in the run itself."""
        if self.compiled_reason() is not None:
            return None
        o, core, twin = self.sensor.o, self._native_core(), self.model.twin
        filt = self.filter
        x = filt.x.copy() if filt is not None else self._no_filter_state
        state = (self.q.copy(), self.qd.copy(), x, self.delay.buffer, self.delay.d,
                 self.saturated, self.tau_m.copy())
        return core, twin, o.wrench in ("exact", "robot"), state

    def compiled_reason(self) -> str | None:
        """Why this plant's next period would not run compiled (``opspace.sim.fused``), in a
        few words; None where it would (an end stop within reach is checked in the run)."""
        o = self.sensor.o
        if type(self) is not Plant:
            return f"the plant is a {type(self).__name__}, not the Plant the compiled period is"
        if not self.native:
            return "the plant's compiled period is off (native=False)"
        if self.robot_controller is not None:
            return "the robot's own controller adds its torque"
        if not self.wrench.never_acts:
            return "an external wrench acts on the plant (its periods run in Python)"
        if o.noise_q > 0 or o.noise_qd > 0 or o.quantization > 0 or o.velocity != "exact" \
                or o.wrench not in ("exact", "robot", "none"):
            return "the sensor is not exact (noise, quantisation, a differenced velocity or " \
                   "a noisy wrench)"
        if not self._own_parts():
            return "a part of the plant is replaced (a subclass, or a method on the instance)"
        if self.end_stops is not None and self.end_stops.in_contact.any():
            return "a joint is at its end stop"
        if self._native_core() is None:
            return "the plant has fixed joints or a filter without dynamics"
        return None

    #: the parts the compiled period stands in for, and their methods it does the work of:
    #: another class (a subclass) or a method replaced on the instance keeps the Python loop
    _FUSED_PARTS = (("sensor", Sensor, ("read",)), ("wrench", Wrench, ("__call__",)),
                    ("delay", DelayLine, ("push",)), ("end_stops", EndStops, ("quiet", "near")))

    def _own_parts(self) -> bool:
        """The sensor, wrench, delay line and end stops are this module's own classes, none
        of the methods the compiled period does the work of replaced on them, and the model's
        pose is RobotModel's."""
        for attr, cls, methods in self._FUSED_PARTS:
            part = getattr(self, attr)
            if part is None and attr == "end_stops":
                continue
            if type(part) is not cls or any(m in vars(part) for m in methods):
                return False
        model = self.model
        return "pose" not in vars(model) and type(model).pose is RobotModel.pose

    def _fused_commit(self, state, k: int, kinks: int, q_read: np.ndarray | None) -> None:
        """What a run of compiled periods leaves of the plant: its step count ``k`` after,
        the ROS34PW2 steps redone, the sensor's last reading of q (None: none taken)."""
        q, qd, x, _, _, _, tau_m = state
        periods = k - self.k
        if periods:
            self.q, self.qd, self.tau_m = q, qd, tau_m
            if self.filter is not None:
                self.filter.x = x
            self.k = k
            self.t = k * self.Ts
            self.kink_steps += kinks
            self.native_periods += periods
            self._direct, self._no_wrench = None, True
        if q_read is not None:
            self.sensor.read_elsewhere(q_read)

    def _advance_native(self, core, u: np.ndarray) -> None:
        """:meth:`advance`'s quiet path, compiled (the same steps; see native_plant)."""
        filt, n = self.filter, self.n
        x = filt.x if filt is not None else self._no_filter_state
        direct = self._direct if self._direct is not None else self._no_direct
        # fresh output arrays: whoever kept the previous q, qd, x or tau_m keeps them intact
        q, qd, tau_m, xn = np.empty(n), np.empty(n), np.empty(n), np.empty_like(x)
        self.kink_steps += core.advance(self.q, self.qd, u, direct, x, q, qd, xn, tau_m,
                                        self.saturated, self.h, self.substeps)
        if filt is not None:
            filt.x = xn
        self.q, self.qd = q, qd
        self.native_periods += 1
        self.k += 1
        self.t = self.k * self.Ts
        self.tau_m = tau_m

    def _torques(self, s0: float, s1: float, nodes) -> list[np.ndarray]:
        """Motor torque at the fractions ``s0 + a (s1 - s0)`` (``a`` in ``nodes``) of the
        current sub-step."""
        u, tau_a, tau_b = self._sub
        if self.filter is None:
            return [tau_a] * len(nodes)
        out = []
        for a in nodes:
            s = s0 if a == 0.0 else s1 if a == 1.0 else s0 + float(a) * (s1 - s0)
            out.append(tau_a if s == 0.0 else tau_b if s == 1.0 else self._motor_torque(u, s))
        return out

    # -- one step of each method -----------------------------------------------------------
    def _rk4(self, q, qd, s0, s1, stops: bool = False):
        """Classical RK4 over the fraction ``[s0, s1]`` of the current sub-step, on
        ``qdd = aba(q, qd, tau + J^T h - tau_stop)`` (never with friction; the stops only if
        ``stops``). Returns ``q, qd`` and the joints whose stop acted at some stage (None
        without ``stops``)."""
        m, d = self._m, self._d
        h = (s1 - s0) * self.h
        t = self.t + s0 * self.h
        t0, t1, t2 = self._torques(s0, s1, RK4_NODES)
        hh = 0.5 * h
        aba = self._held_aba if self.fixed.size else pin.aba
        touched = None
        if stops:
            es, gf = self.end_stops, self._generalised_force
            a1 = aba(m, d, q, qd, gf(q, qd, t0, t, True))
            q2, v2 = q + hh * qd, qd + hh * a1
            a2 = aba(m, d, q2, v2, gf(q2, v2, t1, t + hh, True))
            q3, v3 = q + hh * v2, qd + hh * a2
            a3 = aba(m, d, q3, v3, gf(q3, v3, t1, t + hh, True))
            q4, v4 = q + h * v3, qd + h * a3
            a4 = aba(m, d, q4, v4, gf(q4, v4, t2, t + h, True))
            touched = np.zeros(self.n, dtype=bool)
            for qi in (q, q2, q3, q4):
                touched |= es.penetration(qi) > 0
        elif self._no_wrench:  # the motor torque is all there is
            a1 = aba(m, d, q, qd, t0)
            q2, v2 = q + hh * qd, qd + hh * a1
            a2 = aba(m, d, q2, v2, t1)
            q3, v3 = q + hh * v2, qd + hh * a2
            a3 = aba(m, d, q3, v3, t1)
            q4, v4 = q + h * v3, qd + h * a3
            a4 = aba(m, d, q4, v4, t2)
        else:
            gf = self._generalised_force
            a1 = aba(m, d, q, qd, gf(q, qd, t0, t))
            q2, v2 = q + hh * qd, qd + hh * a1
            a2 = aba(m, d, q2, v2, gf(q2, v2, t1, t + hh))
            q3, v3 = q + hh * v2, qd + hh * a2
            a3 = aba(m, d, q3, v3, gf(q3, v3, t1, t + hh))
            q4, v4 = q + h * v3, qd + h * a3
            a4 = aba(m, d, q4, v4, gf(q4, v4, t2, t + h))
        h6 = h / 6.0
        return (q + h6 * (qd + 2.0 * (v2 + v3) + v4),
                qd + h6 * (a1 + 2.0 * (a2 + a3) + a4), touched)

    def _w_piece(self, q, qd, s0, s1, near):
        """ROS34PW2 over ``[s0, s1]`` of the sub-step; if a joint's velocity crossed the edge
        of the friction band within it (at any stage), the step is redone as two ROS2 steps
        of half the length (see the module docstring)."""
        q1, qd1, touched, kink = self._rosenbrock(ROS34PW2, q, qd, s0, s1, near)
        if not kink:
            return q1, qd1, touched
        self.kink_steps += 1
        sm = 0.5 * (s0 + s1)
        q1, qd1, ta, _ = self._rosenbrock(ROS2, q, qd, s0, sm, near)
        q1, qd1, tb, _ = self._rosenbrock(ROS2, q1, qd1, sm, s1, near)
        return q1, qd1, (None if ta is None else ta | tb)

    def _ac_rows(self, R: RosenbrockW, h: float) -> list[np.ndarray]:
        """Per stage of ``R``, its rows ``a_i.`` and ``c_i. / h`` stacked (2, i)."""
        key = (R.name, h)
        rows = self._ac_cache.get(key)
        if rows is None:
            if len(self._ac_cache) > 256:
                self._ac_cache.clear()
            rows = self._ac_cache[key] = [np.vstack((a, c / h)) for a, c in
                                          zip(R.a_rows, R.c_rows, strict=True)]
        return rows

    def _rosenbrock(self, R: RosenbrockW, q, qd, s0, s1, near):
        """One step of the Rosenbrock-W method ``R`` (ROS34PW2 or ROS2) over the fraction
        ``[s0, s1]`` of the current sub-step, on ``y = (q, qd)`` in the transformed form (see
        :mod:`opspace.plant.integrators`), with the approximate Jacobian

            J = [[0, I], [-B^-1 K, -B^-1 D]],

        ``D = max(dtau_f/dqd, 0) + d_stop``, ``K = k_stop`` (diagonal; the stop terms only for
        joints in contact at the step's start, ``B`` at the step's start). Every stage solves
        ``(I / (gamma h) - J) u = r``; with ``W = B + gamma h D + (gamma h)^2 K`` its solution
        is ``u_qd = gamma h W^-1 (B r_qd - gamma h K r_q)``, ``u_q = gamma h (r_q + u_qd)``,
        i.e. ``u = M r`` with the (2n, 2n) matrix ``M`` built once per step from ``W^-1``.
        The stop force is in the stages if any joint is ``near`` its stop.

        Returns ``q, qd``, the joints whose stop acted at some stage (None: no stops) and
        whether some joint's velocity was inside the friction band at some stages and outside
        at others (the band edge was crossed)."""
        m, d, n = self._m, self._d, self.n
        h = (s1 - s0) * self.h
        t = self.t + s0 * self.h
        taus = self._torques(s0, s1, R.alpha)
        gh = R.gamma * h
        B = self.model.mass_matrix(q)
        fr = self.friction
        if fr is not None:
            Dd = np.maximum(fr.dtorque_dqd(q, qd), 0.0)
            V = np.empty((R.stages + 1, n))  # the velocities of the stages and the result
        else:
            Dd = np.zeros(n)
        stops = near is not None and bool(near.any())
        M = self._M
        if stops:
            es = self.end_stops
            on = es.penetration(q) > 0  # in contact now: the stop's terms go into J
            Kd = np.where(on, es.k, 0.0)
            Dd = Dd + np.where(on, es.d, 0.0)
            Wi = self._w_inverse(B + np.diag(gh * Dd + gh * gh * Kd))
            WiK = Wi * Kd  # W^-1 K
            M[:n, :n] = gh * (self._eye - (gh * gh) * WiK)
            M[n:, :n] = -(gh * gh) * WiK
            touched = np.zeros(n, dtype=bool)
        else:
            Wi = self._w_inverse(B + np.diag(gh * Dd))
            M[:n, :n] = gh * self._eye
            M[n:, :n] = 0.0
            touched = None
        WiB = Wi @ B
        M[:n, n:] = (gh * gh) * WiB
        M[n:, n:] = gh * WiB
        y = np.concatenate((q, qd))
        U = np.empty((R.stages, 2 * n))
        gf = self._generalised_force
        fd = self._held_aba if self.fixed.size else pin.aba
        ac, alpha = self._ac_rows(R, h), R.alpha
        for i in range(R.stages):
            if i == 0:
                qi, vi = q, qd
            else:
                AC = ac[i] @ U[:i]  # rows: sum_j a_ij u_j, sum_j (c_ij / h) u_j
                Yi = y + AC[0]
                qi, vi = Yi[:n], Yi[n:]
            acc = fd(m, d, qi, vi, gf(qi, vi, taus[i], t + alpha[i] * h, stops))
            F = np.concatenate((vi, acc))
            U[i] = M @ (F if i == 0 else F + AC[1])
            if stops:
                touched |= self.end_stops.penetration(qi) > 0
            if fr is not None:
                V[i] = vi
        y = y + R.m @ U
        q1, qd1 = y[:n], y[n:]
        if fr is None:
            return q1, qd1, touched, False
        V[-1] = qd1
        inside = np.abs(V) < fr.p.qd_th
        return q1, qd1, touched, bool((inside != inside[0]).any())
