"""Euler angles (Z-Y-X, i.e. roll-pitch-yaw) and their kinematic maps.

Convention: ``R = Rz(yaw) Ry(pitch) Rx(roll)``, ``Theta = (roll, pitch, yaw)`` [rad].
The angular velocity in the frame the angles are measured in is ``omega = E(Theta) Theta'``.
The representation is singular at ``pitch = +-pi/2``; measure the angles relative to a
reference orientation (e.g. the initial one) to stay away from it.
Equations: docs/equations.md §2.2.
"""

from __future__ import annotations

from math import atan2, cos, hypot, sin

import numpy as np


def euler_zyx(R: np.ndarray) -> np.ndarray:
    """Angles (roll, pitch, yaw) [rad] of a rotation matrix R (3, 3)."""
    r = R.tolist()
    pitch = atan2(-r[2][0], hypot(r[0][0], r[1][0]))
    return np.array([atan2(r[2][1], r[2][2]), pitch, atan2(r[1][0], r[0][0])])


def rot_zyx(theta: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of angles (roll, pitch, yaw) [rad]."""
    r, p, y = (float(a) for a in theta)
    cr, sr, cp, sp, cy, sy = cos(r), sin(r), cos(p), sin(p), cos(y), sin(y)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return Rz @ Ry @ Rx


def euler_rate_matrix(theta: np.ndarray) -> np.ndarray:
    """E(Theta) (3, 3) with ``omega = E Theta'`` (omega in the reference frame)."""
    p, y = float(theta[1]), float(theta[2])
    cp, sp, cy, sy = cos(p), sin(p), cos(y), sin(y)
    return np.array([[cy * cp, -sy, 0.0], [sy * cp, cy, 0.0], [-sp, 0.0, 1.0]])


def euler_rate_matrix_inv(theta: np.ndarray) -> np.ndarray:
    """E(Theta)^-1 (3, 3) in closed form: ``Theta' = E^-1 omega``; singular at cos(pitch) = 0."""
    p, y = float(theta[1]), float(theta[2])
    cp, sp, cy, sy = cos(p), sin(p), cos(y), sin(y)
    return np.array([[cy / cp, sy / cp, 0.0], [-sy, cy, 0.0], [cy * sp / cp, sy * sp / cp, 1.0]])


def euler_rate_matrix_dot(theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
    """Time derivative of E(Theta) (3, 3) along Theta' [rad/s]."""
    p, y = float(theta[1]), float(theta[2])
    pd, yd = float(theta_dot[1]), float(theta_dot[2])
    cp, sp, cy, sy = cos(p), sin(p), cos(y), sin(y)
    return np.array([
        [-sy * cp * yd - cy * sp * pd, -cy * yd, 0.0],
        [cy * cp * yd - sy * sp * pd, -sy * yd, 0.0],
        [-cp * pd, 0.0, 0.0],
    ])
