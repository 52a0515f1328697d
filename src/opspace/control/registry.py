"""Controllers by name: each has a parameter schema and a builder.

A builder gets the validated parameters, the controller's own (belief) model, the control
period and the build context, and returns ``(controller, impedance_model or None)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import ScenarioError, UnknownNameError
from ..impedance import ImpedanceModel
from ..model import RobotModel
from ..schema import MAX_DELAY_STEPS, Field, N
from .base import Controller
from .inverse_dynamics import InverseDynamicsController
from .joint_limits import JointLimits
from .joint_smc import JointSMC
from .opspace_smpc import NULL_SPACE_SURFACES, OpSpaceSMPC
from .qp import SOLVERS, get_solver
from .reference import JointReference
from .switching import SWITCHING_NAMES, make_switching


@dataclass(frozen=True)
class BuildContext:
    """What a builder may know besides its own model: the scenario's initial state."""

    q0: np.ndarray
    Ts: float
    path: str  # dotted path of the controller section, for error messages
    plant_delay: int = 0  # the true delay, the default for a controller's delay estimate
    task_idx: np.ndarray | None = None  # selected task coordinates (robot.task)
    wrench: Callable | None = None  # t -> (6,) external wrench, for the ideal model only


@dataclass(frozen=True)
class ControllerType:
    name: str
    fields: tuple[Field, ...]
    build: Callable[[dict, RobotModel, BuildContext], tuple[Controller, ImpedanceModel | None]]
    doc: str


DEFAULT_SOLVER = "daqp"  # chosen by benchmarks/bench_qp.py, see the README


def joint_target(p: dict, model: RobotModel, ctx: BuildContext) -> np.ndarray:
    """Resolve ``q_final`` or ``x_final`` (position, by IK from q0) to joint angles,
    checking joint limits and reachability."""
    if (p.get("q_final") is None) == (p.get("x_final") is None):
        raise ScenarioError(f"{ctx.path}.q_final", p.get("q_final"),
                            "give exactly one of q_final (joint angles) or x_final (position)")
    if p.get("q_final") is not None:
        q = np.asarray(p["q_final"])
        if np.any(q < model.q_min) or np.any(q > model.q_max):
            raise ScenarioError(f"{ctx.path}.q_final", p["q_final"],
                                f"outside the joint limits [{model.q_min.round(3).tolist()}, "
                                f"{model.q_max.round(3).tolist()}]")
        return q
    x = np.asarray(p["x_final"])
    q, resid = model.inverse_kinematics(x, ctx.q0)
    if resid > 1e-3:
        raise ScenarioError(f"{ctx.path}.x_final", p["x_final"],
                            f"unreachable by {model.name} within its joint limits "
                            f"(closest point found is {resid:.3f} m away)")
    return q


def check_impedance(ctx: BuildContext, names: tuple[str, str, str], M, D, K,
                    values: dict) -> None:
    """Refuse an impedance ``M e'' + D e' + K e`` faster than the control rate: its fastest
    pole (per coordinate) must be at most ``1 / Ts`` [rad/s]. A discrete controller cannot
    realise a faster one, and the ideal response (an explicit ODE solve) would take a time
    proportional to it. ``names``: the fields of M, D, K (M None: unit inertia)."""
    with np.errstate(all="ignore"):
        M, D, K = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (M, D, K)))
        disc = D * D - 4.0 * M * K
        over = disc > 0
        fast = np.where(over, (D + np.sqrt(np.abs(disc))) / (2.0 * M), np.sqrt(K / M))
    limit = 1.0 / ctx.Ts
    bad = ~(np.isfinite(fast) & (fast <= limit))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        name = names[1] if over[i] else names[2]
        ratio = f"{names[1]}/{names[0]}" if over[i] else f"{names[2]}/{names[0]}"
        if names[0] == "1":
            ratio = names[1] if over[i] else names[2]
        raise ScenarioError(f"{ctx.path}.{name}", values[name],
                            f"the impedance's fastest pole is {fast[i]:.3g} rad/s, above "
                            f"1/Ts = {limit:g} rad/s, which a controller at Ts cannot realise; "
                            f"lower {ratio} (or Ts)")


