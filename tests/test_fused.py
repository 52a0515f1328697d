"""The compiled periods (``opspace.sim.fused``, ``_native.run_periods``) against the per-period
Python loop, ``simulate(..., fused=False)``, the reference: on every scenario of the
catalogue the two runs log the same numbers bit for bit (every array of the result but the
measured times, its events and outcome) and leave the plant and the controller in the same
state, whichever periods were compiled and wherever the compiled run handed the loop back
(an end stop within reach, a step that needs the QP, a non-finite torque)."""

from __future__ import annotations

import numpy as np
import pytest

from opspace.core import native
from opspace.sim import fused
from opspace.sim.scenario import REFERENCE_SCENARIO, catalogue, load_scenario
from opspace.sim.simulate import simulate

DURATION = 0.25  # [s]: the default's start transient (its step-2 steps) is in it


def _run(name: str, fused_on: bool, duration: float = DURATION, extra=()):
    b = load_scenario(name, [f"duration={duration!r}", *extra]).build()
    return b, simulate(b.plant, b.controller, duration, fused=fused_on)


def _plant_state(p) -> dict:
    out = {k: getattr(p, k, None) for k in ("q", "qd", "t", "k", "tau_m", "saturated",
                                             "kink_steps", "native_periods")}
    out["delay"] = (p.delay.buffer.copy(), p.delay.index) if hasattr(p, "delay") else None
    filt = getattr(p, "filter", None)
    out["filter_x"] = None if filt is None else filt.x
    sensor = getattr(p, "sensor", None)
    out["sensor_q_prev"] = None if sensor is None else sensor._q_prev
    return out


def _controller_state(c) -> dict:
    names = ("Ix", "Ih", "c", "qd_eq", "qd_prev", "v_eq_prev", "_dx_prev", "_h_prev",
             "_first", "_t_last", "_stepped", "dt", "_E", "_fallback", "signals")
    out = {k: getattr(c, k, None) for k in names}
    pred = getattr(c, "predictor", None)
    if pred is not None:
        out["pred"] = (pred.buffer, pred.index)
    sw = getattr(c, "switching", None)
    out["sw"] = (getattr(sw, "w", None), getattr(sw, "f_prev", None),
                 getattr(sw, "has_f_prev", None))
    ch = getattr(c, "channel", None)
    if ch is not None:
        est = ch.estimate
        out["channel"] = (est.filter.x, est.line, est.u_last, ch._qd_prev, ch._first,
                          ch._a_prev)
    st = getattr(c, "stack", None)
    if st is not None:
        out["stack"] = (st.closed_hits, st.active_hits, st.infeasible_hits, st.step_two_hits,
                        st.active, st.relaxed, st.fallback, list(st.events))
    kernel_state = getattr(c, "_state", None)  # a compiled kernel's (the joint-space SMC's)
    if kernel_state is not None:
        out["kernel"] = {f: getattr(kernel_state, f) for f in c._STATE_FIELDS}
    inner = getattr(c, "inner", None)
    if inner is not None:
        out["inner"] = _controller_state(inner)
    return out


def _same(a, b, where: str) -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list | tuple):
        assert isinstance(b, list | tuple) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.shape == b.shape, where
        assert np.array_equal(a, b, equal_nan=True), where
    else:
        assert a == b or (a != a and b != b), f"{where}: {a!r} != {b!r}"


def _compare(name: str, duration: float = DURATION, extra=()):
    (bf, fast), (br, ref) = _run(name, True, duration, extra), _run(name, False, duration,
                                                                      extra)
    for field in ("t", "q", "qd", "tau_cmd", "tau_m", "pose", "wrench"):
        _same(getattr(fast, field), getattr(ref, field), field)
    _same(fast.signals, ref.signals, "signals")
    _same(fast.reference, ref.reference, "reference")
    for key in ("success", "message", "steps", "controller_events_total"):
        assert fast.meta[key] == ref.meta[key], key
    strip = [{k: v for k, v in ev.items() if k != "traceback"} for ev in fast.meta["events"]]
    strip_ref = [{k: v for k, v in ev.items() if k != "traceback"}
                 for ev in ref.meta["events"]]
    _same(strip, strip_ref, "events")
    _same(_plant_state(bf.plant), _plant_state(br.plant), "plant")
    _same(_controller_state(bf.controller), _controller_state(br.controller), "controller")
    assert ref.meta["fused_periods"] == 0
    return fast, bf


