"""The parameter groups the controller types share: mixins of
:class:`~opspace.control.config.ControllerConfig`, each with its fields and the part of
the build it owns. :class:`JointTargetParams` (the joint-space reference),
:class:`SwitchingParams` (SMC switching function and ISMC), :class:`PredictionParams` (delay
estimate and predictor), :class:`LimitsParams` (joint limits as QP bounds, the QP solver),
:class:`FrictionCompensationParams`, :class:`FLParams` and :class:`FilterTrackingParams` (the
filtered channel), :class:`SMCParams` (all a sliding-mode controller has); the desired joint
and task impedances; the op-space target, null-space surface and QP
(:class:`OpSpaceCommonParams`, :class:`OpSpaceParams`) and the fields of an impedance schedule
(:data:`SCHEDULE_FIELDS`).

A controller type lists its groups as bases, its own group last: a dataclass lists the fields
of its bases first, the base-most first, so the order of the fields is the scenario schema's.
"""

from __future__ import annotations

from ...core.errors import QPError, ScenarioError, UnknownNameError
from ...core.schema import MAX_DELAY_STEPS, Field, N
from ..filtered_channel import ACCELERATION_SOURCES, FL_REFERENCES, FilteredTorqueChannel
from ..friction_compensation import FRICTION_VELOCITIES, FrictionCompensation
from ..joint_limits import JointLimits
from ..opspace_smpc import NULL_SPACE_SURFACES
from ..outer_loop import K_CARE_THESIS
from ..qp import SOLVERS, get_solver
from ..switching import SWITCHING_NAMES, make_switching
from ..tasks import TASKS
from ..tasks.registry import MAX_EXTRA_TASKS
from .fields import ControllerConfig, Entry, Vector, keyword_config, param

DEFAULT_SOLVER = "daqp"  # chosen by benchmarks/bench_qp.py, see docs/performance.md


@keyword_config
class FrictionCompensationParams(ControllerConfig):
    friction_compensation: bool = param("bool", False, "add the model's friction torque")
    friction_velocity: str = param(
        "str", "model", "at which velocity the compensation is evaluated: model (the "
        "predicted, the thesis's), or desired (the velocity the controller plans, qd_eq, "
        "with a smooth sign: a feed-forward that cannot ring with the delay; opspace_smpc "
        "without a filtered channel)", choices=FRICTION_VELOCITIES)
    friction_band: float = param("float", 0.05, "with friction_velocity = desired: the "
                                 "smooth sign's width tanh(v / band) [rad/s]",
                                 check="positive", maximum=1e3)

    def _friction(self, p, model, ctx, supported: bool):
        """The compensation of the section ``p`` (None: off); ``supported``: whether this
        controller can evaluate it at its planned velocity."""
        if not p["friction_compensation"]:
            return None
        if p["friction_velocity"] == "desired" and not supported:
            raise ScenarioError(f"{ctx.path}.friction_velocity", "desired",
                                "only opspace_smpc without a filtered channel plans the "
                                "velocity it is evaluated at; use model here")
        return FrictionCompensation(model.friction_params, p["friction_velocity"],
                                    p["friction_band"])


@keyword_config
class JointTargetParams(ControllerConfig):
    """The joint-space target: exactly one of ``q_final`` or ``x_final`` (by IK from q0),
    reached by a step or a quintic reference."""

    q_final: Vector | None = param("vector", None, "final joint angles [rad]", length=N,
                                   optional=True)
    x_final: tuple[float, float, float] | None = param(
        "vector", None, "final end-effector position [m] (solved by IK)", length=3,
        broadcast=False, optional=True)
    reference: str = param("str", "step", "reference shape", choices=("step", "quintic"))
    reference_duration: float = param(
        "float", 2.0, "quintic duration [s]", check="positive",
        maximum=1e6)  # the longest run (MAX_STEPS at Ts = 1 s); its T^5 overflows >1e61


@keyword_config
class SwitchingParams(ControllerConfig):
    """The SMC correction ``v_smc(sigma)`` and integral SMC."""

    switching: str = param("str", "saturation", "switching function",
                           choices=SWITCHING_NAMES)
    smc_K: Vector = param("vector", 50.0, "first-order SMC gain [rad/s^2]", check="positive",
                          length=N)
    delta: float = param("float", 0.2, "boundary layer of saturation/sigmoid/smoothed STA",
                         check="positive")
    u_g: float = param("float", 1.1, "STA: k1 = u_g sqrt(W)", check="positive")
    v_g: float = param("float", 1.5, "STA: k2 = v_g sqrt(W)", check="positive")
    W: Vector = param("vector", 100.0, "STA gain per joint/axis", check="positive", length=N)
    ismc: bool = param("bool", True, "integral SMC: sigma(0) = 0")


