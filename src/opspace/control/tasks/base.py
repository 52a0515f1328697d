"""What tasks and constraints are: objects that return their QP rows for the current state.

The equivalent control ``v`` (n,) is the solution of a QP; what ``v`` is depends on the
controller order (:attr:`StepState.order`): the joint accelerations ``qdd`` [rad/s^2] at
order 2, the joint jerks ``qddd`` [rad/s^3] at order 3 (the robot plus a first-order torque
filter, feedback-linearised, thesis chapter 5). Each object lists the orders it has rows for
in ``orders`` and refuses the others (``NotImplementedError``). The QP is composed from

- **tasks** (:class:`Task`): soft objectives ``||A v - b||^2``, each with a ``priority``
  (1 = highest; lower levels are optimised in the null space of higher ones, solved
  lexicographically or by the well-conditioned weighted form) and a ``weight`` within its
  level;
- **constraints** (:class:`EqualityConstraint`): hard rows ``A v = b``, each with a
  ``priority`` (0 = highest) that orders which one gives way first when they contradict
  each other (never silently: every relaxation is an event naming its rows);
- **bounds** (:class:`BoundConstraint`): ``lb <= v <= ub`` (joint limits), never relaxed.

:class:`opspace.control.stack.TaskStack` turns a list of them into QPs and solves them.
Adding a task is one new class with ``rows``.
Equations: docs/equations.md §8.1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...core.declared import Structure
from ...core.model import Kinematics
from ..jerk_kinematics import TaskJerk


@dataclass
class StepState:
    """The state tasks and constraints see at one control step (the predicted state when
    the controller predicts a delay).

    t [s]; q [rad], qd [rad/s] (n,); Ts [s]; order: controller order (2: ``v = qdd``,
    3: ``v = qddd``); kin: end-effector kinematics at (q, qd) or None; task-space quantities
    of the selected coordinates (m,) when the controller has a task: x, xd (``J qd``),
    J (m, n), Jd_qd, h (the known wrench's dual), dx = x - x_d (angles wrapped).

    Order 3 adds (None at order 2): qdd [rad/s^2] (n,) the joint acceleration; xdd (m,) the
    task acceleration ``J qdd + Jd qd`` of the selected coordinates; jerk_bias (m,) their
    jerk at ``v = 0``, ``2 Jd qdd + Jdd qd``; jerk: the full 6-vectors (x, y, z, roll,
    pitch, yaw) of both (:class:`opspace.control.jerk_kinematics.TaskJerk`, from
    :func:`~opspace.control.jerk_kinematics.task_jerk`), for the constraints on Euler
    angles. With ``idx`` the selected coordinates, ``xdd = jerk.acc[idx]`` and
    ``jerk_bias = jerk.bias[idx]``.
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    Ts: float
    order: int = 2
    kin: Kinematics | None = None
    x: np.ndarray | None = None
    xd: np.ndarray | None = None
    J: np.ndarray | None = None
    Jd_qd: np.ndarray | None = None
    h: np.ndarray | None = None
    dx: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
    qdd: np.ndarray | None = None
    xdd: np.ndarray | None = None
    jerk_bias: np.ndarray | None = None
    jerk: TaskJerk | None = None


def check_order(obj, s: StepState) -> None:
    """Refuse a state at a controller order ``obj`` (a task or constraint) has no rows at."""
    if s.order not in obj.orders:
        raise NotImplementedError(f"{type(obj).__name__} has no rows at controller order "
                                  f"{s.order} (has {obj.orders})")


def require_fields(s: StepState, obj, *names: str) -> None:
    """Refuse a state that lacks the fields ``names`` (the order-3 ones are optional)."""
    missing = [k for k in names if getattr(s, k) is None]
    if missing:
        raise ValueError(f"{type(obj).__name__} at controller order {s.order} needs "
                         f"StepState.{', StepState.'.join(missing)}")


class Task:
    """A soft objective ``||A v - b||^2`` (``weight`` scalar or per row) at ``priority``."""

    name = "task"
    orders: tuple[int, ...] = (2,)
    #: True when :meth:`rows` always returns ``A = I`` (n, n): alone in a stack with bounds
    #: only, the QP is then solved in closed form (:class:`~opspace.control.stack.TaskStack`)
    identity_rows = False
    #: declared (:mod:`opspace.core.declared`): a compiled stack copies them
    priority, weight = Structure(), Structure()

    def __init__(self, priority: int = 1, weight: float = 1.0, name: str | None = None):
        if int(priority) < 1:
            raise ValueError(f"{type(self).__name__}: priority = {priority!r}: tasks have "
                             "priority >= 1 (0 is for constraints)")
        self.priority, self.weight = int(priority), weight
        if name is not None:
            self.name = name

    def reset(self, q: np.ndarray, kin: Kinematics | None) -> None:
        """Capture what the task holds from the first measurement (default: nothing)."""

    def rows(self, s: StepState) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)``, shapes (r, n) and (r,)."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, priority={self.priority})"


class EqualityConstraint:
    """Hard rows ``A v = b``; ``priority`` 0 is the last to give way."""

    name = "constraint"
    orders: tuple[int, ...] = (2,)
    #: declared (:mod:`opspace.core.declared`): a compiled stack copies them
    priority, l1, l2, l3 = Structure(), Structure(), Structure(), Structure()

    def __init__(self, priority: int = 0, name: str | None = None):
        self.priority = int(priority)
        if name is not None:
            self.name = name

    def reset(self, q: np.ndarray, kin: Kinematics | None) -> None:
        """Capture what the constraint holds from the first measurement."""

    def rows(self, s: StepState) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def __len__(self) -> int:  # number of rows
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, priority={self.priority})"


class BoundConstraint:
    """Bounds ``lb <= v <= ub`` (n,), never relaxed."""

    name = "bounds"
    orders: tuple[int, ...] = (2,)

    def reset(self, q: np.ndarray, kin: Kinematics | None) -> None:
        """Nothing to capture by default."""

    def bounds(self, s: StepState) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError
