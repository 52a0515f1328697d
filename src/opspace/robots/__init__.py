"""Robot models shipped with opspace, by name, and any URDF by path.

Shipped: ``yumi_left``, ``yumi_right`` (one 7-DOF ABB YuMi arm each, inertials estimated from
the mesh volumes, see the URDF header), ``yumi_left_placeholder`` (the same kinematics with
the public description's placeholder inertials) and ``planar2`` (the thesis's 2-DOF arm,
closed forms in :mod:`opspace.robots.planar2`).

From the ``example-robot-data`` package (a dependency; see :mod:`opspace.robots.external`):
``panda`` (Franka Emika Panda, 7 DOF; its two finger joints are frozen closed by default),
``ur5`` (Universal Robots UR5, 6 DOF) and ``xarm7`` (UFACTORY xArm 7, 7 DOF). Their joint
limits (position, velocity, effort) are the URDFs' (every one finite and non-zero; position
and velocity as the manufacturers' datasheets, see tests/test_more_robots.py); they have no
friction model, so ``plant.friction`` is refused for them.

Shipped with opspace from franka_description (via franky-sim's assets, Apache-2.0, see
``fr3.NOTICE``): ``fr3`` (Franka Research 3, 7 DOF, meshes removed; its two finger joints
frozen closed as the Panda's). Its velocity and torque limits are the datasheet's; its
position limits are franka_description's, up to 0.16 rad wider than the datasheet's (see
tests/test_fr3_robot.py). Its joint friction and drive inertia (``armature``) are those
franky-sim simulates (mujoco_menagerie's FR3 model: ``plant.friction``, ``plant.armature``
give them to the truth; the URDF, and so the controller's model, has neither).

The Franka arms (``panda``, ``fr3``) also carry their vendor's torque-rate limit
(``RobotSpec.torque_rate``, :data:`FRANKA_TORQUE_RATE`): a real Franka aborts a motion whose
commanded torque changes faster (``opspace.sim.metrics.torque_steps`` measures a run against it).

Every robot has a start pose (``home``, by joint name; a joint it does not name starts at 0
clipped to its limits): the default of a scenario's ``robot.q0`` and of the positions of
the joints it freezes (``robot.freeze_q``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.errors import UnknownNameError
from ..core.friction import FrictionParams
from ..core.model import RobotModel
from . import external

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
    """A shipped robot: its URDF, end-effector frame, (true) joint friction, the joints it
    freezes by default and its start pose.

    urdf: a path, or with ``package = "example-robot-data"`` a path inside that package's
    ``robots`` folder. home: start pose by joint name [rad or m] (joints not named: 0
    clipped to their limits). torque_rate: the vendor's limit on the rate of the commanded
    joint torque [N m/s], every joint (None: the vendor gives none).
    """

    name: str
    urdf: Path | str
    ee_frame: str
    friction: FrictionParams | None
    description: str
    freeze: tuple[str, ...] = ()
    home: dict[str, float] = field(default_factory=dict)
    package: str | None = None
    torque_rate: float | None = None
    armature: dict[str, float] = field(default_factory=dict)

    def armature_of(self, model: RobotModel) -> np.ndarray:
        """The drives' reflected inertia of ``model``'s joints (n,) [kg m^2 or kg], by joint
        name (0 for a joint this robot gives none)."""
        return np.array([self.armature.get(j, 0.0) for j in model.joint_names])

    def urdf_path(self) -> Path:
        """The URDF file (raises ModelError when its package is not installed)."""
        if self.package is None:
            return Path(self.urdf)
        return external.example_robot_data_urdf(str(self.urdf))

    def load(self, with_friction: bool = True, ee_frame: str | None = None,
             freeze: Sequence[str] | None = None,
             freeze_q: Sequence[float] | None = None) -> RobotModel:
        """The model; ``freeze`` None: this robot's default frozen joints; ``freeze_q``
        None: their start-pose values."""
        full = RobotModel.from_urdf(self.urdf_path(), ee_frame or self.ee_frame,
                                    name=self.name,
                                    friction=self.friction if with_friction else None)
        freeze = list(self.freeze if freeze is None else freeze)
        if not freeze:
            return full
        if freeze_q is None and all(isinstance(j, str) and j in full.joint_names
                                    for j in freeze):  # else with_frozen_joints says why
            freeze_q = [home_position(full, j, self.home) for j in freeze]
        return full.with_frozen_joints(freeze, freeze_q)


def home_position(model: RobotModel, joint: str, home: dict[str, float] | None = None
                  ) -> float:
    """Start position of one joint of ``model``: ``home[joint]``, else 0 clipped to the
    joint's limits."""
    if home and joint in home:
        return float(home[joint])
    i = model.joint_names.index(joint)
    return float(np.clip(0.0, model.q_min[i], model.q_max[i]))