@pytest.mark.parametrize("name", sorted(catalogue()))
def test_fused_periods_log_what_the_python_loop_logs(name):
    _compare(name)


def test_the_default_runs_nearly_every_period_compiled():
    """The reference scenario: all but the few steps that need the QP are compiled periods
    (the comparison above is not vacuous), and its start transient's step-2 steps are among
    them (the stack's bookkeeping of a run with step-2 answers, replayed)."""
    res, b = _compare(REFERENCE_SCENARIO)
    steps = res.meta["steps"]
    assert res.meta["fused_periods"] >= 0.95 * steps
    assert b.controller.stack.step_two_hits > 0
    assert b.plant.native_periods == steps


def test_handing_back_at_steps_that_need_the_qp_keeps_the_numbers():
    """A run whose compiled periods hand the loop back often: the one-step null-space
    surface's steps that need the QP; the runs still agree bit for bit, and both kinds of
    period ran."""
    res, _ = _compare("fig4_8_null_space_one_step", 0.5)
    assert 0 < res.meta["fused_periods"] < res.meta["steps"]
    assert res.meta["fused_handbacks"]["controller"] > 0


def test_handing_back_near_an_end_stop_keeps_the_numbers():
    """End stops 0.05 rad either side of the start: the arm reaches them; the periods with a
    stop within reach (and in contact) are the Python loop's, the others compiled, and the
    two runs agree bit for bit, the stop's contact events included."""
    from opspace.plant.end_stops import EndStops

    runs = []
    for fused_on in (True, False):
        b = load_scenario(REFERENCE_SCENARIO, ["duration=0.4"]).build()
        es = b.plant.end_stops
        q0 = b.plant.q0
        b.plant.end_stops = EndStops(q0 - 0.05, q0 + 0.05, es.k, es.d, margin=0.0)
        b.plant.reset()
        runs.append((b, simulate(b.plant, b.controller, 0.4, fused=fused_on)))
    (bf, fast), (br, ref) = runs
    for field in ("t", "q", "qd", "tau_cmd", "tau_m", "pose"):
        _same(getattr(fast, field), getattr(ref, field), field)
    _same(fast.signals, ref.signals, "signals")
    _same(_plant_state(bf.plant), _plant_state(br.plant), "plant")
    _same(_controller_state(bf.controller), _controller_state(br.controller), "controller")
    assert bf.plant.end_stop_hits == br.plant.end_stop_hits > 0
    assert fast.meta["fused_handbacks"]["plant"] > 0
    assert 0 < fast.meta["fused_periods"] < fast.meta["steps"]


def _poisoned(fused_on: bool, where: str):
    """fig4_5_smpc_delay_locked (every period compiled) with a NaN put in at its reset: in
    the super-twisting's integral (the first torque is not finite) or in the second slot of
    the torque channel's delay line (the plant's state is not finite after period 2)."""
    b = load_scenario("fig4_5_smpc_delay_locked", ["duration=0.05"]).build()
    part = b.controller.switching if where == "torque" else b.plant.delay
    reset = part.reset

    def poisoned(*args):
        reset(*args)
        if where == "torque":
            part.w[0] = np.nan
        else:
            part.buffer[1, 0] = np.nan

    part.reset = poisoned
    return b, simulate(b.plant, b.controller, 0.05, fused=fused_on)


@pytest.mark.parametrize("where", ["torque", "state"])
def test_a_non_finite_torque_or_state_ends_both_loops_alike(where):
    (bf, fast), (br, ref) = _poisoned(True, where), _poisoned(False, where)
    assert not fast.meta["success"] and fast.meta["message"] == ref.meta["message"]
    assert fast.meta["steps"] == ref.meta["steps"] == (1 if where == "torque" else 2)
    assert fast.meta["fused_handbacks"][where] == 1
    assert fast.meta["fused_periods"] == fast.meta["steps"]
    for field in ("t", "q", "qd", "tau_cmd", "tau_m", "pose"):
        _same(getattr(fast, field), getattr(ref, field), field)
    _same(fast.signals, ref.signals, "signals")
    _same(fast.meta["events"], ref.meta["events"], "events")
    _same(_plant_state(bf.plant), _plant_state(br.plant), "plant")
    _same(_controller_state(bf.controller), _controller_state(br.controller), "controller")