@keyword_config
class PredictionParams(ControllerConfig):
    """The torque delay the controller knows and how it predicts the delayed state."""

    prediction: str = param("str", "none", "predict the delayed state",
                            choices=("none", "euler", "zoh"))
    delay_estimate: int = param(
        "int", -1, "delay the controller assumes [control steps]; -1: the plant's; >= 1 "
        "only where it is used (prediction not none, a filtered channel or the wrench "
        "observer)", minimum=0, maximum=MAX_DELAY_STEPS, also=((-1, "the plant's delay"),))

    def _check_delay_estimate(self, p, ctx) -> None:
        """Refuse an explicit ``delay_estimate >= 1`` that nothing would use (it would run
        as if it were 0, silently): see
        :func:`~opspace.control.config.uses_delay_estimate`."""
        de = p["delay_estimate"]
        if de >= 1 and not config_uses_delay_estimate(type(self), p, ctx.wrench_observer):
            raise ScenarioError(f"{ctx.path}.delay_estimate", de,
                                f"unused with {ctx.path}.prediction = \"none\" (no filtered "
                                "channel, no wrench observer): -1 (the plant's) or 0, or "
                                "prediction = \"euler\" or \"zoh\" to predict over it")


@keyword_config
class LimitsParams(ControllerConfig):
    """Joint limits as bounds of the QP, and its solver."""

    joint_limits: bool = param("bool", True, "joint limits as QP bounds")
    qdd_max: Vector = param("vector", 20.0, "acceleration limit [rad/s^2]", check="positive",
                            length=N)
    limit_margin: float = param("float", 0.02, "position-limit margin [rad]",
                                check="nonnegative")
    solver: str = param("str", DEFAULT_SOLVER, "QP solver backend",
                        choices=tuple(sorted(SOLVERS)))


@keyword_config
class FLParams(ControllerConfig):
    """Feedback linearisation of robot + the controller's first-order filter model (5.14)."""

    fl_method: str = param("str", "analytic", "rate terms Bd qdd + Nd: analytic (RNEA "
                           "derivatives) or numerical (differences, as the thesis)",
                           choices=("analytic", "numerical"))
    fl_acceleration: str = param("str", "difference", "qdd: difference (of the measured "
                                 "qd, plus the model's change over the delay) or model "
                                 "(B^-1 (x3 - N_hat): carries the model error)",
                                 choices=ACCELERATION_SOURCES)
    fl_friction_rate: bool = param("bool", False, "with friction_compensation: also the "
                                   "friction's rate d tau_f_hat/dt in the linearisation "
                                   "(5.13); off: the outer loop rejects it (the friction "
                                   "model's steep band near qd = 0 destabilises the loop)")

    def _channel(self, p, model, ctx, delay: int, friction: bool, gains=K_CARE_THESIS,
                 reference: str = "acceleration") -> FilteredTorqueChannel:
        """The filtered channel the torques go through, on the controller's filter model."""
        if ctx.filter_model is None:
            raise ScenarioError("model.filter", "none", "a filter-aware controller needs "
                                "a filter model: give plant.filter (model.filter = "
                                "\"plant\" takes it) or model.filter")
        if friction and model.friction is None:
            raise ScenarioError(f"{ctx.path}.friction_compensation", True,
                                "the controller's model has no friction (model.friction = "
                                "'none'): set model.friction = 'scaled' or this false")
        self._friction(p, model, ctx, supported=False)  # "desired" is refused here
        try:
            return FilteredTorqueChannel(model, ctx.Ts, ctx.filter_model, delay=delay,
                                         method=p["fl_method"],
                                         acceleration=p["fl_acceleration"],
                                         friction=friction, gains=gains, reference=reference,
                                         friction_rate=p["fl_friction_rate"])
        except ValueError:
            num, den = ctx.filter_model
            raise ScenarioError("model.filter", {"num": list(num), "den": list(den)},
                                "a first-order model alpha / (s + beta): feedback "
                                "linearisation to order 3 needs one") from None


