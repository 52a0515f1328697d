"""Constraints of the equivalent-control QP: hard equality rows with priorities, and bounds.
See :mod:`opspace.control.tasks.base`."""

from .joint_limits import JointLimitBounds
from .locked_joints import LockedJoints
from .orientation_hold import OrientationHold, wrap

__all__ = ["OrientationHold", "LockedJoints", "JointLimitBounds", "wrap"]
