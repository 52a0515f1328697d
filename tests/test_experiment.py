"""The experiment of thesis chapter 6 (opspace.experiment.controller.ExperimentController) in
closed loop with the plant: the nominal pass through every state, the bumpless hand-over
and return, one injected fault of each kind (and the state machine's timeout) ending in
the safe hold, and stale measurements.

Every run is a shortened ``fig6_4_experiment`` (the thesis's SMPC on the YuMi's left arm,
friction and all, the robot's own joint PID inside the plant): 0.3 s under the controller,
a faster move to ``q_start`` (5 rad/s^2, 50 rad/s^3) and, for the faults in IMPEDANCE,
the arm starting at ``q_start`` (a one-period move), so that each run is 0.3-1.45 s of
simulated time. Faults are injected by wrapping the plant (its measurement corrupted or
stale from some time on) or the experiment's controller (its torque or sliding variable
corrupted, or its step slowed), triggered by the experiment's own state, so the runs are
deterministic: nothing depends on the machine's speed but the missed deadline, whose
injected step (60 ms) is far beyond its deadline (20 ms) and the controller's normal step
(1-3 ms).
"""

import math
import time

import numpy as np
import pytest

from opspace.core.errors import StepContractError
from opspace.core.measurement import Measurement
from opspace.experiment.controller import STATE_INDEX
from opspace.experiment.faults import FAULT_KINDS
from opspace.experiment.state_machine import State
from opspace.sim.scenario import load_scenario
from opspace.sim.simulate import simulate

Q_START = [0.0, 0.0, 0.0, 0.0, 0.0, math.pi / 2, 0.0]  # the scenario's q_start
SHORT = ("experiment.impedance_time=0.3", "experiment.a_max=5.0", "experiment.j_max=50.0")
#: a start 0.3 rad from q_start on the elbow (index 3, yumi_joint_3_l): a move of 0.5 s at
#: up to 1.2 rad/s, for the faults during MOVE_TO_START (a wrist joint, lagging against its
#: friction, would hardly move in the first 0.15 s)
Q_MOVING = [0.0, 0.0, 0.0, -0.3, 0.0, math.pi / 2, 0.0]
CLOSED_LOOP = {STATE_INDEX[s] for s in (State.HANDOVER, State.IMPEDANCE, State.RETURN)}
ORDER = [State.INIT, State.MOVE_TO_START, State.SETTLE, State.HANDOVER, State.IMPEDANCE,
         State.RETURN, State.DONE]

#: the torque-rate bound of the hand-over [N m per 1 ms step]: torque-controlled arms limit
#: the rate of the commanded joint torque to ~1000 N m/s (e.g. Franka's libfranka rejects
#: faster commands, "the torque rate limit"): a bumpless switch keeps within it
TORQUE_STEP_MAX = 1.0

#: how far the held arm may be from the hold position [rad], once the hold has settled
#: (HOLD_SETTLE after the fault): the scenario's own "at a pose" tolerance
#: (experiment.settle_tol = 20 mrad, what the joint PID leaves against friction and the
#: model's 10 % gravity error until its integral has caught up)
HOLD_TOL = 0.02
HOLD_SETTLE = 0.15  # [s]: the hold's transient (the arm moving at the fault) is over


def build(*overrides, q0=Q_START, duration=1.0):
    """The shortened scenario with ``overrides``, the arm starting at ``q0``. Its plant's
    joint 6 is free here (the scenario fixes it, as the thesis's arm had it): the state
    machine's moves and faults are tested on every joint (the fixed joint: test_fixed_joint)."""
    sc = load_scenario("fig6_4_experiment", ["plant.fixed_joints=[]", f"robot.q0={list(q0)}",
                                             *SHORT,
                                             f"duration={duration}", *overrides])
    return sc.build(), sc.data["duration"]


def first_step(res, state: State) -> int:
    """The first logged step in ``state`` (the step whose period entered it)."""
    k = np.flatnonzero(res.signals["state"] == STATE_INDEX[state])
    assert k.size, f"never in {state.name}"
    return int(k[0])


def state_events(res):
    return [ev for ev in res.meta["events"] if ev["kind"] == "state"]