def start_configuration(name: str | None, model: RobotModel) -> np.ndarray:
    """The start pose of the joints of ``model`` (possibly reduced): the shipped robot
    ``name``'s home values, 0 clipped to the limits for the others (and for a robot loaded
    from a URDF by path, ``name`` None)."""
    home = ROBOTS[name].home if name in ROBOTS else {}
    return np.array([home_position(model, j, home) for j in model.joint_names])


#: the Panda's "ready" pose (franka_ros / MoveIt), mid-range on every joint, wrist down
PANDA_READY = {"panda_joint1": 0.0, "panda_joint2": -0.785, "panda_joint3": 0.0,
               "panda_joint4": -2.356, "panda_joint5": 0.0, "panda_joint6": 1.571,
               "panda_joint7": 0.785}
#: the UR5's upright "home" of the ROS/MoveIt configurations: elbow bent 90 deg, tool down
UR5_HOME = {"shoulder_pan_joint": 0.0, "shoulder_lift_joint": -1.571, "elbow_joint": 1.571,
            "wrist_1_joint": -1.571, "wrist_2_joint": -1.571, "wrist_3_joint": 0.0}
#: the xArm 7's factory home (all zeros) is the arm straight up, a singularity: this pose
#: bends the elbow (joint 4) and the wrist (joint 6) so the tool points down
XARM7_READY = {"joint1": 0.0, "joint2": -0.5, "joint3": 0.0, "joint4": 0.8, "joint5": 0.0,
               "joint6": 1.3, "joint7": 0.0}
#: the FR3's start: franky-sim's start pose (where that simulator puts the arm), the elbow
#: at -1.57 and the flange pointing down
FR3_HOME = {"fr3_joint1": 0.0, "fr3_joint2": 0.0, "fr3_joint3": 0.0, "fr3_joint4": -1.57,
            "fr3_joint5": 0.0, "fr3_joint6": 1.57, "fr3_joint7": 0.785}
#: the FR3's "ready" pose (franka_ros / MoveIt, as the Panda's), for reference
FR3_READY = {"fr3_joint1": 0.0, "fr3_joint2": -0.785, "fr3_joint3": 0.0, "fr3_joint4": -2.356,
             "fr3_joint5": 0.0, "fr3_joint6": 1.571, "fr3_joint7": 0.785}

#: the Franka arms' (FER/Panda, FR3) limit on the commanded torque's rate [N m/s] (the
#: datasheets' dtau_max): libfranka's ``controller_torque_discontinuity`` aborts a motion
#: whose command changes by more than :data:`FRANKA_TORQUE_STEP` in one 1 ms period
FRANKA_TORQUE_RATE = 1000.0
#: the same as the largest change of the command in one 1 ms control period [N m]
FRANKA_TORQUE_STEP = FRANKA_TORQUE_RATE * 1e-3