def _build_inverse_dynamics(p, model, ctx):
    qf = joint_target(p, model, ctx)
    check_impedance(ctx, ("1", "kv", "kp"), 1.0, p["kv"], p["kp"], p)
    ref = JointReference(qf, kind=p["reference"], duration=p["reference_duration"])
    ctrl = InverseDynamicsController(model, ctx.Ts, p["kp"], p["kv"], ref,
                                     friction_compensation=p["friction_compensation"])
    n = model.n

    def forcing(t):
        q_d, qd_d, qdd_d = ref(t)
        return qdd_d + ctrl.kv * qd_d + ctrl.kp * q_d

    imp = ImpedanceModel(M=np.ones(n), D=ctrl.kv, K=ctrl.kp, forcing=forcing,
                         coordinate="joint", idx=np.arange(n))
    return ctrl, imp


def _build_joint_smc(p, model, ctx):
    qf = joint_target(p, model, ctx)
    ref = JointReference(qf, kind=p["reference"], duration=p["reference_duration"])
    n = model.n
    check_impedance(ctx, ("Bb", "Cb", "Gb"), p["Bb"], p["Cb"], p["Gb"], p)
    sw, limits, delay = _smc_parts(p, model, ctx)
    ctrl = JointSMC(model, ctx.Ts, p["Bb"], p["Cb"], p["Gb"], ref, sw, ismc=p["ismc"],
                    delay=delay, prediction=p["prediction"], limits=limits,
                    solver=p["solver"], friction_compensation=p["friction_compensation"])

    def forcing(t):
        q_d, qd_d, qdd_d = ref(t)
        return ctrl.Bb * qdd_d + ctrl.Cb * qd_d + ctrl.Gb * q_d

    imp = ImpedanceModel(M=ctrl.Bb, D=ctrl.Cb, K=ctrl.Gb, forcing=forcing, coordinate="joint",
                         idx=np.arange(n))
    return ctrl, imp


def _smc_parts(p, model, ctx):
    """Switching function, joint limits and the delay estimate shared by the SMC builders."""
    n = model.n
    sw = make_switching(p["switching"], n, ctx.Ts, K=p["smc_K"], delta=p["delta"],
                        u_g=p["u_g"], v_g=p["v_g"], W=p["W"])
    limits = None
    if p["joint_limits"]:
        limits = JointLimits(model.q_min, model.q_max, model.qd_max, p["qdd_max"], ctx.Ts,
                             margin=p["limit_margin"])
    delay = ctx.plant_delay if p["delay_estimate"] == -1 else p["delay_estimate"]
    try:
        get_solver(p["solver"])
    except UnknownNameError:
        raise ScenarioError(f"{ctx.path}.solver", p["solver"],
                            f"one of {', '.join(sorted(SOLVERS))}") from None
    return sw, limits, delay


def _task_vector(p, key, m, ctx, positive=True):
    v = p[key]
    if v is None:
        return None
    v = np.asarray(v, dtype=float)
    if v.shape == (1,):
        v = np.full(m, v[0])
    if v.shape != (m,):
        raise ScenarioError(f"{ctx.path}.{key}", p[key],
                            f"expected {'1 value' if m == 1 else f'1 or {m} values'} (one per "
                            "task coordinate of robot.task)")
    if positive and not np.all(v > 0):
        raise ScenarioError(f"{ctx.path}.{key}", p[key],
                            "must be > 0 (a positive-definite diagonal impedance)")
    return v


