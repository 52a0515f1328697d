"""The keyword-field framework of the controller configurations: a field declared by its
schema (:func:`param`), the frozen keyword-only dataclass that refuses what it does not know
(:func:`keyword_config`), the base :class:`ControllerConfig` (validation, the scenario section
both ways, building) and what a builder may know besides its model (:class:`BuildContext`).

Every keyword is checked when the object is made: an unknown (misspelt) keyword, a value of
the wrong type or out of its bounds is a one-line :class:`~opspace.core.errors.ConfigError`
naming it. What depends on the robot is checked by :meth:`ControllerConfig.build`, with the
scenario's messages.

Values are held canonically, so equal settings compare equal: a number field is a float (an
int for integer fields), a vector field one float (the same value for every joint or task
coordinate) or a tuple of floats (one per element); a one-element list is its one float. A
scenario's section, whose scalars the schema broadcasts to every joint, gives the one float
back for a per-joint vector whose values are all equal, so the configuration of a scenario
equals the one written in Python with the file's values (``smc_K = 20.0`` in the file,
``smc_K=20.0`` in Python).
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ...core.errors import ConfigError, ScenarioError
from ...core.impedance import ImpedanceModel
from ...core.model import RobotModel, task_indices
from ...core.schema import MAX_DELAY_STEPS, Field, N, check_value, validate_section
from ..base import Controller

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
    """Base of the controller configurations (see :mod:`opspace.control.config`)."""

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