def test_the_joint_space_smc_runs_every_period_compiled():
    """The joint-space SMC's kernel in the compiled loop (the comparison above is not
    vacuous for it): every period of its scenarios without joint limits or a filtered
    channel."""
    for name in ("fig2_9_smc_sta", "fig3_4_predictive_smc", "fig2_8a_smc_sign"):
        res, b = _compare(name)
        assert res.meta["fused_periods"] == res.meta["steps"], name


@pytest.mark.parametrize("extra", [(), ("controller.prediction=\"euler\"", "plant.delay=2"),
                                   ("controller.fl_acceleration=\"model\"",),
                                   ("controller.qdd_max=0.5",)])
def test_the_3rd_order_joint_space_smc_runs_every_period_compiled(extra):
    """JointSMC3's kernel in the compiled loop, the channel's arrays advanced in place: every
    period, bit for bit the Python loop's (with the delay's prediction, the model's
    acceleration, a joint limit's clip that cuts)."""
    res, b = _compare("fig5_5_smc3", extra=extra)
    assert res.meta["fused_periods"] == res.meta["steps"]
    if extra == ("controller.qdd_max=0.5",):
        assert b.controller.stack.events


def test_no_runner_without_the_compiled_period():
    """A plant without the compiled period (MuJoCo): no runner, the loop is the Python one,
    every period; a controller whose step is not all compiled (the 3rd-order joint-space
    SMC with the numerical rate terms) runs every period in Python and says why."""
    b = load_scenario(REFERENCE_SCENARIO, ["duration=0.05", "plant.engine='mujoco'"]).build()
    logs = dict(t=np.zeros(50), signals={k: None for k in b.controller.signal_shapes()})
    assert fused.FusedPeriods.for_run(b.plant, b.controller, logs) is None
    res = simulate(b.plant, b.controller, 0.05)
    assert res.meta["fused_periods"] == 0 and res.meta["success"]
    b = load_scenario("fig5_5_smc3", ["duration=0.05", "controller.fl_method=\"numerical\""]
                      ).build()
    res = simulate(b.plant, b.controller, 0.05)
    assert res.meta["fused_periods"] == 0 and res.meta["success"]
    assert res.meta["python_part"].startswith("the channel's numerical rate terms")


POSTURE = ('controller.tasks=[{type="posture", priority=%d, weight=1e-4, kp=25.0, kd=10.0, '
           'q_p=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]}]')


@pytest.mark.parametrize(("overrides", "says"), [
    ([], None),  # the default: compiled, but for the steps that need the QP (counted)
    ([POSTURE % 2], None),  # a posture task below the impedance: compiled too
    (["plant.engine='mujoco'"], "the plant (MujocoPlant) has no compiled period"),
    ("fig5_13_smpc3", None),  # the 3rd-order law: compiled periods too
    ("impedance_wrench", "an external wrench acts on the plant"),
])
def test_the_run_says_which_part_kept_it_in_python(overrides, says):
    """``meta["python_part"]`` names the part that kept a run's periods in Python, and the
    metrics (metrics.json, the summary) carry it; None where no part did."""
    from opspace.sim.metrics import compute_metrics

    name, overrides = (overrides, []) if isinstance(overrides, str) else (REFERENCE_SCENARIO,
                                                                        overrides)
    b = load_scenario(name, [*overrides, "duration=0.05"]).build()
    res = simulate(b.plant, b.controller, 0.05)
    part = res.meta["python_part"]
    if says is None:
        assert part is None and res.meta["fused_periods"] > 0
    else:
        assert part is not None and part.startswith(says), part
        assert res.meta["fused_periods"] == 0
    assert compute_metrics(res)["cost"]["python_part"] == part


def test_a_task_the_compiled_step_does_not_take_is_named():
    """A task other than the impedance, the joint-velocity and posture tasks below it (here
    a posture task at the impedance's own level, which a scenario cannot ask for) keeps the
    periods in Python, and the run says which task."""
    from opspace.control.tasks import PostureTask

    b = load_scenario(REFERENCE_SCENARIO, ["duration=0.05"]).build()
    st = b.controller.stack
    st.tasks = (st.tasks[0], PostureTask(b.controller.n, b.plant.q.copy(), priority=1,
                                         weight=1e-4), *st.tasks[1:])
    res = simulate(b.plant, b.controller, 0.05)
    assert res.meta["fused_periods"] == 0 and res.meta["success"]
    assert res.meta["python_part"].startswith("the task stack's posture task at priority 1")


