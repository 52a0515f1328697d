#!/usr/bin/env python3
"""Generate the robot URDFs shipped in ``src/opspace/robots/`` from documented numbers.

Run from anywhere::

    python tools/make_robot_urdfs.py           # (re)write the URDFs
    python tools/make_robot_urdfs.py --check   # exit 1 if a file differs from what is generated

Files written
-------------
* ``yumi_left.urdf``, ``yumi_right.urdf``: one ABB YuMi (IRB 14000) 7-DOF arm each, root link
  ``yumi_body`` (fixed base), with ABB-exact kinematics, mesh-based mass estimate, ABB servo
  gripper load and derived torque limits.
* ``yumi_left_placeholder.urdf``: same as ``yumi_left.urdf`` but with the public ORU placeholder
  link inertials (2 kg, 0.1 kg m^2 diagonal per link, ORU CoMs).
* ``planar2.urdf``: the thesis's 2-DOF planar arm, generated from
  ``opspace.robots.planar2.Planar2Params``.

Sources (all numbers from ``YUMI.md``; section numbers refer to it)
---------------------------------------------------------------------
Kinematics (section 8): ORU base transform of joint 1 (section 1 / 3); ORU child offsets with
the link_3 -> link_4 offset patched from (-0.04188, 0, 0.07873) to (-0.0405, 0, 0.07867) so the
chain equals the RoboDK modified-DH table of section 5 exactly (a = 30/30/40.5/40.5/27/27 mm,
d3 = 251.5 mm, d5 = 265 mm, d7 = 36 mm to tool0). Flange ``yumi_tool0_*`` = ORU
``gripper_*_base`` pose on link_7 (xyz 0 0 0.007, rpy 0 0 pi; section 4); TCP 114.2 mm along
tool0 z (section 4). Joint limits and speeds: datasheet values (sections 1 and 6).

Masses (section 2b, an ESTIMATE, not published data): link mass = effective density x mesh
enclosed volume, density chosen so that links 1-7 of one arm weigh ARM_MASS = 7.0 kg. The
single-arm IRB 14050 is quoted at ~9.5 kg including its base/mounting flange; we assign ~2.5 kg
of that to the base and housing that does not move, leaving 7.0 kg for the moving links.
CoM = mesh centroid, inertia about the CoM = mass x (per-kg tensor of section 2b). The links
are really hollow shells carrying motors, so treat these values as a physically consistent
prior only.

Gripper load (section 4, ABB tooldata of the servo SmartGripper as commonly used): 0.215 kg,
CoG (8.7, 12.3, 49.2) mm in tool0, principal inertia (0.00021, 0.00024, 0.00009) kg m^2 aligned
with tool0. It is the inertial of link ``yumi_gripper_*``, fixed at tool0 (Pinocchio merges it
into link_7's body inertia).

Torque limits (not public; derived here, see ``effort_rule_text``): for each joint
``tau_max_i = roundup(max(MARGIN * G_i, G_i + ACC_TEST * Bmax_ii, FLOOR_i))`` where ``G_i`` is
the largest static gravity torque |g_i(q)| and ``Bmax_ii`` the largest inertia-matrix diagonal
entry over N_SAMPLES uniformly random configurations within the joint limits (seed SEED), with
the gripper load plus the 0.5 kg rated payload at the TCP, taken over both arms (so left and
right share the limits); roundup = next multiple of 1 N m below 10 N m, of 5 N m above.
The placeholder variant applies the same rule to its own (heavier) inertials.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
ROBOTS_DIR = ROOT / "src" / "opspace" / "robots"

# ---------------------------------------------------------------------------------------------
# YuMi numbers (YUMI.md)
# ---------------------------------------------------------------------------------------------

#: Total mass of the seven moving links of one arm [kg] (our choice, see module docstring).
ARM_MASS = 7.0

#: Physical joint order ABB axes 1, 2, 7, 3, 4, 5, 6 -> URDF joint name suffixes.
AXIS_ORDER = ("1", "2", "7", "3", "4", "5", "6")

#: Joint 1 origin (pose of link_1's joint frame in yumi_body): xyz, rpy (section 1 / 3).
BASE_ORIGIN = {
    "l": ((0.05355, 0.07250, 0.41492), (0.9781, -0.5716, 2.3180)),
    "r": ((0.05355, -0.07250, 0.41492), (-0.9795, -0.5682, -2.3155)),
}

HALF_PI = math.pi / 2.0

#: Child joint origins (joints 2..7 in physical order), ORU with the link_3->link_4 patch.
CHILD_ORIGINS = (
    ((0.03, 0.0, 0.1), (HALF_PI, 0.0, 0.0)),  # link_1 -> link_2 (axis 2)
    ((-0.03, 0.17283, 0.0), (-HALF_PI, 0.0, 0.0)),  # link_2 -> link_3 (axis 7)
    ((-0.0405, 0.0, 0.07867), (HALF_PI, -HALF_PI, 0.0)),  # link_3 -> link_4 (axis 3), patched
    ((0.0405, 0.16461, 0.0), (-HALF_PI, 0.0, 0.0)),  # link_4 -> link_5 (axis 4)
    ((-0.027, 0.0, 0.10039), (HALF_PI, 0.0, 0.0)),  # link_5 -> link_6 (axis 5)
    ((0.027, 0.029, 0.0), (-HALF_PI, 0.0, 0.0)),  # link_6 -> link_7 (axis 6)
)

#: Joint limits in degrees and speed in deg/s, physical order (datasheet, section 1 / 6).
LIMITS_DEG = (
    (-168.5, 168.5, 180.0),  # axis 1
    (-143.5, 43.5, 180.0),  # axis 2
    (-168.5, 168.5, 180.0),  # axis 7
    (-123.5, 80.0, 180.0),  # axis 3
    (-290.0, 290.0, 400.0),  # axis 4
    (-88.0, 138.0, 400.0),  # axis 5
    (-229.0, 229.0, 400.0),  # axis 6
)

#: Flange (tool0) on link_7 and TCP along tool0 z (section 4).
TOOL0_ORIGIN = ((0.0, 0.0, 0.007), (0.0, 0.0, math.pi))
TCP_Z = 0.1142

#: Servo gripper load in tool0 (ABB tooldata, section 4).
GRIPPER_MASS = 0.215
GRIPPER_COG = (0.0087, 0.0123, 0.0492)
GRIPPER_INERTIA = (0.00021, 0.00024, 0.00009)

#: Rated payload [kg], placed at the TCP for the torque-limit rule only.
PAYLOAD_MASS = 0.5


@dataclass(frozen=True)
class MeshLink:
    """Geometry of one link from section 2b (volume [cm^3], centroid [m], I/m [m^2])."""

    volume_cm3: float
    centroid: tuple[float, float, float]
    inertia_per_kg: tuple[float, float, float, float, float, float]  # ixx ixy ixz iyy iyz izz


MESH_LINKS = (
    MeshLink(
        977, (0.0131, -0.0264, 0.0644), (2.63e-3, 2.54e-4, -5.17e-4, 2.69e-3, 6.92e-4, 1.75e-3)
    ),
    MeshLink(
        1584, (-0.0186, 0.0675, -0.0157), (5.01e-3, 7.54e-4, 1.90e-4, 1.63e-3, -9.17e-4, 4.95e-3)
    ),
    MeshLink(
        740, (-0.0239, -0.0285, 0.0571), (1.77e-3, -2.80e-4, 4.85e-4, 2.06e-3, 4.41e-4, 1.58e-3)
    ),
    MeshLink(
        1303, (0.0234, 0.0588, -0.0157), (4.29e-3, -9.35e-4, -2.59e-4, 1.55e-3, -8.08e-4, 4.40e-3)
    ),
    MeshLink(
        386, (-0.0094, -0.0303, 0.0532), (2.02e-3, -1.55e-4, 3.82e-4, 1.89e-3, 6.29e-4, 1.05e-3)
    ),
    MeshLink(
        517, (0.0126, -0.0111, -0.0118), (1.02e-3, -7.9e-6, -6.1e-5, 1.03e-3, 5.1e-5, 1.11e-3)
    ),
    MeshLink(47, (0.0, -0.0007, -0.0004), (2.20e-4, 7.7e-7, -3.0e-8, 2.14e-4, 6.2e-6, 3.67e-4)),
)

#: ORU placeholder inertials (section 2): 2 kg, 0.1 kg m^2 diagonal, CoM per ORU.
PLACEHOLDER_MASS = 2.0
PLACEHOLDER_INERTIA = (0.1, 0.0, 0.0, 0.1, 0.0, 0.1)
PLACEHOLDER_COMS = ((0.0, -0.03, 0.12),) + ((0.0, 0.0, 0.0),) * 6

#: Nominal inertial of the fixed body (irrelevant to the arm dynamics).
BODY_INERTIAL = (15.0, (0.0, 0.0, 0.0), (0.5, 0.0, 0.0, 0.6, 0.0, 0.3))

# ---------------------------------------------------------------------------------------------
# Torque-limit rule
# ---------------------------------------------------------------------------------------------

N_SAMPLES = 20000
SEED = 20240601
MARGIN = 2.5
ACC_TEST = 20.0  # rad/s^2 the arm must be able to add on top of holding gravity
FLOOR = (20.0, 20.0, 10.0, 10.0, 5.0, 5.0, 5.0)  # N m, physical order


def effort_rule_text() -> str:
    """Return the human-readable statement of the torque-limit rule."""
    return (
        "tau_max_i = roundup(max(MARGIN * G_i, G_i + ACC_TEST * Bmax_ii, FLOOR_i)),\n"
        "  G_i     = max |g_i(q)| (pin.computeGeneralizedGravity),\n"
        "  Bmax_ii = max B_ii(q) (pin.crba),\n"
        f"  over {N_SAMPLES} uniform random q within the joint limits (numpy default_rng"
        f" seed {SEED}),\n"
        f"  with the gripper load and the {PAYLOAD_MASS} kg rated payload at the TCP, max over"
        " both arms;\n"
        f"  MARGIN = {MARGIN}, ACC_TEST = {ACC_TEST} rad/s^2,"
        f" FLOOR = {', '.join(f'{f:g}' for f in FLOOR)} N m;\n"
        "  roundup = next multiple of 1 N m below 10 N m, of 5 N m from 10 N m."
    )


def roundup_clean(x: float) -> float:
    """Round a torque up to a clean value (1 N m steps below 10 N m, 5 N m steps above)."""
    step = 1.0 if x < 10.0 else 5.0
    return step * math.ceil(x / step - 1e-9)


# ---------------------------------------------------------------------------------------------
# Mass model
# ---------------------------------------------------------------------------------------------


def density() -> float:
    """Effective density [kg/m^3] making links 1-7 weigh ``ARM_MASS``."""
    total_volume = sum(m.volume_cm3 for m in MESH_LINKS) * 1e-6
    return ARM_MASS / total_volume


def estimated_inertials() -> list[tuple[float, tuple, tuple]]:
    """Return (mass, com, (ixx, ixy, ixz, iyy, iyz, izz)) per link from the mesh estimate."""
    rho = density()
    out = []
    for link in MESH_LINKS:
        mass = rho * link.volume_cm3 * 1e-6
        out.append((mass, link.centroid, tuple(mass * v for v in link.inertia_per_kg)))
    return out


def placeholder_inertials() -> list[tuple[float, tuple, tuple]]:
    """Return the ORU placeholder inertials (2 kg, 0.1 kg m^2 diagonal, ORU CoMs)."""
    return [(PLACEHOLDER_MASS, com, PLACEHOLDER_INERTIA) for com in PLACEHOLDER_COMS]


def inertia_matrix(i6: tuple) -> np.ndarray:
    """3x3 matrix from (ixx, ixy, ixz, iyy, iyz, izz)."""
    ixx, ixy, ixz, iyy, iyz, izz = i6
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def check_inertia(i6: tuple, name: str) -> None:
    """Raise ValueError unless the tensor is positive definite and obeys a + b >= c."""
    ev = np.linalg.eigvalsh(inertia_matrix(i6))
    if ev[0] <= 0.0:
        raise ValueError(f"{name}: inertia not positive definite, eigenvalues {ev}")
    if ev[0] + ev[1] < ev[2] * (1.0 - 1e-12):
        raise ValueError(f"{name}: inertia violates the triangle inequality, {ev}")


# ---------------------------------------------------------------------------------------------
# URDF writing
# ---------------------------------------------------------------------------------------------


def _f(x: float) -> str:
    """Format a float as the shortest string that round-trips exactly (Python ``repr``)."""
    x = float(x)
    if x == 0.0:
        return "0"
    s = repr(x)
    return s[:-2] if s.endswith(".0") else s


def _v(xs) -> str:
    return " ".join(_f(x) for x in xs)


def _inertial(mass: float, com, i6, indent: str = "    ") -> str:
    ixx, ixy, ixz, iyy, iyz, izz = i6
    return (
        f"{indent}<inertial>\n"
        f'{indent}  <origin xyz="{_v(com)}" rpy="0 0 0"/>\n'
        f'{indent}  <mass value="{_f(mass)}"/>\n'
        f'{indent}  <inertia ixx="{_f(ixx)}" ixy="{_f(ixy)}" ixz="{_f(ixz)}"'
        f' iyy="{_f(iyy)}" iyz="{_f(iyz)}" izz="{_f(izz)}"/>\n'
        f"{indent}</inertial>\n"
    )


def _comment(text: str) -> str:
    body = text.replace("--", "- -")
    return "<!--\n" + body.rstrip() + "\n-->\n"


def yumi_urdf(
    side: str,
    inertials: list[tuple[float, tuple, tuple]],
    efforts: list[float],
    header: str,
    name_suffix: str = "",
) -> str:
    """Return the URDF text of one YuMi arm.

    Parameters
    ----------
    side : {"l", "r"}
        Arm side.
    inertials : list of (mass, com, i6)
        Link 1..7 inertials in physical order.
    efforts : list of float
        Joint torque limits [N m], physical order.
    header : str
        Comment block placed at the top of the file.
    name_suffix : str
        Appended to the robot name.
    """
    s = side
    links = [f"yumi_link_{k}_{s}" for k in range(1, 8)]
    joints = [f"yumi_joint_{ax}_{s}" for ax in AXIS_ORDER]
    origins = [BASE_ORIGIN[s], *CHILD_ORIGINS]
    out = ['<?xml version="1.0"?>\n', _comment(header)]
    out.append(f'<robot name="yumi_{"left" if s == "l" else "right"}{name_suffix}">\n')
    out.append('  <link name="yumi_body">\n')
    out.append(_inertial(BODY_INERTIAL[0], BODY_INERTIAL[1], BODY_INERTIAL[2]))
    out.append("  </link>\n")
    parent = "yumi_body"
    for i in range(7):
        mass, com, i6 = inertials[i]
        check_inertia(i6, links[i])
        lo, hi, vel = LIMITS_DEG[i]
        xyz, rpy = origins[i]
        out.append(
            f'  <joint name="{joints[i]}" type="revolute">\n'
            f'    <parent link="{parent}"/>\n'
            f'    <child link="{links[i]}"/>\n'
            f'    <origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>\n'
            '    <axis xyz="0 0 1"/>\n'
            f'    <limit lower="{_f(math.radians(lo))}" upper="{_f(math.radians(hi))}"'
            f' velocity="{_f(math.radians(vel))}" effort="{_f(efforts[i])}"/>\n'
            '    <dynamics damping="0" friction="0"/>\n'
            "  </joint>\n"
        )
        out.append(f'  <link name="{links[i]}">\n')
        out.append(_inertial(mass, com, i6))
        out.append("  </link>\n")
        parent = links[i]
    tool0, gripper, tcp = f"yumi_tool0_{s}", f"yumi_gripper_{s}", f"yumi_tcp_{s}"
    xyz, rpy = TOOL0_ORIGIN
    out.append(
        f'  <joint name="yumi_joint_tool0_{s}" type="fixed">\n'
        f'    <parent link="{links[6]}"/>\n'
        f'    <child link="{tool0}"/>\n'
        f'    <origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>\n'
        "  </joint>\n"
        f"  <!-- ABB flange (tool0) = ORU gripper_{s}_base -->\n"
        f'  <link name="{tool0}"/>\n'
        f'  <joint name="yumi_joint_gripper_{s}" type="fixed">\n'
        f'    <parent link="{tool0}"/>\n'
        f'    <child link="{gripper}"/>\n'
        '    <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        "  </joint>\n"
        "  <!-- servo SmartGripper load, ABB tooldata (in tool0 axes) -->\n"
        f'  <link name="{gripper}">\n'
    )
    gi = GRIPPER_INERTIA
    out.append(_inertial(GRIPPER_MASS, GRIPPER_COG, (gi[0], 0.0, 0.0, gi[1], 0.0, gi[2])))
    out.append(
        "  </link>\n"
        f'  <joint name="yumi_joint_tcp_{s}" type="fixed">\n'
        f'    <parent link="{tool0}"/>\n'
        f'    <child link="{tcp}"/>\n'
        f'    <origin xyz="0 0 {_f(TCP_Z)}" rpy="0 0 0"/>\n'
        "  </joint>\n"
        f"  <!-- servo gripper TCP, 114.2 mm along tool0 z -->\n"
        f'  <link name="{tcp}"/>\n'
        "</robot>\n"
    )
    return "".join(out)


# ---------------------------------------------------------------------------------------------
# Torque-limit computation
# ---------------------------------------------------------------------------------------------


def add_payload(model: pin.Model, side: str, mass: float = PAYLOAD_MASS) -> pin.Model:
    """Return a copy of ``model`` with a point mass at the TCP added to link_7's inertia."""
    model = model.copy()
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    fid = model.getFrameId(f"yumi_tcp_{side}")
    frame = model.frames[fid]
    jid = frame.parentJoint
    com = frame.placement.translation.copy()
    model.inertias[jid] = model.inertias[jid] + pin.Inertia(mass, com, np.zeros((3, 3)))
    return model


