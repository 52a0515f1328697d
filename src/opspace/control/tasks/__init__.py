"""Tasks (soft objectives with priorities) of the equivalent-control QP; constraints are in
:mod:`opspace.control.constraints`. See :mod:`opspace.control.tasks.base`."""

from .base import BoundConstraint, EqualityConstraint, StepState, Task
from .impedance import ImpedanceTask
from .joint_acceleration import JointAccelerationTask
from .joint_velocity import JointVelocityTask
from .posture import PostureTask

__all__ = ["Task", "EqualityConstraint", "BoundConstraint", "StepState", "ImpedanceTask",
           "JointVelocityTask", "JointAccelerationTask", "PostureTask"]
