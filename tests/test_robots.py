"""Tests of the robot models in ``src/opspace/robots`` (URDFs and planar2 closed forms)."""

from __future__ import annotations

import importlib.util
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from types import ModuleType

import numpy as np
import pinocchio as pin
import pytest

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "src/opspace/robots"
TOOLS = ROOT / "tools"

#: Documented total mass of links 1-7 of one arm [kg] (tools/make_robot_urdfs.py ARM_MASS).
ARM_MASS = 7.0
#: ABB servo gripper load (tooldata) [kg].
GRIPPER_MASS = 0.215
#: Rated payload [kg].
PAYLOAD_MASS = 0.5

#: Datasheet limits, physical order ABB axes 1, 2, 7, 3, 4, 5, 6: lower, upper [deg], [deg/s].
DATASHEET = (
    (-168.5, 168.5, 180.0),
    (-143.5, 43.5, 180.0),
    (-168.5, 168.5, 180.0),
    (-123.5, 80.0, 180.0),
    (-290.0, 290.0, 400.0),
    (-88.0, 138.0, 400.0),
    (-229.0, 229.0, 400.0),
)
AXES = ("1", "2", "7", "3", "4", "5", "6")

YUMI_FILES = ("yumi_left.urdf", "yumi_right.urdf", "yumi_left_placeholder.urdf")


def _load_module(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def planar2() -> ModuleType:
    return _load_module("_test_planar2", ROBOTS / "planar2.py")


def _model(name: str) -> tuple[pin.Model, pin.Data]:
    model = pin.buildModelFromUrdf(str(ROBOTS / name))
    return model, model.createData()


def _side(name: str) -> str:
    return "r" if "right" in name else "l"


def _random_q(model: pin.Model, rng: np.random.Generator, n: int) -> np.ndarray:
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    return lo + (hi - lo) * rng.random((n, model.nq))


# ---------------------------------------------------------------------------------------------
# planar2
# ---------------------------------------------------------------------------------------------


def test_planar2_structure(planar2: ModuleType) -> None:
    model, _ = _model("planar2.urdf")
    assert model.nq == 2 and model.nv == 2
    assert [model.names[i] for i in range(1, model.njoints)] == ["joint1", "joint2"]
    assert model.existFrame("ee")
    p = planar2.DEFAULT
    np.testing.assert_allclose(model.effortLimit, [p.effort] * 2)
    np.testing.assert_allclose(model.velocityLimit, [p.velocity] * 2)
    np.testing.assert_allclose(model.upperPositionLimit, [p.q_limit] * 2)
    np.testing.assert_allclose(model.lowerPositionLimit, [-p.q_limit] * 2)
    np.testing.assert_allclose(model.gravity.linear, [0.0, 0.0, -p.g0])


def test_planar2_dynamics_match_closed_form(planar2: ModuleType) -> None:
    model, data = _model("planar2.urdf")
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 2)
        qd = rng.uniform(-5.0, 5.0, 2)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(M, planar2.B(q), rtol=0, atol=1e-10)
        nle = pin.nonLinearEffects(model, data, q, qd)
        np.testing.assert_allclose(
            nle, planar2.C_thesis(q, qd) @ qd + planar2.g(q), rtol=0, atol=1e-10
        )
        grav = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(grav, planar2.g(q), rtol=0, atol=1e-10)


def test_planar2_gravity_convention(planar2: ModuleType) -> None:
    # q = 0: arm horizontal, gravity pulls it down, so holding it needs positive torque.
    assert np.all(planar2.g(np.zeros(2)) > 0.0)
    # q1 = pi/2, q2 = 0: arm straight up, no gravity torque.
    np.testing.assert_allclose(planar2.g([np.pi / 2, 0.0]), 0.0, atol=1e-12)


def test_planar2_coriolis_factorisations(planar2: ModuleType) -> None:
    rng = np.random.default_rng(2)
    eps = 1e-6
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 2)
        qd = rng.uniform(-5.0, 5.0, 2)
        Ct = planar2.C_thesis(q, qd)
        Cc = planar2.C_christoffel(q, qd)
        np.testing.assert_allclose(Ct @ qd, Cc @ qd, rtol=0, atol=1e-12)
        Bdot = (planar2.B(q + eps * qd) - planar2.B(q - eps * qd)) / (2 * eps)
        S = Bdot - 2.0 * Cc
        np.testing.assert_allclose(S, -S.T, rtol=0, atol=1e-7)
        # Christoffel C also satisfies Bdot = C + C^T.
        np.testing.assert_allclose(Bdot, Cc + Cc.T, rtol=0, atol=1e-7)


