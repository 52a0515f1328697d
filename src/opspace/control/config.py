"""Controller configurations: typed, validated, immutable objects, one class per controller
type, the single source of every controller parameter's name, default, bounds and doc.

The scenario schema (the ``[controller]`` section's :class:`~opspace.core.schema.Field` tuples in
:data:`opspace.control.registry.CONTROLLERS`) is derived from these classes
(:meth:`ControllerConfig.schema`), so a TOML file and Python code accept exactly the same
keywords with the same checks. From Python::

    from opspace.control.config import OpSpaceSMPCConfig
    cfg = OpSpaceSMPCConfig(K=[200.0] * 3, D=40.0, W=20.0, switching="sta")
    ctrl = cfg.build(model, Ts=0.001, q0=q0)          # model: the controller's own belief

Every keyword is checked when the object is made: an unknown (misspelt) keyword, a value of
the wrong type or out of its bounds is a one-line :class:`~opspace.core.errors.ConfigError`
naming it (``formulation="hirarchical"`` fails). What depends on the robot (vector lengths,
joint numbers, reachability of the target, the impedance's poles against ``Ts``) is checked
by :meth:`ControllerConfig.build`, with the scenario's messages.

Values are held canonically, so equal settings compare equal: a number field is a float (an
int for integer fields), a vector field one float (the same value for every joint or task
coordinate) or a tuple of floats (one per element); a one-element list is its one float. A
scenario's section, whose scalars the schema broadcasts to every joint, gives the one float
back for a per-joint vector whose values are all equal, so the configuration of a scenario
equals the one written in Python with the file's values (``smc_K = 20.0`` in the file,
``smc_K=20.0`` in Python). ``dataclasses.replace(cfg, W=50.0)`` makes a validated variant;
:meth:`ControllerConfig.to_dict` gives the scenario section.

The parts shared between controller types are mixins: :class:`JointTargetParams` (the
joint-space reference), :class:`SwitchingParams` (SMC switching function and ISMC),
:class:`PredictionParams` (delay estimate and predictor), :class:`LimitsParams` (joint limits
as QP bounds, the QP solver), :class:`FrictionCompensationParams`.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..core.errors import ConfigError, QPError, ScenarioError, UnknownNameError
from ..core.impedance import ImpedanceModel
from ..core.model import TASK_COORDINATES, RobotModel, task_indices
from ..core.schema import MAX_DELAY_STEPS, Field, N, check_value, validate_section
from .base import Controller
from .cartesian_impedance import CartesianImpedance
from .filtered_channel import ACCELERATION_SOURCES, FL_REFERENCES, FilteredTorqueChannel
from .friction_compensation import FRICTION_VELOCITIES, FrictionCompensation
from .inverse_dynamics import InverseDynamicsController
from .joint_limits import JointLimits
from .joint_smc import JointSMC
from .joint_smc3 import JointSMC3
from .opspace_smpc import NULL_SPACE_SURFACES, OpSpaceSMPC
from .opspace_smpc3 import OpSpaceSMPC3
from .outer_loop import K_CARE_THESIS
from .qp import SOLVERS, get_solver
from .reference import JointReference
from .switching import SWITCHING_NAMES, make_switching
from .tasks import TASKS, build_tasks
from .tasks.registry import MAX_EXTRA_TASKS

DEFAULT_SOLVER = "daqp"  # chosen by benchmarks/bench_qp.py, see docs/performance.md

#: a vector parameter: one float for every element, or one per element
Vector = float | tuple[float, ...]


@dataclass(frozen=True)
class BuildContext:
    """What a builder may know besides its own model: the run's initial state."""

    q0: np.ndarray
    Ts: float
    path: str  # dotted path of the controller section (or the config class), for errors
    plant_delay: int = 0  # the true delay, the default for a controller's delay estimate
    task_idx: np.ndarray | None = None  # selected task coordinates (robot.task)
    wrench: Callable | None = None  # t -> (6,) external wrench, for the ideal model only
    #: the controller's model of the torque filter, (num, den), or None (it believes the
    #: channel has no filter); what a filter-aware controller linearises
    filter_model: tuple | None = None
    #: the scenario wraps the controller in the wrench observer
    #: (``plant.measurement.wrench = "observer"``), which uses the delay estimate too
    wrench_observer: bool = False


