"""Closed-form dynamics of the 2-DOF planar arm of the thesis (section 5.2.1).

The arm moves in a vertical plane under gravity. Two uniform rods of length ``a1``, ``a2``
and mass ``m1``, ``m2`` are joined by revolute joints; ``l1``, ``l2`` are the distances of the
centres of mass from the joint axes and ``I1``, ``I2`` the moments of inertia of the links
about their centres of mass, about the joint-axis direction.

Conventions (shared with ``planar2.urdf``, which is generated from :class:`Planar2Params` by
``tools/make_robot_urdfs.py``):

* ``q1`` is measured from the horizontal, ``q2`` relative to link 1; a positive rotation
  raises the arm (counter-clockwise seen in the plane with "up" pointing up).
* The plane of motion is the URDF world x-z plane: in-plane coordinate x -> world x
  (horizontal), in-plane y -> world z (up). The joint axes point along world -y.
  Gravity is Pinocchio's default, (0, 0, -g0) in world coordinates, i.e. along in-plane -y.

With these conventions Pinocchio's ``crba`` / ``nonLinearEffects`` /
``computeGeneralizedGravity`` reproduce the closed forms below (see ``tests/test_robots.py``).

Default parameters: a1 = a2 = 0.5 m, l1 = l2 = 0.25 m, m1 = m2 = 5 kg,
I1 = I2 = m a^2 / 12 = 0.1041667 kg m^2 (uniform slender rod), g0 = 9.81 m/s^2.
Equations: docs/equations.md §11.3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DEFAULT",
    "Planar2Params",
    "B",
    "C_christoffel",
    "C_thesis",
    "g",
    "forward_kinematics",
]


@dataclass(frozen=True)
class Planar2Params:
    """Parameters of the 2-DOF planar arm (SI units).

    Attributes
    ----------
    a1, a2 : float
        Link lengths [m] (joint axis to next joint axis / to the end effector).
    l1, l2 : float
        Distance from the joint axis to the link's centre of mass, along the link [m].
    m1, m2 : float
        Link masses [kg].
    I1, I2 : float
        Link moments of inertia about the centre of mass, about the joint-axis direction
        [kg m^2].
    g0 : float
        Gravitational acceleration magnitude [m/s^2].
    effort : float
        Joint torque limit written to the URDF [N m].
    velocity : float
        Joint velocity limit written to the URDF [rad/s].
    q_limit : float
        Symmetric joint position limit written to the URDF [rad].
    rod_radius : float
        Radius used only for the two (dynamically irrelevant) inertia components about the
        link's own axis and the in-plane normal in the URDF [m].
    """

    a1: float = 0.5
    a2: float = 0.5
    l1: float = 0.25
    l2: float = 0.25
    m1: float = 5.0
    m2: float = 5.0
    I1: float = 5.0 * 0.5**2 / 12.0
    I2: float = 5.0 * 0.5**2 / 12.0
    g0: float = 9.81
    effort: float = 100.0
    velocity: float = 5.0
    q_limit: float = float(np.pi)
    rod_radius: float = 0.02


DEFAULT = Planar2Params()


def B(q: ArrayLike, p: Planar2Params = DEFAULT) -> NDArray[np.float64]:
    """Joint-space inertia matrix.

    Parameters
    ----------
    q : array_like, shape (2,)
        Joint positions [rad].
    p : Planar2Params, optional
        Arm parameters.

    Returns
    -------
    ndarray, shape (2, 2)
        Symmetric positive-definite inertia matrix [kg m^2].
    """
    q = np.asarray(q, dtype=float)
    c2 = np.cos(q[1])
    b11 = p.m1 * p.l1**2 + p.I1 + p.m2 * (p.a1**2 + p.l2**2 + 2.0 * p.a1 * p.l2 * c2) + p.I2
    b12 = p.m2 * (p.l2**2 + p.a1 * p.l2 * c2) + p.I2
    b22 = p.m2 * p.l2**2 + p.I2
    return np.array([[b11, b12], [b12, b22]])


def C_thesis(q: ArrayLike, qd: ArrayLike, p: Planar2Params = DEFAULT) -> NDArray[np.float64]:
    """Coriolis/centrifugal matrix as written in the thesis (section 5.2.1).

    This factorisation is not the Christoffel one: ``Bdot - 2 C`` is not skew-symmetric in
    general. Its product with the velocity equals that of :func:`C_christoffel`, i.e.
    ``C_thesis(q, qd) @ qd == C_christoffel(q, qd) @ qd``.

    Parameters
    ----------
    q : array_like, shape (2,)
        Joint positions [rad].
    qd : array_like, shape (2,)
        Joint velocities [rad/s].
    p : Planar2Params, optional
        Arm parameters.

    Returns
    -------
    ndarray, shape (2, 2)
        Matrix such that ``C @ qd`` is the Coriolis/centrifugal torque [N m s/rad].
    """
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    h = p.m2 * p.a1 * p.l2 * np.sin(q[1])
    return np.array([[-2.0 * h * qd[1], -h * qd[1]], [h * qd[0], 0.0]])


def C_christoffel(q: ArrayLike, qd: ArrayLike, p: Planar2Params = DEFAULT) -> NDArray[np.float64]:
    """Coriolis/centrifugal matrix from the Christoffel symbols of :func:`B`.

    Satisfies the passivity property: ``Bdot - 2 C`` is skew-symmetric. ``C @ qd`` equals
    ``C_thesis(q, qd) @ qd``.

    Parameters
    ----------
    q : array_like, shape (2,)
        Joint positions [rad].
    qd : array_like, shape (2,)
        Joint velocities [rad/s].
    p : Planar2Params, optional
        Arm parameters.

    Returns
    -------
    ndarray, shape (2, 2)
        Christoffel Coriolis/centrifugal matrix [N m s/rad].
    """
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    h = -p.m2 * p.a1 * p.l2 * np.sin(q[1])
    return np.array([[h * qd[1], h * (qd[0] + qd[1])], [-h * qd[0], 0.0]])


def g(q: ArrayLike, p: Planar2Params = DEFAULT) -> NDArray[np.float64]:
    """Gravity torque vector.

    Parameters
    ----------
    q : array_like, shape (2,)
        Joint positions [rad].
    p : Planar2Params, optional
        Arm parameters.

    Returns
    -------
    ndarray, shape (2,)
        Torque needed to hold the arm static against gravity [N m].
    """
    q = np.asarray(q, dtype=float)
    c1 = np.cos(q[0])
    c12 = np.cos(q[0] + q[1])
    return np.array(
        [
            (p.m1 * p.l1 + p.m2 * p.a1) * p.g0 * c1 + p.m2 * p.g0 * p.l2 * c12,
            p.m2 * p.l2 * p.g0 * c12,
        ]
    )


def forward_kinematics(q: ArrayLike, p: Planar2Params = DEFAULT) -> NDArray[np.float64]:
    """End-effector (frame ``ee``, tip of link 2) position in the plane.

    Parameters
    ----------
    q : array_like, shape (2,)
        Joint positions [rad].
    p : Planar2Params, optional
        Arm parameters.

    Returns
    -------
    ndarray, shape (2,)
        In-plane position ``(x, y)`` [m], x horizontal and y up. In the URDF world frame the
        ``ee`` frame is at ``(x, 0, y)`` (world x, world z).
    """
    q = np.asarray(q, dtype=float)
    return np.array(
        [
            p.a1 * np.cos(q[0]) + p.a2 * np.cos(q[0] + q[1]),
            p.a1 * np.sin(q[0]) + p.a2 * np.sin(q[0] + q[1]),
        ]
    )