def test_a_users_switching_function_is_named():
    from opspace.control.switching import Sign

    class Half(Sign):
        def __call__(self, sigma, dt=None):
            return 0.5 * super().__call__(sigma, dt)

    b = load_scenario("fig2_8a_smc_sign", ["duration=0.02"]).build()
    b.controller.switching = Half(b.controller.switching.K)
    res = simulate(b.plant, b.controller, 0.02)
    assert res.meta["fused_periods"] == 0
    assert res.meta["python_part"].startswith("the switching function Half is the user's")


def test_a_replaced_step_or_measure_is_called_every_period():
    """A spy put on the controller's step or the plant's measure (as the tests and the
    benchmarks do) sees every period: such a run stays in the Python loop."""
    for part, name in (("controller", "step"), ("plant", "measure")):
        b = load_scenario(REFERENCE_SCENARIO, ["duration=0.05"]).build()
        obj = getattr(b, part)
        calls, orig = [], getattr(obj, name)

        def spy(*a, orig=orig, calls=calls):
            calls.append(1)
            return orig(*a)

        setattr(obj, name, spy)
        res = simulate(b.plant, b.controller, 0.05)
        assert res.meta["fused_periods"] == 0
        assert len(calls) == res.meta["steps"] + (part == "plant")  # (+ the reset's reading)


def test_ctrl_c_during_a_compiled_run_is_held_until_its_periods_count(monkeypatch):
    """A Ctrl-C that arrives while a run of compiled periods is called (here: right after the
    second run returns) is delivered once the run is committed and counted: the result ends
    as interrupted with every period the plant completed, and the plant and the controller
    are those of the Python loop run for exactly that many periods."""
    import os
    import signal

    real, calls = native._native.run_periods, []

    def interrupted(*args):
        out = real(*args)
        calls.append(out[0])
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGINT)
        return out

    monkeypatch.setattr(native._native, "run_periods", interrupted)
    bf, fast = _run("fig4_5_smpc_delay_locked", True, 0.5)
    monkeypatch.setattr(native._native, "run_periods", real)
    steps = sum(calls)
    assert fast.meta["events"][-1]["kind"] == "interrupted" and not fast.meta["success"]
    assert fast.meta["steps"] == steps == bf.plant.k == 2 * fused.CHUNK
    br, ref = _run("fig4_5_smpc_delay_locked", False, steps * bf.plant.Ts)
    for field in ("t", "q", "qd", "tau_cmd", "tau_m", "pose"):
        _same(getattr(fast, field), getattr(ref, field), field)
    _same(_plant_state(bf.plant), _plant_state(br.plant), "plant")
    _same(_controller_state(bf.controller), _controller_state(br.controller), "controller")
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_wrapper_forwarding_to_the_smpc_keeps_its_own_step():
    """A controller that forwards attribute lookups to an inner op-space SMPC (as the
    momentum-observer wrapper does) is not taken for it: its own step runs every period."""
    from opspace.control.base import Controller

    b = load_scenario(REFERENCE_SCENARIO, ["duration=0.05"]).build()
    inner = b.controller

    class Forwarding(Controller):
        name = "forwarding"

        def __init__(self):
            super().__init__(inner.model, inner.Ts)
            self.calls = 0

        def __getattr__(self, name):
            return getattr(inner, name)

        def signal_shapes(self):
            return inner.signal_shapes()

        def _reset(self, meas):
            inner.reset(meas)

        def _step(self, meas, dt):
            self.calls += 1
            tau = inner.step(meas)
            self.signals = inner.signals
            return tau

    ctrl = Forwarding()
    res = simulate(b.plant, ctrl, 0.05)
    assert res.meta["fused_periods"] == 0 and ctrl.calls == res.meta["steps"] == 50


def test_a_replaced_sensor_part_keeps_the_python_loop():
    """The sensor's read replaced on the instance (or a sensor of another class): the
    compiled period, which reads the exact state itself, does not stand in for it."""
    b = load_scenario(REFERENCE_SCENARIO, ["duration=0.05"]).build()
    read, calls = b.plant.sensor.read, []

    def spy(*a):
        calls.append(1)
        return read(*a)

    b.plant.sensor.read = spy
    res = simulate(b.plant, b.controller, 0.05)
    assert res.meta["fused_periods"] == 0 and len(calls) == res.meta["steps"] + 1