def sample_configurations(model: pin.Model, n: int = N_SAMPLES, seed: int = SEED) -> np.ndarray:
    """Uniform random configurations within the joint limits, shape (n, nq)."""
    rng = np.random.default_rng(seed)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    return lo + (hi - lo) * rng.random((n, model.nq))


def gravity_and_inertia_stats(model: pin.Model, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (max_q |g(q)|, max_q diag B(q)) over the rows of ``qs``."""
    data = model.createData()
    gmax = np.zeros(model.nv)
    bmax = np.zeros(model.nv)
    for q in qs:
        gmax = np.maximum(gmax, np.abs(pin.computeGeneralizedGravity(model, data, q)))
        bmax = np.maximum(bmax, np.diag(pin.crba(model, data, q)))
    return gmax, bmax


@dataclass(frozen=True)
class EffortResult:
    """Outcome of the torque-limit rule (physical joint order)."""

    gmax: np.ndarray
    bmax: np.ndarray
    effort: np.ndarray


def compute_efforts(inertials: list[tuple[float, tuple, tuple]]) -> EffortResult:
    """Apply the torque-limit rule to both arms with the given link inertials."""
    gmax = np.zeros(7)
    bmax = np.zeros(7)
    for side in ("l", "r"):
        xml = yumi_urdf(side, inertials, [1.0] * 7, "tmp")
        model = add_payload(pin.buildModelFromXML(xml), side)
        g_s, b_s = gravity_and_inertia_stats(model, sample_configurations(model))
        gmax = np.maximum(gmax, g_s)
        bmax = np.maximum(bmax, b_s)
    raw = np.maximum(np.maximum(MARGIN * gmax, gmax + ACC_TEST * bmax), np.array(FLOOR))
    effort = np.array([roundup_clean(x) for x in raw])
    return EffortResult(gmax=gmax, bmax=bmax, effort=effort)


# ---------------------------------------------------------------------------------------------
# Headers
# ---------------------------------------------------------------------------------------------


def _yumi_header(side: str, variant: str, inertials, res: EffortResult) -> str:
    arm = "LEFT" if side == "l" else "RIGHT"
    names = [f"yumi_joint_{ax}_{side}" for ax in AXIS_ORDER]
    lines = [
        f"ABB YuMi (IRB 14000) {arm} arm, 7 DOF, fixed base (root link yumi_body).",
        "GENERATED by tools/make_robot_urdfs.py - do not edit by hand.",
        "",
        "Kinematics: ORU (OrebroUniversity/yumi) base transform of joint 1 and child offsets,",
        "link_3->link_4 offset patched to x=-0.0405, z=0.07867 so the chain equals the RoboDK",
        "modified-DH table of the IRB 14050 exactly (a=30/30/40.5/40.5/27/27 mm, d3=251.5,",
        "d5=265, d7=36 mm to tool0). Joint order is physical: ABB axes 1,2,7,3,4,5,6.",
        "Frames: yumi_tool0 = ABB flange (= ORU gripper base, link_7 xyz 0 0 0.007 rpy 0 0 pi);",
        "yumi_tcp = servo-gripper TCP, 114.2 mm along tool0 z.",
        "Limits and speeds: ABB datasheet values (ax1/7 +-168.5, ax2 -143.5/+43.5,",
        "ax3 -123.5/+80, ax4 +-290, ax5 -88/+138, ax6 +-229 deg; 180 deg/s ax1,2,7,3,",
        "400 deg/s ax4,5,6).",
        "Gripper load (link yumi_gripper, fixed at tool0): ABB servo tooldata, 0.215 kg,",
        "CoG (8.7, 12.3, 49.2) mm, I = (0.00021, 0.00024, 0.00009) kg m^2 in tool0 axes.",
        "Joint damping/friction are 0 here: friction is modelled separately by opspace.",
        "yumi_body inertial is nominal (ORU's 15 kg); the body is fixed, so it has no effect.",
        "",
    ]
    if variant == "estimate":
        lines += [
            "MASSES AND INERTIAS ARE AN ESTIMATE, NOT PUBLISHED DATA: uniform effective density",
            f"{density():.2f} kg/m^3 times the ORU coarse-mesh volume of each link, chosen so that",
            f"links 1-7 weigh {ARM_MASS:g} kg (IRB 14050 single arm ~9.5 kg incl. its base,",
            "~2.5 kg of which is taken as base/housing). CoM = mesh centroid; inertia about the",
            "CoM = mass x per-kg mesh inertia. Each tensor checked positive definite and",
            "satisfying the triangle inequality.",
        ]
    else:
        lines += [
            "PLACEHOLDER INERTIALS: the public ORU values (2 kg and 0.1 kg m^2 diagonal per",
            "link, ORU CoMs: link_1 (0, -0.03, 0.12), others at the joint origin), inherited",
            "from a KUKA iiwa template. Provided only to compare with models built from the",
            "public description. Kinematics, gripper load and limits as yumi_left.urdf; torque",
            "limits from the same rule applied to these inertials.",
        ]
    lines += [
        "",
        "link masses [kg]: " + ", ".join(f"{m:.4f}" for m, _, _ in inertials),
        f"total links 1-7: {sum(m for m, _, _ in inertials):.4f} kg",
        "",
        "TORQUE LIMITS (effort) are not public; derived with the rule",
        effort_rule_text(),
        "",
        "joint                max|g| [Nm]  max B_ii [kg m^2]  effort [Nm]",
    ]
    for n, gm, bm, e in zip(names, res.gmax, res.bmax, res.effort, strict=True):
        lines.append(f"{n:<20} {gm:11.3f}  {bm:17.4f}  {e:11.0f}")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# Planar 2-DOF arm
# ---------------------------------------------------------------------------------------------


def load_planar2() -> ModuleType:
    """Import ``opspace/robots/planar2.py`` by path (independent of the package ``__init__``)."""
    spec = importlib.util.spec_from_file_location("_opspace_planar2", ROBOTS_DIR / "planar2.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def planar2_urdf() -> str:
    """Return the URDF text of the thesis's 2-DOF planar arm (default ``Planar2Params``)."""
    p = load_planar2().DEFAULT
    header = "\n".join(
        [
            "2-DOF planar arm of the thesis, section 5.2.1, in a vertical plane.",
            "GENERATED by tools/make_robot_urdfs.py from opspace.robots.planar2.Planar2Params.",
            "",
            "Plane of motion = world x-z plane (in-plane x -> world x, in-plane y -> world z up);",
            "joint1 frame is rotated rpy (pi/2, 0, 0) so the local z axes (joint axes) point",
            "along world -y and each link's local x axis runs along the link. q1 is measured",
            "from the horizontal, positive rotation raises the arm. With Pinocchio's default",
            "gravity (0, 0, -9.81) this gives the closed forms of planar2.py.",
            "",
            f"a1 = {p.a1:g} m, a2 = {p.a2:g} m, l1 = {p.l1:g} m, l2 = {p.l2:g} m,",
            f"m1 = {p.m1:g} kg, m2 = {p.m2:g} kg, I1 = {p.I1:.7g} kg m^2, I2 = {p.I2:.7g} kg m^2",
            "(I about the CoM, about the joint axis direction: izz; uniform rod m a^2 / 12).",
            f"ixx (along the rod) = m r^2 / 2 with r = {p.rod_radius:g} m, iyy = izz; these two",
            "do not affect the planar dynamics.",
            f"Limits: +-{p.q_limit:.6g} rad, {p.velocity:g} rad/s, effort {p.effort:g} N m.",
            "End-effector frame 'ee' at the tip of link 2 (distance a2 from joint2).",
        ]
    )
    out = ['<?xml version="1.0"?>\n', _comment(header), '<robot name="planar2">\n']
    out.append('  <link name="base"/>\n')
    links = (("link1", p.a1, p.l1, p.m1, p.I1), ("link2", p.a2, p.l2, p.m2, p.I2))
    joints = (
        ("joint1", "base", "link1", (0.0, 0.0, 0.0), (HALF_PI, 0.0, 0.0)),
        ("joint2", "link1", "link2", (p.a1, 0.0, 0.0), (0.0, 0.0, 0.0)),
    )
    for (jn, parent, child, xyz, rpy), (ln, _a, l_c, m, inertia) in zip(joints, links, strict=True):
        out.append(
            f'  <joint name="{jn}" type="revolute">\n'
            f'    <parent link="{parent}"/>\n'
            f'    <child link="{child}"/>\n'
            f'    <origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>\n'
            '    <axis xyz="0 0 1"/>\n'
            f'    <limit lower="{_f(-p.q_limit)}" upper="{_f(p.q_limit)}"'
            f' velocity="{_f(p.velocity)}" effort="{_f(p.effort)}"/>\n'
            '    <dynamics damping="0" friction="0"/>\n'
            "  </joint>\n"
        )
        i6 = (0.5 * m * p.rod_radius**2, 0.0, 0.0, inertia, 0.0, inertia)
        check_inertia(i6, ln)
        out.append(f'  <link name="{ln}">\n' + _inertial(m, (l_c, 0.0, 0.0), i6) + "  </link>\n")
    out.append(
        '  <joint name="ee_joint" type="fixed">\n'
        '    <parent link="link2"/>\n'
        '    <child link="ee"/>\n'
        f'    <origin xyz="{_f(p.a2)} 0 0" rpy="0 0 0"/>\n'
        "  </joint>\n"
        '  <link name="ee"/>\n'
        "</robot>\n"
    )
    return "".join(out)


# ---------------------------------------------------------------------------------------------
# Main
# ---------------------------------------------------------------------------------------------


def generate(verbose: bool = False) -> dict[str, str]:
    """Return {file name: URDF text} for all generated robots."""
    files: dict[str, str] = {}
    for variant, inertials, suffix in (
        ("estimate", estimated_inertials(), ""),
        ("placeholder", placeholder_inertials(), "_placeholder"),
    ):
        res = compute_efforts(inertials)
        if verbose:
            print(f"[{variant}] masses", np.round([m for m, _, _ in inertials], 4))
            print(f"[{variant}] max|g| ", np.round(res.gmax, 3))
            print(f"[{variant}] max Bii", np.round(res.bmax, 4))
            print(f"[{variant}] effort ", res.effort)
        sides = ("l", "r") if variant == "estimate" else ("l",)
        for side in sides:
            header = _yumi_header(side, variant, inertials, res)
            name = f"yumi_{'left' if side == 'l' else 'right'}{suffix}.urdf"
            files[name] = yumi_urdf(side, inertials, list(res.effort), header, suffix)
    files["planar2.urdf"] = planar2_urdf()
    return files


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only compare with existing files")
    args = parser.parse_args(argv)
    files = generate(verbose=not args.check)
    stale = []
    for name, text in files.items():
        path = ROBOTS_DIR / name
        if args.check:
            if not path.exists() or path.read_text() != text:
                stale.append(name)
        else:
            path.write_text(text)
            print(f"wrote {path.relative_to(ROOT)}")
    if stale:
        print("out of date:", ", ".join(stale))
        return 1
    if not args.check:
        print(f"density {density():.2f} kg/m^3 (links 1-7 = {ARM_MASS:g} kg)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
