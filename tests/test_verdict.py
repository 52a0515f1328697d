"""The run verdict (opspace.sim.verdict): each verdict from what happened, the most severe wins,
the lost-control command is not `ok`, the default scenario is."""

import numpy as np
import pytest
from conftest import run_cached

from opspace.sim import verdict as V
from opspace.sim.metrics import compute_metrics
from opspace.sim.result import Result


def fake(K=100, n=3, events=(), q=None, err=0.0, coordinate="task", constraints=None):
    """A Result of K steps whose tracking error is ``err`` on every coordinate."""
    t = np.arange(K) * 1e-3
    q = np.zeros((K, n)) if q is None else q
    pose = np.zeros((K, 6))
    meta = {"Ts": 1e-3, "events": list(events), "joint_names": [f"j{i}" for i in range(n)],
            "joint_limits": [[-1.0] * n, [1.0] * n], "reference_coordinate": coordinate,
            "reference_idx": [0, 1, 2], "reference_names": (["x", "y", "z"] if coordinate ==
                                                            "task" else ["j0", "j1", "j2"])}
    if constraints:
        meta["constraints"] = constraints
    z = np.zeros((K, n))
    res = Result(t=t, q=q, qd=z, tau_cmd=z, tau_m=z, pose=pose, wrench=np.zeros((K, 6)),
                 ctrl_time=np.zeros(K), meta=meta)
    src = pose[:, :3] if coordinate == "task" else q[:, :3]
    res.reference["x_ref"] = src - err
    return res


def verdict_of(res):
    m = compute_metrics(res)
    return m["verdict"]


def test_a_quiet_run_is_ok_with_exit_code_0():
    v = verdict_of(fake())
    assert v == {"verdict": "ok", "reasons": [], "expected": True, "exit_code": 0}


def test_a_scenario_expecting_a_failure_exits_0_on_it_and_7_on_ok():
    """``expect`` names the verdicts a scenario shows on purpose: one of them exits 0, an
    ``ok`` it did not expect exits 7, any other failure keeps its own code."""
    res = fake(events=[{"t": 0.05, "kind": "non_finite_state"}])
    res.meta["scenario"] = {"expect": ["diverged", "limits_hit"]}
    v = verdict_of(res)
    assert (v["verdict"], v["expected"], v["exit_code"]) == ("diverged", True, 0)
    quiet = fake()
    quiet.meta["scenario"] = {"expect": ["limits_hit"]}
    v = verdict_of(quiet)
    assert (v["verdict"], v["expected"], v["exit_code"]) == ("ok", False, V.UNEXPECTED_OK)
    assert V.exit_code("tracking_lost", ["limits_hit"]) == V.EXIT_CODES["tracking_lost"]
    assert V.exit_code("ok") == 0 and V.exit_code("limits_hit") == 5
    assert V.UNEXPECTED_OK not in V.EXIT_CODES.values() and V.UNEXPECTED_OK != 2


@pytest.mark.parametrize(("event", "expected"), [
    ({"t": 0.05, "kind": "error", "detail": "ZeroDivisionError: x"}, "error"),
    ({"t": 0.05, "kind": "interrupted"}, "interrupted"),
    ({"t": 0.05, "kind": "non_finite_state"}, "diverged"),
    ({"t": 0.05, "kind": "non_finite_torque"}, "diverged"),
    ({"t": 0.05, "kind": "end_stop", "joint": 1, "side": "upper", "q": 1.03}, "limits_hit"),
])
def test_events_give_their_verdict(event, expected):
    v = verdict_of(fake(events=[event]))
    assert v["verdict"] == expected and v["exit_code"] == V.EXIT_CODES[expected]
    assert len(v["reasons"]) == 1 and "0.050" in v["reasons"][0]


def test_position_limit_violation_beyond_tolerance_is_limits_hit():
    q = np.zeros((100, 3))
    q[50:, 2] = 1.0 + 0.5 * V.LIMIT_TOL  # within the tolerance: not a violation
    assert verdict_of(fake(q=q))["verdict"] == "ok"
    q[60:, 2] = 1.0 + 2 * V.LIMIT_TOL
    v = verdict_of(fake(q=q))
    assert v["verdict"] == "limits_hit" and "joint 3 (j2)" in v["reasons"][0]