class Trigger:
    """True (and from then on always) once the experiment has been ``after`` [s] in
    ``state``; ``t_fire`` the time it first was."""

    def __init__(self, exp, state: State, after: float = 0.0):
        self.exp, self.state, self.after = exp, state, after
        self.t_enter: float | None = None
        self.t_fire: float | None = None

    def __call__(self, t: float) -> bool:
        if self.t_fire is None:
            if self.t_enter is None and self.exp.machine.state is self.state:
                self.t_enter = t
            if self.t_enter is not None and t >= self.t_enter + self.after - 1e-9:
                self.t_fire = t
        return self.t_fire is not None


class CorruptPlant:
    """The plant, its measurement replaced by ``corrupt(meas, last_good)`` once
    ``trigger(t)``; everything else is the plant's."""

    def __init__(self, plant, trigger: Trigger, corrupt):
        self._plant, self.trigger, self.corrupt = plant, trigger, corrupt
        self.last_good = None

    def __getattr__(self, name):
        return getattr(self._plant, name)

    def measure(self):
        meas = self._plant.measure()
        if self.trigger(self._plant.t):
            return self.corrupt(meas, self.last_good)
        self.last_good = meas
        return meas


class FaultyInner:
    """The experiment's controller, its output replaced by ``fault(inner, meas, tau)`` once
    ``trigger(meas.t)``; it records the stamps it is stepped on."""

    def __init__(self, inner, trigger: Trigger, fault=None):
        self._inner, self.trigger, self.fault = inner, trigger, fault
        self.stamps: list[float] = []

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def step(self, meas):
        tau = self._inner.step(meas)
        self.stamps.append(float(meas.t))
        if self.fault is not None and self.trigger(float(meas.t)):
            tau = self.fault(self._inner, meas, tau)
        return tau


def run(plant, exp, duration):
    res = simulate(plant, exp, duration)
    assert res.meta["success"], res.meta["message"]
    assert np.all(np.isfinite(res.tau_cmd)), "a non-finite torque left the experiment"
    return res


# -- the nominal experiment -----------------------------------------------------------------
@pytest.fixture(scope="module")
def nominal():
    """The nominal run: a real move to q_start (0.07 rad on index 5, yumi_joint_5_l), on to
    DONE."""
    built, duration = build(q0=[0.0, 0.0, 0.0, 0.0, 0.0, 1.5, 0.0], duration=1.45)
    res = run(built.plant, built.controller, duration)
    return res, built.controller


def test_nominal_passes_every_state_in_order(nominal):
    res, exp = nominal
    evs = state_events(res)
    assert [State[e["from"]] for e in evs] == ORDER[:-1]
    assert [State[e["to"]] for e in evs] == ORDER[1:]
    assert [e["reason"] for e in evs] == ["start", "otg_done", "settled", "handover_done",
                                          "experiment_done", "return_done"]
    assert exp.machine.state is State.DONE and exp.machine.fault is None
    # the logged state signal runs through the same states, each once, in order
    st = res.signals["state"].astype(int)
    runs = [int(s) for i, s in enumerate(st) if i == 0 or s != st[i - 1]]
    assert runs == [STATE_INDEX[s] for s in ORDER[1:]]
    # the times: the move is Ruckig's, the controller had impedance_time, the ramps theirs
    t = {e["to"]: e["t"] for e in evs}
    assert t["RETURN"] - t["IMPEDANCE"] == pytest.approx(0.3, abs=1.5e-3)
    assert t["DONE"] - t["RETURN"] == pytest.approx(0.1, abs=1.5e-3)
    assert t["IMPEDANCE"] - t["HANDOVER"] == pytest.approx(0.1, abs=1.5e-3)
    assert exp.t_impedance == pytest.approx(t["HANDOVER"], abs=1.5e-3)
    # DONE: the PID holds the pose of RETURN's start alone, tau_fw = 0
    assert np.all(res.tau_cmd[first_step(res, State.DONE) + 1:] == 0.0)


@pytest.mark.parametrize("window", [(State.HANDOVER, State.IMPEDANCE),
                                    (State.RETURN, State.DONE)])
