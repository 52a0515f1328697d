"""More arms: frozen joints (``robot.freeze``, a Pinocchio reduced model) and the arms of
the ``example-robot-data`` package (Franka Panda, Universal Robots UR5, UFACTORY xArm 7) with
a catalogue scenario each that the default operational-space controller tracks without chatter."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from opspace.core.errors import ModelError, ScenarioError
from opspace.core.model import RobotModel
from opspace.robots import ROBOTS, external, load_robot, start_configuration
from opspace.sim.metrics import high_frequency_share
from opspace.sim.scenario import Scenario, load_scenario
from opspace.sim.simulate import run_scenario

PLANAR2_URDF = Path(__file__).resolve().parents[1] / "src/opspace/robots/planar2.urdf"
YUMI_URDF = Path(__file__).resolve().parents[1] / "src/opspace/robots/yumi_left.urdf"
FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]
PANDA_READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
UR5_HOME = [0.0, -1.571, 1.571, -1.571, -1.571, 0.0]
XARM7_READY = [0.0, -0.5, 0.0, 0.8, 0.0, 1.3, 0.0]
START = {"panda": PANDA_READY, "ur5": UR5_HOME, "xarm7": XARM7_READY}

#: new robots -> (catalogue scenario, number of joints after the default freeze)
NEW = {"panda": ("panda_smpc", 7), "ur5": ("ur5_smpc", 6), "xarm7": ("xarm7_smpc", 7)}

#: Same rigid-body algorithms on a tree whose frozen bodies are merged into their parents:
#: the results differ by round-off only. Entries are O(0.01-10) [kg m^2, N m, m]; 1e-10 is
#: ~1e5 times double precision at that size and far below any physical difference (a
#: frozen joint placed wrongly by 1 mrad changes them by ~1e-3).
EXACT = 1e-10


def _free_frozen(full: RobotModel, red: RobotModel):
    """Indices (into the full model's joints) of the free and the frozen joints."""
    names = full.joint_names
    free = [names.index(j) for j in red.joint_names]
    frozen = [names.index(j) for j in red.frozen]
    return np.array(free), np.array(frozen)


def _full_q(full, red, free, frozen, q_free):
    q = np.zeros(full.n)
    q[free] = q_free
    q[frozen] = [red.frozen[full.joint_names[i]] for i in frozen]
    return q


FREEZE_CASES = [
    # the Panda's fingers (two prismatic joints at the end of the chain), half open
    ("panda", FINGERS, [0.01, 0.03]),
    # a YuMi joint inside the chain (the third, ABB axis 7) and the last one (axis 6)
    ("yumi_left", ["yumi_joint_7_l", "yumi_joint_6_l"], [0.4, -1.0]),
]


@pytest.mark.parametrize("name, freeze, values", FREEZE_CASES,
                         ids=[c[0] for c in FREEZE_CASES])
def test_frozen_dynamics_equal_the_full_models_free_block(name, freeze, values):
    """Independent check, no closed form: Pinocchio on the *full* model at
    q_full = (q_free, frozen values), restricted to the free joints (qd and qdd of the frozen
    joints zero), against the reduced model built by ``pin.buildReducedModel``."""
    full = load_robot(name, freeze=[])
    red = full.with_frozen_joints(freeze, values)
    assert red.n == full.n - len(freeze)
    assert red.frozen == dict(zip(freeze, values, strict=True))
    free, frozen = _free_frozen(full, red)
    m, d = full.model, full.model.createData()
    fid = m.getFrameId(full.ee_frame)
    rng = np.random.default_rng(8)
    for _ in range(20):
        q = rng.uniform(np.maximum(red.q_min, -2.5), np.minimum(red.q_max, 2.5))
        qd = rng.uniform(-1.0, 1.0, red.n)
        qf = _full_q(full, red, free, frozen, q)
        qdf = np.zeros(full.n)
        qdf[free] = qd
        M = pin.crba(m, d, qf)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(red.mass_matrix(q), M[np.ix_(free, free)], atol=EXACT)
        g = pin.computeGeneralizedGravity(m, d, qf)
        np.testing.assert_allclose(red.gravity(q), g[free], atol=EXACT)
        nle = pin.nonLinearEffects(m, d, qf, qdf)
        np.testing.assert_allclose(red.nonlinear_effects(q, qd), nle[free], atol=EXACT)
        J = pin.computeFrameJacobian(m, d, qf, fid, pin.LOCAL_WORLD_ALIGNED)
        kin = red.kinematics(q, qd)
        np.testing.assert_allclose(kin.J, J[:, free], atol=EXACT)
        pin.framesForwardKinematics(m, d, qf)
        np.testing.assert_allclose(kin.p, d.oMf[fid].translation, atol=EXACT)
        np.testing.assert_allclose(kin.R, d.oMf[fid].rotation, atol=EXACT)


def test_frozen_model_keeps_limits_friction_and_makes_a_belief():
    full = load_robot("yumi_left")
    red = full.with_frozen_joints(["yumi_joint_7_l"], [0.4])
    free, _ = _free_frozen(full, red)
    assert red.joint_names == [full.joint_names[i] for i in free]
    assert red.ee_frame == full.ee_frame and red.name == full.name
    for attr in ("q_min", "q_max", "qd_max", "effort_max"):
        np.testing.assert_array_equal(getattr(red, attr), getattr(full, attr)[free], attr)
    for f in ("tc", "ts", "a", "kv", "eta", "q0", "qd_th"):
        np.testing.assert_array_equal(getattr(red.friction_params, f),
                                      getattr(full.friction_params, f)[free], f)
    q = np.array([0.1, -0.5, 0.3, 0.2, 0.4, -0.3])
    qd = np.array([0.2, -0.1, 0.05, 0.3, -0.2, 0.1])
    np.testing.assert_allclose(red.friction_torque(q, qd),
                               full.friction_torque(np.insert(q, 2, 0.4),
                                                    np.insert(qd, 2, 0.0))[free], atol=0)
    # the controller's belief (RobotModel.perturbed) works on the reduced model
    belief = red.perturbed(n_scale=0.9, mass_scale=1.1, friction_scale=0.95)
    assert belief.n == 6 and belief.model is not red.model
    np.testing.assert_allclose(belief.mass_matrix(q), 1.1 * red.mass_matrix(q), rtol=1e-12)
    np.testing.assert_allclose(belief.gravity(q), 0.9 * 1.1 * red.gravity(q), rtol=1e-12)
    np.testing.assert_allclose(belief.friction_torque(q, qd),
                               0.95 * red.friction_torque(q, qd), rtol=1e-12)
    # freezing nothing is the same model
    same = full.with_frozen_joints([], [])
    assert same.n == full.n and same.frozen == {}


@pytest.mark.parametrize("freeze, values, words", [
    (["nope"], [0.0], "unknown joint"),
    (FINGERS, [0.0], "2 values"),
    (FINGERS, [0.0, 0.05], "limits"),
    ([FINGERS[0], FINGERS[0]], [0.0, 0.0], "twice"),
])
def test_with_frozen_joints_refuses_bad_input(freeze, values, words):
    full = load_robot("panda", freeze=[])
    with pytest.raises(ModelError, match=words):
        full.with_frozen_joints(freeze, values)


def test_at_least_two_joints_stay_free():
    """A one-joint model is refused (RobotModel's kinematics needs n >= 2: Pinocchio hands a
    6 x 1 Jacobian back as a vector)."""
    full = load_robot("planar2")
    for freeze in (["joint1"], ["joint1", "joint2"]):
        with pytest.raises(ModelError, match="at least 2"):
            full.with_frozen_joints(freeze, [0.0] * len(freeze))


# -- scenarios ---------------------------------------------------------------------------

def _error(overrides, name="panda_smpc") -> ScenarioError:
    with pytest.raises(ScenarioError) as exc:
        load_scenario(name, overrides)
    assert "\n" not in str(exc.value)
    return exc.value


def test_scenario_freeze_defaults_and_overrides():
    d = load_scenario("panda_smpc").data["robot"]
    assert d["freeze"] == FINGERS and d["freeze_q"] == [0.0, 0.0]  # fingers closed
    assert d["q0"] == PANDA_READY
    b = load_scenario("panda_smpc", ["duration=0.01"]).build()
    assert b.truth.n == b.belief.n == 7 and b.plant.n == 7
    # freezing nothing gives the 9-joint arm, its start pose extended by the fingers at 0
    d9 = load_scenario("panda_smpc", ["robot.freeze=[]"]).data["robot"]
    assert d9["freeze"] == [] and d9["freeze_q"] == [] and d9["q0"] == [*PANDA_READY, 0, 0]
    # freezing a joint of the arm: its default is its start-pose value
    d6 = load_scenario("panda_smpc", ['robot.freeze=["panda_joint7", '
                                      '"panda_finger_joint1", "panda_finger_joint2"]']
                       ).data["robot"]
    assert d6["freeze_q"] == [0.785, 0.0, 0.0] and d6["q0"] == PANDA_READY[:6]
    # the YuMi scenarios freeze nothing
    assert load_scenario("fig4_1_smpc_uncertain").data["robot"]["freeze"] == []
    # a URDF by path can freeze its joints too; its start pose is 0 clipped to the limits
    sc = Scenario({"robot": {"urdf": str(YUMI_URDF), "ee_frame": "yumi_tool0_l",
                             "freeze": ["yumi_joint_7_l"], "freeze_q": [0.3]},
                   "controller": {"type": "inverse_dynamics", "q_final": [0.1] * 6}})
    assert sc.data["robot"]["q0"] == [0.0] * 6
    assert sc.build().truth.frozen == {"yumi_joint_7_l": 0.3}


def test_scenario_round_trips_through_show(tmp_path):
    sc = load_scenario("panda_smpc")
    p = tmp_path / "s.toml"
    p.write_text(sc.to_toml())
    assert load_scenario(str(p)).data == sc.data


@pytest.mark.parametrize("overrides, field, words", [
    (['robot.freeze=["panda_joint9"]'], "robot.freeze",
     "known joints: panda_joint1, panda_joint2"),
    (['robot.freeze=["panda_joint1", "panda_joint1"]'], "robot.freeze", "twice"),
    (["robot.freeze=3"], "robot.freeze", "list of joint names"),
    (['robot.freeze=["panda_joint1", 2]'], "robot.freeze", "list of joint names"),
    (["robot.freeze_q=[0.0]"], "robot.freeze_q", "expected 2 values"),
    (["robot.freeze_q=[0.0, 0.05]"], "robot.freeze_q", "limits"),
    (["robot.freeze_q=[0.0, nan]"], "robot.freeze_q", "finite"),
    (["robot.freeze=[]", "robot.q0=[0, -0.785, 0, -2.356, 0, 1.571, 0.785]"], "robot.q0",
     "expected 9 values"),
])
def test_bad_freeze_is_a_one_line_error_naming_the_field(overrides, field, words):
    err = _error(overrides)
    assert err.field == field, str(err)
    assert words in str(err)


def test_missing_package_is_a_one_line_error(monkeypatch):
    def missing():
        raise ModelError("needs the example-robot-data package: pip install "
                         "example-robot-data")

    monkeypatch.setattr(external, "example_robot_data_dir", missing)
    err = _error([])
    assert err.field == "robot.name" and "pip install example-robot-data" in str(err)


def test_example_robot_data_is_found_without_its_python_module(monkeypatch):
    # the cmeel wheel has no Python module; the lookup goes through the distribution's files
    path = external.example_robot_data_dir()
    assert (path / "panda_description" / "urdf" / "panda.urdf").is_file()
    monkeypatch.setattr(external, "_from_distribution", lambda: None)
    assert external.example_robot_data_dir() == path  # found again on sys.path (cmeel.prefix)


# -- the new robots ----------------------------------------------------------------------

#: Manufacturer limits: Franka Emika Panda datasheet ("Robot and interface specifications"):
#: position [rad], velocity [rad/s], torque [N m]. UR5 (CB3) datasheet: +-360 deg on every
#: joint, 180 deg/s (the ROS description rounds it up to 3.15 and 3.2 rad/s), torque
#: 150 N m (joints 1-3) / 28 N m (wrists).
DATASHEET = {
    "panda": (
        [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973],
        [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
        [2.175] * 4 + [2.61] * 3,
        [87.0] * 4 + [12.0] * 3,
    ),
    # (the ROS description limits the elbow to +-180 deg, as UR's own software does against
    # self-collision)
    "ur5": ([-2 * np.pi] * 2 + [-np.pi] + [-2 * np.pi] * 3,
            [2 * np.pi] * 2 + [np.pi] + [2 * np.pi] * 3, [np.pi] * 6,
            [150.0] * 3 + [28.0] * 3),
    # xArm 7 user manual: J1, J3, J5, J7 +-360 deg, J2 -118..120, J4 -11..225, J6 -97..180
    # deg, 180 deg/s; it prints no joint torques (the URDF's 50/30/20 N m are checked > 0)
    "xarm7": (np.radians([-360, -118, -360, -11, -360, -97, -360]),
              np.radians([360, 120, 360, 225, 360, 180, 360]), [np.pi] * 7, None),
}


@pytest.mark.parametrize("name", list(NEW))
def test_new_robot_limits_start_pose_and_frame(name):
    spec = ROBOTS[name]
    model = load_robot(name)
    assert model.n == NEW[name][1]
    assert model.ee_frame == spec.ee_frame and model.friction_params is None
    lo, hi, vel, eff = DATASHEET[name]
    # the URDF's limits are the datasheet's (to the URDFs' 3-4 printed decimals, e.g. the
    # xArm's -2.059 for -118 deg; velocity: the URDFs round 180 deg/s to 3.14 (xArm) and
    # 3.15 or 3.2 (UR5), within 0.06 rad/s)
    np.testing.assert_allclose(model.q_min, lo, atol=1e-3)
    np.testing.assert_allclose(model.q_max, hi, atol=1e-3)
    np.testing.assert_allclose(model.qd_max, vel, atol=0.06)
    if eff is not None:
        np.testing.assert_allclose(model.effort_max, eff, atol=0)
    assert np.all(np.isfinite(model.effort_max)) and np.all(model.effort_max > 0)
    q0 = start_configuration(name, model)
    assert q0.tolist() == START[name]
    # away from the limits: 0.3 rad keeps the joint-limit QP bounds (margin 0.02 rad and a
    # braking distance qd^2 / (2 qdd_max) ~ 0.1 rad at 2 rad/s) inactive at the start
    assert np.min(np.minimum(q0 - model.q_min, model.q_max - q0)) > 0.3
    # away from singularities: the default scenarios track position (3 rows) and hold the
    # orientation (3 rows), so the full 6 x n Jacobian must have full rank with room to
    # spare; the YuMi's own start is singular in orientation (its smallest value ~1e-16)
    sv = np.linalg.svd(model.kinematics(q0).J, compute_uv=False)
    assert sv.min() > 0.15, sv
    # gravity at the start uses at most half of any joint's torque
    assert np.all(np.abs(model.gravity(q0)) < 0.5 * model.effort_max)


def test_panda_without_freeze_is_the_nine_joint_arm():
    full = load_robot("panda", freeze=[])
    assert full.n == 9 and full.joint_names[-2:] == FINGERS
    assert load_robot("panda").frozen == dict.fromkeys(FINGERS, 0.0)


#: C7's bound for the YuMi: the op-space controller under N_hat = 0.9 N keeps the impedance
#: error of a 10-20 cm move within 1 cm ("grows only slightly"; the YuMi measures 3.1 mm).
TRACKING_BOUND = 0.01
#: A chattering joint has nearly all its torque power above 10 Hz (the issue: 99% on the
#: 9-joint Panda's fingers); a smooth one has most of it in the move, below 10 Hz. Over the
#: whole run even a smooth torque has some power above 10 Hz: the step of the target at
#: t = 0 and the jump the FFT sees from the last sample back to the first are broadband,
#: and on a joint whose torque hardly varies (UR5 wrist 1: std 0.013 N m) they make up a
#: large share (measured 0.42). Bound over the run: less than half, on every joint.
HF_BOUND = 0.5
#: After the first 0.5 s (the onset transient gone) the same share measures <= 0.10 on
#: every joint of the three robots (UR5 wrist 2); a chattering joint keeps ~100% (the
#: 9-joint Panda: fingers 1.0, and through them joints 1 and 5 0.99 and 1.0). Bound: 0.25.
HF_BOUND_SETTLED = 0.25


@pytest.mark.parametrize("name", list(NEW))
def test_default_controller_tracks_each_new_robot_without_chatter(name):
    scenario, n = NEW[name]
    res, built = run_scenario(scenario)
    m = res.meta["metrics"]
    assert m["verdict"]["verdict"] == "ok", m["verdict"]
    assert built.truth.n == n
    # the target is a real move: 10-20 cm from the start
    x_d = np.asarray(built.controller.x_d)
    dist = np.linalg.norm(x_d - res.pose[0, :3])
    assert 0.1 <= dist <= 0.2, dist
    assert np.linalg.norm(res.pose[-1, :3] - res.pose[0, :3]) > 0.5 * dist  # it moved
    assert max(m["tracking"]["max_abs"]) < TRACKING_BOUND, m["tracking"]["max_abs"]
    hf = m["chattering"]["hf_share"]
    assert len(hf) == n and max(hf) < HF_BOUND, hf
    settled = high_frequency_share(res.tau_cmd[res.t >= 0.5], res.Ts, 10.0)
    assert settled.max() < HF_BOUND_SETTLED, settled


def test_frozen_fingers_stop_the_chatter():
    """The issue's observation, reproduced and removed: the 9-joint Panda's finger torques
    are >= 90% above 10 Hz; with them frozen, no joint of the same run chatters."""
    res, _ = run_scenario("panda_smpc", ["duration=1.0", "robot.freeze=[]"])
    hf = res.meta["metrics"]["chattering"]["hf_share"]
    assert min(hf[7:]) > 0.9, hf
    res, _ = run_scenario("panda_smpc", ["duration=1.0"])
    assert max(res.meta["metrics"]["chattering"]["hf_share"]) < HF_BOUND


@pytest.mark.parametrize("attr, bad", [("velocity", "0"), ("effort", "0")])
def test_a_urdf_without_usable_limits_is_refused(tmp_path, attr, bad):
    """A zero velocity or effort limit would clip every torque to 0 or size the end stops
    from nothing: refused with the joint named, unless that joint is frozen."""
    text = PLANAR2_URDF.read_text()
    head, sep, tail = text.partition('name="joint2"')
    tail = re.sub(rf'{attr}="[^"]*"', f'{attr}="{bad}"', tail, count=1)
    p = tmp_path / "bad_limits.urdf"
    p.write_text(head + sep + tail)
    base = {"urdf": str(p), "ee_frame": "ee", "q0": [0.0, 0.0]}
    with pytest.raises(ScenarioError) as exc:
        Scenario({"robot": base, "controller": {"type": "gravity_compensation"}})
    assert exc.value.field == "robot.urdf" and "joint2 without usable limits" in str(exc.value)