def _build_opspace_smpc(p, model, ctx):
    idx = np.asarray(ctx.task_idx, dtype=int)
    m, n = len(idx), model.n
    M, D, K = (_task_vector(p, k, m, ctx) for k in ("M", "D", "K"))
    check_impedance(ctx, ("M", "D", "K"), M, D, K, p)
    x0 = model.pose(ctx.q0)[idx]
    kin0 = model.kinematics(ctx.q0)
    still = np.linalg.norm(kin0.J_task(idx), axis=1) < 1e-9
    if still.any():
        from ..model import TASK_COORDINATES
        names = [TASK_COORDINATES[i] for i in idx[still]]
        raise ScenarioError("robot.task", [TASK_COORDINATES[i] for i in idx],
                            f"{', '.join(names)} cannot move on {model.name} (a zero Jacobian "
                            "row); drop it from the task")
    x_d = _task_vector(p, "x_d", m, ctx, positive=False)
    if x_d is None:
        x_d = x0
    pos = [i for i in range(m) if idx[i] < 3]
    if pos:  # reachability of the position part of the target
        p_target = model.position(ctx.q0)
        p_target[idx[pos]] = x_d[pos]
        _, resid = model.inverse_kinematics(p_target, ctx.q0)
        if resid > 1e-3:
            raise ScenarioError(f"{ctx.path}.x_d", p["x_d"],
                                f"unreachable by {model.name} within its joint limits "
                                f"(closest point found is {resid:.3f} m away)")
    locked = [int(j) for j in p["locked_joints"]]  # integers in 1..n (the schema)
    if len(set(locked)) != len(locked):
        raise ScenarioError(f"{ctx.path}.locked_joints", p["locked_joints"],
                            f"distinct joint numbers between 1 and {n}")
    sw, limits, delay = _smc_parts(p, model, ctx)
    ctrl = OpSpaceSMPC(model, ctx.Ts, idx, M, D, K, x_d, sw, null_space=p["null_space"],
                       Q1=p["Q1"], Q2=p["Q2"], hold_orientation=p["hold_orientation"],
                       l1=p["l1"], l2=p["l2"], locked=[j - 1 for j in locked], limits=limits,
                       delay=delay, prediction=p["prediction"], solver=p["solver"],
                       formulation=p["formulation"],
                       friction_compensation=p["friction_compensation"],
                       use_wrench=p["use_wrench"], ismc=p["ismc"])
    wrench = ctx.wrench

    def forcing(t):
        f = K * x_d
        if wrench is not None:
            w = np.asarray(wrench(t))
            h = np.concatenate([w[:3], np.zeros(3)])[idx]  # forces on the position axes
            f = f + h
        return f

    imp = ImpedanceModel(M=M, D=D, K=K, forcing=forcing, coordinate="task", idx=idx)
    return ctrl, imp


_SMC = (
    Field("switching", "str", "saturation", "switching function", choices=SWITCHING_NAMES),
    Field("smc_K", "vector", 50.0, "first-order SMC gain [rad/s^2]", check="positive",
          length=N),
    Field("delta", "float", 0.2, "boundary layer of saturation/sigmoid/smoothed STA",
          check="positive"),
    Field("u_g", "float", 1.1, "STA: k1 = u_g sqrt(W)", check="positive"),
    Field("v_g", "float", 1.5, "STA: k2 = v_g sqrt(W)", check="positive"),
    Field("W", "vector", 100.0, "STA gain per joint/axis", check="positive", length=N),
    Field("ismc", "bool", True, "integral SMC: sigma(0) = 0"),
    Field("prediction", "str", "none", "predict the delayed state",
          choices=("none", "euler", "zoh")),
    Field("delay_estimate", "int", -1, "delay the controller assumes [control steps]; -1: "
          "the plant's", minimum=0, maximum=MAX_DELAY_STEPS,
          also=((-1, "the plant's delay"),)),
    Field("joint_limits", "bool", True, "joint limits as QP bounds"),
    Field("qdd_max", "vector", 20.0, "acceleration limit [rad/s^2]", check="positive",
          length=N),
    Field("limit_margin", "float", 0.02, "position-limit margin [rad]", check="nonnegative"),
    Field("solver", "str", DEFAULT_SOLVER, "QP solver backend"),
    Field("friction_compensation", "bool", False, "add the model's friction torque"),
)