def test_bumpless_switches(nominal, window):
    """The motor torque (the filtered channel plus the robot's PID) has no step at the
    hand-over to the controller and back: from 10 ms before the first state's entry to
    50 ms after the second's, no joint's torque changes by more than TORQUE_STEP_MAX in a
    1 ms period (1000 N m/s, the torque-rate limit of torque-controlled arms). Measured:
    0.24 N m (HANDOVER -> IMPEDANCE) and 0.21 N m (RETURN -> DONE), on the shoulder (index
    1, yumi_joint_2_l), against
    9.7 and 16.4 N m with no ramps (settle_dwell = handover_time = return_time = 0)."""
    res, _ = nominal
    a, b = window
    k0, k1 = first_step(res, a) - 10, first_step(res, b) + 50
    assert k1 < len(res.t)
    steps = np.abs(np.diff(res.tau_m[k0:k1 + 1], axis=0))
    print(f"{a.name} -> {b.name}: largest torque step {steps.max():.4f} N m "
          f"(joint index {np.unravel_index(steps.argmax(), steps.shape)[1]})")
    assert steps.max() < TORQUE_STEP_MAX


# -- fault injection ----------------------------------------------------------------------
def _nan_q(exp, trig):
    return "plant", lambda m, last: Measurement(t=m.t, q=np.full(m.q.shape, np.nan), qd=m.qd,
                                                h=m.h)


def _stale(exp, trig):
    return "plant", lambda m, last: last  # the link delivers nothing new: the old sample


def _beyond_stop(exp, trig):
    """The shoulder's (index 1) reading 50 mrad past its upper stop (q_max + 0.03 rad): an
    encoder glitch, or the joint in its stop."""
    def corrupt(m, last):
        q = m.q.copy()
        q[1] = exp.model.q_max[1] + exp.monitor.limits.end_stop_margin + 0.05
        return Measurement(t=m.t, q=q, qd=m.qd, h=m.h)
    return "plant", corrupt


def _nan_tau(exp, trig):
    return "inner", lambda inner, m, tau: np.full(tau.shape, np.nan)


def _saturated(exp, trig):
    """The shoulder (index 1, the heaviest link: the gentlest fling) at -effort_max."""
    def fault(inner, m, tau):
        tau = tau.copy()
        tau[1] = -exp.model.effort_max[1]
        return tau
    return "inner", fault


def _sigma_blows_up(exp, trig):
    """The sliding variable doubling every period from the injection on."""
    def fault(inner, m, tau):
        k = round((m.t - trig.t_fire) / exp.Ts)
        inner.signals["sigma"] = inner.signals["sigma"] + 2.0 ** k
        return tau
    return "inner", fault


def _slow_step(exp, trig):
    def fault(inner, m, tau):
        time.sleep(0.06)  # 60 ms against the 20 ms deadline (the normal step: 1-3 ms)
        return tau
    return "inner", fault


#: kind -> (injection, extra overrides, the fault's delay after the injection [s]: periods)
INJECT = {
    "non_finite_measurement": (_nan_q, (), 0.0),
    "non_finite_command": (_nan_tau, (), 0.0),
    "torque_saturation": (_saturated, (), 0.050),  # the 51st saturated period: > 50
    "end_stop": (_beyond_stop, (), 0.0),
    "sliding_divergence": (_sigma_blows_up, (), 0.006),  # sqrt(7) 2^6 > sigma_max = 100
    "missed_deadline": (_slow_step, ("experiment.deadline=0.02",), 0.003),  # 4 in a row: > 3
    "link_lost": (_stale, (), 0.020),  # the 21st stale period: > 20 (link_timeout 0.02 s)
}
#: faults of the measurement: the pose held is the one before (the reading is not a pose)
MEASUREMENT_FAULTS = ("non_finite_measurement", "end_stop")