def test_planar2_forward_kinematics(planar2: ModuleType) -> None:
    model, data = _model("planar2.urdf")
    fid = model.getFrameId("ee")
    rng = np.random.default_rng(3)
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 2)
        pin.framesForwardKinematics(model, data, q)
        xy = planar2.forward_kinematics(q)
        np.testing.assert_allclose(
            data.oMf[fid].translation, [xy[0], 0.0, xy[1]], rtol=0, atol=1e-12
        )


def test_planar2_params_frozen(planar2: ModuleType) -> None:
    p = planar2.Planar2Params()
    with pytest.raises(AttributeError):
        p.m1 = 1.0  # type: ignore[misc]
    assert math.isclose(p.I1, p.m1 * p.a1**2 / 12.0)


# ---------------------------------------------------------------------------------------------
# YuMi
# ---------------------------------------------------------------------------------------------


def _check_tensor(I3: np.ndarray, label: str) -> None:
    np.testing.assert_allclose(I3, I3.T, atol=1e-15, err_msg=label)
    ev = np.linalg.eigvalsh(I3)
    assert ev[0] > 0.0, f"{label}: not positive definite {ev}"
    assert ev[0] + ev[1] >= ev[2] * (1 - 1e-12), f"{label}: triangle inequality {ev}"


@pytest.mark.parametrize("name", YUMI_FILES)
def test_yumi_structure(name: str) -> None:
    model, _ = _model(name)
    s = _side(name)
    assert model.nq == 7 and model.nv == 7  # fixed base, no floating joint
    assert [model.names[i] for i in range(1, model.njoints)] == [
        f"yumi_joint_{a}_{s}" for a in AXES
    ]
    for i in range(1, model.njoints):
        assert model.joints[i].shortname() == "JointModelRZ"
    for frame in ("yumi_body", f"yumi_tool0_{s}", f"yumi_tcp_{s}", f"yumi_gripper_{s}"):
        assert model.existFrame(frame), frame
    root = ET.parse(ROBOTS / name).getroot()
    for joint in root.iter("joint"):
        if joint.get("type") == "revolute":
            assert joint.find("axis").get("xyz") == "0 0 1"
            dyn = joint.find("dynamics")
            assert float(dyn.get("damping")) == 0.0 and float(dyn.get("friction")) == 0.0
    assert root.find("link").get("name") == "yumi_body"