def param(kind: str, default: Any, doc: str = "", **bounds) -> Any:
    """A configuration field declared by its schema: ``kind``, the scenario ``default``, the
    ``doc`` (unit in ``[...]``) and the bounds of :class:`~opspace.core.schema.Field`."""
    spec = Field("?", kind, default, doc, **bounds)
    return dataclasses.field(default=_canonical(spec, _validated("?", spec, default)),
                             metadata={"schema": spec})


def _plain(v):
    """NumPy arrays and scalars, tuples -> the plain Python values the schema checks."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    if isinstance(v, list):
        return [_plain(x) if isinstance(x, dict) else x.item() if isinstance(x, np.generic)
                else x for x in v]
    if isinstance(v, dict):  # an entry of a "tables" field
        return {k: _plain(x) for k, x in v.items()}
    return v


def _validated(path: str, spec: Field, v):
    return check_value(path, spec, _plain(v), None)


class Entry(dict):
    """An entry of a "tables" field (e.g. one of ``controller.tasks``) as held by a
    configuration: a read-only, hashable dict of canonical values."""

    def __hash__(self):
        return hash(tuple(self.items()))

    def _read_only(self, *args, **kwargs):
        raise TypeError("a configuration's entry is read-only; use dataclasses.replace")

    __setitem__ = __delitem__ = update = pop = popitem = clear = setdefault = _read_only

    def __reduce__(self):  # pickled and copied by its items (not item by item)
        return (Entry, (dict(self),))

    def __copy__(self):
        return self  # read-only: a copy is the entry itself

    def __deepcopy__(self, memo):
        return self


def _entry_fields(spec: Field, e: dict) -> dict[str, Field]:
    return {f.name: f for f in dict(spec.items)[e["type"]]}


def _canonical(spec: Field, v):
    """The held form of a validated value (see the module docstring): a vector as a tuple,
    a one-element vector of a broadcasting field as its one value; a "tables" field as a
    tuple of :class:`Entry`, their values held alike."""
    if spec.kind == "tables" and v is not None:
        out = []
        for e in v:
            fs = _entry_fields(spec, e)
            out.append(Entry({k: x if k == "type" else _canonical(fs[k], x)
                              for k, x in e.items()}))
        return tuple(out)
    if spec.kind != "vector" or v is None:
        return v
    if spec.broadcast and len(v) == 1:
        return v[0]
    return tuple(v)


def _toml(v):
    if isinstance(v, dict):
        return {k: _toml(x) for k, x in v.items()}
    return [_toml(x) for x in v] if isinstance(v, tuple) else v


def _one_for_all(f: Field, v, n: int | None):
    """A per-joint vector the schema broadcast from one value (all ``n`` equal): that
    value; entries of a "tables" field alike; anything else as it is."""
    if f.kind == "vector" and f.length == N and f.broadcast and v and n is not None \
            and len(v) == n and all(x == v[0] for x in v):
        return v[0]
    if f.kind == "tables" and v:
        out = []
        for e in v:
            fs = _entry_fields(f, e)
            out.append({k: x if k == "type" else _one_for_all(fs[k], x, n)
                        for k, x in e.items()})
        return out
    return v


def keyword_config(cls):
    """Make ``cls`` a frozen keyword-only dataclass whose constructor refuses positional
    arguments and unknown keywords with a :class:`ConfigError` (naming the keyword and the
    closest known one)."""
    cls = dataclass(frozen=True, kw_only=True)(cls)
    init = cls.__init__
    names = tuple(f.name for f in dataclasses.fields(cls))

    @functools.wraps(init)
    def __init__(self, *args, **kwargs):
        if args:
            raise ConfigError(cls.__name__, list(args),
                              f"takes keyword arguments only: {', '.join(names)}")
        for key in kwargs:
            if key not in names:
                close = difflib.get_close_matches(key, names, 1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                raise ConfigError(f"{cls.__name__}.{key}", kwargs[key],
                                  f"unknown keyword; {hint}known: "
                                  f"{', '.join(names) or 'none'}")
        init(self, **kwargs)

    cls.__init__ = __init__
    return cls


@keyword_config
class ControllerConfig:
    """Base of the controller configurations (see the module docstring)."""

    #: the scenario's ``controller.type``
    type: ClassVar[str] = ""
    #: one line for ``opspace list`` and the docs
    doc: ClassVar[str] = ""

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in dataclasses.fields(self):
            spec = f.metadata["schema"]
            try:
                v = _validated(f"{name}.{f.name}", spec, getattr(self, f.name))
            except ScenarioError as exc:  # the schema's message, as a ConfigError
                raise ConfigError(exc.field, exc.value, exc.allowed) from None
            object.__setattr__(self, f.name, _canonical(spec, v))
        object.__setattr__(self, "_section", None)  # the scenario's own values, if any

    # -- schema and conversions -----------------------------------------------------------
    @classmethod
    def schema(cls) -> tuple[Field, ...]:
        """The scenario fields of this controller type, in declaration order."""
        return tuple(dataclasses.replace(f.metadata["schema"], name=f.name)
                     for f in dataclasses.fields(cls))

    @classmethod
    def from_section(cls, data: dict | None, path: str = "controller",
                     n: int | None = None) -> ControllerConfig:
        """From a scenario's controller section (without ``type``), validated like the file
        (one-line :class:`ScenarioError` naming ``path.key``; ``n``: the robot's joints)."""
        fields = cls.schema()
        p = validate_section(path, data, fields, n)
        held = dict(p)
        for f in fields:  # per-joint vectors the schema broadcast from one value: that value
            held[f.name] = _one_for_all(f, p[f.name], n)
        cfg = cls(**held)
        if n is not None:  # keep the scenario's values for the builder's messages
            object.__setattr__(cfg, "_section", (n, p))
        return cfg

    def to_dict(self) -> dict:
        """The scenario section (without ``type``): TOML-ready values."""
        return {f.name: _toml(getattr(self, f.name)) for f in dataclasses.fields(self)}

    # -- building -------------------------------------------------------------------------
    def build(self, model: RobotModel, *, Ts: float, q0, task: Sequence[str] = ("x", "y", "z"),
              plant_delay: int = 0, wrench: Callable | None = None,
              filter_model: tuple | None = None) -> Controller:
        """The controller on ``model`` (its own belief of the robot) at the control period
        ``Ts`` [s], for a run starting at the joint angles ``q0`` [rad] (which resolves the
        target and checks reachability); ``task``: the task coordinates of an op-space
        controller; ``plant_delay``: what ``delay_estimate = -1`` stands for; ``wrench``: the
        external wrench ``t -> (6,)``, for the ideal impedance model only; ``filter_model``:
        the controller's model ``(num, den)`` of the torque filter (what a filter-aware
        controller linearises; e.g. ``opspace.core.torque_filter.F1``). The controller
        keeps this configuration as ``controller.config``."""
        return self.build_with_impedance(model, Ts=Ts, q0=q0, task=task,
                                         plant_delay=plant_delay, wrench=wrench,
                                         filter_model=filter_model)[0]

    def build_with_impedance(self, model: RobotModel, *, Ts: float, q0,
                             task: Sequence[str] = ("x", "y", "z"), plant_delay: int = 0,
                             wrench: Callable | None = None, filter_model: tuple | None = None
                             ) -> tuple[Controller, ImpedanceModel | None]:
        """:meth:`build`, and the ideal impedance model the controller imposes (the
        yardstick of the tracking metrics, :func:`opspace.core.impedance.ideal_response`)."""
        name = type(self).__name__
        try:
            Ts = float(Ts)
        except (TypeError, ValueError):
            raise ConfigError(f"{name}.build: Ts", Ts, "must be a number [s]") from None
        if not (np.isfinite(Ts) and Ts > 0):
            raise ConfigError(f"{name}.build: Ts", Ts, "must be a finite number > 0 [s]")
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (model.n,):
            raise ConfigError(f"{name}.build: q0", q0.tolist(),
                              f"expected {model.n} joint angles [rad] for {model.name}")
        if isinstance(plant_delay, bool) or not isinstance(plant_delay, int | np.integer) \
                or not 0 <= plant_delay <= MAX_DELAY_STEPS:
            raise ConfigError(f"{name}.build: plant_delay", plant_delay,
                              f"an integer between 0 and {MAX_DELAY_STEPS} [control steps]")
        try:
            idx = task_indices(task)
        except Exception as exc:  # noqa: BLE001 - a ModelError, or not a list of names
            raise ConfigError(f"{name}.build: task", task, str(exc)) from None
        ctx = BuildContext(q0=q0, Ts=Ts, path=name, plant_delay=int(plant_delay),
                           task_idx=idx, wrench=wrench, filter_model=filter_model)
        try:
            return self.build_in(model, ctx)
        except ConfigError:
            raise
        except ScenarioError as exc:  # the builders' checks, named after this class
            raise ConfigError(exc.field, exc.value, exc.allowed) from None

    def build_in(self, model: RobotModel, ctx: BuildContext
                 ) -> tuple[Controller, ImpedanceModel | None]:
        """Build in a scenario's context (what the registry's builders call); errors name
        ``ctx.path.key``."""
        sec = self._section
        if sec is not None and sec[0] == model.n:
            p = sec[1]
        else:
            p = validate_section(ctx.path, self.to_dict(), self.schema(), model.n)
        ctrl, imp = self._build(p, model, ctx)
        ctrl.config = self
        return ctrl, imp

    def _build(self, p: dict, model: RobotModel, ctx: BuildContext
               ) -> tuple[Controller, ImpedanceModel | None]:
        """From the section ``p`` validated for ``model.n`` joints."""
        raise NotImplementedError


# -- the shared parts ------------------------------------------------------------------------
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
        as if it were 0, silently): see :func:`uses_delay_estimate`."""
        de = p["delay_estimate"]
        if de >= 1 and not _delay_estimate_used(type(self), p, ctx.wrench_observer):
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


def _delay_estimate_used(cls: type, p: dict, wrench_observer: bool) -> bool:
    if not issubclass(cls, PredictionParams):
        return False  # the type has no delay estimate
    if p.get("prediction", "none") != "none" or wrench_observer:
        return True
    # the filtered channel's model runs the delay line on the estimate: always for the
    # 3rd-order types, with torque_filter = "fl" for the 2nd-order ones
    if issubclass(cls, FilterTrackingParams):
        return p.get("torque_filter", "ignore") == "fl"
    return issubclass(cls, FLParams)


def uses_delay_estimate(section: dict, wrench_observer: bool = False) -> bool:
    """Whether a controller section's ``delay_estimate`` does anything: the controller's
    type has the field and it predicts the delayed state (``prediction`` not "none"), its
    torques go through a filtered channel whose model delays them (``torque_filter = "fl"``,
    and the 3rd-order types always), or the scenario's wrench observer (``wrench_observer``)
    takes it. Else the estimate is unused and a value >= 1 is refused by the builder.
    ``section``: with its ``type`` (default ``inverse_dynamics``, as in a scenario)."""
    cls = CONFIGS.get(section.get("type", "inverse_dynamics"))
    return cls is not None and _delay_estimate_used(cls, section, wrench_observer)


# -- helpers of the builders ---------------------------------------------------------------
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


def check_impedance3(ctx: BuildContext, names: tuple[str, str, str, str], P, Q, R, T,
                     values: dict) -> None:
    """Refuse a 3rd-order impedance ``P e^(3) + Q e'' + R e' + T e`` that is unstable (its
    diagonal coefficients positive, Hurwitz needs ``Q R > P T``) or has a pole faster than
    ``1 / Ts`` [rad/s] (see :func:`check_impedance`)."""
    P, Q, R, T = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (P, Q, R, T)))
    for i in range(P.shape[0]):
        roots = np.roots([P[i], Q[i], R[i], T[i]])
        # Routh-Hurwitz on the exact coefficients (positive here), not the sign of the
        # computed roots' real parts: Q R = P T (poles on the imaginary axis) would go either
        # way by a rounding error; a relative 1e-9 margin refuses it
        if not Q[i] * R[i] > P[i] * T[i] * (1.0 + 1e-9):
            raise ScenarioError(f"{ctx.path}.{names[1]}", values[names[1]],
                                f"the impedance {names[0]} s^3 + {names[1]} s^2 + {names[2]} "
                                f"s + {names[3]} must be stable (Hurwitz: {names[1]} "
                                f"{names[2]} > {names[0]} {names[3]}); coordinate {i} has "
                                f"poles {np.round(roots, 3).tolist()}")
        fast = float(np.max(np.abs(roots)))
        if fast > 1.0 / ctx.Ts:
            raise ScenarioError(f"{ctx.path}.{names[1]}", values[names[1]],
                                f"the impedance's fastest pole is {fast:.3g} rad/s, above "
                                f"1/Ts = {1.0 / ctx.Ts:g} rad/s; lower {names[1]}/{names[0]}")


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


# -- the controller types ------------------------------------------------------------------
# (a dataclass lists the fields of its bases first, the base-most first, so each type's own
# fields are a mixin listed last: the order of the fields is the scenario schema's)
@keyword_config
class JointPDParams(ControllerConfig):
    """The joint impedance of inverse dynamics, ``v = qdd_d + Kv e' + Kp e``."""

    kp: Vector = param("vector", 25.0, "joint stiffness Kp [1/s^2]", check="positive",
                       length=N)
    kv: Vector = param("vector", 10.0, "joint damping Kv [1/s]", check="positive", length=N)