def inject(kind, state=State.IMPEDANCE, after=0.05, q0=Q_START, duration=0.9):
    """Run the experiment with the fault ``kind`` injected ``after`` s into ``state``;
    ``(res, exp, trigger)``."""
    make, extra, _ = INJECT[kind]
    built, duration = build(*extra, q0=q0, duration=duration)
    exp, plant = built.controller, built.plant
    trig = Trigger(exp, state, after)
    where, fn = make(exp, trig)
    if where == "plant":
        plant = CorruptPlant(plant, trig, fn)
    else:
        exp.inner = FaultyInner(exp.inner, trig, fn)
    return run(plant, exp, duration), exp, trig


def check_safe_hold(res, exp, trig, kind, state, delay=0.0):
    """The run ends in SAFE_HOLD for ``kind``, entered from ``state`` ``delay`` s after the
    injection, in the right mode; it held (``"hold"``) or stopped (``"damped"``) the arm.
    Returns the step that entered it."""
    m = exp.machine
    mode = "damped" if kind == "link_lost" else "hold"
    assert trig.t_fire is not None, "never injected"
    assert m.state is State.SAFE_HOLD
    assert m.fault.kind == kind and m.safe_hold_mode == mode
    # (1.5 ms: the experiment's clock, k periods after the reset, runs one period ahead of
    # the plant's stamps in simulation, whose first step repeats the reset's measurement)
    assert m.fault.t == pytest.approx(trig.t_fire + delay, abs=1.5e-3)
    evs = state_events(res)
    assert [State[e["to"]] for e in evs[:-1]] == ORDER[1:ORDER.index(state) + 1]
    last = evs[-1]
    assert (last["from"], last["to"], last["reason"], last["fault"], last["mode"]) == \
        (state.name, "SAFE_HOLD", kind, kind, mode)
    assert last["detail"] == m.fault.detail and last["detail"]
    assert np.all(np.isfinite(res.tau_cmd))  # (run() checks it too): nothing non-finite left
    k = first_step(res, State.SAFE_HOLD)
    assert np.all(res.signals["state"][k:] == STATE_INDEX[State.SAFE_HOLD])
    if mode == "hold":  # the last good measured pose: the fault's own period's, or the one before
        k_pose = k - 1 if kind in MEASUREMENT_FAULTS else k
        np.testing.assert_array_equal(m.hold_position, res.q[k_pose])
    ks = k + int(round(HOLD_SETTLE / exp.Ts))
    assert len(res.t) - ks >= 50, "the run ends too soon after the fault to judge the hold"
    if mode == "hold":
        # the PID holds the hold position; the channel its constant share of the hold command
        assert exp.robot.mode == "position"
        np.testing.assert_array_equal(exp.robot.q_ref, m.hold_position)
        assert np.all(res.tau_cmd[k:] == res.tau_cmd[k])
        drift = np.abs(res.q[ks:] - m.hold_position).max()
        print(f"{kind} in {state.name}: hold drift {drift * 1e3:.2f} mrad after "
              f"{HOLD_SETTLE * 1e3:.0f} ms (whole hold "
              f"{np.abs(res.q[k:] - m.hold_position).max() * 1e3:.1f} mrad, "
              f"{np.abs(res.qd[k]).max():.2f} rad/s at the fault)")
        assert drift < HOLD_TOL
    else:
        # the damped stop: the robot's -kd qd + gravity alone, tau_fw = 0; it brakes the arm
        assert exp.robot.mode == "damped" and exp.robot.gravity_scale == 1.0
        assert np.all(res.tau_cmd[k + 1:] == 0.0)
        v0, v1 = np.abs(res.qd[k]).max(), np.abs(res.qd[ks:]).max()
        print(f"{kind} in {state.name}: damped stop from {v0:.3f} to {v1:.2e} rad/s "
              f"{HOLD_SETTLE * 1e3:.0f} ms on")
        assert v0 > 0.3, "the arm was not moving at the fault: nothing to show"
        assert v1 < 0.05 * v0
    return k


