"""Cartesian impedance, the law of franka_ros's ``cartesian_impedance_example_controller``
(franka_example_controllers): the controller Franka users run today, as a baseline.

Per control period, on the controller's own model (the end-effector frame's pose and its
6-D Jacobian ``J``, world-aligned: rows linear; angular)::

    e        = [p - p_f ; e_rot]                                      (base frame)
    tau_task = J^T (-K e - D J qd),           K = diag(K_trans, K_rot),  D = 2 sqrt(K)
    tau_null = (I - J^T pinv(J^T)) (k_ns (q_ns - q) - 2 sqrt(k_ns) qd),   q_ns = q(0)
    tau_d    = tau_task + tau_null + C(q, qd) qd                        (coriolis on)
    tau_d    = tau_d(k-1) + clip(tau_d - tau_d(k-1), -dtau_max, dtau_max)  (rate limit)
    tau      = tau_d + g(q)

The orientation error, from the quaternions ``q`` of the end-effector and ``q_f`` of the
(filtered) target, ``q`` sign-flipped onto ``q_f``'s hemisphere (the shortest rotation):

* ``"quaternion"`` (the default, franka_ros 0.7 on and its franka_ros2 port):
  ``q_err = q^-1 q_f``, ``e_rot = -R vec(q_err)``; for the target rotated from the
  end-effector by a small angle ``a`` about the base-frame axis ``u``,
  ``e_rot = -sin(a/2) u ~ -(a/2) u``: the stiffness is ``K_rot / 2`` per radian there.
* ``"axis_angle"`` (later versions of the example): ``e_rot = angle * axis`` of
  ``q q_f^-1``, i.e. ``log(R R_f^T)``, exactly ``-a u`` in the case above.

``D = 2 sqrt(K)`` is the example's critical damping **for a unit mass**: the law shapes no
inertia, so the arm's own task inertia ``(J B^-1 J^T)^-1`` stays in the closed loop. The
ideal impedance the tracking metrics compare with (:class:`CartesianImpedanceConfig`) is the
unit-mass one on the task's translational coordinates, ``x'' + D x' + K (x - x_f) = h``.

``pinv`` is the example's damped pseudo-inverse (``pseudoInverse``: singular values ``s`` ->
``s / (s^2 + lambda^2)``, ``lambda = 0.2``), so the projector is exact only for
``pinv_damping = 0`` (Moore-Penrose); with ``lambda > 0`` the null-space torque leaks into
the task by ``lambda^2 / (s^2 + lambda^2)`` along each singular direction of ``J^T``.

The target: the task coordinates ``robot.task`` get ``x_d`` (positions [m]; Euler angles
[rad] relative to the model's ``R_ref``, as the model's pose); every other coordinate is
held at the start pose (the example holds the start orientation). The example moves its
target by a first-order filter once per period, ``p_f <- a p_t + (1 - a) p_f`` (``a =
target_filter``, 0.005; the orientation by slerp), starting at the start pose; ``a = 0``
takes the target at once. The filtered target snaps onto the target once within 1e-12 of
it (so it settles exactly and the target history stays short). The rate limit acts on the
command without gravity (``tau_d``; the example's ``saturateTorqueRate`` against
``tau_J_d``, the robot's last desired torque; 0 at a reset, as a freshly started torque
controller's), and counts the periods it acted in (:attr:`rate_limited_steps`, per joint
:attr:`rate_limited_joints`, the signal ``rate_limited``). Gravity: the Franka's torque
interface adds it; in opspace's convention the command includes ``g(q)`` (the runtime
subtracts the model's gravity from it for a robot that adds gravity itself), so the
simulation on the own plant, which adds none, runs the same law.

The example's stiffness, damping and null-space stiffness are also filtered (from zero at
its start, toward the dynamic-reconfigure values); here they are constants. The measured
wrench is not used (the example has no force feedback); a wrench moves the arm through the
impedance.
Equations: docs/equations.md §14.
"""

from __future__ import annotations

from math import sqrt

import numpy as np

from ..core.measurement import Measurement
from ..core.model import RobotModel
from ..core.rotations import euler_zyx, rot_zyx
from .base import Controller

ORIENTATION_ERRORS = ("quaternion", "axis_angle")

#: relative distance below which the filtered target snaps onto the target
SNAP = 1e-12


