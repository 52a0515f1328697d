"""Euler angles (Z-Y-X, i.e. roll-pitch-yaw).

Convention: ``R = Rz(yaw) Ry(pitch) Rx(roll)``, ``Theta = (roll, pitch, yaw)`` [rad].
The angular velocity in the frame the angles are measured in is ``omega = E(Theta) Theta'``.
The representation is singular at ``pitch = +-pi/2``; measure the angles relative to a
reference orientation (e.g. the initial one) to stay away from it. The angles of a rotation
and their kinematic maps (``E``, ``J_A``, ``Jd_A qd``, in :meth:`RobotModel.kinematics`) are
the compiled twin's (src/native/dynamics.cpp); tests/kinematics_reference.py writes them out
in numpy for the tests.
Equations: docs/equations.md §2.2.
"""

from __future__ import annotations

from math import cos, sin

import numpy as np

from . import native


def euler_zyx(R: np.ndarray) -> np.ndarray:
    """Angles (roll, pitch, yaw) [rad] (3,) of a rotation matrix R (3, 3)."""
    return native._native.euler_zyx(np.asarray(R, dtype=float))


def rot_zyx(theta: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of angles (roll, pitch, yaw) [rad]."""
    r, p, y = (float(a) for a in theta)
    cr, sr, cp, sp, cy, sy = cos(r), sin(r), cos(p), sin(p), cos(y), sin(y)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return Rz @ Ry @ Rx