@keyword_config
class InverseDynamicsConfig(FrictionCompensationParams, JointTargetParams, JointPDParams):
    """Inverse dynamics + joint impedance (:class:`InverseDynamicsController`)."""

    type: ClassVar[str] = "inverse_dynamics"
    doc: ClassVar[str] = ("inverse dynamics + joint impedance (docs/equations.md §4, "
                          "thesis fig. 2.4)")

    def _build(self, p, model, ctx):
        qf = joint_target(p, model, ctx)
        check_impedance(ctx, ("1", "kv", "kp"), 1.0, p["kv"], p["kp"], p)
        ref = JointReference(qf, kind=p["reference"], duration=p["reference_duration"])
        fc = self._friction(p, model, ctx, supported=False)
        ctrl = InverseDynamicsController(model, ctx.Ts, p["kp"], p["kv"], ref,
                                         friction_compensation=fc is not None)
        n = model.n

        def forcing(t):
            q_d, qd_d, qdd_d = ref(t)
            return qdd_d + ctrl.kv * qd_d + ctrl.kp * q_d

        imp = ImpedanceModel(M=np.ones(n), D=ctrl.kv, K=ctrl.kp, forcing=forcing,
                             coordinate="joint", idx=np.arange(n))
        return ctrl, imp


@keyword_config
class JointImpedanceParams(ControllerConfig):
    """The desired joint impedance ``Bb e'' + Cb e' + Gb e = 0`` (diagonal)."""

    Bb: Vector = param("vector", 1.0, "desired joint inertia (diagonal)", check="positive",
                       length=N)
    Cb: Vector = param("vector", 10.0, "desired joint damping", check="positive", length=N)
    Gb: Vector = param("vector", 25.0, "desired joint stiffness", check="positive", length=N)