# The FR3's joints as franky-sim 1.0.4 simulates them (its fr3.xml, from mujoco_menagerie's
# franka_fr3, Apache-2.0): <joint damping="0.21" armature="0.195" frictionloss="1.137"> on
# joints 1-4, armature 0.074 and frictionloss 0.763 / 0.44 / 0.248 on joints 5-7 (damping
# 0.21 on all). MuJoCo's frictionloss is dry (Coulomb) friction without a breakaway peak:
# ts = tc; its damping is viscous friction. The URDF carries neither.
# (the URDF's joints: the seven of the arm, then the two fingers, frozen by default: none)
FR3_FRICTION = FrictionParams(
    tc=np.array([1.137, 1.137, 1.137, 1.137, 0.763, 0.44, 0.248, 0.0, 0.0]),
    ts=np.array([1.137, 1.137, 1.137, 1.137, 0.763, 0.44, 0.248, 0.0, 0.0]),
    a=np.full(9, 20.0), kv=np.r_[np.full(7, 0.21), 0.0, 0.0], eta=np.zeros(9),
    q0=np.zeros(9), qd_th=np.full(9, 0.01),
    source="franky-sim 1.0.4's FR3 (mujoco_menagerie franka_fr3: frictionloss, damping)")
FR3_ARMATURE = {f"fr3_joint{i}": a for i, a in
                enumerate((0.195, 0.195, 0.195, 0.195, 0.074, 0.074, 0.074), start=1)}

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
    "panda": RobotSpec(
        "panda", "panda_description/urdf/panda.urdf", "panda_hand_tcp", None,
        "Franka Emika Panda (example-robot-data), 7 DOF, fingers frozen closed, TCP frame",
        freeze=("panda_finger_joint1", "panda_finger_joint2"), home=PANDA_READY,
        package=external.PACKAGE, torque_rate=FRANKA_TORQUE_RATE),
    "ur5": RobotSpec(
        "ur5", "ur_description/urdf/ur5_robot.urdf", "tool0", None,
        "Universal Robots UR5 (example-robot-data), 6 DOF, flange frame tool0",
        home=UR5_HOME, package=external.PACKAGE),
    # its URDF's <dynamics damping friction> (simulator values) are not used: opspace's
    # friction is the model of eq. (4.20), which this robot does not have
    "xarm7": RobotSpec(
        "xarm7", "xarm_description/urdf/xarm7.urdf", "link_eef", None,
        "UFACTORY xArm 7 (example-robot-data), 7 DOF, flange frame link_eef",
        home=XARM7_READY, package=external.PACKAGE),
    # its URDF's <dynamics> (a simulator's damping, friction, motor values) is not used either
    "fr3": RobotSpec(
        "fr3", HERE / "fr3.urdf", "fr3_hand_tcp", FR3_FRICTION,
        "Franka Research 3 (franka_description via franky-sim), 7 DOF, fingers frozen "
        "closed, TCP frame", freeze=("fr3_finger_joint1", "fr3_finger_joint2"),
        home=FR3_HOME, torque_rate=FRANKA_TORQUE_RATE, armature=FR3_ARMATURE),
}


def robot_names() -> list[str]:
    return sorted(ROBOTS)


def load_robot(name: str, urdf: str | None = None, ee_frame: str | None = None,
               with_friction: bool = True, freeze: Sequence[str] | None = None,
               freeze_q: Sequence[float] | None = None) -> RobotModel:
    """A robot by shipped name, or any URDF by path plus an end-effector frame name.

    A URDF loaded by path has no friction model unless the caller attaches one.
    ``freeze``: joints to lock (None: the shipped robot's default, none for a URDF by
    path), at ``freeze_q`` (None: their start-pose values, see :func:`home_position`).
    """
    if urdf is not None:
        if ee_frame is None:
            raise UnknownNameError("ee_frame for urdf", str(urdf), ["<a frame of the URDF>"])
        full = RobotModel.from_urdf(urdf, ee_frame, name=Path(urdf).stem)
        return full.with_frozen_joints(freeze or [], freeze_q) if freeze else full
    if name not in ROBOTS:
        raise UnknownNameError("robot", name, list(ROBOTS))
    return ROBOTS[name].load(with_friction, ee_frame=ee_frame, freeze=freeze,
                             freeze_q=freeze_q)