@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_fault_in_impedance_ends_in_safe_hold(kind):
    """Each fault kind, injected 50 ms into IMPEDANCE (the arm moving, the elbow at ~2
    rad/s), ends the run in SAFE_HOLD with its kind, from IMPEDANCE, holding the arm (a
    damped stop for link_lost); no non-finite torque is ever sent. Measured hold drift
    150 ms after the fault: 6-7 mrad, 16.6 mrad after the saturated shoulder (8.4 rad/s at
    the fault; the wrist left stuck by its friction); link_lost: 2.0 rad/s -> < 1e-8."""
    assert set(INJECT) == set(FAULT_KINDS)
    res, exp, trig = inject(kind)
    check_safe_hold(res, exp, trig, kind, State.IMPEDANCE, INJECT[kind][2])
    if kind == "missed_deadline":
        assert exp.monitor_deadline and exp.monitor.deadline == 0.02
        assert "in a row" in exp.machine.fault.detail
    if kind != "link_lost":
        # in IMPEDANCE the channel carried the whole weight (the PID's gravity share 0): it
        # goes on doing so at the hold position, whatever the controller sent (a NaN, a
        # saturated torque); sent from the fault's own period on
        hold = exp.machine.hold_position
        k = first_step(res, State.SAFE_HOLD)
        np.testing.assert_allclose(res.tau_cmd[k], exp.inner.channel.hold_command(
            hold, np.zeros(exp.n)), rtol=0, atol=1e-12)
    if kind == "end_stop":  # the reading past the stop is not held (it was before the fix)
        assert exp.machine.hold_position[1] <= exp.model.q_max[1]


@pytest.mark.parametrize("kind", ["non_finite_measurement", "link_lost"])
def test_fault_in_move_to_start(kind):
    """Open loop: a fault 0.15 s into the move (the elbow at ~0.45 rad/s) ends it in
    SAFE_HOLD from MOVE_TO_START; the hold stops the move where it was (the whole arm's
    weight on the PID, tau_fw = 0), the damped stop brakes it."""
    res, exp, trig = inject(kind, State.MOVE_TO_START, 0.15, q0=Q_MOVING, duration=0.5)
    k = check_safe_hold(res, exp, trig, kind, State.MOVE_TO_START, INJECT[kind][2])
    assert np.all(res.tau_cmd == 0.0)  # the channel never carried anything
    assert exp.robot.gravity_scale == 1.0
    assert np.abs(res.q[k:] - Q_START).max() > 0.1  # stopped on the way, not at q_start


def test_timeout_ends_in_safe_hold():
    """The state machine's own fault: a move longer than move_timeout (0.1 s against the
    0.5 s move) ends in SAFE_HOLD (kind "timeout", mode "hold") from MOVE_TO_START."""
    built, duration = build("experiment.move_timeout=0.1", q0=Q_MOVING, duration=0.35)
    exp = built.controller
    res = run(built.plant, exp, duration)
    m = exp.machine
    assert m.state is State.SAFE_HOLD and m.fault.kind == "timeout"
    assert m.safe_hold_mode == "hold" and "move_timeout" in m.fault.detail
    last = state_events(res)[-1]
    assert (last["from"], last["reason"], last["fault"], last["mode"]) == \
        ("MOVE_TO_START", "timeout", "timeout", "hold")
    assert last["t"] == pytest.approx(0.1, abs=2.5e-3)
    k = first_step(res, State.SAFE_HOLD)
    np.testing.assert_array_equal(m.hold_position, res.q[k])
    drift = np.abs(res.q[k + int(round(HOLD_SETTLE / exp.Ts)):] - m.hold_position).max()
    print(f"timeout in MOVE_TO_START: hold drift {drift * 1e3:.2f} mrad")
    assert drift < HOLD_TOL
    assert np.all(np.isfinite(res.tau_cmd)) and np.all(res.tau_cmd == 0.0)