@keyword_config
class JointSMCConfig(SMCParams, FilterTrackingParams, JointTargetParams, JointImpedanceParams):
    """Joint-space SMC / ISMC / predictive SMC (:class:`JointSMC`)."""

    type: ClassVar[str] = "joint_smc"
    doc: ClassVar[str] = ("decentralized SMC / ISMC / predictive SMC in joint space "
                          "(docs/equations.md §6-7, thesis ch. 3)")

    def _build(self, p, model, ctx):
        qf = joint_target(p, model, ctx)
        ref = JointReference(qf, kind=p["reference"], duration=p["reference_duration"])
        n = model.n
        check_impedance(ctx, ("Bb", "Cb", "Gb"), p["Bb"], p["Cb"], p["Gb"], p)
        sw, limits, delay = self._smc_parts(p, model, ctx)
        ctrl = JointSMC(model, ctx.Ts, p["Bb"], p["Cb"], p["Gb"], ref, sw, ismc=p["ismc"],
                        delay=delay, prediction=p["prediction"], limits=limits,
                        solver=p["solver"],
                        friction_compensation=self._friction(p, model, ctx, False) is not None,
                        channel=self._maybe_channel(p, model, ctx, delay))

        def forcing(t):
            q_d, qd_d, qdd_d = ref(t)
            return ctrl.Bb * qdd_d + ctrl.Cb * qd_d + ctrl.Gb * q_d

        imp = ImpedanceModel(M=ctrl.Bb, D=ctrl.Cb, K=ctrl.Gb, forcing=forcing,
                             coordinate="joint", idx=np.arange(n))
        return ctrl, imp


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
class JointSMC3Config(SMCParams, FLParams, JointTargetParams, JointImpedance3Params):
    """3rd-order joint-space SMC through the filtered channel (:class:`JointSMC3`)."""

    type: ClassVar[str] = "joint_smc3"
    doc: ClassVar[str] = ("3rd-order decentralized SMC on the feedback-linearised robot + "
                          "filter (docs/equations.md §12.1, thesis 5.7-5.10)")

    def _build(self, p, model, ctx):
        qf = joint_target(p, model, ctx)
        ref = JointReference(qf, kind=p["reference"], duration=p["reference_duration"])
        n = model.n
        check_impedance3(ctx, ("P", "Q", "R", "T"), p["P"], p["Q"], p["R"], p["T"], p)
        sw, limits, delay = self._smc_parts(p, model, ctx)
        channel = self._channel(p, model, ctx, delay, p["friction_compensation"])
        ctrl = JointSMC3(model, ctx.Ts, p["P"], p["Q"], p["R"], p["T"], ref, sw, channel,
                         ismc=p["ismc"], delay=delay, prediction=p["prediction"],
                         limits=limits, solver=p["solver"])

        def forcing(t):
            q_d, qd_d, qdd_d = ref(t)
            return ctrl.P * ref.jerk(t) + ctrl.Q * qdd_d + ctrl.R * qd_d + ctrl.T * q_d

        imp = ImpedanceModel(M=ctrl.Q, D=ctrl.R, K=ctrl.T, forcing=forcing,
                             coordinate="joint", idx=np.arange(n), P=ctrl.P)
        return ctrl, imp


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

    def _target(self, p, model, ctx):
        """``(idx, x_d, locked)``: the task coordinates, the target (default: the initial
        pose; reachability checked) and the 0-based locked joints."""
        idx = np.asarray(ctx.task_idx, dtype=int)
        m, n = len(idx), model.n
        x0 = model.pose(ctx.q0)[idx]
        kin0 = model.kinematics(ctx.q0)
        still = np.linalg.norm(kin0.J_task(idx), axis=1) < 1e-9
        if still.any():
            names = [TASK_COORDINATES[i] for i in idx[still]]
            raise ScenarioError("robot.task", [TASK_COORDINATES[i] for i in idx],
                                f"{', '.join(names)} cannot move on {model.name} (a zero "
                                "Jacobian row); drop it from the task")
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
        return idx, x_d, [j - 1 for j in locked]

    @staticmethod
    def _forcing(stiffness, x_d, idx, wrench):
        """``t -> T x_d + h(t)``: the ideal model's forcing (forces on the position axes)."""

        def forcing(t):
            f = stiffness * x_d
            if wrench is not None:
                w = np.asarray(wrench(t))
                f = f + np.concatenate([w[:3], np.zeros(3)])[idx]
            return f

        return forcing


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


