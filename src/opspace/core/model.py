"""RobotModel: one arm and one end-effector frame on top of Pinocchio.

A RobotModel is a *description plus scratch buffers* (Pinocchio's Model/Data). The plant owns
one (the truth); each controller owns another (its belief, see :meth:`RobotModel.perturbed`).
Every model owns everything it holds: its constructor copies the Pinocchio model, the
friction parameters and ``R_ref`` it is given, so two models never share an array, a
Pinocchio model or a Pinocchio data object. The library never changes a model once built: a
variant is a new model (:meth:`RobotModel.replace`, :meth:`RobotModel.perturbed`,
:meth:`RobotModel.with_frozen_joints`).

Task coordinates: the end-effector position ``p`` [m] (world frame) and Z-Y-X Euler angles
``Theta`` [rad] of ``R_ref^T R`` (``R_ref`` the reference orientation, identity by default),
in the order ``x, y, z, roll, pitch, yaw``. A task selects some of them.

The kinematics and the dynamics are the compiled twin's (``opspace._native.Dynamics``,
src/native/dynamics.cpp: Pinocchio's C++ templates on a copy of this model rebuilt joint by
joint, with the Euler angles' maps and the belief's ``n_scale``); the tests compare it with
Pinocchio's Python algorithms on the same model (tests/kinematics_reference.py).
Equations: docs/equations.md §2.1, §2.2.
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from . import declared, native
from .errors import ModelError
from .friction import FrictionModel, FrictionParams

TASK_COORDINATES = ("x", "y", "z", "roll", "pitch", "yaw")


def task_indices(names) -> np.ndarray:
    """Indices into ``(x, y, z, roll, pitch, yaw)`` of the selected task coordinates."""
    names = list(names)
    bad = [c for c in names if c not in TASK_COORDINATES]
    if bad or not names or len(set(names)) != len(names):
        raise ModelError(f"task {names!r}: choose distinct names from {TASK_COORDINATES}")
    return np.array([TASK_COORDINATES.index(c) for c in names], dtype=int)


@dataclass
class Kinematics:
    """End-effector kinematics at one state (all in the world frame).

    p: position [m] (3,); R: rotation (3, 3); theta: Euler angles [rad] (3,);
    J: geometric Jacobian (6, n), rows (linear; angular); Jd_qd: ``Jd qd`` (6,) [m/s^2; rad/s^2];
    JA: Euler-angle analytical Jacobian (3, n); JdA_qd: ``Jd_A qd`` (3,) [rad/s^2];
    E: Euler-rate matrix (3, 3), ``omega_ref = E Theta'``.
    """

    p: np.ndarray
    R: np.ndarray
    theta: np.ndarray
    J: np.ndarray
    Jd_qd: np.ndarray
    JA: np.ndarray
    JdA_qd: np.ndarray
    E: np.ndarray

    def x(self, idx: np.ndarray) -> np.ndarray:
        """Selected task coordinates (m,)."""
        return np.concatenate([self.p, self.theta])[idx]

    def J_task(self, idx: np.ndarray) -> np.ndarray:
        """Jacobian of the selected task coordinates (m, n): position rows and J_A rows."""
        return np.vstack([self.J[:3], self.JA])[idx]

    def Jd_qd_task(self, idx: np.ndarray) -> np.ndarray:
        """``d/dt(J_task) qd`` (m,)."""
        return np.concatenate([self.Jd_qd[:3], self.JdA_qd])[idx]


@contextmanager
def _stderr_fd_captured(into: list[str]):
    """Redirect the process's file descriptor 2 (where C++ libraries write) to a temporary
    file for the block; append what was written to ``into``. Without a usable fd 2, a no-op."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):
        yield
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            into.append(tmp.read().decode(errors="replace"))


def _one_line(text: str, limit: int = 200) -> str:
    """C++ parser output as one short line: no "Error:" prefixes nor source locations."""
    lines = [ln.strip() for ln in text.splitlines()]
    lines = [re.sub(r"^(Error|Warning):\s*", "", ln) for ln in lines
             if ln and not ln.startswith("at line ")]
    out = " ".join(" ".join(lines).split())
    return out if len(out) <= limit else out[: limit - 3] + "..."


