"""opspace: robust operational-space impedance control of robot manipulators, in simulation.

The public API is the names in ``__all__``, all available as ``opspace.NAME``:

* robot models: :func:`load_robot`, :class:`RobotModel`, :data:`ROBOTS`;
* the plant (the simulated robot): :class:`Plant`, :class:`Wrench`, :class:`TorqueFilter`,
  :class:`MeasurementOptions`; what a controller sees: :class:`Measurement`;
* controllers: :class:`InverseDynamicsController`, :class:`JointSMC`,
  :class:`OpSpaceSMPC`, the 3rd-order (filter-aware, chapter 5) :class:`JointSMC3` and
  :class:`OpSpaceSMPC3`, :data:`CONTROLLERS` (by scenario name), :class:`JointReference`
  (the joint-space controllers' reference), :func:`make_switching` (switching functions);
  their typed configurations (:class:`ControllerConfig` and one class per controller type:
  :class:`InverseDynamicsConfig`, :class:`JointSMCConfig`, :class:`OpSpaceSMPCConfig`,
  :class:`JointSMC3Config`, :class:`OpSpaceSMPC3Config`,
  :class:`GravityCompensationConfig`, :class:`CartesianImpedanceConfig` (franka_ros's
  Cartesian impedance example controller, the baseline), from
  :mod:`opspace.control.config`);
* the filtered torque channel (chapter 5): :class:`FeedbackLinearization` (robot + filter
  to a triple integrator), :class:`LinearOuterLoop` (its CARE or pole-placement gains),
  :class:`FilteredTorqueChannel` (both, on the controller's own filter model);
* tasks and constraints of the equivalent-control QP: :class:`ImpedanceTask`,
  :class:`ImpedanceTask3`,
  :class:`JointVelocityTask`, :class:`PostureTask`, :class:`JointAccelerationTask`,
  :class:`OrientationHold`, :class:`LockedJoints`, :class:`JointLimitBounds`,
  :class:`TaskStack`, :class:`JointLimits`;
* running and judging: :func:`simulate`, :class:`ImpedanceModel` (the ideal response a run
  is compared with), :func:`run_scenario`, :class:`Result`, :func:`load_scenario`,
  :class:`Scenario`, :func:`compute_metrics`, :func:`assess` and :data:`EXIT_CODES` (the
  verdict).

Each name is imported from its module on first use, so ``import opspace`` (which the
command line does) loads none of NumPy, SciPy or Pinocchio.

The package is layered, each layer importing only from those below it (tests/test_layers.py):
:mod:`opspace.core` (the robot model, rotations, the friction law, errors, the compiled
extension's bridge) -> :mod:`opspace.control` and :mod:`opspace.plant` (the controllers; the
simulated robot) -> :mod:`opspace.experiment` (the chapter-6 experiment around a controller)
-> :mod:`opspace.sim` (scenarios, the simulation loop, metrics, verdict, plots) ->
:mod:`opspace.runtime` (the real-time runtime, drivers, the robot server) ->
:mod:`opspace.studies` (claims, sweeps, tuning, identification and the other studies) ->
:mod:`opspace.cli` (the command line).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

#: public name -> the module it is imported from (relative to this package)
_EXPORTS: dict[str, str] = {
    "load_robot": ".robots", "ROBOTS": ".robots",
    "RobotModel": ".core.model",
    "Plant": ".plant", "Wrench": ".plant", "TorqueFilter": ".plant",
    "MeasurementOptions": ".plant", "Measurement": ".plant",
    "InverseDynamicsController": ".control.inverse_dynamics",
    "JointSMC": ".control.joint_smc",
    "OpSpaceSMPC": ".control.opspace_smpc",
    "JointSMC3": ".control.joint_smc3", "OpSpaceSMPC3": ".control.opspace_smpc3",
    "FeedbackLinearization": ".control.feedback_linearization",
    "LinearOuterLoop": ".control.outer_loop",
    "FilteredTorqueChannel": ".control.filtered_channel",
    "CONTROLLERS": ".control.registry",
    "JointReference": ".control.reference",
    "make_switching": ".control.switching",
    "ControllerConfig": ".control.config", "InverseDynamicsConfig": ".control.config",
    "JointSMCConfig": ".control.config", "OpSpaceSMPCConfig": ".control.config",
    "GravityCompensationConfig": ".control.config",
    "JointSMC3Config": ".control.config", "OpSpaceSMPC3Config": ".control.config",
    "CartesianImpedanceConfig": ".control.config",
    "ImpedanceTask": ".control.tasks", "ImpedanceTask3": ".control.tasks",
    "JointVelocityTask": ".control.tasks",
    "PostureTask": ".control.tasks", "JointAccelerationTask": ".control.tasks",
    "OrientationHold": ".control.constraints", "LockedJoints": ".control.constraints",
    "JointLimitBounds": ".control.constraints",
    "TaskStack": ".control.stack",
    "JointLimits": ".control.joint_limits",
    "ImpedanceModel": ".core.impedance",
    "simulate": ".sim.simulate", "run_scenario": ".sim.simulate",
    "Result": ".sim.result",
    "load_scenario": ".sim.scenario", "Scenario": ".sim.scenario",
    "compute_metrics": ".sim.metrics",
    "assess": ".sim.verdict", "EXIT_CODES": ".sim.verdict",
}

__all__ = [
    "__version__",
    "load_robot", "ROBOTS", "RobotModel",
    "Plant", "Wrench", "TorqueFilter", "MeasurementOptions", "Measurement",
    "InverseDynamicsController", "JointSMC", "OpSpaceSMPC", "CONTROLLERS", "JointReference",
    "make_switching", "JointSMC3", "OpSpaceSMPC3",
    "FeedbackLinearization", "LinearOuterLoop", "FilteredTorqueChannel",
    "ControllerConfig", "InverseDynamicsConfig", "JointSMCConfig", "OpSpaceSMPCConfig",
    "GravityCompensationConfig", "JointSMC3Config", "OpSpaceSMPC3Config",
    "CartesianImpedanceConfig",
    "ImpedanceTask", "ImpedanceTask3", "JointVelocityTask", "PostureTask", "JointAccelerationTask",
    "OrientationHold", "LockedJoints", "JointLimitBounds", "TaskStack", "JointLimits",
    "ImpedanceModel", "simulate", "run_scenario", "Result", "load_scenario", "Scenario",
    "compute_metrics", "assess", "EXIT_CODES",
]


def __getattr__(name: str):
    """Import a public name on first use (PEP 562) and keep it in the package."""
    where = _EXPORTS.get(name)
    if where is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(where, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # for type checkers and editors; at run time the names load lazily
    from .control.config import (
        CartesianImpedanceConfig,
        ControllerConfig,
        GravityCompensationConfig,
        InverseDynamicsConfig,
        JointSMC3Config,
        JointSMCConfig,
        OpSpaceSMPC3Config,
        OpSpaceSMPCConfig,
    )
    from .control.constraints import JointLimitBounds, LockedJoints, OrientationHold
    from .control.feedback_linearization import FeedbackLinearization
    from .control.filtered_channel import FilteredTorqueChannel
    from .control.inverse_dynamics import InverseDynamicsController
    from .control.joint_limits import JointLimits
    from .control.joint_smc import JointSMC
    from .control.joint_smc3 import JointSMC3
    from .control.opspace_smpc import OpSpaceSMPC
    from .control.opspace_smpc3 import OpSpaceSMPC3
    from .control.outer_loop import LinearOuterLoop
    from .control.reference import JointReference
    from .control.registry import CONTROLLERS
    from .control.stack import TaskStack
    from .control.switching import make_switching
    from .control.tasks import (
        ImpedanceTask,
        ImpedanceTask3,
        JointAccelerationTask,
        JointVelocityTask,
        PostureTask,
    )
    from .core.impedance import ImpedanceModel
    from .core.model import RobotModel
    from .plant import Measurement, MeasurementOptions, Plant, TorqueFilter, Wrench
    from .robots import ROBOTS, load_robot
    from .sim.metrics import compute_metrics
    from .sim.result import Result
    from .sim.scenario import Scenario, load_scenario
    from .sim.simulate import run_scenario, simulate
    from .sim.verdict import EXIT_CODES, assess