@keyword_config
class OpSpaceSMPCConfig(SMCParams, FilterTrackingParams, OpSpaceParams):
    """Operational-space sliding-mode MPC (:class:`OpSpaceSMPC`)."""

    type: ClassVar[str] = "opspace_smpc"
    doc: ClassVar[str] = ("operational-space sliding-mode MPC: task impedance, QP equivalent "
                          "control, null-space surfaces, constraints, prediction "
                          "(docs/equations.md §8-9, thesis ch. 4)")

    schedule: tuple[Entry, ...] = param(
        "tables", [], "stiffness/damping changes, each {type = \"ramp\", t = ..., K = [...], "
        "D = [...], ramp = 0.5, budget = 0.0}: ramped, an increase paid by the damper's "
        "dissipation (opspace.control.impedance_schedule)", items=(("ramp", SCHEDULE_FIELDS),),
        max_length=64)
    target_v_max: Vector | None = param(
        "vector", None, "rate limit of the target [m/s, rad/s on angles] (default: none, a "
        "target is taken at once)", check="positive", length=None, optional=True)
    target_a_max: Vector | None = param(
        "vector", None, "acceleration limit of the target [m/s^2, rad/s^2]",
        check="positive", length=None, optional=True)

    def _changes(self, p, ctx, m, M, D, K):
        """The schedule as ``(t, K, D, ramp, budget)`` tuples (each target impedance's poles
        checked against ``Ts``) and the limiter's bounds."""
        changes = []
        for i, e in enumerate(p["schedule"]):
            where = f"{ctx.path}.schedule[{i}]"
            if e.get("K") is None and e.get("D") is None:
                raise ScenarioError(f"{where}.K", None, "give K and/or D (the new gains)")
            sub = BuildContext(q0=ctx.q0, Ts=ctx.Ts, path=where)
            K1, D1 = (_task_vector(e, k, m, sub) if e.get(k) is not None else None
                      for k in ("K", "D"))
            check_impedance(sub, ("M", "D", "K"), M, D if D1 is None else D1,
                            K if K1 is None else K1, {**e, "M": p["M"], "D": e.get("D", p["D"]),
                                                      "K": e.get("K", p["K"])})
            changes.append((e["t"], K1, D1, e["ramp"], e["budget"]))
        if (p["target_v_max"] is None) != (p["target_a_max"] is None):
            key = "target_a_max" if p["target_a_max"] is None else "target_v_max"
            raise ScenarioError(f"{ctx.path}.{key}", None, "give target_v_max and "
                                "target_a_max together (or neither: no limiter)")
        return (changes, _task_vector(p, "target_v_max", m, ctx),
                _task_vector(p, "target_a_max", m, ctx))

    def _build(self, p, model, ctx):
        idx, x_d, locked = self._target(p, model, ctx)
        M, D, K = (_task_vector(p, k, len(idx), ctx) for k in ("M", "D", "K"))
        check_impedance(ctx, ("M", "D", "K"), M, D, K, p)
        changes, v_max, a_max = self._changes(p, ctx, len(idx), M, D, K)
        sw, limits, delay = self._smc_parts(p, model, ctx)
        ctrl = OpSpaceSMPC(model, ctx.Ts, idx, M, D, K, x_d, sw, null_space=p["null_space"],
                           Q1=p["Q1"], Q2=p["Q2"], hold_orientation=p["hold_orientation"],
                           l1=p["l1"], l2=p["l2"], locked=locked,
                           limits=limits, delay=delay, prediction=p["prediction"],
                           solver=p["solver"], formulation=p["formulation"],
                           friction_compensation=self._friction(
                               p, model, ctx, supported=p["torque_filter"] == "ignore"),
                           use_wrench=p["use_wrench"], ismc=p["ismc"],
                           extra_tasks=build_tasks(p["tasks"], model, ctx.Ts,
                                                   f"{ctx.path}.tasks"),
                           channel=self._maybe_channel(p, model, ctx, delay),
                           schedule=changes, target_v_max=v_max, target_a_max=a_max)
        imp = ImpedanceModel(M=M, D=D, K=K, forcing=self._forcing(K, x_d, idx, ctx.wrench),
                             coordinate="task", idx=idx, x_d=x_d)
        return ctrl, imp


