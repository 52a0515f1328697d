"""Robot models shipped with opspace, by name, and any URDF by path.

Shipped: ``yumi_left``, ``yumi_right`` (one 7-DOF ABB YuMi arm each, inertials estimated from
the mesh volumes, see the URDF header), ``yumi_left_placeholder`` (the same kinematics with
the public description's placeholder inertials) and ``planar2`` (the thesis's 2-DOF arm,
closed forms in :mod:`opspace.robots.planar2`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UnknownNameError
from ..model import RobotModel
from ..plant.friction import FrictionParams

HERE = Path(__file__).resolve().parent

# Friction of the YuMi joints. The thesis takes its parameters from an earlier
# identification it does not print, so these are plausible values, not identified ones:
# Coulomb levels of a few tenths of a N m, as reported for small harmonic-drive joints, and
# breakaway (static) friction ~1.4x Coulomb on joints 1-4; the wrist joints (5-7) get the
# larger low-speed friction the thesis describes ("the wrist joints have high friction at
# slow speeds"): breakaway 0.8-0.9 N m, above every other joint's, ~3x their Coulomb level.
# qd_th = 0.01 rad/s is the half-width of the linear band that keeps the model continuous
# through zero velocity.
YUMI_FRICTION = FrictionParams(
    tc=np.array([0.50, 0.50, 0.40, 0.40, 0.30, 0.30, 0.25]),
    ts=np.array([0.70, 0.70, 0.60, 0.60, 0.90, 0.90, 0.80]),
    a=np.full(7, 20.0),
    kv=np.array([0.30, 0.30, 0.20, 0.20, 0.10, 0.10, 0.08]),
    eta=np.zeros(7),
    q0=np.zeros(7),
    qd_th=np.full(7, 0.01),
    source="plausible values for small harmonic-drive joints (see opspace.robots)",
)

PLANAR2_FRICTION = FrictionParams(
    tc=np.array([1.0, 0.6]), ts=np.array([1.5, 0.9]), a=np.full(2, 20.0),
    kv=np.array([0.5, 0.3]), eta=np.zeros(2), q0=np.zeros(2), qd_th=np.full(2, 0.01),
    source="plausible values chosen for the 2-DOF example",
)


@dataclass(frozen=True)
class RobotSpec:
    """A shipped robot: its URDF, end-effector frame and (true) joint friction."""

    name: str
    urdf: Path
    ee_frame: str
    friction: FrictionParams | None
    description: str

    def load(self, with_friction: bool = True) -> RobotModel:
        return RobotModel.from_urdf(self.urdf, self.ee_frame, name=self.name,
                                    friction=self.friction if with_friction else None)


ROBOTS: dict[str, RobotSpec] = {
    "yumi_left": RobotSpec("yumi_left", HERE / "yumi_left.urdf", "yumi_tool0_l", YUMI_FRICTION,
                           "ABB YuMi left arm, 7 DOF, mesh-volume inertials, servo gripper"),
    "yumi_right": RobotSpec("yumi_right", HERE / "yumi_right.urdf", "yumi_tool0_r",
                            YUMI_FRICTION,
                            "ABB YuMi right arm, 7 DOF, mesh-volume inertials, servo gripper"),
    "yumi_left_placeholder": RobotSpec(
        "yumi_left_placeholder", HERE / "yumi_left_placeholder.urdf", "yumi_tool0_l",
        YUMI_FRICTION, "YuMi left arm with the public description's placeholder inertials"),
    "planar2": RobotSpec("planar2", HERE / "planar2.urdf", "ee", PLANAR2_FRICTION,
                         "thesis 2-DOF planar arm in a vertical plane (section 5.2.1)"),
}


def robot_names() -> list[str]:
    return sorted(ROBOTS)


def load_robot(name: str, urdf: str | None = None, ee_frame: str | None = None,
               with_friction: bool = True) -> RobotModel:
    """A robot by shipped name, or any URDF by path plus an end-effector frame name.

    A URDF loaded by path has no friction model unless the caller attaches one.
    """
    if urdf is not None:
        if ee_frame is None:
            raise UnknownNameError("ee_frame for urdf", str(urdf), ["<a frame of the URDF>"])
        return RobotModel.from_urdf(urdf, ee_frame, name=Path(urdf).stem)
    if name not in ROBOTS:
        raise UnknownNameError("robot", name, list(ROBOTS))
    spec = ROBOTS[name]
    if ee_frame is not None and ee_frame != spec.ee_frame:
        return RobotModel.from_urdf(spec.urdf, ee_frame, name=name,
                                    friction=spec.friction if with_friction else None)
    return spec.load(with_friction)
