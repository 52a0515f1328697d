"""Controllers by name: each has a parameter schema and a builder, both from its
configuration class (:mod:`opspace.control.config`, the one source of every parameter's name,
default, bounds and doc).

A builder gets the validated parameters, the controller's own (belief) model and the build
context, and returns ``(controller, impedance_model or None)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..core.errors import UnknownNameError
from ..core.impedance import ImpedanceModel
from ..core.model import RobotModel
from ..core.schema import Field
from .base import Controller
from .config import (
    CONFIGS,
    DEFAULT_SOLVER,
    BuildContext,
    ControllerConfig,
    check_impedance,
    joint_target,
)

__all__ = ["CONTROLLERS", "DEFAULT_SOLVER", "BuildContext", "ControllerType",
           "check_impedance", "controller_type", "joint_target"]


@dataclass(frozen=True)
class ControllerType:
    name: str
    fields: tuple[Field, ...]
    build: Callable[[dict, RobotModel, BuildContext], tuple[Controller, ImpedanceModel | None]]
    doc: str
    config: type[ControllerConfig] | None = None


def _builder(cls: type[ControllerConfig]):
    def build(p: dict, model: RobotModel, ctx: BuildContext):
        return cls.from_section(p, ctx.path, model.n).build_in(model, ctx)

    build.__doc__ = f"Build a {cls.type} controller from its validated scenario section."
    return build


CONTROLLERS: dict[str, ControllerType] = {
    name: ControllerType(name, cls.schema(), _builder(cls), cls.doc, cls)
    for name, cls in CONFIGS.items()
}


def controller_type(name: str) -> ControllerType:
    if name not in CONTROLLERS:
        raise UnknownNameError("controller", name, list(CONTROLLERS))
    return CONTROLLERS[name]
