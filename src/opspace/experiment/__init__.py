"""The experiment of thesis chapter 6 around any controller.

Online trajectory generation of the move to the start pose (:class:`JointTrajectory`,
Ruckig), the state machine of figure 6.3 (:class:`ExperimentStateMachine`), the fault
monitor (:class:`FaultMonitor`) and the program that runs them around a controller
(:class:`ExperimentController`). The same program runs in simulation and in the real-time
runtime (:mod:`opspace.runtime`). Equations: docs/equations.md §15.
"""

from .controller import ExperimentController
from .faults import FAULT_KINDS, Fault, FaultLimits, FaultMonitor
from .otg import JointTrajectory
from .state_machine import ExperimentStateMachine, Inputs, MachineConfig, State

__all__ = ["JointTrajectory", "ExperimentStateMachine", "MachineConfig", "Inputs", "State",
           "FaultMonitor", "FaultLimits", "Fault", "FAULT_KINDS", "ExperimentController"]
