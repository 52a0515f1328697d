"""The identified model file: a robot's inertial parameters, armature and friction as
``opspace identify-dynamics`` found them, in TOML, for a scenario's ``[model] file``.

Layout (every number in SI units)::

    format = "opspace-identified-model"
    robot = "yumi_left"            # the catalogue robot (or URDF stem) it was identified on
    joints = ["j1", ...]           # the model's joints, in order (the frozen ones removed)
    [bodies.j1]                    # the body each joint moves (merged with what is fixed
    mass = 2.1                     #   to it), about the joint frame's origin:
    mc = [0.0, 0.01, 0.2]          #   mass [kg], first moment m c [kg m]
    inertia = [Ixx, Ixy, Iyy, Ixz, Iyz, Izz]   # [kg m^2]
    [armature]
    values = [...]                 # per joint [kg m^2]
    [friction]                     # per joint: the plant's friction model (its eta = 0)
    tc = [...]; ts = [...]; kv = [...]; a = [...]; qd_th = [...]

The kinematics (and so the joint limits and frames) stay the robot's own: the file holds only
what identification estimates.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import tomli_w

from .errors import ScenarioError
from .friction import FrictionParams
from .model import RobotModel

FORMAT = "opspace-identified-model"


@dataclass(frozen=True)
class IdentifiedModel:
    """What a model file holds: per joint (model order) the body's 10 parameters
    ``(m, m c, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz)`` (n, 10), the armature (n,) and the
    friction."""

    robot: str
    joints: list[str]
    bodies: np.ndarray
    armature: np.ndarray
    friction: FrictionParams

    def write(self, path: str | Path, header: str = "") -> Path:
        path = Path(path)
        doc = {"format": FORMAT, "robot": self.robot, "joints": list(self.joints),
               "bodies": {j: {"mass": float(b[0]), "mc": [float(x) for x in b[1:4]],
                              "inertia": [float(x) for x in b[4:10]]}
                          for j, b in zip(self.joints, self.bodies, strict=True)},
               "armature": {"values": self.armature.tolist()},
               "friction": {k: getattr(self.friction, k).tolist()
                            for k in ("tc", "ts", "kv", "a", "qd_th")}}
        text = tomli_w.dumps(doc)
        lead = "".join(f"# {line}\n" for line in header.splitlines())
        path.write_text(lead + text)
        return path

    def apply(self, robot: RobotModel) -> RobotModel:
        """``robot`` (same joints) with these inertias, armature and friction."""
        if list(robot.joint_names) != list(self.joints):
            raise ValueError(f"the file's joints {self.joints} are not the robot's "
                             f"{robot.joint_names}")
        m = pin.Model(robot.model)
        for i, b in enumerate(self.bodies, start=1):
            m.inertias[i] = pin.Inertia.FromDynamicParameters(np.asarray(b, dtype=float))
        m.armature = np.asarray(self.armature, dtype=float)
        out = RobotModel(m, robot.ee_frame, friction=self.friction, n_scale=robot.n_scale,
                         R_ref=robot.R_ref, name=robot.name)
        out.frozen = dict(robot.frozen)
        return out


def read(path: str | Path, field: str = "model.file") -> IdentifiedModel:
    """The model file at ``path``; a :class:`~opspace.core.errors.ScenarioError` naming ``field``
    when it is missing, not TOML or not such a file."""
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(field, str(path), "an identified model file (opspace "
                            "identify-dynamics writes model.toml); no such file")
    try:
        doc = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(field, str(path), f"a TOML file ({exc})") from None
    if doc.get("format") != FORMAT:
        raise ScenarioError(field, str(path), f'a file with format = "{FORMAT}" (opspace '
                            "identify-dynamics' model.toml)")
    try:
        joints = [str(j) for j in doc["joints"]]
        n = len(joints)
        bodies = np.array([[doc["bodies"][j]["mass"], *doc["bodies"][j]["mc"],
                            *doc["bodies"][j]["inertia"]] for j in joints], dtype=float)
        arm = np.asarray(doc["armature"]["values"], dtype=float)
        f = doc["friction"]
        fr = FrictionParams(tc=f["tc"], ts=f["ts"], a=f["a"], kv=f["kv"], eta=np.zeros(n),
                            q0=np.zeros(n), qd_th=f["qd_th"], source=f"identified ({p.name})")
    except (KeyError, TypeError, ValueError) as exc:
        raise ScenarioError(field, str(path), f"a complete identified model ({exc!r} is "
                            "missing or malformed)") from None
    if bodies.shape != (n, 10) or arm.shape != (n,) or fr.n != n \
            or not np.all(np.isfinite(bodies)):
        raise ScenarioError(field, str(path), f"{n} joints with 10 inertial parameters, an "
                            "armature and friction each")
    return IdentifiedModel(robot=str(doc.get("robot", "")), joints=joints, bodies=bodies,
                           armature=arm, friction=fr)


def belief_from_file(robot: RobotModel, path: str | Path) -> RobotModel:
    """The robot of a scenario with the file's identified parameters (see :func:`read`)."""
    ident = read(path)
    try:
        return ident.apply(robot)
    except ValueError as exc:
        raise ScenarioError("model.file", str(path), f"a model of this robot ({exc})") from None
