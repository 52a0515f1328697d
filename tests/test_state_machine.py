"""ExperimentStateMachine (opspace.experiment.state_machine): every transition of the table,
faults from every state, SAFE_HOLD absorbing, timeouts, the timeline, config validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from opspace.experiment.faults import Fault
from opspace.experiment.state_machine import (
    TRANSITIONS,
    ExperimentStateMachine,
    Inputs,
    MachineConfig,
    State,
    format_transitions,
)

TS = 0.01
Q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, math.pi / 2, 0.0])
FAR = Q0 + 0.5
ZERO = np.zeros(7)
CFG = MachineConfig(settle_pos_tol=0.005, settle_speed_tol=0.01, settle_dwell=0.1,
                    handover_time=0.2, experiment_duration=0.5, return_time=0.2,
                    move_timeout=1.0, settle_timeout=0.5, ramp_timeout=0.4)


class Driver:
    """Steps a machine at a fixed period with integer step counts (exact times)."""

    def __init__(self, config=CFG):
        self.m = ExperimentStateMachine(Q0, config)
        self.k = 0

    @property
    def t(self) -> float:
        return self.k * TS

    def step(self, **kw) -> State:
        kw.setdefault("q", Q0)
        kw.setdefault("qd", ZERO)
        s = self.m.update(self.t, Inputs(**kw))
        self.k += 1
        return s

    def run_until(self, state: State, limit: int = 10_000, **kw) -> None:
        for _ in range(limit):
            if self.step(**kw) is state:
                return
        raise AssertionError(f"never reached {state}; at {self.m.state}")


def drive_to(state: State) -> Driver:
    """A machine driven along the nominal path until it is in ``state``."""
    d = Driver()
    order = [State.INIT, State.MOVE_TO_START, State.SETTLE, State.HANDOVER, State.IMPEDANCE,
             State.RETURN, State.DONE]
    if state is State.INIT:
        return d
    d.step(q=FAR)  # INIT -> MOVE_TO_START
    for target in order[2:order.index(state) + 1]:
        d.run_until(target, otg_done=True)
    assert d.m.state is state
    return d


def covered(m: ExperimentStateMachine) -> set[tuple[State, State, str]]:
    return {(h.source, h.target, h.condition) for h in m.history}


# -- the table ----------------------------------------------------------------------------
def test_table_is_data_and_printable():
    rows = {(tr.source, tr.target, tr.condition) for tr in TRANSITIONS}
    assert len(rows) == len(TRANSITIONS)  # no duplicates
    for s in State:
        if s is not State.SAFE_HOLD:
            assert (s, State.SAFE_HOLD, "fault") in rows
    assert not any(tr.source is State.SAFE_HOLD for tr in TRANSITIONS)  # absorbing
    text = format_transitions()
    assert text.count("\n") == len(TRANSITIONS) + 1
    assert "MOVE_TO_START | SETTLE | otg_done" in text
    source, target, condition, description = TRANSITIONS[0]  # plain tuples
    assert source is State.INIT and description


def test_nominal_path_timing_and_timeline():
    d = Driver()
    assert d.step(q=FAR) is State.MOVE_TO_START  # k = 0
    for _ in range(20):  # OTG running
        assert d.step(q=FAR, otg_done=False) is State.MOVE_TO_START
    assert d.step(q=FAR, otg_done=True) is State.SETTLE  # k = 21, not yet at the start
    for _ in range(5):
        assert d.step(q=Q0 + 0.006) is State.SETTLE  # just outside the tolerance
    # at start from k = 27: the dwell 0.1 s = 10 periods ends at k = 37
    for _ in range(10):
        assert d.step() is State.SETTLE
    assert d.step() is State.HANDOVER and d.t == pytest.approx(0.38)
    t_h = d.m.history[-1].t
    assert d.m.pid_gain_scale(t_h) == 1.0 and d.m.closed_loop
    assert d.m.pid_gain_scale(t_h + 0.1) == pytest.approx(0.5)
    for _ in range(19):  # handover_time 0.2 s = 20 periods, timed by the machine
        assert d.step() is State.HANDOVER
    assert d.step() is State.IMPEDANCE
    t_i = d.m.history[-1].t
    assert t_i - t_h == pytest.approx(0.2) and d.m.pid_gain_scale(t_i) == 0.0
    for _ in range(49):
        assert d.step() is State.IMPEDANCE
    q_end = Q0 + 0.001
    assert d.step(q=q_end) is State.RETURN
    t_r = d.m.history[-1].t
    assert t_r - t_i == pytest.approx(0.5)
    np.testing.assert_array_equal(d.m.hold_position, q_end)
    assert d.m.pid_gain_scale(t_r + 0.05) == pytest.approx(0.25) and d.m.closed_loop
    for _ in range(19):
        assert d.step() is State.RETURN
    assert d.step() is State.DONE and d.m.finished and not d.m.closed_loop
    for _ in range(5):
        assert d.step() is State.DONE
    assert [h.target for h in d.m.history] == [State.MOVE_TO_START, State.SETTLE,
                                               State.HANDOVER, State.IMPEDANCE, State.RETURN,
                                               State.DONE]
    assert all(h.reason == h.condition for h in d.m.history)
    tl = d.m.timeline()
    assert [s for _, _, s in tl] == [State.INIT] + [h.target for h in d.m.history]
    assert tl[0] == (0.0, 0.0, State.INIT)
    assert all(a[1] == b[0] for a, b in zip(tl, tl[1:], strict=False))
    assert tl[-1][1] == (d.k - 1) * TS
    assert d.m.timeline(t_end=99.0)[-1] == (tl[-1][0], 99.0, State.DONE)
    assert d.m.time_in_state(d.m.history[-1].t + 0.3) == pytest.approx(0.3)


def test_settle_dwell_must_be_unbroken():
    d = drive_to(State.SETTLE)
    for i in range(60):  # 9 periods at start, then one too fast: never 10 in a row
        d.step(qd=np.full(7, 0.02) if i % 10 == 9 else ZERO)
    assert d.m.state is State.SAFE_HOLD and d.m.fault.kind == "timeout"
    assert State.HANDOVER not in [h.target for h in d.m.history]


def test_settle_dwell_zero_and_entering_at_start():
    cfg = MachineConfig(settle_dwell=0.0)
    d = Driver(cfg)
    d.step()
    assert d.step(otg_done=True) is State.SETTLE  # at the start already when entering
    assert d.step() is State.HANDOVER  # dwell 0: the next update hands over


def test_at_start():
    m = ExperimentStateMachine(Q0, CFG)
    assert m.at_start(Q0 + 0.005, np.full(7, 0.01))  # tolerances are inclusive
    assert not m.at_start(Q0 + 0.0051, ZERO)
    assert not m.at_start(Q0, np.full(7, -0.011))
    assert not m.at_start(None, ZERO) and not m.at_start(Q0, None)
    assert not m.at_start(np.full(7, np.nan), ZERO)
    with pytest.raises(ValueError, match="shape"):
        m.at_start(np.zeros(6), np.zeros(6))


def test_reported_ramps():
    d = drive_to(State.HANDOVER)
    for _ in range(30):  # the robot-side controller reports: the machine's clock is ignored
        assert d.step(handover_done=False) is State.HANDOVER
    assert d.step(handover_done=True) is State.IMPEDANCE
    d.run_until(State.RETURN)
    assert d.step(return_done=False) is State.RETURN
    assert d.step(return_done=True) is State.DONE


def test_every_transition_of_the_table_is_exercised():
    seen: set = set()
    seen |= covered(drive_to(State.DONE).m)
    for state in State:
        if state is State.SAFE_HOLD:
            continue
        d = drive_to(state)
        d.step(fault=Fault("torque_saturation", d.t, "joint 0"))
        seen |= covered(d.m)
    for state, kw in ((State.MOVE_TO_START, dict(q=FAR, otg_done=False)),
                      (State.SETTLE, dict(q=FAR)),
                      (State.HANDOVER, dict(handover_done=False)),
                      (State.RETURN, dict(return_done=False))):
        d = drive_to(state)
        d.run_until(State.SAFE_HOLD, **kw)
        seen |= covered(d.m)
    assert seen == {(tr.source, tr.target, tr.condition) for tr in TRANSITIONS}


# -- faults -------------------------------------------------------------------------------
@pytest.mark.parametrize("state", [s for s in State if s is not State.SAFE_HOLD])
@pytest.mark.parametrize("kind", ["non_finite_measurement", "torque_saturation", "end_stop",
                                  "sliding_divergence", "missed_deadline", "link_lost"])
def test_fault_from_every_state(state, kind):
    d = drive_to(state)
    n_before = len(d.m.history)
    f = Fault(kind, d.t, "detail")
    assert d.step(fault=f) is State.SAFE_HOLD
    h = d.m.history[-1]
    assert len(d.m.history) == n_before + 1
    assert (h.source, h.target, h.reason, h.condition) == (state, State.SAFE_HOLD, kind,
                                                           "fault")
    assert d.m.fault is f and d.m.faults == [f] and d.m.finished
    assert d.m.safe_hold_mode == ("damped" if kind == "link_lost" else "hold")
    assert d.m.pid_gain_scale(d.t) == 1.0 and not d.m.closed_loop


def test_link_not_ok_is_a_damped_safe_hold():
    d = drive_to(State.IMPEDANCE)
    assert d.step(link_ok=False) is State.SAFE_HOLD
    assert d.m.fault.kind == "link_lost" and d.m.safe_hold_mode == "damped"


def test_link_not_ok_with_another_fault_is_damped():
    d = drive_to(State.IMPEDANCE)
    other = Fault("missed_deadline", d.t, "late")
    assert d.step(link_ok=False, fault=other) is State.SAFE_HOLD
    assert d.m.fault.kind == "link_lost" and d.m.faults[1] is other
    assert d.m.history[-1].reason == "link_lost" and d.m.safe_hold_mode == "damped"
    d = drive_to(State.IMPEDANCE)
    with pytest.raises(TypeError, match="Fault"):
        d.step(fault="end_stop")


def test_fault_wins_over_a_normal_transition():
    d = drive_to(State.MOVE_TO_START)
    assert d.step(otg_done=True, fault=Fault("end_stop", d.t)) is State.SAFE_HOLD


def test_safe_hold_is_absorbing():
    d = drive_to(State.IMPEDANCE)
    q_hold = Q0 + 0.002
    first = Fault("missed_deadline", d.t, "late")
    d.step(q=q_hold, fault=first)
    np.testing.assert_array_equal(d.m.hold_position, q_hold)
    n = len(d.m.history)
    for _ in range(200):  # every normal condition true: nothing leaves SAFE_HOLD
        assert d.step(otg_done=True, handover_done=True, return_done=True) is State.SAFE_HOLD
    assert d.m.safe_hold_mode == "hold"
    later = Fault("link_lost", d.t)
    assert d.step(fault=later) is State.SAFE_HOLD
    assert d.m.fault is first and d.m.faults == [first, later]
    assert d.m.safe_hold_mode == "damped"  # escalated, never back
    d.step(fault=Fault("end_stop", d.t))
    assert d.m.safe_hold_mode == "damped"
    assert len(d.m.history) == n
    d.m.reset()
    assert d.m.state is State.INIT and d.m.fault is None and d.m.history == []
    assert d.m.safe_hold_mode is None and d.m.timeline() == []


def test_hold_position_is_last_finite_measurement():
    d = drive_to(State.IMPEDANCE)
    q_last = Q0 + 0.003
    d.step(q=q_last)
    d.step(q=np.full(7, np.nan), fault=Fault("non_finite_measurement", d.t))
    np.testing.assert_array_equal(d.m.hold_position, q_last)


# -- timeouts -----------------------------------------------------------------------------
@pytest.mark.parametrize("state,kw,limit", [
    (State.MOVE_TO_START, dict(q=FAR, otg_done=False), 1.0),
    (State.SETTLE, dict(q=FAR), 0.5),
    (State.HANDOVER, dict(handover_done=False), 0.4),
    (State.RETURN, dict(return_done=False), 0.4),
])
def test_timeouts_fire_just_after_the_limit(state, kw, limit):
    d = drive_to(state)
    t_enter = d.m.history[-1].t
    periods = round(limit / TS)
    for _ in range(periods):  # up to and including elapsed == limit: still in the state
        assert d.step(**kw) is state
    assert (d.k - 1) * TS - t_enter == pytest.approx(limit)  # the last update
    assert d.step(**kw) is State.SAFE_HOLD  # elapsed = limit + Ts > limit
    h = d.m.history[-1]
    assert (h.reason, h.condition) == ("timeout", "timeout")
    assert d.m.fault.kind == "timeout" and state.name in d.m.fault.detail
    assert d.m.safe_hold_mode == "hold"


def test_condition_met_at_the_timeout_wins():
    d = drive_to(State.MOVE_TO_START)
    for _ in range(100):
        d.step(q=FAR)
    assert d.step(q=FAR, otg_done=True) is State.SETTLE  # elapsed 1.0 + Ts, condition first


# -- misuse and validation ----------------------------------------------------------------
def test_time_must_not_decrease():
    m = ExperimentStateMachine(Q0, CFG)
    m.update(1.0, Inputs())
    m.update(1.0, Inputs())  # equal is fine
    with pytest.raises(ValueError, match="decrease"):
        m.update(0.5, Inputs())
    with pytest.raises(ValueError, match="finite"):
        m.update(math.nan, Inputs())
    with pytest.raises(ValueError, match="shape"):
        m.update(2.0, Inputs(q=np.zeros(3)))


def test_before_first_update():
    m = ExperimentStateMachine(Q0)
    assert m.state is State.INIT and m.time_in_state(5.0) == 0.0 and m.timeline() == []
    assert m.pid_gain_scale(0.0) == 1.0 and not m.changed
    m.update(0.0, Inputs())
    assert m.changed and m.state is State.MOVE_TO_START


@pytest.mark.parametrize("field,value", [
    ("settle_pos_tol", 0.0), ("settle_speed_tol", -1.0), ("settle_dwell", -0.1),
    ("handover_time", math.nan), ("experiment_duration", 0.0), ("return_time", math.inf),
    ("move_timeout", 0.0), ("settle_timeout", 0.2), ("ramp_timeout", 0.5),
    ("experiment_duration", "10"), ("settle_dwell", True),
])
def test_config_validation(field, value):
    with pytest.raises(ValueError, match=f"MachineConfig.{field}") as e:
        MachineConfig(**{field: value})
    assert str(value) in str(e.value) and ("finite number" in str(e.value))


def test_config_cross_field_rules():
    with pytest.raises(ValueError, match="settle_timeout.*> settle_dwell"):
        MachineConfig(settle_dwell=1.0, settle_timeout=1.0)
    with pytest.raises(ValueError, match="ramp_timeout.*handover_time"):
        MachineConfig(handover_time=3.0)
    MachineConfig(handover_time=0.0, return_time=0.0, settle_dwell=0.0)  # fine


def test_machine_validation():
    with pytest.raises(ValueError, match="q_start"):
        ExperimentStateMachine([0.0, math.nan])
    with pytest.raises(ValueError, match="q_start"):
        ExperimentStateMachine([])
    with pytest.raises(ValueError, match="config"):
        ExperimentStateMachine(Q0, {"settle_dwell": 1.0})
