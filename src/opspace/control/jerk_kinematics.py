"""End-effector acceleration and jerk bias for the 3rd-order controllers (thesis
5.22, 5.34).

At controller order 3 the decision variable is the joint jerk ``v = qddd``. The task jerk is

    x''' = J v + (2 Jd qdd + Jdd qd)        (5.22d; the same with J_A for the Euler angles)

and the rows need its value at ``v = 0``, the *jerk bias* ``2 Jd qdd + Jdd qd``. It is the
time derivative at ``t = 0`` of ``x''(t) = J(q(t)) qdd + Jd(q(t), qd(t)) qd(t)`` along the
jerk-free trajectory ``q(t) = q + qd t + qdd t^2 / 2``, ``qd(t) = qd + qdd t``: with
``qddd = 0``, ``d/dt (J qdd + Jd qd) = Jd qdd + Jdd qd + Jd qdd``. :func:`task_jerk` takes
that derivative by a central difference of the library's exact ``x''`` (Pinocchio's
``J`` and classical ``Jd qd``; ``J_A``, ``Jd_A qd`` for the Euler angles,
:meth:`opspace.core.model.RobotModel.kinematics`) at ``t = +-h``: two extra kinematics passes.

Step ``h`` [s] (default :func:`default_step`): the central difference has truncation error
``h^2 / 6 |x^(5)|`` and rounding error ``~ eps |x''| / h``; with the trajectory's rate
``w = max(1 rad/s, ||qd||_inf, sqrt(||qdd||_inf))`` [1/s] each time derivative brings a
factor ``~ w``, so both balance at ``h ~ (3 eps)^(1/3) / w``, i.e. ``h = 1e-5 s / w``
(``(3 eps)^(1/3) = 8.7e-6``), and the relative error of the bias is ``~ eps^(2/3) ~ 1e-10``
of ``w^3`` times the kinematics' length scale. ``tests/test_jerk_kinematics.py`` checks it
against hand-derived closed forms (planar arm; measured ~2e-10, tested to 1e-8 relative)
and against finite differences of the pose alone (YuMi; tested to 1e-7 relative, the
reference's own accuracy).

An exact route would go through Pinocchio's ``computeForwardKinematicsDerivatives`` and
``getFrameAccelerationDerivatives`` (``d a / dq qd + d a / dv qdd`` of the spatial
acceleration, converted to the classical one, plus the Euler-rate terms differentiated by
hand); it is not built: the difference is accurate far beyond the controller's needs.
Equations: docs/equations.md §12.2.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..core.model import Kinematics, RobotModel

_ALL = np.arange(6)
#: ``h * w`` [-]: the step of the central difference times the trajectory's rate
STEP_SCALE = 1e-5


@dataclass
class TaskJerk:
    """End-effector acceleration and jerk bias, full 6-vectors in the task-coordinate order
    ``(x, y, z, roll, pitch, yaw)`` (position in the world frame [m/s^2, m/s^3], Euler
    angles of :meth:`opspace.core.model.RobotModel.pose` [rad/s^2, rad/s^3]).

    acc: ``x''`` = ``J qdd + Jd qd`` (position), ``J_A qdd + Jd_A qd`` (Euler angles);
    bias: the task jerk at ``qddd = 0``, ``2 Jd qdd + Jdd qd`` (position),
    ``2 Jd_A qdd + Jdd_A qd`` (Euler angles); h: the difference step used [s].
    """

    acc: np.ndarray
    bias: np.ndarray
    h: float = 0.0

    def acc_task(self, idx: np.ndarray) -> np.ndarray:
        """``x''`` of the selected task coordinates (m,)."""
        return self.acc[idx]

    def bias_task(self, idx: np.ndarray) -> np.ndarray:
        """The jerk bias of the selected task coordinates (m,)."""
        return self.bias[idx]


def default_step(qd: np.ndarray, qdd: np.ndarray) -> float:
    """The difference step [s] of :func:`task_jerk`: ``STEP_SCALE / w`` with the trajectory's
    rate ``w = max(1, ||qd||_inf, sqrt(||qdd||_inf))`` [1/s] (see the module docstring)."""
    w = max(1.0, float(np.max(np.abs(qd), initial=0.0)),
            float(np.sqrt(np.max(np.abs(qdd), initial=0.0))))
    return STEP_SCALE / w


def _acc(model: RobotModel, q, qd, qdd) -> np.ndarray:
    kin = model.kinematics(q, qd)
    return kin.J_task(_ALL) @ qdd + kin.Jd_qd_task(_ALL)


def task_jerk(model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
              h: float | None = None, kin: Kinematics | None = None) -> TaskJerk:
    """Acceleration ``x''`` and jerk bias ``2 Jd qdd + Jdd qd`` (each (6,)) of the
    end-effector pose at ``(q, qd, qdd)`` [rad, rad/s, rad/s^2] (n,).

    ``h`` [s]: the central-difference step (None: :func:`default_step`). ``kin``: the
    caller's ``model.kinematics(q, qd)`` if it has it (saves one pass). Three kinematics
    passes of ``model`` (two with ``kin``); its scratch data is overwritten, nothing else.
    """
    q, qd, qdd = (np.asarray(a, dtype=float) for a in (q, qd, qdd))
    h = default_step(qd, qdd) if h is None else float(h)
    if not h > 0.0:
        raise ValueError(f"task_jerk: step h = {h!r} s, expected > 0")
    if kin is None:
        acc = _acc(model, q, qd, qdd)
    else:
        acc = kin.J_task(_ALL) @ qdd + kin.Jd_qd_task(_ALL)
    dq = h * qd + 0.5 * h * h * qdd
    ap = _acc(model, q + dq, qd + h * qdd, qdd)
    dq = -h * qd + 0.5 * h * h * qdd
    am = _acc(model, q + dq, qd - h * qdd, qdd)
    return TaskJerk(acc=acc, bias=(ap - am) / (2.0 * h), h=h)