@keyword_config
class FilterTrackingParams(FLParams):
    """How a 2nd-order controller's torques reach a filtered channel (section 5.3.1)."""

    torque_filter: str = param(
        "str", "ignore", "ignore: inverse dynamics, as if the channel had no filter "
        "(chapter 4); fl: the desired acceleration tracked through the filter by feedback "
        "linearisation and the linear outer loop (chapter 5)", choices=("ignore", "fl"))
    fl_reference: str = param("str", "acceleration", "outer loop: track the acceleration "
                              "(k2) or the integrated reference (k0, k1, k2)",
                              choices=FL_REFERENCES)
    k_fl: tuple[float, float, float] = param(
        "vector", list(K_CARE_THESIS), "outer-loop gains k0, k1, k2 [1/s^3, 1/s^2, 1/s] of "
        "s^3 + k2 s^2 + k1 s + k0 (table 6.1's k_CARE)", check="positive", length=3,
        broadcast=False)

    def _maybe_channel(self, p, model, ctx, delay: int) -> FilteredTorqueChannel | None:
        if p["torque_filter"] == "ignore":
            return None
        return self._channel(p, model, ctx, delay, p["friction_compensation"],
                             gains=tuple(p["k_fl"]), reference=p["fl_reference"])


@keyword_config
class SMCParams(FrictionCompensationParams, LimitsParams, PredictionParams, SwitchingParams):
    """Everything the sliding-mode controllers share (field order: switching, prediction,
    limits, friction compensation)."""

    def _smc_parts(self, p, model, ctx):
        """Switching function, joint limits and the delay estimate."""
        n = model.n
        sw = make_switching(p["switching"], n, ctx.Ts, K=p["smc_K"], delta=p["delta"],
                            u_g=p["u_g"], v_g=p["v_g"], W=p["W"])
        limits = None
        if p["joint_limits"]:
            limits = JointLimits(model.q_min, model.q_max, model.qd_max, p["qdd_max"], ctx.Ts,
                                 margin=p["limit_margin"])
        self._check_delay_estimate(p, ctx)
        delay = ctx.plant_delay if p["delay_estimate"] == -1 else p["delay_estimate"]
        try:
            get_solver(p["solver"])
        except UnknownNameError:
            raise ScenarioError(f"{ctx.path}.solver", p["solver"],
                                f"one of {', '.join(sorted(SOLVERS))}") from None
        except QPError as exc:  # its library is an extra that is not installed
            raise ScenarioError(f"{ctx.path}.solver", p["solver"], str(exc)) from None
        return sw, limits, delay


def config_uses_delay_estimate(cls: type, p: dict, wrench_observer: bool) -> bool:
    """Whether the configuration class ``cls`` uses the delay estimate of its section ``p``
    (see :func:`opspace.control.config.uses_delay_estimate`)."""
    if not issubclass(cls, PredictionParams):
        return False  # the type has no delay estimate
    if p.get("prediction", "none") != "none" or wrench_observer:
        return True
    # the filtered channel's model runs the delay line on the estimate: always for the
    # 3rd-order types, with torque_filter = "fl" for the 2nd-order ones
    if issubclass(cls, FilterTrackingParams):
        return p.get("torque_filter", "ignore") == "fl"
    return issubclass(cls, FLParams)


# -- the desired impedances ----------------------------------------------------------------
@keyword_config
class JointPDParams(ControllerConfig):
    """The joint impedance of inverse dynamics, ``v = qdd_d + Kv e' + Kp e``."""

    kp: Vector = param("vector", 25.0, "joint stiffness Kp [1/s^2]", check="positive",
                       length=N)
    kv: Vector = param("vector", 10.0, "joint damping Kv [1/s]", check="positive", length=N)


@keyword_config
class JointImpedanceParams(ControllerConfig):
    """The desired joint impedance ``Bb e'' + Cb e' + Gb e = 0`` (diagonal)."""

    Bb: Vector = param("vector", 1.0, "desired joint inertia (diagonal)", check="positive",
                       length=N)
    Cb: Vector = param("vector", 10.0, "desired joint damping", check="positive", length=N)
    Gb: Vector = param("vector", 25.0, "desired joint stiffness", check="positive", length=N)