def test_link_lost_during_hold_turns_it_into_the_damped_stop():
    """A hold (a NaN measurement in IMPEDANCE) whose link is then lost becomes the damped
    stop: the robot's controller brakes with its full gravity; tau_fw = 0. (Before, the
    channel's share of the weight was dropped while the PID kept its zero gravity share: the
    arm sagged by 0.14 rad in 0.35 s.)"""
    built, duration = build(duration=1.0)
    exp = built.controller
    nan_from = Trigger(exp, State.IMPEDANCE, 0.05)
    stale_from = Trigger(exp, State.SAFE_HOLD, 0.05)
    frozen = []

    def corrupt(m, last):
        if not (stale_from(m.t) and frozen):
            frozen[:] = [Measurement(t=m.t, q=np.full(m.q.shape, np.nan), qd=m.qd)]
        return frozen[0]

    res = run(CorruptPlant(built.plant, nan_from, corrupt), exp, duration)
    m = exp.machine
    assert m.fault.kind == "non_finite_measurement" and m.safe_hold_mode == "damped"
    assert "link_lost" in {f.kind for f in m.faults}
    switch = [ev for ev in res.meta["events"] if ev["kind"] == "safe_hold_mode"]
    assert len(switch) == 1 and (switch[0]["from"], switch[0]["to"]) == ("hold", "damped")
    assert exp.robot.mode == "damped" and exp.robot.gravity_scale == 1.0
    k = int(np.searchsorted(res.t, switch[0]["t"] - 1e-9))
    assert np.all(res.tau_cmd[k:] == 0.0)
    # the arm, at rest when the link went, stays where the hold had it (gravity is carried)
    assert np.abs(res.q[-1] - m.hold_position).max() < HOLD_TOL
    assert np.abs(res.qd[-100:]).max() < 1e-2


# -- stale measurements -------------------------------------------------------------------
def test_stale_measurements_do_not_raise():
    """The experiment's step allows what the controller contract refuses: a measurement
    whose stamp repeats, is not finite or goes back is stale, not an error (the link
    delivered nothing new); a step before the reset still is one."""
    built, _ = build(duration=0.1)
    exp, plant = built.controller, built.plant
    plant.reset()
    m0 = plant.measure()
    with pytest.raises(StepContractError):
        exp.step(m0)
    exp.reset(m0)
    m1 = Measurement(t=m0.t + exp.Ts, q=m0.q, qd=m0.qd, h=m0.h)
    exp.step(m1)
    assert exp.monitor.stale_count == 0
    for meas in (m1, m1, Measurement(t=math.nan, q=m0.q, qd=m0.qd),
                 Measurement(t=-1.0, q=m0.q, qd=m0.qd), m0):
        tau = exp.step(meas)
        assert tau.shape == (exp.n,) and np.all(np.isfinite(tau))
    assert exp.monitor.stale_count == 5 and exp.machine.fault is None
    # the controller itself refuses the repeat
    inner = exp.inner
    inner.reset(m0)
    inner.step(m1)
    with pytest.raises(StepContractError):
        inner.step(m1)


def test_stale_burst_in_impedance_is_ridden_out():
    """Five stale periods 50 ms into IMPEDANCE (fewer than link_timeout's 20): the run goes
    on to DONE; the controller is not stepped on them (every stamp it sees is new, and it
    misses exactly those five periods) and the command is held meanwhile."""
    built, duration = build(duration=1.0)
    exp = built.controller
    trig = Trigger(exp, State.IMPEDANCE, 0.05)
    burst = 5

    def corrupt(m, last):
        return last if m.t < trig.t_fire + (burst - 0.5) * exp.Ts else m

    spy = exp.inner = FaultyInner(exp.inner, trig)
    res = run(CorruptPlant(built.plant, trig, corrupt), exp, duration)
    assert exp.machine.state is State.DONE and exp.machine.fault is None
    assert not [ev for ev in res.meta["events"] if ev["kind"] == "error"]
    stamps = np.array(spy.stamps)
    assert np.all(np.diff(stamps) > 0)  # never stepped twice on one stamp
    k0 = int(round(trig.t_fire / exp.Ts))
    stale_t = res.t[k0:k0 + burst]
    assert not np.isin(stale_t, stamps).any()  # nor on the periods the link missed
    closed = sum(int(s) in CLOSED_LOOP for s in res.signals["state"][:-1])
    assert len(stamps) == closed - burst
    # the last command is held over the burst, then the controller resumes
    assert np.all(res.tau_cmd[k0:k0 + burst] == res.tau_cmd[k0 - 1])
    assert np.any(res.tau_cmd[k0 + burst] != res.tau_cmd[k0 - 1])