@keyword_config
class OpSpaceSMPC3Config(SMCParams, FLParams, OpSpaceCommonParams, TaskImpedance3Params):
    """3rd-order operational-space SMPC through the filtered channel
    (:class:`OpSpaceSMPC3`)."""

    type: ClassVar[str] = "opspace_smpc3"
    doc: ClassVar[str] = ("3rd-order operational-space SMPC on the feedback-linearised robot "
                          "+ filter: QP at jerk level (docs/equations.md §12.3, thesis 5.19-5.36)")

    l3: float = param("float", 1.1, "third constraint pole lambda_3 [1/s] (thesis 5.4.3: "
                      "3.5, 2.5, 1.1)", check="positive")
    qddd_max: Vector | None = param("vector", None, "jerk limit [rad/s^3] (default: qdd_max "
                                    "/ 0.02 s)", check="positive", length=N, optional=True)

    def _build(self, p, model, ctx):
        idx, x_d, locked = self._target(p, model, ctx)
        P, Q, R, T = (_task_vector(p, k, len(idx), ctx) for k in ("P", "Q", "R", "T"))
        check_impedance3(ctx, ("P", "Q", "R", "T"), P, Q, R, T, p)
        sw, limits, delay = self._smc_parts(p, model, ctx)
        if limits is not None and p["qddd_max"] is not None:
            limits = JointLimits(model.q_min, model.q_max, model.qd_max, p["qdd_max"],
                                 ctx.Ts, margin=p["limit_margin"], qddd_max=p["qddd_max"])
        channel = self._channel(p, model, ctx, delay, p["friction_compensation"])
        ctrl = OpSpaceSMPC3(model, ctx.Ts, idx, P, Q, R, T, x_d, sw, channel,
                            null_space=p["null_space"], Q1=p["Q1"], Q2=p["Q2"],
                            hold_orientation=p["hold_orientation"], l1=p["l1"], l2=p["l2"],
                            l3=p["l3"], locked=locked, limits=limits, delay=delay,
                            prediction=p["prediction"], solver=p["solver"],
                            formulation=p["formulation"], use_wrench=p["use_wrench"],
                            ismc=p["ismc"])
        imp = ImpedanceModel(M=Q, D=R, K=T, forcing=self._forcing(T, x_d, idx, ctx.wrench),
                             coordinate="task", idx=idx, P=P, x_d=x_d)
        return ctrl, imp