@pytest.mark.parametrize("name", YUMI_FILES)
def test_yumi_limits_match_datasheet(name: str) -> None:
    model, _ = _model(name)
    lo, hi, vel = (np.radians([row[k] for row in DATASHEET]) for k in range(3))
    np.testing.assert_allclose(model.lowerPositionLimit, lo, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.upperPositionLimit, hi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.velocityLimit, vel, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", YUMI_FILES)
def test_yumi_inertias_physical(name: str) -> None:
    model, _ = _model(name)
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        assert inertia.mass > 0.0
        _check_tensor(np.asarray(inertia.inertia), f"{name} {model.names[i]}")
    root = ET.parse(ROBOTS / name).getroot()
    for link in root.iter("link"):
        el = link.find("inertial/inertia")
        if el is None:
            continue
        v = {k: float(el.get(k)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        I3 = np.array(
            [
                [v["ixx"], v["ixy"], v["ixz"]],
                [v["ixy"], v["iyy"], v["iyz"]],
                [v["ixz"], v["iyz"], v["izz"]],
            ]
        )
        _check_tensor(I3, f"{name} {link.get('name')} (raw URDF)")


def _urdf_link_masses(name: str) -> dict[str, float]:
    root = ET.parse(ROBOTS / name).getroot()
    return {
        link.get("name"): float(link.find("inertial/mass").get("value"))
        for link in root.iter("link")
        if link.find("inertial/mass") is not None
    }


@pytest.mark.parametrize(
    ("name", "total"),
    [
        ("yumi_left.urdf", ARM_MASS),
        ("yumi_right.urdf", ARM_MASS),
        ("yumi_left_placeholder.urdf", 14.0),
    ],
)
def test_yumi_total_mass(name: str, total: float) -> None:
    s = _side(name)
    masses = _urdf_link_masses(name)
    arm = sum(masses[f"yumi_link_{k}_{s}"] for k in range(1, 8))
    assert arm == pytest.approx(total, abs=1e-9)
    assert masses[f"yumi_gripper_{s}"] == pytest.approx(GRIPPER_MASS)
    model, _ = _model(name)
    moving = sum(model.inertias[i].mass for i in range(1, model.njoints))
    assert moving == pytest.approx(total + GRIPPER_MASS, abs=1e-9)


# Modified DH (Craig) of the IRB 14050 arm (RoboDK), rows 2..7: alpha_{i-1}, a_{i-1}, d_i, offset.
MDH_ROWS = (
    (-np.pi / 2, -0.030, 0.0, 0.0),
    (np.pi / 2, 0.030, 0.2515, 0.0),
    (-np.pi / 2, 0.0405, 0.0, np.pi / 2),
    (np.pi / 2, -0.0405, 0.265, 0.0),
    (-np.pi / 2, 0.027, 0.0, 0.0),
    (np.pi / 2, -0.027, 0.036, 0.0),
)
ORU_BASE = {
    "l": ((0.05355, 0.07250, 0.41492), (0.9781, -0.5716, 2.3180)),
    "r": ((0.05355, -0.07250, 0.41492), (-0.9795, -0.5682, -2.3155)),
}


def _rx(a: float) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(a, 0.0, 0.0), np.zeros(3))


def _rz(a: float) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, a), np.zeros(3))


def _t(x: float, y: float, z: float) -> pin.SE3:
    return pin.SE3(np.eye(3), np.array([x, y, z]))


def mdh_tool0(q: np.ndarray, side: str) -> pin.SE3:
    """tool0 pose in yumi_body from the RoboDK MDH table (YUMI.md section 5 alignment).

    MDH frame 1 = ORU joint-1 frame x Rz(q1) x Rz(pi) x Tz(0.100 m), then rows 2..7.
    """
    xyz, rpy = ORU_BASE[side]
    M = pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.array(xyz)) * _rz(q[0]) * _rz(np.pi)
    M = M * _t(0.0, 0.0, 0.100)
    for (alpha, a, d, off), qi in zip(MDH_ROWS, q[1:], strict=True):
        M = M * _rx(alpha) * _t(a, 0.0, 0.0) * _rz(qi + off) * _t(0.0, 0.0, d)
    return M


