"""Readable references of the model's compiled kinematics (opspace._native.Dynamics,
src/native/dynamics.cpp): Pinocchio's Python algorithms on the same model for the frame pass,
and the Z-Y-X Euler angles' maps written out in numpy (docs/equations.md §2.2)."""

from __future__ import annotations

from math import atan2, cos, hypot, sin

import numpy as np
import pinocchio as pin


def euler_zyx(R: np.ndarray) -> np.ndarray:
    """Angles (roll, pitch, yaw) [rad] of a rotation matrix R (3, 3)."""
    r = np.asarray(R, dtype=float).tolist()
    pitch = atan2(-r[2][0], hypot(r[0][0], r[1][0]))
    return np.array([atan2(r[2][1], r[2][2]), pitch, atan2(r[1][0], r[0][0])])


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


def frame_pass(robot, q, qd):
    """p (3,), R (3, 3), J (6, n), Jd qd (6,) of the end-effector, LOCAL_WORLD_ALIGNED, by
    Pinocchio's Python bindings."""
    m, d, f = robot.model, robot.model.createData(), robot.frame_id
    pin.forwardKinematics(m, d, q, qd, np.zeros(robot.n))
    pin.computeJointJacobians(m, d)
    pin.updateFramePlacement(m, d, f)
    J = pin.getFrameJacobian(m, d, f, pin.LOCAL_WORLD_ALIGNED)
    acc = pin.getFrameClassicalAcceleration(m, d, f, pin.LOCAL_WORLD_ALIGNED)
    M = d.oMf[f]
    return (M.translation.copy(), M.rotation.copy(), J,
            np.concatenate([acc.linear, acc.angular]))


def kinematics(robot, q, qd) -> dict:
    """RobotModel.kinematics' fields: the pass, then the Euler angles of R_ref^T R and
    their maps."""
    p, R, J, Jd_qd = frame_pass(robot, q, qd)
    Rref_T = robot.R_ref.T
    theta = euler_zyx(Rref_T @ R)
    E, Einv = euler_rate_matrix(theta), euler_rate_matrix_inv(theta)
    Einv_R = Einv @ Rref_T
    JA = Einv_R @ J[3:]
    theta_dot = JA @ qd
    JdA_qd = Einv_R @ Jd_qd[3:] - Einv @ (euler_rate_matrix_dot(theta, theta_dot) @ theta_dot)
    return {"p": p, "R": R, "theta": theta, "J": J, "Jd_qd": Jd_qd, "JA": JA,
            "JdA_qd": JdA_qd, "E": E}


def pose(robot, q) -> np.ndarray:
    """(x, y, z, roll, pitch, yaw) of the end-effector by Pinocchio's Python placement."""
    m, d = robot.model, robot.model.createData()
    pin.framesForwardKinematics(m, d, q)
    M = d.oMf[robot.frame_id]
    return np.concatenate([M.translation, euler_zyx(robot.R_ref.T @ M.rotation)])
