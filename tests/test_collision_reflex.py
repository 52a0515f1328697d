"""The collision reflex in the loop (:class:`opspace.control.collision_reflex.CollisionReflex`,
scenario section ``[collision]``): the detector's per-joint threshold against the observer's
closed-form rise, the reaction within 10 ms of the first contact in ``contact_collision``, no
false alarm in a free motion with the thesis's model error, and bad input as one line.

Reference for the detection time: an arm held still (``qd = 0``) with a constant external
torque ``F`` on one joint; the momentum observer's residual (``r = K_O (p - p0 - int (tau +
C^T qd - g + r) dt)``, its integral by explicit Euler) then rises as ``r_k = F (1 - (1 - K_O
Ts)^k)`` towards ``F (1 - exp(-K_O t))``: the first sample over the threshold is computed
from that closed form, independently of the observer's code.
"""

import math

import numpy as np
import pytest

from opspace.control.collision_detector import CollisionDetector
from opspace.core.errors import ScenarioError
from opspace.robots import load_robot
from opspace.sim.scenario import load_scenario
from opspace.sim.simulate import run_scenario
from opspace.sim.verdict import assess

#: the issue's bound: a collision reacted to within 10 ms of the first contact
REACTION_MAX = 0.010


def _first_over(F, thr, K_O, Ts):
    """The first sample k whose residual is over ``thr`` (the observer's discrete rise)."""
    k = 0
    while True:
        k += 1
        if F * (1.0 - (1.0 - K_O * Ts) ** k) > thr:
            return k


@pytest.mark.parametrize("joint, F", [(1, 3.0), (3, 1.5), (6, 0.5)])
def test_a_joint_torque_step_is_detected_when_the_residual_crosses_the_threshold(joint, F):
    m = load_robot("yumi_left").replace(friction=None)
    q = np.array([0.2, -0.5, 0.1, 0.6, -0.3, 0.4, 0.1])
    Ts, K_O, thr, dwell = 1e-3, 50.0, 0.2, 2
    det = CollisionDetector(m, K_O=K_O, bias_time=0.0, dwell=dwell, joint_threshold=thr)
    z = np.zeros(7)
    det.reset(0.0, q, z)
    g = m.inverse_dynamics(q, z, z)
    ext = np.zeros(7)
    ext[joint] = F
    # the arm held still: the motors' torque plus the external one balance gravity
    t, k = 0.0, 0
    det.update(Ts, q, z, g, Ts)  # the bias sample (bias_time 0: zero bias)
    while det.detected is None and k < 2000:
        k += 1
        t = (k + 1) * Ts
        det.update(t, q, z, g - ext, Ts)
    expected = _first_over(F, thr, K_O, Ts) + dwell - 1
    assert k == expected, (k, expected)
    assert det.events[0]["joint"] == joint + 1
    # and the continuous rise's time, within the samples the discretisation shifts it
    assert abs(k * Ts - (-math.log(1 - thr / F) / K_O)) < (dwell + 2) * Ts


def test_the_threshold_must_be_positive_per_joint():
    m = load_robot("yumi_left")
    with pytest.raises(ValueError, match="joint_threshold"):
        CollisionDetector(m, joint_threshold=[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0])


@pytest.fixture(scope="module")
def collision():
    res, built = run_scenario("contact_collision")
    return res, built


def _first_contact(res):
    starts = [e["t"] for e in res.meta["events"] if e.get("kind") == "contact"
              and e.get("state") == "start"]
    return starts[0] if starts else None


def test_contact_collision_reacts_within_10_ms_and_ends_ok(collision):
    res, built = collision
    t_contact = _first_contact(res)
    hits = [e for e in res.meta["events"] if e.get("kind") == "collision"]
    assert t_contact is not None and len(hits) == 1
    assert hits[0]["reaction"] == "compliant" and built.controller.reacted == hits[0]["t"]
    assert 0.0 <= hits[0]["t"] - t_contact <= REACTION_MAX
    react = res.signals["reacting"][:, 0]
    k = int(np.flatnonzero(react)[0])
    assert res.t[k] == hits[0]["t"] and np.all(react[k:] == 1.0)  # latched, from that step
    v = assess(res, res.meta["metrics"])
    assert v["verdict"] == "ok" and v["exit_code"] == 0, v
    # it yields: no contact after the first lets go
    assert [e for e in res.meta["events"] if e.get("kind") == "contact"
            and e.get("state") == "start"] == [e for e in res.meta["events"]
                                                if e.get("kind") == "contact"
                                                and e.get("state") == "start"][:1]


def test_without_the_reflex_the_arm_pushes_on_into_its_end_stops():
    res, _ = run_scenario("contact_collision", ['collision.reaction="none"'])
    v = assess(res, res.meta["metrics"])
    assert v["verdict"] == "limits_hit" and v["exit_code"] == 5, v
    assert not [e for e in res.meta["events"] if e.get("kind") == "collision"]


def test_the_hold_reaction_stops_the_arm_where_it_was():
    res, built = run_scenario("contact_collision", ['collision.reaction="hold"',
                                                    "duration=0.6"])
    t_hit = built.controller.reacted
    assert t_hit is not None and t_hit - _first_contact(res) <= REACTION_MAX
    k = int(np.searchsorted(res.t, t_hit))
    late = res.t >= t_hit + 0.3
    # the hand held where it was, within the wall's few mm of contact compliance [m]
    assert np.abs(res.pose[k:, :3] - res.pose[k, :3]).max() < 3e-3
    # the arm's joints at rest (measured: the light wrist joints 6-7 keep ringing at up to
    # ~0.13 rad/s against the contact under the hold's PD, so they are not asserted)
    assert np.abs(res.qd[late, :5]).max() < 0.05


def test_no_false_alarm_in_a_free_motion_with_the_thesis_model_error():
    res, built = run_scenario("contact_collision", ["plant.obstacles=[]", "model.n_scale=0.9",
                                                    "duration=0.6"])
    assert built.controller.reacted is None
    assert np.abs(res.signals["tau_ext"]).max() < 1.0  # the scenario's threshold


@pytest.mark.parametrize("override, words", [
    ('collision.reaction="stop"', "collision.reaction = 'stop'"),
    ("collision.threshold=-1.0", "collision.threshold = "),
    ("collision.threshold=[1.0, 2.0]", "collision.threshold = "),
    ("collision.dwell=0", "collision.dwell = 0"),
])
def test_bad_collision_settings_are_one_line_errors(override, words):
    with pytest.raises(ScenarioError) as e:
        load_scenario("contact_collision", [override])
    msg = str(e.value)
    assert "\n" not in msg and words in msg, msg