def test_mdh_table_reproduces_abb_home() -> None:
    # With the IRB 14050 base (d1 = 305 mm) the MDH table gives tool0 = (341.5, 0, 597) mm at
    # q = 0 (RobotStudio: 598 mm with its 306 mm base), tool0 z pointing along base x.
    M = _t(0.0, 0.0, 0.305)
    for alpha, a, d, off in MDH_ROWS:
        M = M * _rx(alpha) * _t(a, 0.0, 0.0) * _rz(off) * _t(0.0, 0.0, d)
    np.testing.assert_allclose(M.translation, [0.3415, 0.0, 0.597], atol=1e-12)
    np.testing.assert_allclose(M.rotation[:, 2], [1.0, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("name", YUMI_FILES)
def test_yumi_matches_mdh(name: str) -> None:
    s = _side(name)
    model, data = _model(name)
    fid = model.getFrameId(f"yumi_tool0_{s}")
    rng = np.random.default_rng(4)
    for q in _random_q(model, rng, 500):
        pin.framesForwardKinematics(model, data, q)
        ref = mdh_tool0(q, s)
        got = data.oMf[fid]
        assert np.linalg.norm(got.translation - ref.translation) < 1e-9
        assert np.linalg.norm(pin.log3(got.rotation.T @ ref.rotation)) < 1e-9


def test_yumi_tcp_offset() -> None:
    model, data = _model("yumi_left.urdf")
    q = _random_q(model, np.random.default_rng(5), 1)[0]
    pin.framesForwardKinematics(model, data, q)
    tool0 = data.oMf[model.getFrameId("yumi_tool0_l")]
    tcp = data.oMf[model.getFrameId("yumi_tcp_l")]
    np.testing.assert_allclose(tool0.actInv(tcp).translation, [0.0, 0.0, 0.1142], atol=1e-12)


def test_yumi_left_right_mirror() -> None:
    ml, dl = _model("yumi_left.urdf")
    mr, dr = _model("yumi_right.urdf")
    q0 = np.zeros(7)
    pin.framesForwardKinematics(ml, dl, q0)
    pin.framesForwardKinematics(mr, dr, q0)
    pl = dl.oMf[ml.getFrameId("yumi_tool0_l")].translation
    pr = dr.oMf[mr.getFrameId("yumi_tool0_r")].translation
    assert pl[1] < 0.0 < pr[1]
    np.testing.assert_allclose(pl * [1, -1, 1], pr, atol=0.01)
    # Every joint origin mirrors too.
    for i in range(1, 8):
        np.testing.assert_allclose(
            dl.oMi[i].translation * [1, -1, 1], dr.oMi[i].translation, atol=0.01
        )


@pytest.mark.parametrize("name", YUMI_FILES)
def test_yumi_effort_holds_gravity(name: str) -> None:
    s = _side(name)
    model, _ = _model(name)
    # Add the rated payload at the TCP (worst case for holding).
    tcp = model.frames[model.getFrameId(f"yumi_tcp_{s}")]
    model.inertias[tcp.parentJoint] = model.inertias[tcp.parentJoint] + pin.Inertia(
        PAYLOAD_MASS, tcp.placement.translation, np.zeros((3, 3))
    )
    data = model.createData()
    rng = np.random.default_rng(6)
    gmax = np.zeros(7)
    for q in _random_q(model, rng, 3000):
        gmax = np.maximum(gmax, np.abs(pin.computeGeneralizedGravity(model, data, q)))
        B = pin.crba(model, data, q)
        # Spare torque for at least 20 rad/s^2 on each joint on its own.
        assert np.all(
            model.effortLimit
            >= np.abs(pin.computeGeneralizedGravity(model, data, q)) + 20.0 * np.diag(B)
        )
    assert np.all(model.effortLimit > 2.0 * gmax), (model.effortLimit, gmax)


def _ik_position(
    model: pin.Model,
    data: pin.Data,
    fid: int,
    target: np.ndarray,
    rng: np.random.Generator,
    restarts: int = 20,
) -> float:
    """Damped least-squares position IK within the joint limits; returns the residual [m]."""
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    best = np.inf
    for k in range(restarts):
        q = np.zeros(model.nq) if k == 0 else lo + (hi - lo) * rng.random(model.nq)
        for _ in range(200):
            pin.framesForwardKinematics(model, data, q)
            err = target - data.oMf[fid].translation
            if np.linalg.norm(err) < 1e-7:
                return float(np.linalg.norm(err))
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            q = np.clip(q + J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), err), lo, hi)
        pin.framesForwardKinematics(model, data, q)
        best = min(best, float(np.linalg.norm(target - data.oMf[fid].translation)))
    return best


def test_yumi_left_workspace() -> None:
    model, data = _model("yumi_left.urdf")
    fid = model.getFrameId("yumi_tool0_l")
    rng = np.random.default_rng(7)
    pin.framesForwardKinematics(model, data, np.zeros(7))
    p0 = data.oMf[fid].translation.copy()
    np.testing.assert_allclose(p0, [0.56776, -0.00414, 0.41434], atol=1e-5)
    assert _ik_position(model, data, fid, np.array([0.4, 0.1, 0.5]), rng) < 1e-6
    for _ in range(20):
        v = rng.normal(size=3)
        assert _ik_position(model, data, fid, p0 + 0.1 * v / np.linalg.norm(v), rng) < 1e-6


def test_generated_files_up_to_date() -> None:
    gen = _load_module("_test_make_robot_urdfs", TOOLS / "make_robot_urdfs.py")
    files = gen.generate()
    assert set(files) == {*YUMI_FILES, "planar2.urdf"}
    for fname, text in files.items():
        assert (ROBOTS / fname).read_text() == text, f"{fname} is stale: rerun the tool"
    assert gen.ARM_MASS == ARM_MASS
