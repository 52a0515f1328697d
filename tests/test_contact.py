"""Contact on the MuJoCo engine: the contact wrench against MuJoCo's own
generalised constraint force, the box geometry against closed forms, the scenario rules,
the wall press against ``K * depth``, the collision detector's time, and (slow) the
wiping's friction against Coulomb's law."""

import numpy as np
import pytest

from opspace.core.errors import ScenarioError
from opspace.plant.contact import Box, penetration
from opspace.robots import ROBOTS, load_robot
from opspace.sim.scenario import load_scenario

pytest.importorskip("mujoco")

Q0 = np.array([0.0, -0.8, 0.0, 0.9, 0.0, 0.0, 0.0])


def test_box_distance_closed_forms():
    b = Box(np.array([1.0, 0.0, 0.0]), np.array([0.1, 0.2, 0.3]), np.eye(3), 0.5)
    d, n = b.signed_distance([0.5, 0.0, 0.0])  # 0.4 m in front of the -x face
    assert d == pytest.approx(0.4) and np.allclose(n, [-1, 0, 0])
    d, n = b.signed_distance([1.4, 0.5, 0.0])  # off the +x,+y edge: sqrt(0.3^2 + 0.3^2)
    assert d == pytest.approx(np.hypot(0.3, 0.3)) and np.allclose(n, [0.5**0.5, 0.5**0.5, 0])
    d, n = b.signed_distance([1.0, 0.0, 0.25])  # inside, 0.05 m under the +z face
    assert d == pytest.approx(-0.05) and np.allclose(n, [0, 0, 1])
    # rotated 90 deg about z: the box's x-axis is the world's y-axis
    r = Box(np.zeros(3), np.array([0.1, 0.2, 0.3]), np.array([[0, -1, 0], [1, 0, 0],
                                                              [0, 0, 1.0]]), 0.5)
    d, n = r.signed_distance([0.0, 0.5, 0.0])
    assert d == pytest.approx(0.4) and np.allclose(n, [0, 1, 0])
    pen, _ = penetration([b], 0.02, np.array([[0.89, 0.0, 0.0], [0.5, 0.0, 0.0]]))
    assert pen == pytest.approx([0.01, -0.38])


def test_contact_wrench_is_mujocos_constraint_force():
    """With the sphere 2 mm into a wall (no joint limit active), ``J^T h`` of the assembled
    contact wrench equals MuJoCo's own generalised constraint force ``qfrc_constraint``: the
    sign, the frame and the moment arm of :func:`contact_wrench` are right."""
    from opspace.plant import MujocoPlant

    model = load_robot("yumi_left", with_friction=False)
    x0 = model.pose(Q0)[:3]
    wall = {"type": "box", "center": [x0[0] + 0.02 - 0.002 + 0.01, 0.1, 0.5],
            "half_size": [0.01, 0.3, 0.3], "friction": 0.5}
    p = MujocoPlant(model, 0.001, urdf=ROBOTS["yumi_left"].urdf_path(), friction=False,
                    obstacles=[wall], ee_radius=0.02, end_stops=False, q0=Q0)
    h = p.wrench_now()
    assert h[0] < -1.0  # the wall pushes the end-effector back (-x), clearly non-zero
    J = model.kinematics(Q0).J
    ref = p.d.qfrc_constraint
    # rounding only: both are MuJoCo's numbers, combined differently
    assert np.allclose(J.T @ h, ref, atol=1e-8 * np.abs(ref).max())
    assert p.events[0]["kind"] == "contact" and p.events[0]["state"] == "start"
    assert p.measure().h == pytest.approx(h)  # the sensor hands the same wrench over


def test_scenario_rules_for_obstacles():
    box = {"type": "box", "center": [0.5, 0, 0.5], "half_size": [0.01, 0.3, 0.3]}
    with pytest.raises(ScenarioError, match="plant.obstacles.*needs plant.engine = mujoco"):
        load_scenario("default", ["plant.engine=\"own\"",
                                  f"plant.obstacles=[{{type=\"box\", center={box['center']}, "
                                  f"half_size={box['half_size']}}}]"])
    with pytest.raises(ScenarioError, match=r"plant.obstacles\[0\].half_size"):
        load_scenario("contact_wall_press", ["plant.obstacles=[{type=\"box\", "
                                             "center=[0.5, 0, 0.5], half_size=[0, 1, 1]}]"])
    with pytest.raises(ScenarioError, match=r"plant.obstacles\[0\].type"):
        load_scenario("contact_wall_press", ["plant.obstacles=[{type=\"cone\"}]"])
    with pytest.raises(ScenarioError, match="plant.ee_radius"):
        load_scenario("contact_wall_press", ["plant.ee_radius=-0.1"])
    with pytest.raises(ScenarioError, match="plant.ee_radius.*needs plant.engine = mujoco"):
        load_scenario("default", ["plant.ee_radius=0.02"])
    with pytest.raises(ScenarioError, match=r"plant.obstacles\[0\].center.*finite"):
        load_scenario("contact_wall_press", ["plant.obstacles=[{type=\"box\", "
                                             "center=[nan, 0, 0], half_size=[1, 1, 1]}]"])
    with pytest.raises(ScenarioError, match=r"plant.obstacles\[0\].colour.*unknown key"):
        load_scenario("contact_wall_press", ["plant.obstacles=[{type=\"box\", center=[0, 0, "
                                             "0], half_size=[1, 1, 1], colour=1}]"])
    # obstacles without the end-effector's collision sphere: nothing would touch them
    with pytest.raises(ScenarioError, match="plant.ee_radius.*> 0 with plant.obstacles"):
        load_scenario("contact_wall_press", ["plant.ee_radius=0.0"])
    data = load_scenario("contact_wall_press").data["plant"]
    assert data["obstacles"][0]["euler"] == [0.0, 0.0, 0.0]  # the default filled in