@keyword_config
class JointImpedance3Params(ControllerConfig):
    """The desired 3rd-order joint dynamics ``P e^(3) + Q e'' + R e' + T e = 0`` (diagonal;
    default poles -3, -4, -5 rad/s: ``(s + 3)(s + 4)(s + 5)``, the thesis gives none)."""

    P: Vector = param("vector", 1.0, "leading coefficient (diagonal)", check="positive",
                      length=N)
    Q: Vector = param("vector", 12.0, "coefficient of e''", check="positive", length=N)
    R: Vector = param("vector", 47.0, "coefficient of e'", check="positive", length=N)
    T: Vector = param("vector", 60.0, "coefficient of e (stiffness)", check="positive",
                      length=N)


@keyword_config
class TaskImpedanceParams(ControllerConfig):
    """The 2nd-order task impedance ``M x'' + D x' + K (x - x_d) = h`` (diagonal)."""

    M: Vector = param("vector", 1.0, "task inertia, diagonal (one per task coordinate) [kg]",
                      check="positive", length=None)
    D: Vector = param("vector", 10.0, "task damping [N s/m]", check="positive", length=None)
    K: Vector = param("vector", 8.0, "task stiffness [N/m]", check="positive", length=None)


@keyword_config
class TaskImpedance3Params(ControllerConfig):
    """The 3rd-order task impedance ``P x^(3) + Q x'' + R x' + T (x - x_d) = h`` (diagonal;
    thesis 5.4.3: P = 1, Q = 4, R = 5, T = 2, over-damped)."""

    P: Vector = param("vector", 1.0, "coefficient of x^(3) [kg s]", check="positive",
                      length=None)
    Q: Vector = param("vector", 4.0, "coefficient of x'' [kg]", check="positive",
                      length=None)
    R: Vector = param("vector", 5.0, "damping [N s/m]", check="positive", length=None)
    T: Vector = param("vector", 2.0, "stiffness [N/m]", check="positive", length=None)


# -- the op-space target, null-space surface and QP ----------------------------------------
@keyword_config
class OpSpaceCommonParams(ControllerConfig):
    """The target, the null-space surface and the QP of the op-space SMPCs."""

    x_d: Vector | None = param("vector", None, "target (task coordinates; default: the "
                               "initial pose)", length=None, optional=True)
    null_space: str = param("str", "velocity", "null-space sliding surface",
                            choices=NULL_SPACE_SURFACES)
    Q1: float = param("float", 1e10, "weight of the impedance task", check="positive")
    Q2: float = param("float", 1.0, "weight of the joint-velocity task", check="positive")
    hold_orientation: bool = param("bool", True, "hold the Euler angles not in the task")
    l1: float = param("float", 3.0, "constraint pole lambda_1 [1/s]", check="positive")
    l2: float = param("float", 2.0, "constraint pole lambda_2 [1/s]", check="positive")
    locked_joints: tuple[int, ...] = param(
        "vector", [], "joint numbers (1-based) held at their start", length=None,
        broadcast=False, integer=True, minimum=1, maximum=N)
    formulation: str = param("str", "hierarchical", "QP formulation (see OpSpaceSMPC)",
                             choices=("hierarchical", "factored", "normal"))
    use_wrench: bool = param("bool", True, "use the measured wrench h")


@keyword_config
class OpSpaceParams(OpSpaceCommonParams, TaskImpedanceParams):
    """The 2nd-order task impedance, the null-space surface and the QP of the op-space
    SMPC, and its extra tasks."""

    tasks: tuple[Entry, ...] = param(
        "tables", [], "extra tasks of the QP, each a table naming its type (see "
        "opspace.control.tasks.registry), e.g. {type = \"posture\", q_p = [...]}; "
        "priority >= 2", items=tuple((k, t.fields) for k, t in TASKS.items()),
        max_length=MAX_EXTRA_TASKS)


#: one entry of ``controller.schedule`` (type "ramp"): see ImpedanceSchedule
SCHEDULE_FIELDS = (
    Field("t", "float", None, "when the change starts [s]", check="nonnegative"),
    Field("K", "vector", None, "new stiffness (one per task coordinate) [N/m]",
          check="positive", length=None, optional=True),
    Field("D", "vector", None, "new damping [N s/m]", check="positive", length=None,
          optional=True),
    Field("ramp", "float", 0.5, "duration of the change [s] (0: one step)",
          check="nonnegative"),
    Field("budget", "float", 0.0, "energy a stiffness increase may inject beyond what the "
          "damper dissipates [J]", check="nonnegative"),
)
