"""Tasks (soft objectives with priorities) of the equivalent-control QP; constraints are in
:mod:`opspace.control.constraints`. See :mod:`opspace.control.tasks.base`.

:data:`TASKS`: the task types a scenario's ``controller.tasks`` may name (one entry per
type, see :mod:`opspace.control.tasks.registry`)."""

from .base import BoundConstraint, EqualityConstraint, StepState, Task
from .impedance import ImpedanceTask, ImpedanceTask3
from .joint_acceleration import JointAccelerationTask
from .joint_velocity import JointVelocityTask
from .posture import PostureTask
from .registry import TASKS, TaskType, build_tasks, task_type

__all__ = ["Task", "EqualityConstraint", "BoundConstraint", "StepState", "ImpedanceTask",
           "ImpedanceTask3", "JointVelocityTask", "JointAccelerationTask", "PostureTask",
           "TASKS", "TaskType",
           "build_tasks", "task_type"]
