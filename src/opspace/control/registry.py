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
from ..schema import Field, N
from .base import Controller
from .inverse_dynamics import InverseDynamicsController
from .joint_limits import JointLimits
from .joint_smc import JointSMC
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


def _build_inverse_dynamics(p, model, ctx):
    qf = joint_target(p, model, ctx)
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
    sw = make_switching(p["switching"], n, ctx.Ts, K=p["K"], delta=p["delta"], u_g=p["u_g"],
                        v_g=p["v_g"], W=p["W"])
    limits = None
    if p["joint_limits"]:
        limits = JointLimits(model.q_min, model.q_max, model.qd_max, p["qdd_max"], ctx.Ts,
                             margin=p["limit_margin"])
    delay = ctx.plant_delay if p["delay_estimate"] < 0 else p["delay_estimate"]
    try:
        get_solver(p["solver"])
    except UnknownNameError:
        raise ScenarioError(f"{ctx.path}.solver", p["solver"],
                            f"one of {', '.join(sorted(SOLVERS))}") from None
    ctrl = JointSMC(model, ctx.Ts, p["Bb"], p["Cb"], p["Gb"], ref, sw, ismc=p["ismc"],
                    delay=delay, prediction=p["prediction"], limits=limits,
                    solver=p["solver"], friction_compensation=p["friction_compensation"])

    def forcing(t):
        q_d, qd_d, qdd_d = ref(t)
        return ctrl.Bb * qdd_d + ctrl.Cb * qd_d + ctrl.Gb * q_d

    imp = ImpedanceModel(M=ctrl.Bb, D=ctrl.Cb, K=ctrl.Gb, forcing=forcing, coordinate="joint",
                         idx=np.arange(n))
    return ctrl, imp


_SMC = (
    Field("switching", "str", "saturation", "switching function", choices=SWITCHING_NAMES),
    Field("K", "vector", 50.0, "first-order SMC gain [rad/s^2]", check="positive", length=N),
    Field("delta", "float", 0.2, "boundary layer of saturation/sigmoid/smoothed STA",
          check="positive"),
    Field("u_g", "float", 1.1, "STA: k1 = u_g sqrt(W)", check="positive"),
    Field("v_g", "float", 1.5, "STA: k2 = v_g sqrt(W)", check="positive"),
    Field("W", "vector", 100.0, "STA gain per joint/axis", check="positive", length=N),
    Field("ismc", "bool", True, "integral SMC: sigma(0) = 0"),
    Field("prediction", "str", "none", "predict the delayed state",
          choices=("none", "euler", "zoh")),
    Field("delay_estimate", "int", -1, "delay the controller assumes [steps]; -1: the "
          "plant's"),
    Field("joint_limits", "bool", True, "joint limits as QP bounds"),
    Field("qdd_max", "vector", 20.0, "acceleration limit [rad/s^2]", check="positive",
          length=N),
    Field("limit_margin", "float", 0.02, "position-limit margin [rad]", check="nonnegative"),
    Field("solver", "str", DEFAULT_SOLVER, "QP solver backend"),
    Field("friction_compensation", "bool", False, "add the model's friction torque"),
)


def _build_gravity_compensation(p, model, ctx):
    return InverseDynamicsController.gravity_compensation(model, ctx.Ts), None


_TARGET = (
    Field("q_final", "vector", None, "final joint angles [rad]", length=N, optional=True),
    Field("x_final", "vector", None, "final end-effector position [m] (solved by IK)",
          length=3, broadcast=False, optional=True),
    Field("reference", "str", "step", "reference shape", choices=("step", "quintic")),
    Field("reference_duration", "float", 2.0, "quintic duration [s]", check="positive"),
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
    "gravity_compensation": ControllerType(
        "gravity_compensation", (), _build_gravity_compensation,
        "tau = N_hat(q, qd): the arm floats where it is"),
}


def controller_type(name: str) -> ControllerType:
    if name not in CONTROLLERS:
        raise UnknownNameError("controller", name, list(CONTROLLERS))
    return CONTROLLERS[name]