@keyword_config
class GravityCompensationConfig(ControllerConfig):
    """``tau = N_hat(q, qd)``: no parameters."""

    type: ClassVar[str] = "gravity_compensation"
    doc: ClassVar[str] = "tau = N_hat(q, qd): the arm floats where it is"

    def _build(self, p, model, ctx):
        return InverseDynamicsController.gravity_compensation(model, ctx.Ts), None


@keyword_config
class CartesianImpedanceConfig(ControllerConfig):
    """franka_ros's Cartesian impedance example controller, the baseline Franka users run
    (:class:`~opspace.control.cartesian_impedance.CartesianImpedance`)."""

    type: ClassVar[str] = "cartesian_impedance"
    doc: ClassVar[str] = ("Cartesian impedance of franka_ros's example controller: J^T (-K e "
                          "- D J qd) + null-space PD + C qd + g, D = 2 sqrt(K) (baseline)")

    x_d: Vector | None = param("vector", None, "target (task coordinates of robot.task) [m, "
                               "rad]; default: the initial pose", length=None, optional=True)
    K_trans: Vector = param("vector", 200.0, "translational stiffness per base axis x, y, z "
                            "[N/m]", check="positive", length=3)
    K_rot: Vector = param("vector", 10.0, "rotational stiffness per base axis [N m/rad]",
                          check="positive", length=3)
    nullspace_stiffness: float = param("float", 0.5, "null-space stiffness toward the start "
                                       "joint angles [N m/rad] (damping 2 sqrt of it; 0: "
                                       "off)", check="nonnegative")
    target_filter: float = param("float", 0.005, "the target's first-order filter per "
                                 "period, x_f += a (x_d - x_f) (0: off)",
                                 check="nonnegative", maximum=1.0)
    delta_tau_max: float | None = param("float", 1.0, "torque rate limit per period [N m] "
                                        "(0: off)", check="nonnegative", optional=True)
    coriolis: bool = param("bool", True, "add the model's Coriolis torque C qd")
    orientation_error: str = param("str", "quaternion", "quaternion: -R vec(q^-1 q_d) (the "
                                   "example's); axis_angle: angle * axis of q q_d^-1",
                                   choices=("quaternion", "axis_angle"))
    pinv_damping: float = param("float", 0.2, "damping of the pseudo-inverse of J^T in the "
                                "null-space projector (the example's; 0: Moore-Penrose)",
                                check="nonnegative", maximum=1e3)

    def _build(self, p, model, ctx):
        idx, x_d, _ = OpSpaceCommonParams._target(self, {**p, "locked_joints": []}, model,
                                                  ctx)
        limit = 1.0 / ctx.Ts
        for key in ("K_trans", "K_rot", "nullspace_stiffness"):  # poles of a unit mass
            fast = float(np.sqrt(np.max(p[key])))
            if fast > limit:
                raise ScenarioError(f"{ctx.path}.{key}", p[key],
                                    f"the unit-mass impedance's pole sqrt({key}) = "
                                    f"{fast:.3g} rad/s is above 1/Ts = {limit:g} rad/s, which "
                                    f"a controller at Ts cannot realise; lower {key} (or Ts)")
        ctrl = CartesianImpedance(model, ctx.Ts, idx, x_d, p["K_trans"], p["K_rot"],
                                  nullspace_stiffness=p["nullspace_stiffness"],
                                  target_filter=p["target_filter"],
                                  delta_tau_max=p["delta_tau_max"], coriolis=p["coriolis"],
                                  orientation_error=p["orientation_error"],
                                  pinv_damping=p["pinv_damping"])
        pos = idx < 3
        if not pos.any():
            return ctrl, None  # no translational coordinate: no ideal model to compare with
        K = ctrl.K[idx[pos]]
        imp = ImpedanceModel(M=np.ones(int(pos.sum())), D=ctrl.D[idx[pos]], K=K,
                             forcing=OpSpaceCommonParams._forcing(K, x_d[pos], idx[pos],
                                                                  ctx.wrench),
                             coordinate="task", idx=idx[pos], x_d=x_d[pos])
        return ctrl, imp


#: every configuration class by controller type
CONFIGS: dict[str, type[ControllerConfig]] = {
    c.type: c for c in (InverseDynamicsConfig, JointSMCConfig, JointSMC3Config,
                        OpSpaceSMPCConfig, OpSpaceSMPC3Config, GravityCompensationConfig,
                        CartesianImpedanceConfig)}


def config_from_section(section: dict, path: str = "controller",
                        n: int | None = None) -> ControllerConfig:
    """The configuration of a scenario's controller section (with its ``type``, default
    ``inverse_dynamics`` as in a scenario)."""
    data = dict(section or {})
    ctype = data.pop("type", "inverse_dynamics")
    if not isinstance(ctype, str) or ctype not in CONFIGS:
        raise ScenarioError(f"{path}.type", ctype, f"one of {', '.join(sorted(CONFIGS))}")
    return CONFIGS[ctype].from_section(data, path, n)