def test_tracking_lost_only_when_the_error_stays():
    bound = V.TRACKING_LOST_POSITION
    assert verdict_of(fake(err=0.9 * bound))["verdict"] == "ok"
    v = verdict_of(fake(err=1.1 * bound))
    assert v["verdict"] == "tracking_lost" and len(v["reasons"]) == 3  # x, y, z
    # a transient beyond the bound that recovers before the last 20%: not lost
    res = fake(err=0.0)
    res.reference["x_ref"][:50] -= 2 * bound
    assert verdict_of(res)["verdict"] == "ok"


def test_joint_space_reference_beyond_the_limit_is_clipped():
    """A joint held at its limit while the ideal response goes past it has not lost control;
    a joint 1.2 rad from a reachable reference has."""
    res = fake(coordinate="joint", q=np.full((100, 3), 1.0))
    res.reference["x_ref"] = np.full((100, 3), 3.0)  # beyond the limit 1.0
    assert verdict_of(res)["verdict"] == "ok"
    res = fake(coordinate="joint", q=np.full((100, 3), -0.5))
    res.reference["x_ref"] = np.full((100, 3), 0.7)
    assert verdict_of(res)["verdict"] == "tracking_lost"


def test_constraints_lost_beyond_their_bounds():
    q = np.zeros((100, 3))
    q[:, 1] = np.linspace(0.0, 1.5 * V.LOCKED_LOST, 100)
    v = verdict_of(fake(q=q, constraints={"locked_joints": [1], "held_angles": []}))
    assert v["verdict"] == "constraint_violated" and "locked joint 2" in v["reasons"][0]
    res = fake(constraints={"locked_joints": [], "held_angles": [1]})
    res.pose[:, 4] = np.linspace(0.0, 0.9 * V.ORIENTATION_LOST, 100)
    res.reference["x_ref"] = res.pose[:, :3].copy()
    assert verdict_of(res)["verdict"] == "ok"
    res.pose[:, 4] = np.linspace(0.0, 1.1 * V.ORIENTATION_LOST, 100)
    v = verdict_of(res)
    assert v["verdict"] == "constraint_violated" and "held pitch" in v["reasons"][0]


def test_the_most_severe_verdict_wins_and_every_reason_is_listed():
    q = np.zeros((100, 3))
    q[80:, 0] = 1.5  # past the limit
    events = [{"t": 0.09, "kind": "non_finite_state"}]
    v = verdict_of(fake(q=q, events=events, err=1.0))
    assert v["verdict"] == "diverged"
    assert len(v["reasons"]) == 1 + 3 + 1  # diverged, tracking x/y/z, joint 1 past limit
    assert list(V.EXIT_CODES) == list(V.VERDICTS)
    codes = list(V.EXIT_CODES.values())
    assert len(set(codes)) == len(codes) and 2 not in codes  # 2 is bad input


def test_the_lost_control_command_is_not_ok():
    """Issue 7's command: a 60 ms delay with 0.8 N and no prediction; it used to print
    "completed" and exit 0 with a locked joint 9 rad off."""
    # (the command also set controller.delay_estimate = 3, which nothing used without a
    # prediction and which is refused now)
    res, m, _ = run_cached("fig4_5_smpc_delay_40ms_no_prediction", "plant.delay=3",
                           "model.n_scale=0.8")
    v = m["verdict"]
    # not ok, whatever the scenario expects (it expects this loss: its exit code is 0)
    assert v["verdict"] != "ok" and V.exit_code(v["verdict"]) != 0, v


def test_the_default_scenario_is_ok():
    from opspace.sim.scenario import DEFAULT_SCENARIO

    _, m, _ = run_cached(DEFAULT_SCENARIO)
    assert m["verdict"]["verdict"] == "ok", m["verdict"]