#: "not given" for :meth:`RobotModel.replace` (None is a value there)
_KEEP = object()


def _own_friction(fr: FrictionParams | None) -> FrictionParams | None:
    """``fr`` with a copy of each of its arrays (a FrictionParams is frozen, its arrays are
    not): a model never holds the arrays of another model or of the robot catalogue."""
    if fr is None:
        return None
    return replace(fr, **{f.name: np.array(getattr(fr, f.name), dtype=float)
                          for f in fields(fr) if isinstance(getattr(fr, f.name), np.ndarray)})


class RobotModel:
    """Kinematics and dynamics of a fixed-base arm with revolute/prismatic 1-DOF joints.

    Parameters
    ----------
    model : pinocchio.Model (copied; the instance owns its copy).
    ee_frame : name of the end-effector frame.
    friction : the friction this model believes in (None: frictionless; copied).
    n_scale : factor on ``N = C qd + g`` (the thesis's ``N_hat = rho N``).
    R_ref : reference orientation for the Euler angles (3, 3) (None: identity; copied).
    """

    #: declared (:mod:`opspace.core.declared`): the compiled controllers copy them
    n_scale, R_ref = declared.Structure(), declared.Structure()

    def __init__(self, model: pin.Model, ee_frame: str, friction: FrictionParams | None = None,
                 n_scale: float = 1.0, R_ref: np.ndarray | None = None, name: str = "robot"):
        self.model = pin.Model(model)  # C++ copy constructor: a deep copy
        self.data = self.model.createData()
        self.name = name
        self.frozen: dict[str, float] = {}  # see the annotation below the constructor
        if self.model.nq != self.model.nv:
            raise ModelError(f"robot {name!r}: nq = {self.model.nq} != nv = {self.model.nv}; "
                             "only 1-DOF joints are supported")
        if not native.supports(self.model):
            kinds = sorted({self.model.joints[i].shortname()
                            for i in range(1, self.model.njoints)} - set(native.JOINT_KINDS))
            raise ModelError(f"robot {name!r}: joints of type {', '.join(kinds)}; opspace "
                             f"takes {', '.join(native.JOINT_KINDS)}")
        if not self.model.existFrame(ee_frame):
            frames = [f.name for f in self.model.frames]
            raise ModelError(f"ee_frame {ee_frame!r} not in robot {name!r}; frames: {frames}")
        self.ee_frame = ee_frame
        self.frame_id = self.model.getFrameId(ee_frame)
        self.n = self.model.nv
        if friction is not None and friction.n != self.n:
            raise ModelError(f"friction has {friction.n} joints, robot {name!r} has {self.n}")
        self.friction_params = _own_friction(friction)
        self.friction = FrictionModel(self.friction_params) if friction is not None else None
        self.n_scale = float(n_scale)
        self.R_ref = np.eye(3) if R_ref is None else np.array(R_ref, dtype=float)  # a copy
        if self.R_ref.shape != (3, 3):
            raise ModelError(f"R_ref: expected a (3, 3) rotation, got shape {self.R_ref.shape}")
        self._zero = np.zeros(self.n)
        self._twin = None  # the compiled twin (opspace.core.native), built on first use
        #: the count of :meth:`model_changed` calls (what a copy of this model was made at)
        self.version = 0

    # -- construction -------------------------------------------------------------------
    #: joints locked by :meth:`with_frozen_joints`: name -> position [rad or m] (each model
    #: its own dict); a model built directly has none, :meth:`replace` and :meth:`perturbed`
    #: keep them (the belief describes the same reduced robot)
    frozen: dict[str, float]

    @classmethod
    def from_urdf(cls, path: str | Path, ee_frame: str, freeze=(), freeze_q=None,
                  **kw) -> RobotModel:
        """The robot of a URDF file; ``freeze``: names of joints to lock at ``freeze_q``
        (see :meth:`with_frozen_joints`; ``friction`` is then given for every joint of the
        file and kept for the free ones)."""
        path = Path(path)
        if not path.is_file():
            raise ModelError(f"urdf {str(path)!r}: no such file")
        noise: list[str] = []
        try:
            with _stderr_fd_captured(noise):  # urdfdom prints its errors from C++ to fd 2
                model = pin.buildModelFromUrdf(str(path))
        except Exception as exc:  # pinocchio raises plain RuntimeError/ValueError
            said = _one_line(noise[0] if noise else "")
            raise ModelError(f"urdf {str(path)!r}: cannot be parsed ({said or exc})") from None
        robot = cls(model, ee_frame, name=kw.pop("name", path.stem), **kw)
        return robot.with_frozen_joints(freeze, freeze_q) if len(freeze) else robot

    def with_frozen_joints(self, names, values=None) -> RobotModel:
        """A new model of this robot with the joints ``names`` locked at ``values``.

        Pinocchio's ``buildReducedModel`` merges each frozen joint's child bodies into its
        parent at the given position: the free joints keep their order, position, velocity
        and effort limits, and every frame (the end-effector frame among them). The friction
        model keeps the free joints' parameters; n_scale, R_ref and the name are kept.
        ``values`` default: 0 clipped to each joint's position limits (Pinocchio's neutral
        configuration of a 1-DOF joint is 0).
        """
        names = list(names)
        known = self.joint_names
        if not all(isinstance(j, str) for j in names):
            raise ModelError(f"freeze {names!r}: a list of joint names of robot "
                             f"{self.name!r}; known joints: {', '.join(known)}")
        bad = [j for j in names if j not in known]
        if bad:
            raise ModelError(f"freeze: unknown joint{'s' if len(bad) > 1 else ''} "
                             f"{', '.join(bad)} of robot {self.name!r}; known joints: "
                             f"{', '.join(known)}")
        twice = sorted({j for j in names if names.count(j) > 1})
        if twice:
            raise ModelError(f"freeze: {', '.join(twice)} given twice")
        if names and self.n - len(names) < 2:  # Pinocchio returns a 6 x 1 Jacobian as (6,)
            raise ModelError(f"freeze: must leave at least 2 of the {self.n} joints of robot "
                             f"{self.name!r} free; {len(names)} given")
        m = self.model
        iq = [m.joints[m.getJointId(j)].idx_q for j in names]
        lo, hi = self.q_min[iq], self.q_max[iq]
        vals = np.clip(0.0, lo, hi) if values is None \
            else np.atleast_1d(np.asarray(values, dtype=float))
        if vals.shape != (len(names),):
            raise ModelError(f"freeze_q: expected {len(names)} values, one per frozen joint "
                             f"({', '.join(names) or 'none'}), got {vals.size}")
        out = [i for i in range(len(names)) if not (np.isfinite(vals[i])
                                                    and lo[i] <= vals[i] <= hi[i])]
        if out:
            i = out[0]
            raise ModelError(f"freeze_q: {names[i]} = {vals[i]:g} is outside its limits "
                             f"[{lo[i]:g}, {hi[i]:g}]")
        q_ref = pin.neutral(m)
        q_ref[iq] = vals
        reduced = pin.buildReducedModel(m, [m.getJointId(j) for j in names], q_ref) \
            if names else m
        iv = [m.joints[m.getJointId(j)].idx_v for j in names]
        free = np.array([i for i in range(self.n) if i not in iv], dtype=int)
        fr = self.friction_params
        if fr is not None and names:
            fr = replace(fr, **{f: getattr(fr, f)[free] for f in
                                ("tc", "ts", "a", "kv", "eta", "q0", "qd_th")})
        robot = RobotModel(reduced, self.ee_frame, friction=fr, n_scale=self.n_scale,
                           R_ref=self.R_ref, name=self.name)
        robot.frozen = {**self.frozen, **dict(zip(names, vals.tolist(), strict=True))}
        return robot

    def replace(self, *, friction: FrictionParams | None | object = _KEEP,
                n_scale: float | object = _KEEP, R_ref: np.ndarray | None | object = _KEEP,
                name: str | object = _KEEP, armature: np.ndarray | object = _KEEP
                ) -> RobotModel:
        """A new model of this robot with the options given changed, like
        :func:`dataclasses.replace`: ``friction`` (None: frictionless), ``n_scale``,
        ``R_ref`` (None: identity), ``name``, ``armature`` (n,) [kg m^2 or kg]: the drives'
        reflected inertia added to each joint's diagonal of ``B`` (Pinocchio's
        ``Model.armature``). The Pinocchio model, the frozen joints and every option not
        given are this model's, copied; this model is not changed. A scenario builds its
        truth this way (``robot.replace(R_ref=..., friction=...)``)."""
        m = self.model
        if armature is not _KEEP:
            arm = np.array(armature, dtype=float)
            if arm.shape != (self.n,) or not np.all(np.isfinite(arm)) or np.any(arm < 0):
                raise ModelError(f"armature: expected {self.n} finite values >= 0 for robot "
                                 f"{self.name!r}, got {arm.tolist()}")
            m = pin.Model(m)
            m.armature = arm
        robot = RobotModel(
            m, self.ee_frame,
            friction=self.friction_params if friction is _KEEP else friction,
            n_scale=self.n_scale if n_scale is _KEEP else n_scale,
            R_ref=self.R_ref if R_ref is _KEEP else R_ref,
            name=self.name if name is _KEEP else name)
        robot.frozen = dict(self.frozen)
        return robot

    @property
    def armature(self) -> np.ndarray:
        """The drives' reflected inertia on each joint (n,) [kg m^2 or kg] (a copy)."""
        return np.array(self.model.armature, dtype=float)

    def perturbed(self, n_scale: float = 1.0, mass_scale: float = 1.0,
                  friction_scale: float | None = 1.0) -> RobotModel:
        """A separate model instance: the controller's belief about this robot.

        n_scale multiplies ``N = C qd + g``; mass_scale multiplies every link's mass and
        rotational inertia (so ``B`` and ``N``); friction_scale multiplies the friction
        levels (None: the belief has no friction model). Everything else (kinematics,
        limits, ``R_ref``, the end-effector frame, the frozen joints, the name) is this
        model's. The belief shares nothing with this model: its Pinocchio model is a deep
        copy, its data its own, its friction parameters and ``R_ref`` copies, so changing
        either model afterwards never changes the other.
        """
        m = pin.Model(self.model)
        for i in range(1, m.njoints):
            I = m.inertias[i]
            m.inertias[i] = pin.Inertia(I.mass * mass_scale, I.lever, I.inertia * mass_scale)
        fr = None
        if friction_scale is not None and self.friction_params is not None:
            fr = self.friction_params.scaled(friction_scale)
        robot = RobotModel(m, self.ee_frame, friction=fr, n_scale=self.n_scale * n_scale,
                           R_ref=self.R_ref, name=self.name)
        robot.frozen = dict(self.frozen)
        return robot

    # -- limits ---------------------------------------------------------------------------
    @property
    def q_min(self) -> np.ndarray:
        return np.array(self.model.lowerPositionLimit)

    @property
    def q_max(self) -> np.ndarray:
        return np.array(self.model.upperPositionLimit)

    @property
    def qd_max(self) -> np.ndarray:
        return np.array(self.model.velocityLimit)

    @property
    def effort_max(self) -> np.ndarray:
        return np.array(self.model.effortLimit)

    @property
    def joint_names(self) -> list[str]:
        return list(self.model.names)[1:]

    # -- kinematics -----------------------------------------------------------------------
    @property
    def twin(self):
        """The compiled twin with the end-effector frame (``_native.Dynamics``), built on
        first use from the Pinocchio model as it is then (see :meth:`model_changed`)."""
        twin = self._twin
        if twin is None:
            twin = native.dynamics(self.model)
            fr = self.model.frames[self.frame_id]
            twin.set_frame(int(fr.parentJoint), np.array(fr.placement.rotation),
                           np.array(fr.placement.translation))
            self._twin = twin
        return twin

    def model_changed(self) -> None:
        """Call after changing :attr:`model` (the Pinocchio model) in place: the compiled
        twin, a copy made on first use, is rebuilt from it on the next call (and every
        compiled kernel built on it: a declared change); likewise after changing the
        friction parameters' arrays in place (the friction kernel holds a copy)."""
        self._twin = None
        self.version += 1
        if self.friction is not None:
            self.friction.params_changed()
        declared.changed()

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_twin"] = None  # a compiled object does not pickle; rebuilt on first use
        return state

    def frame_pass(self, q: np.ndarray, qd: np.ndarray | None = None):
        """The library's pass at (q, qd): the end-effector's position [m] (3,), rotation
        (3, 3), Jacobian (6, n) and classical acceleration ``Jd qd`` (6,), both
        LOCAL_WORLD_ALIGNED [linear; angular]."""
        qd = self._zero if qd is None else qd
        p, R, J, Jd_qd = np.empty(3), np.empty((3, 3)), np.empty((6, self.n)), np.empty(6)
        self.twin.kinematics(q, qd, p, R, J, Jd_qd)
        return p, R, J, Jd_qd

    def _placement(self, q: np.ndarray):
        """The end-effector's position [m] (3,) and rotation (3, 3)."""
        p, R = np.empty(3), np.empty((3, 3))
        self.twin.placement(q, p, R)
        return p, R

    def kinematics(self, q: np.ndarray, qd: np.ndarray | None = None) -> Kinematics:
        """Everything about the end-effector at (q, qd) in one pass of the library, with the
        Euler angles' maps: ``E`` with ``omega = E theta'``, ``J_A = E^-1 R_ref^T J_omega``,
        ``Jd_A qd = E^-1 R_ref^T (Jd qd)_omega - E^-1 Ed theta'``."""
        qd = self._zero if qd is None else qd
        n = self.n
        p, R, theta, J, Jd_qd = (np.empty(3), np.empty((3, 3)), np.empty(3), np.empty((6, n)),
                                 np.empty(6))
        JA, JdA_qd, E = np.empty((3, n)), np.empty(3), np.empty((3, 3))
        self.twin.task_kinematics(q, qd, self.R_ref, p, R, theta, J, Jd_qd, JA, JdA_qd, E)
        return Kinematics(p=p, R=R, theta=theta, J=J, Jd_qd=Jd_qd, JA=JA, JdA_qd=JdA_qd, E=E)

    def pose(self, q: np.ndarray) -> np.ndarray:
        """End-effector ``(x, y, z, roll, pitch, yaw)`` [m, rad] (6,)."""
        x = np.empty(6)
        self.twin.pose(q, self.R_ref, x)
        return x

    def position(self, q: np.ndarray) -> np.ndarray:
        """End-effector position [m] (3,)."""
        return self._placement(q)[0]

    def inverse_kinematics(self, p_target: np.ndarray, q0: np.ndarray, tol: float = 1e-6,
                           iters: int = 200, restarts: int = 8,
                           damping: float = 1e-4) -> tuple[np.ndarray, float]:
        """Damped least-squares IK for the position, within joint limits.

        Starts from ``q0``, then from ``restarts`` seeded random configurations if needed;
        steps are limited to 0.2 rad. Returns (q, residual [m]) of the best attempt; the
        caller decides whether the residual is acceptable.
        """
        lo, hi = self.q_min, self.q_max
        rng = np.random.default_rng(0)
        seeds = [np.clip(np.asarray(q0, dtype=float), lo, hi)]
        seeds += [rng.uniform(np.maximum(lo, -2.5), np.minimum(hi, 2.5)) for _ in range(restarts)]
        best_q, best_r = seeds[0], np.inf
        for q in seeds:
            q = q.copy()
            for _ in range(iters):
                err = p_target - self.position(q)
                if np.linalg.norm(err) < tol:
                    break
                Jp = pin.computeFrameJacobian(self.model, self.data, q, self.frame_id,
                                              pin.LOCAL_WORLD_ALIGNED)[:3]
                dq = Jp.T @ np.linalg.solve(Jp @ Jp.T + damping * np.eye(3), err)
                step = np.abs(dq).max()
                if step > 0.2:
                    dq *= 0.2 / step
                q = np.clip(q + dq, lo, hi)
            r = float(np.linalg.norm(p_target - self.position(q)))
            if r < best_r:
                best_q, best_r = q, r
            if best_r < tol * 10:
                break
        return best_q, best_r

    # -- dynamics -------------------------------------------------------------------------
    @staticmethod
    def _floats(*arrays):
        return (np.asarray(a, dtype=float) for a in arrays)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia B(q) (n, n), symmetric [kg m^2]."""
        return self.twin.mass_matrix(np.asarray(q, dtype=float))

    def nonlinear_effects(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``N = C(q, qd) qd + g(q)`` times this model's n_scale [N m] (n,)."""
        return self.n_scale * self.twin.nonlinear_effects(*self._floats(q, qd))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``g(q)`` times this model's n_scale [N m] (n,)."""
        return self.n_scale * self.twin.gravity(np.asarray(q, dtype=float))

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """``B qdd + n_scale N`` [N m] (n,), without friction."""
        return self.twin.inverse_dynamics(*self._floats(q, qd, qdd), self.n_scale)

    def rnea_derivatives(self, q, qd, qdd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Partial derivatives of RNEA (n, n) each: d tau/d q, d tau/d qd, d tau/d qdd."""
        return self.twin.rnea_derivatives(*self._floats(q, qd, qdd))

    def friction_torque(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """This model's friction torque [N m] (n,); zeros if it has none."""
        return self._zero.copy() if self.friction is None else self.friction.torque(q, qd)

    def dynamics_rate(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """``d/dt [B(q) qdd + n_scale N(q, qd)]`` at constant ``qdd`` [N m/s] (n,).

        That is ``Bd qdd + n_scale Nd`` along the motion ``q' = qd``, ``qd' = qdd``, from
        Pinocchio's analytic RNEA derivatives (no finite differences)::

            d RNEA/dq (q, qd, qdd) qd + d RNEA/dqd (q, qd, qdd) qdd
              - (1 - n_scale) [d RNEA/dq (q, qd, 0) qd + d RNEA/dqd (q, qd, 0) qdd]

        the bracket being ``Nd`` (RNEA at ``qdd = 0`` is ``N``). The mass scale of a belief
        (:meth:`perturbed`) is in the Pinocchio model, so it is honoured too. Friction is
        not included (see :meth:`friction_rate`). q [rad or m], qd [/s], qdd [/s^2], (n,).
        """
        return self.twin.dynamics_rate(*self._floats(q, qd, qdd), self.n_scale)

    def friction_rate(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """``d/dt tau_f(q, qd) = eta qd + (d tau_f/d qd) qdd`` of this model's friction
        [N m/s] (n,); zeros if it has none. The friction model is piecewise smooth: at the
        edges of its linear band ``|qd| = qd_th`` this is the derivative of the side the
        state is on."""
        if self.friction is None:
            return self._zero.copy()
        return self.friction.rate(qd, qdd)

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """This model's acceleration ``B^-1 (tau - n_scale N)`` [rad/s^2 or m/s^2] (n,) under
        the joint torque ``tau`` [N m] (n,), without friction (subtract it from ``tau``
        first), the inverse of :meth:`inverse_dynamics`: ABA with ``(1 - n_scale) N`` added
        to the torque when ``n_scale != 1``."""
        return self.twin.forward_dynamics(*self._floats(q, qd, tau), self.n_scale)

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """``0.5 qd^T B qd`` [J]."""
        return float(pin.computeKineticEnergy(self.model, self.data, q, qd))
