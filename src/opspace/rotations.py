"""Euler angles (Z-Y-X, i.e. roll-pitch-yaw) and their kinematic maps.

Convention: ``R = Rz(yaw) Ry(pitch) Rx(roll)``, ``Theta = (roll, pitch, yaw)`` [rad].
The angular velocity in the frame the angles are measured in is ``omega = E(Theta) Theta'``.
The representation is singular at ``pitch = +-pi/2``; measure the angles relative to a
reference orientation (e.g. the initial one) to stay away from it.
"""

from __future__ import annotations

import numpy as np


def euler_zyx(R: np.ndarray) -> np.ndarray:
    """Angles (roll, pitch, yaw) [rad] of a rotation matrix R (3, 3)."""
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    roll = np.arctan2(R[2, 1], R[2, 2])
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def rot_zyx(theta: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of angles (roll, pitch, yaw) [rad]."""
    r, p, y = theta
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return Rz @ Ry @ Rx


def euler_rate_matrix(theta: np.ndarray) -> np.ndarray:
    """E(Theta) (3, 3) with ``omega = E Theta'`` (omega in the reference frame)."""
    _, p, y = theta
    cp, sp, cy, sy = np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, -sy, 0.0], [sy * cp, cy, 0.0], [-sp, 0.0, 1.0]])


def euler_rate_matrix_dot(theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
    """Time derivative of E(Theta) (3, 3) along Theta' [rad/s]."""
    _, p, y = theta
    _, pd, yd = theta_dot
    cp, sp, cy, sy = np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        [-sy * cp * yd - cy * sp * pd, -cy * yd, 0.0],
        [cy * cp * yd - sy * sp * pd, -sy * yd, 0.0],
        [-cp * pd, 0.0, 0.0],
    ])