# -- unit quaternions (x, y, z, w), as numpy arrays (copied and pickled with the controller)
def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """The unit quaternion ``(x, y, z, w)`` of a rotation matrix (Shepperd's method)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = np.asarray(R, dtype=float).tolist()
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * sqrt(tr + 1.0)
        q = ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * sqrt(1.0 + m00 - m11 - m22)
        q = (0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    elif m11 > m22:
        s = 2.0 * sqrt(1.0 + m11 - m00 - m22)
        q = ((m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s)
    else:
        s = 2.0 * sqrt(1.0 + m22 - m00 - m11)
        q = ((m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s)
    q = np.array(q)
    return q / sqrt(float(q @ q))


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The Hamilton product ``a b`` of quaternions ``(x, y, z, w)``."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + bw * ax + ay * bz - az * by,
                     aw * by + bw * ay + az * bx - ax * bz,
                     aw * bz + bw * az + ax * by - ay * bx,
                     aw * bw - ax * bx - ay * by - az * bz])


def quat_conj(a: np.ndarray) -> np.ndarray:
    """The inverse of a unit quaternion."""
    return np.array([-a[0], -a[1], -a[2], a[3]])


def quat_to_matrix(a: np.ndarray) -> np.ndarray:
    """The rotation matrix of a unit quaternion ``(x, y, z, w)``."""
    x, y, z, w = a
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def slerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """Spherical interpolation from ``a`` (s = 0) to ``b`` (s = 1), the shorter way."""
    d = float(a @ b)
    if d < 0.0:
        b, d = -b, -d
    if d > 1.0 - 1e-12:  # (nearly) the same rotation: the chord, normalised
        q = a + s * (b - a)
        return q / np.linalg.norm(q)
    th = np.arccos(min(d, 1.0))
    q = (np.sin((1.0 - s) * th) * a + np.sin(s * th) * b) / np.sin(th)
    return q / np.linalg.norm(q)


def orientation_error(R: np.ndarray, q: np.ndarray, q_d: np.ndarray,
                      kind: str = "quaternion") -> np.ndarray:
    """The example's orientation error (3,) in the base frame of the end-effector's rotation
    ``R`` (its quaternion ``q``) against the target's quaternion ``q_d`` (module
    docstring): ``-R vec(q^-1 q_d)`` ("quaternion") or ``angle * axis`` of ``q q_d^-1``
    ("axis_angle"), ``q`` flipped onto ``q_d``'s hemisphere first."""
    if float(q_d @ q) < 0.0:
        q = -q
    if kind == "quaternion":
        return -R @ quat_mul(quat_conj(q), q_d)[:3]
    err = quat_mul(q, quat_conj(q_d))  # w >= 0 after the flip: the angle is in [0, pi]
    v, w = err[:3], err[3]
    sv = float(np.linalg.norm(v))
    if sv < 1e-12:
        return 2.0 * v  # angle * axis to third order
    return (2.0 * np.arctan2(sv, w) / sv) * v