def test_wall_press_force_is_K_depth():
    """The catalogue's wall press (K = 300 N/m, depth 10 mm): the steady normal force of
    MuJoCo's contact is ``K depth`` within 5% (the issue's bound; the soft contact's
    0.06 mm penetration costs 0.6%), the impedance's own law ``K (x - x_d)`` at the
    position reached within 1% (the controller enforces it with the measured force; the
    rest is the 0.5 s mean's transient), no ripple in steady contact (std < 1% of the
    force: no chattering), and one contact start (no bounce)."""
    from opspace.studies.contact_study import wall_press

    r = wall_press(overrides=["duration=1.3"], window=0.4)
    assert r["success"]
    assert r["force_expected"] == pytest.approx(3.0)  # K 300 N/m x 10 mm: the geometry
    assert r["force_error"] < 0.05
    assert r["force_law_error"] < 0.01
    assert r["force_std"] < 0.01 * r["force_expected"]
    assert r["contact_starts"] == 1
    assert 0 < r["penetration_steady"] < 0.1 * r["depth"]


def test_collision_is_detected_soon_and_only_after_contact():
    """An unexpected wall in a free motion (exact model, no wrench sensor): the detector
    (5 N on the momentum observer's force, K_O = 50 1/s) fires within 20 ms of the first
    contact (the impact at ~0.4 m/s gives tens of newtons at once: the observer's lag
    ``1/K_O`` = 20 ms bounds the time to a force well above the threshold), never before
    it; without the wall the same motion raises no alarm."""
    from opspace.studies.contact_study import collision_detection

    r = collision_detection(overrides=["duration=0.3"])
    assert r["first_contact"] is not None and not r["false_alarm"]
    assert r["delay"] is not None and 0 <= r["delay"] <= 0.020
    free = collision_detection(overrides=["duration=0.3", "plant.obstacles=[]"])
    assert free["first_contact"] is None and free["detected"] is None


def test_wiping_keeps_the_normal_force_and_coulombs_friction():
    """Sliding 100 mm along the table pressing 10 mm deep (K = 300 N/m, mu = 0.5): while it
    slides, the normal force stays within 25% of ``K depth`` (a wiping tolerance: the
    friction force, half the press, acts through the arm's coupled inertia and the
    controller's 10% model error), the contact is never lost after its first 0.1 s, and
    MuJoCo's tangential force is Coulomb's ``mu f_n`` (median ratio within 5%: the
    elliptic cone makes it exact in sliding)."""
    from opspace.studies.contact_study import wiping

    r = wiping(overrides=["duration=1.0"])
    assert r["success"]
    assert r["sliding_time"] > 0.2 and r["slid"] > 0.08  # it did slide (most of 100 mm)
    assert r["force_band"] < 0.25
    assert r["contact_ends_after_settle"] == 0
    assert r["friction_ratio"] == pytest.approx(r["mu"], rel=0.05)


THESIS_PLANT = ("contact_wall_press_thesis_plant", "contact_wiping_thesis_plant")


def test_contact_holds_under_the_thesis_plant():
    """Under the thesis's plant (a 2-step torque delay, joint friction with a 5% model
    error, compensated) the wall press settles to one contact (no start 0.2 s or more after
    the first) with a force std below 5% of its mean and its mean ``K depth`` within 5%;
    the wiping keeps its contact while it slides (no re-contact, no loss after settling)
    with a normal force std below 5% of its mean."""
    from opspace.studies.contact_study import wall_press, wiping

    w = wall_press(THESIS_PLANT[0], overrides=["duration=1.3"], window=0.4)
    assert w["success"] and w["contact_starts_late"] == 0
    assert w["force_std"] < 0.05 * w["force_steady"]
    assert w["force_error"] < 0.05
    r = wiping(THESIS_PLANT[1], overrides=["duration=1.0"])
    assert r["success"] and r["sliding_time"] > 0.2 and r["slid"] > 0.08
    assert r["contact_starts_late"] == 0 and r["contact_ends_after_settle"] == 0
    assert r["force_std"] < 0.05 * r["force_mean"]


def test_in_contact_the_delay_prediction_is_what_chatters():
    """The explanation the thesis-plant scenarios give, measured: the same wall press with
    the delay prediction back (``euler``) and the thesis's compensation (at the predicted
    velocity) re-contacts again and again; with the prediction but no compensation the
    contact holds but rings, its force std over 10x the no-prediction run's."""
    from opspace.studies.contact_study import wall_press

    def run(*sets):
        return wall_press(THESIS_PLANT[0], overrides=["duration=1.3", *sets], window=0.4)

    base = run()
    thesis = run('controller.prediction="euler"', 'controller.friction_velocity="model"')
    assert thesis["contact_starts_late"] > 10
    ringing = run('controller.prediction="euler"', "controller.friction_compensation=false")
    assert ringing["contact_starts_late"] == 0
    assert ringing["force_std"] > 10 * base["force_std"]
