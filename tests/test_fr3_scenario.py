"""``fr3_impedance``: the Franka Research 3 under op-space SMPC keeps its commanded torque
within what a real Franka accepts, and ``opspace.sim.metrics.torque_steps`` that measures it."""

from __future__ import annotations

import numpy as np
import pytest

from opspace.sim.metrics import TORQUE_STEP_MAX, torque_steps
from opspace.sim.simulate import run_scenario

#: A real Franka aborts a motion (libfranka's controller_torque_discontinuity) when the
#: commanded torque of any joint changes by more than 1 N m from one 1 ms period to the next
#: (the datasheet's dtau_max = 1000 N m/s). The scenario must stay within it BEFORE any rate
#: limiter, on at least 99.9% of the periods: the vendor's bound, not to be loosened.
STEP_MAX = 1.0  # [N m per 1 ms period]
SMOOTH_SHARE = 0.999


def test_torque_steps_closed_form():
    # joint 0 ramps by 0.5 N m per step, joint 1 jumps by +3 then -3 N m once, joint 2 is
    # constant: the steps are 0 -> 1 (0.5, 0, 0), 1 -> 2 (0.5, 3, 0), 2 -> 3 (0.5, 3, 0),
    # 3 -> 4 (0.5, 0, 0)
    tau = np.array([[0.0, 1.0, 2.0],
                    [0.5, 1.0, 2.0],
                    [1.0, 4.0, 2.0],
                    [1.5, 1.0, 2.0],
                    [2.0, 1.0, 2.0]])
    out = torque_steps(tau)
    assert out == {"step_max": 1.0, "steps": 4, "count": 2, "share": 0.5,
                   "max_per_joint": [0.5, 3.0, 0.0], "max": 3.0}
    # a bound above 3 N m: no step over it; below 0.5: every step
    assert torque_steps(tau, 3.0)["count"] == 0  # exactly at the bound is within it
    assert torque_steps(tau, 0.4)["count"] == 4
    # a change of exactly the bound is allowed, a non-finite one never
    assert torque_steps(np.array([[0.0], [1.0], [2.0]]))["count"] == 0
    nan = torque_steps(np.array([[0.0, 0.0], [np.nan, 0.0], [0.0, 0.0]]))
    assert nan["count"] == 2 and nan["share"] == 1.0
    # one sample: no step
    assert torque_steps(np.zeros((1, 7))) == {"step_max": 1.0, "steps": 0, "count": 0,
                                             "share": 0.0, "max_per_joint": [0.0] * 7,
                                             "max": 0.0}
    assert TORQUE_STEP_MAX == STEP_MAX
    with pytest.raises(ValueError, match=r"\(K, n\)"):
        torque_steps(np.zeros(5))


def _check(res, built) -> dict:
    m = res.meta["metrics"]
    assert m["verdict"]["verdict"] == "ok", m["verdict"]
    ts = m["torque_steps"]
    assert ts["step_max"] == STEP_MAX and ts["steps"] == len(res.t) - 1
    # recomputed from the commanded torque (the controller's output, no limiter after it)
    assert ts == torque_steps(res.tau_cmd, STEP_MAX)
    assert 1.0 - ts["share"] >= SMOOTH_SHARE, ts
    # the joint velocities stay within the FR3's limits
    assert np.all(np.abs(res.qd) < built.truth.qd_max)
    # the target is a real move of 10-20 cm, and the arm gets there
    x_d = np.asarray(built.controller.x_d)
    dist = np.linalg.norm(x_d - res.pose[0, :3])
    assert 0.1 <= dist <= 0.2, dist
    # the arm gets there, and tracks its impedance on the way, within C7's 1 cm (measured at
    # the end 1.5-1.6 mm, on the way 2.6-2.8 mm at most: the FR3's dry friction and drive
    # inertia, which the controller's model lacks, within the SMC's boundary layer)
    assert np.linalg.norm(res.pose[-1, :3] - x_d) < 0.01
    assert max(m["tracking"]["max_abs"]) < 0.01, m["tracking"]
    # without chatter: the torque power above 10 Hz at most 10 % on any joint (measured
    # 5.2-5.6 %)
    assert max(m["chattering"]["hf_share"]) < 0.1
    return ts


def test_fr3_impedance_on_the_own_plant_stays_within_the_franka_torque_step():
    res, built = run_scenario("fr3_impedance")
    assert built.truth.name == "fr3" and built.plant.n == 7
    assert res.meta["scenario"]["plant"]["delay"] == 1
    ts = _check(res, built)
    assert ts["count"] == 0 and ts["max"] < 0.1  # measured 0.021 N m


@pytest.mark.parametrize("overrides", [['plant.engine="mujoco"'], ["plant.delay=2"]],
                         ids=["mujoco", "delay2"])
def test_fr3_impedance_on_mujoco_and_a_slower_loop(overrides):
    if "mujoco" in overrides[0]:
        pytest.importorskip("mujoco")
    res, built = run_scenario("fr3_impedance", overrides)
    ts = _check(res, built)
    assert ts["count"] == 0 and ts["max"] < 0.1  # measured 0.021 N m both


def test_a_step_target_would_be_refused_by_a_franka():
    """Why the scenario limits its target's rate: the same move as a step is a step of
    K (x - x_d) in the first period, far beyond 1 N m (measured 105 N m on joint 2)."""
    res, _ = run_scenario("fr3_impedance", ["duration=0.1", "controller.target_v_max=1e3",
                                            "controller.target_a_max=1e6"])
    assert res.meta["metrics"]["torque_steps"]["max"] > 10 * STEP_MAX