class CartesianImpedance(Controller):
    """Parameters
    ----------
    model : the controller's own belief model (its ``R_ref`` sets the Euler-angle reference
        of angle targets).
    task_idx : the task coordinates ``x_d`` is given on, indices into (x, y, z, roll,
        pitch, yaw); the others are held at the start pose.
    x_d : (m,) target [m, rad], or None: the start pose.
    K_trans : (3,) or scalar translational stiffness per base axis [N/m].
    K_rot : (3,) or scalar rotational stiffness per base axis [N m/rad].
    nullspace_stiffness : ``k_ns`` [N m/rad] toward the start joint angles (0: no
        null-space torque).
    target_filter : ``a`` of the per-period target filter, in [0, 1] (0: off).
    delta_tau_max : rate limit of ``tau_d`` per period [N m] (None or 0: off).
    coriolis : add the model's ``C(q, qd) qd``.
    orientation_error : one of :data:`ORIENTATION_ERRORS` (module docstring).
    pinv_damping : ``lambda`` of the damped pseudo-inverse of ``J^T`` (0: exact).

    The documented way to build one is
    :class:`opspace.control.config.CartesianImpedanceConfig` (validated keywords; it
    resolves the target and checks reachability); this constructor takes the built parts.
    The controller has no state integrated over time: the filter and the rate limit act
    once per period, as the example's.
    """

    name = "cartesian_impedance"

    def __init__(self, model: RobotModel, Ts: float, task_idx, x_d=None, K_trans=200.0,
                 K_rot=10.0, nullspace_stiffness: float = 0.5, target_filter: float = 0.005,
                 delta_tau_max: float | None = 1.0, coriolis: bool = True,
                 orientation_error: str = "quaternion", pinv_damping: float = 0.2):
        super().__init__(model, Ts)
        self.idx = np.asarray(task_idx, dtype=int)
        self.m = len(self.idx)
        #: the target on the task coordinates (m,); not given: each reset's start pose
        self.x_d = None if x_d is None else np.array(x_d, dtype=float)
        self._x_d_given = x_d is not None
        if self.x_d is not None and self.x_d.shape != (self.m,):
            raise ValueError(f"x_d: expected {self.m} values (one per task coordinate), got "
                             f"shape {self.x_d.shape}")
        self.K = np.concatenate([np.broadcast_to(np.asarray(K_trans, dtype=float), (3,)),
                                 np.broadcast_to(np.asarray(K_rot, dtype=float), (3,))])
        self.D = 2.0 * np.sqrt(self.K)
        self.k_ns = float(nullspace_stiffness)
        self.d_ns = 2.0 * np.sqrt(self.k_ns)
        if not 0.0 <= target_filter <= 1.0:
            raise ValueError(f"target_filter {target_filter!r}: in [0, 1]")
        self.a = float(target_filter)
        self.delta_tau_max = None if not delta_tau_max else float(delta_tau_max)
        self.coriolis = bool(coriolis)
        if orientation_error not in ORIENTATION_ERRORS:
            raise ValueError(f"orientation_error {orientation_error!r}: one of "
                             f"{ORIENTATION_ERRORS}")
        self.orientation_error = orientation_error
        self.pinv_damping = float(pinv_damping)
        self._pos = np.flatnonzero(self.idx < 3)  # entries of x_d that are positions
        self._ang = np.flatnonzero(self.idx >= 3)  # ... and Euler angles
        self._I = np.eye(self.n)
        self._reset_state()

    def signal_shapes(self):
        n = self.n
        return {"e": (6,), "tau_d": (n,), "tau_null": (n,), "rate_limited": (1,),
                "x_f": (self.m,)}

    # -- state ------------------------------------------------------------------------------
    def _reset_state(self) -> None:
        n = self.n
        #: periods (since the reset) in which the rate limit changed the command
        self.rate_limited_steps = 0
        #: ... per joint (n,)
        self.rate_limited_joints = np.zeros(n, dtype=int)
        self._tau_prev = np.zeros(n)  # the last tau_d sent (the example's tau_J_d)
        self._hist: list = []
        self.q_ns = np.zeros(n)
        self.p0 = np.zeros(3)
        self.R0 = np.eye(3)
        self.p_f = np.zeros(3)
        self.quat_f = np.array([0.0, 0.0, 0.0, 1.0])
        self._target_cache = None  # (x_d's bytes, p_t, quaternion) of the last target

    def _reset(self, meas: Measurement) -> None:
        self._reset_state()
        q = np.asarray(meas.q, dtype=float)
        self.q_ns = q.copy()
        self.p0, self.R0 = self.model.frame_pass(q)[:2]
        if not self._x_d_given:
            self.x_d = self._task_x(self.p0, self.R0)
        if self.a == 0.0:  # no filter: the target at once
            p_t, quat_t = self._target()
            self.p_f, self.quat_f = p_t.copy(), quat_t.copy()
        else:  # the example's: the filter starts at the start pose
            self.p_f, self.quat_f = self.p0.copy(), quat_from_matrix(self.R0)

    def _target(self) -> tuple[np.ndarray, np.ndarray]:
        """The 6-D target ``(p_t (3,), quaternion)`` of this period: ``x_d`` on the task
        coordinates, the start pose on the others (computed again only when ``x_d``, which
        the runtime may set every period, changed)."""
        x_d = np.array(self.x_d, dtype=float)
        key = x_d.tobytes()
        if self._target_cache is not None and self._target_cache[0] == key:
            return self._target_cache[1], self._target_cache[2]
        p_t = self.p0.copy()
        p_t[self.idx[self._pos]] = x_d[self._pos]
        if not len(self._ang):
            quat = quat_from_matrix(self.R0)
        else:
            theta = euler_zyx(self.model.R_ref.T @ self.R0)
            theta[self.idx[self._ang] - 3] = x_d[self._ang]
            quat = quat_from_matrix(self.model.R_ref @ rot_zyx(theta))
        self._target_cache = (key, p_t, quat)
        return p_t, quat

    def _task_x(self, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The task coordinates (m,) of the pose ``(p, R)``."""
        if not len(self._ang):
            return p[self.idx].copy()
        return np.concatenate([p, euler_zyx(self.model.R_ref.T @ R)])[self.idx]

    @property
    def x_f(self) -> np.ndarray:
        """The filtered target on the task coordinates (m,) the law acts about now."""
        if not len(self._ang):
            return self.p_f[self.idx].copy()
        return self._task_x(self.p_f, quat_to_matrix(self.quat_f))

    def impedance_history(self):
        """``(t (N,), D (N, m'), K (N, m'), x_d (N, m'))`` on the translational task
        coordinates: the filtered target in force from each step's stamp on (an entry only
        where it changed), gains constant; None if it never moved from ``x_d`` (no filter,
        a constant target)."""
        if not self._hist:
            return None
        t, x = zip(*self._hist, strict=True)
        axes = self.idx[self._pos]
        N = len(t)
        return (np.array(t), np.tile(self.D[axes], (N, 1)), np.tile(self.K[axes], (N, 1)),
                np.array(x))

    # -- the law ----------------------------------------------------------------------------
    def null_space_projector(self, J: np.ndarray) -> np.ndarray:
        """``I - J^T pinv(J^T)`` (n, n) with the damped pseudo-inverse of ``J^T`` (module
        docstring): ``I - U diag(s^2 / (s^2 + lambda^2)) U^T`` from the thin SVD
        ``J^T = U diag(s) V^T``; with ``lambda = 0``, the Moore-Penrose one (singular values
        below ``1e-12 max(s)`` dropped)."""
        U, s, _ = np.linalg.svd(J.T, full_matrices=False)
        lam2 = self.pinv_damping ** 2
        if lam2 > 0.0:
            w = s * s / (s * s + lam2)
        else:
            w = (s > 1e-12 * max(float(s[0]) if s.size else 0.0, 1e-300)).astype(float)
        return self._I - (U * w) @ U.T

    def _step(self, meas: Measurement, dt: float) -> np.ndarray:
        q, qd = meas.q, meas.qd
        model = self.model
        p, R, J, _ = model.frame_pass(q)
        e = np.empty(6)
        e[:3] = p - self.p_f
        e[3:] = orientation_error(R, quat_from_matrix(R), self.quat_f,
                                  self.orientation_error)
        tau_d = J.T @ (-self.K * e - self.D * (J @ qd))
        tau_null = np.zeros(self.n)
        if self.k_ns > 0.0:
            tau_null = self.null_space_projector(J) @ (self.k_ns * (self.q_ns - q)
                                                       - self.d_ns * qd)
            tau_d = tau_d + tau_null
        g = model.gravity(q)
        if self.coriolis:
            tau_d = tau_d + (model.nonlinear_effects(q, qd) - g)
        limited = False
        if self.delta_tau_max is not None:
            lim, prev = self.delta_tau_max, self._tau_prev
            diff = tau_d - prev
            hit = np.abs(diff) > lim  # (a joint within the limit keeps tau_d to the bit)
            if hit.any():
                limited = True
                self.rate_limited_steps += 1
                self.rate_limited_joints += hit
                tau_d = np.where(hit, prev + np.copysign(lim, diff), tau_d)
        self._tau_prev = tau_d.copy()
        s = self.signals
        s["e"], s["tau_d"], s["tau_null"] = e, tau_d, tau_null
        s["rate_limited"] = np.array([float(limited)])
        x_f = self.x_f
        s["x_f"] = x_f
        self._record(meas.t, x_f)
        self._advance_target()
        return tau_d + g

    def _record(self, t: float, x_f: np.ndarray) -> None:
        """Keep the target this step acted about on the translational task coordinates,
        where it differs from the last one kept (the first: from ``x_d``)."""
        if not len(self._pos):
            return
        x = x_f[self._pos]
        last = self._hist[-1][1] if self._hist else np.asarray(self.x_d)[self._pos]
        if not np.array_equal(x, last):
            self._hist.append((float(t), x.copy()))

    def _advance_target(self) -> None:
        """The example's filter, once per period after the command: the target moves by
        ``a`` of the way (0: it is the target at once); within ``SNAP`` it is the target."""
        p_t, quat_t = self._target()
        a = self.a
        if a == 0.0:
            self.p_f, self.quat_f = p_t.copy(), quat_t.copy()
            return
        p_f = a * p_t + (1.0 - a) * self.p_f
        if np.all(np.abs(p_f - p_t) <= SNAP * np.maximum(1.0, np.abs(p_t))):
            p_f = p_t.copy()
        self.p_f = p_f
        if float(quat_t @ self.quat_f) < 0.0:
            quat_t = -quat_t
        if np.all(np.abs(self.quat_f - quat_t) <= SNAP):
            self.quat_f = quat_t.copy()
        else:
            self.quat_f = slerp(self.quat_f, quat_t, a)
