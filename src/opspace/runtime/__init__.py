"""The experiment on the robot (thesis chapter 6): online trajectory generation of the move
to the start pose (:class:`JointTrajectory`, Ruckig), the state machine of figure 6.3
(:class:`ExperimentStateMachine`), the fault monitor (:class:`FaultMonitor`) and the
program that runs them around any controller (:class:`ExperimentController`)."""

from .experiment import ExperimentController
from .faults import FAULT_KINDS, Fault, FaultLimits, FaultMonitor
from .otg import JointTrajectory
from .state_machine import ExperimentStateMachine, Inputs, MachineConfig, State

__all__ = ["JointTrajectory", "ExperimentStateMachine", "MachineConfig", "Inputs", "State",
           "FaultMonitor", "FaultLimits", "Fault", "FAULT_KINDS", "ExperimentController"]