_OPSPACE = (
    Field("M", "vector", 1.0, "task inertia, diagonal (one per task coordinate) [kg]",
          check="positive", length=None),
    Field("D", "vector", 10.0, "task damping [N s/m]", check="positive", length=None),
    Field("K", "vector", 8.0, "task stiffness [N/m]", check="positive", length=None),
    Field("x_d", "vector", None, "target (task coordinates; default: the initial pose)",
          length=None, optional=True),
    Field("null_space", "str", "velocity", "null-space sliding surface",
          choices=NULL_SPACE_SURFACES),
    Field("Q1", "float", 1e10, "weight of the impedance task", check="positive"),
    Field("Q2", "float", 1.0, "weight of the joint-velocity task", check="positive"),
    Field("hold_orientation", "bool", True, "hold the Euler angles not in the task"),
    Field("l1", "float", 3.0, "constraint pole lambda_1 [1/s]", check="positive"),
    Field("l2", "float", 2.0, "constraint pole lambda_2 [1/s]", check="positive"),
    Field("locked_joints", "vector", [], "joint numbers (1-based) held at their start",
          length=None, broadcast=False, integer=True, minimum=1, maximum=N),
    Field("formulation", "str", "hierarchical", "QP formulation (see OpSpaceSMPC)",
          choices=("hierarchical", "factored", "normal")),
    Field("use_wrench", "bool", True, "use the measured wrench h"),
)


def _build_gravity_compensation(p, model, ctx):
    return InverseDynamicsController.gravity_compensation(model, ctx.Ts), None


_TARGET = (
    Field("q_final", "vector", None, "final joint angles [rad]", length=N, optional=True),
    Field("x_final", "vector", None, "final end-effector position [m] (solved by IK)",
          length=3, broadcast=False, optional=True),
    Field("reference", "str", "step", "reference shape", choices=("step", "quintic")),
    Field("reference_duration", "float", 2.0, "quintic duration [s]", check="positive",
          maximum=1e6),  # the longest run (MAX_STEPS at Ts = 1 s); its T^5 overflows >1e61
)

CONTROLLERS: dict[str, ControllerType] = {
    "inverse_dynamics": ControllerType(
        "inverse_dynamics",
        (Field("kp", "vector", 25.0, "joint stiffness Kp [1/s^2]", check="positive", length=N),
         Field("kv", "vector", 10.0, "joint damping Kv [1/s]", check="positive", length=N),
         *_TARGET,
         Field("friction_compensation", "bool", False, "add the model's friction torque")),
        _build_inverse_dynamics,
        "inverse dynamics + joint impedance (SPEC 4.1, thesis fig. 2.4)"),
    "joint_smc": ControllerType(
        "joint_smc",
        (Field("Bb", "vector", 1.0, "desired joint inertia (diagonal)", check="positive",
               length=N),
         Field("Cb", "vector", 10.0, "desired joint damping", check="positive", length=N),
         Field("Gb", "vector", 25.0, "desired joint stiffness", check="positive", length=N),
         *_TARGET, *_SMC),
        _build_joint_smc,
        "decentralized SMC / ISMC / predictive SMC in joint space (SPEC 4.3-4.4, thesis ch. 3)"),
    "opspace_smpc": ControllerType(
        "opspace_smpc", (*_OPSPACE, *_SMC), _build_opspace_smpc,
        "operational-space sliding-mode MPC: task impedance, QP equivalent control, "
        "null-space surfaces, constraints, prediction (SPEC 4.5-4.6, thesis ch. 4)"),
    "gravity_compensation": ControllerType(
        "gravity_compensation", (), _build_gravity_compensation,
        "tau = N_hat(q, qd): the arm floats where it is"),
}


def controller_type(name: str) -> ControllerType:
    if name not in CONTROLLERS:
        raise UnknownNameError("controller", name, list(CONTROLLERS))
    return CONTROLLERS[name]
