"""Smooth gain and target changes: the interpolator and the limiter against
closed forms, and runs against the ideal impedance model with the same K(t) and x_d(t).

The runs come from ``opspace.studies.smooth_study`` (docs/smooth-changes.md's numbers, printed by
``tools/smooth_report.py``): K 200 -> 600 N/m while the arm moves, and a 0.3 m target jump
(scenario ``smooth_target_jump``).
"""

from __future__ import annotations

import numpy as np
import pytest

from opspace.control.impedance_schedule import ImpedanceSchedule
from opspace.control.target_limiter import TargetLimiter
from opspace.core.errors import ConfigError, ScenarioError
from opspace.sim.scenario import Scenario, load_raw
from opspace.studies import smooth_study as report


# -- the interpolator ---------------------------------------------------------------------
def test_schedule_without_deflection_is_the_linear_ramp():
    """e = 0: nothing to pay, so K(t), D(t) are the closed-form linear ramp, monotone, and
    reach the new values exactly at t0 + ramp."""
    K, D = np.array([100.0, 50.0]), np.array([20.0, 20.0])
    K1, D1 = np.array([400.0, 10.0]), np.array([30.0, 5.0])
    sch = ImpedanceSchedule(K, D, [(0.1, K1, D1, 0.25, 0.0)])
    dt, Ks, Ds, ts = 1e-3, [], [], []
    for k in range(500):
        t = k * dt
        sch.step(t, dt, np.zeros(2), np.ones(2))
        Ks.append(K.copy()), Ds.append(D.copy()), ts.append(t)
    Ks, Ds, ts = np.array(Ks), np.array(Ds), np.array(ts)
    # the change starts at the first step at t >= 0.1 and advances dt / ramp per step, from
    # that step on
    s = np.clip((np.round(ts / dt) - 99) / 250.0, 0.0, 1.0)[:, None]
    s[ts < 0.1 - 1e-12] = 0.0
    K0 = np.array([100.0, 50.0])
    np.testing.assert_allclose(Ks, K0 + s * (K1 - K0), atol=1e-9)
    np.testing.assert_allclose(Ds, 20.0 + s * (D1 - 20.0), atol=1e-9)
    assert np.all(np.diff(Ks[:, 0]) >= 0) and np.all(np.diff(Ks[:, 1]) <= 0)
    np.testing.assert_array_equal(Ks[-1], K1)
    assert not sch.active


def test_tank_never_pays_more_than_the_damper_dissipated(rng):
    """A random deflection and velocity: the cumulative energy put into the spring by the
    increase, sum 0.5 e^2 dK, never exceeds budget + the damper's dissipation the tank was
    credited with (sum D min(v^2) dt), up to rounding; K monotone toward K1; a decrease on
    the other coordinate is free (the plain ramp)."""
    m, dt = 2, 1e-3
    K, D = np.array([100.0, 400.0]), np.array([10.0, 10.0])
    sch = ImpedanceSchedule(K, D)
    sch.start(K=[800.0, 100.0], ramp=0.05, budget=0.01)
    paid = np.zeros(m)
    credit = np.full(m, 0.01)
    v_prev, steps = None, 0
    while sch.active and steps < 100000:
        e, v = rng.normal(0.0, 0.05, m), rng.normal(0.0, 0.1, m)
        K_before = K.copy()
        sch.step(steps * dt, dt, e, v)
        if v_prev is not None:
            credit += 10.0 * np.minimum(v_prev ** 2, v ** 2) * dt
        v_prev, steps = v, steps + 1
        dK = K - K_before
        assert dK[0] >= 0.0 and dK[1] <= 0.0  # monotone toward the new values
        paid += 0.5 * e * e * np.maximum(dK, 0.0)
        assert paid[0] <= credit[0] * (1 + 1e-9)
    assert K.tolist() == [800.0, 100.0]  # both reached
    # the tank, not the ramp (50 steps), set the pace of the increase: the test can fail
    assert steps > 2 * 50


def _ideal_1d(K_of_step, M=1.0, D=8.0, x0=0.05, steps=600, dt=1e-3):
    """Exact per-step solution of M x'' + D x' + K x = 0 with K held over each step;
    K_of_step(k, x, v) -> K (the schedule sees the model's own state)."""
    z, H, Ad = np.array([x0, 0.0]), [], {}
    for k in range(steps):
        Kk = K_of_step(k, z[0], z[1])
        H.append(0.5 * M * z[1] ** 2 + 0.5 * Kk * z[0] ** 2)
        if Kk not in Ad:  # e^(A dt) by the eigen-decomposition (distinct poles here)
            lam, V = np.linalg.eig(np.array([[0.0, 1.0], [-Kk / M, -D / M]]))
            Ad[Kk] = (V @ np.diag(np.exp(lam * dt)) @ np.linalg.inv(V)).real
        z = Ad[Kk] @ z
    return np.array(H)


def test_ideal_energy_does_not_grow_through_a_stiffness_increase():
    """The ideal 1-D impedance (exact solution) with K 100 -> 900 N/m at t = 0.1 s under the
    schedule: its stored energy never exceeds its value at the change (the tank's guarantee;
    1e-9 J: rounding). The same change as a plain linear ramp (no tank) raises it: the check
    can fail."""
    K, D = np.array([100.0]), np.array([8.0])
    sch = ImpedanceSchedule(K, D, [(0.1, np.array([900.0]), None, 0.2, 0.0)])

    def scheduled(k, x, v):
        sch.step(k * 1e-3, 1e-3, np.array([x]), np.array([v]))
        return K[0]

    H = _ideal_1d(scheduled)
    assert K[0] == 900.0  # reached
    assert np.max(H[100:] - H[99]) <= 1e-9
    H_plain = _ideal_1d(lambda k, x, v: 100.0 + 800.0 * min(max(k - 100, 0) / 200.0, 1.0))
    assert np.max(H_plain[100:] - H_plain[99]) > 0.1 * H_plain[99]


# -- the target limiter ----------------------------------------------------------------------
def test_limiter_follows_the_closed_form_trapezoid():
    """0.3 m at 0.25 m/s, 1 m/s^2: the time-optimal trapezoid (accelerate 0.25 s, cruise,
    brake 0.25 s; T = d / v + v / a = 1.45 s). The limited target is within one step's
    travel (v dt) of it, its finite differences within the bounds, and it lands on the goal
    without overshoot."""
    dt, d, vm, am = 1e-3, 0.3, 0.25, 1.0
    lim = TargetLimiter(vm, am, 1)
    lim.reset([0.0], [d])
    p = np.array([0.0] + [lim.step(dt)[0] for _ in range(1600)])
    t = np.arange(p.size) * dt
    T, ta = d / vm + vm / am, vm / am

    def trapezoid(t):
        return np.where(t < ta, 0.5 * am * t ** 2, np.where(
            t < T - ta, 0.5 * am * ta ** 2 + vm * (t - ta),
            d - 0.5 * am * np.clip(T - t, 0.0, None) ** 2))

    assert np.max(np.abs(p - trapezoid(t))) <= vm * dt
    v = np.diff(p) / dt
    assert np.max(np.abs(v)) <= vm * (1 + 1e-9)
    assert np.max(np.abs(np.diff(v) / dt)) <= am * (1 + 1e-6)
    assert p.max() <= d + 1e-15 and p[-1] == d  # 1e-15: the rounding of p + dt v
    assert abs(t[np.argmax(p >= d)] - T) <= 2 * dt


def test_limiter_wraps_angles():
    """A yaw target across +-pi goes the short way (0.2 rad, not 2 pi - 0.2)."""
    lim = TargetLimiter(1.0, 10.0, 1, angle_rows=[True])
    lim.reset([np.pi - 0.1], [-np.pi + 0.1])
    for _ in range(1000):
        p = lim.step(1e-3)
    assert abs(p[0] - (np.pi + 0.1)) < 1e-12  # p + e: continuous, 0.2 rad further


# -- runs -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def stiffness_runs():
    return {mode: report.stiffness_change(mode) for mode in ("naive", "ramp")}


def test_ramped_stiffness_change_has_no_torque_jump(stiffness_runs):
    """The largest torque step around the change, ramped over 0.3 s vs K set at once: the
    ramp spreads dK over 300 steps, so its own part of a step is 1/300 of the instantaneous
    one; 1/20 leaves room for the motion's own torque steps (in both runs)."""
    naive, ramp = stiffness_runs["naive"], stiffness_runs["ramp"]
    assert ramp["torque_step"] <= naive["torque_step"] / 20.0
    assert ramp["controller"].K.tolist() == [report.K_NEW] * 3  # the change completed


def test_ramped_stiffness_change_injects_no_energy(stiffness_runs):
    """H = sum 0.5 M xd^2 + 0.5 K(t) e^2 of the run: set at once, K jumps and H with it by
    0.5 dK |e|^2 (closed form; at least half of it must show); under the schedule the ideal
    H never exceeds its value at the change (tank), so the run's rise is at most 5% of that
    jump (the SMC's tracking of the ideal)."""
    naive, ramp = stiffness_runs["naive"], stiffness_runs["ramp"]
    res = naive["result"]
    k_c = int(np.argmax(res.t >= report.T_CHANGE - 1e-12))
    e = res.pose[k_c, :3] - naive["controller"].x_d
    jump = 0.5 * (report.K_NEW - 200.0) * float(e @ e)
    assert naive["energy_rise"] >= 0.5 * jump
    assert ramp["energy_rise"] <= 0.05 * jump


def test_ramped_stiffness_change_tracks_the_varying_ideal(stiffness_runs):
    """The reference follows the controller's K(t): the run is within 1/5 of the distance
    between that reference and the constant-gain ideal (which the change really moves)."""
    err, moved = report.reference_check(stiffness_runs["ramp"])
    assert moved > 1e-3  # the change moves the ideal by more than a millimetre
    assert err <= moved / 5.0


@pytest.fixture(scope="module")
def jump_runs():
    return {"limited": report.target_jump(True),
            "at_once": report.target_jump(False, duration=0.5)}


def test_target_jump_is_rate_limited(jump_runs):
    """The x_d the controller used (logged): finite differences within 0.25 m/s, 1 m/s^2
    (by construction of the limiter; this checks it is what the controller acted on), and
    the goal reached."""
    r = jump_runs["limited"]
    res, ctrl = r["result"], r["controller"]
    x_d = res.signals["x_d"]
    v = np.diff(x_d, axis=0) / res.Ts
    assert np.max(np.abs(v)) <= 0.25 * (1 + 1e-9)
    assert np.max(np.abs(np.diff(v, axis=0) / res.Ts)) <= 1.0 * (1 + 1e-6)
    np.testing.assert_array_equal(x_d[-1], ctrl.limiter.goal)


def test_target_jump_does_not_lunge(jump_runs):
    """Peak end-effector speed: the ideal overdamped impedance filters the limited target's
    rate (<= v_max) with a nonnegative impulse response, so it never exceeds v_max; 20% for
    the SMC. At once, the ideal response to the 0.3 m step peaks at
    A K / (M (p2 - p1)) (e^-p1 t* - e^-p2 t*) (closed form, ~1.2 m/s); the arm must show at
    least half of that lunge (else the comparison would be empty)."""
    assert jump_runs["limited"]["peak_speed"] <= 1.2 * 0.25
    M, D, K, A = 1.0, 40.0, 200.0, 0.3
    p1, p2 = (D - np.sqrt(D * D - 4 * M * K)) / 2, (D + np.sqrt(D * D - 4 * M * K)) / 2
    ts = np.log(p2 / p1) / (p2 - p1)
    peak = A * K / (M * (p2 - p1)) * (np.exp(-p1 * ts) - np.exp(-p2 * ts))
    assert jump_runs["at_once"]["peak_speed"] >= 0.5 * peak


def test_target_jump_tracks_the_limited_ideal(jump_runs):
    """The reference is the ideal impedance about the same limited x_d(t): the run follows
    it within 5 mm, a tenth of the ideal's own lag behind the cruising target
    (D v_max / K = 50 mm), which a reference about the raw jump would miss by far."""
    assert jump_runs["limited"]["max_tracking_error"] <= 0.1 * 40.0 * 0.25 / 200.0


# -- the step API, the static path, errors ------------------------------------------------
def _scenario(**controller):
    raw, _ = load_raw("smooth_target_jump")
    raw = {**raw, "duration": 0.1, "controller": {**raw["controller"], **controller}}
    for k, v in list(raw["controller"].items()):
        if v is None:
            del raw["controller"][k]
    return Scenario(raw)


def test_set_target_keeps_the_surface_continuous():
    """A 1 cm target jump by set_target (no limiter): the surface S = M x' + int(D x') +
    int(K e) - int(h) + c does not jump (the form (4.3) would, by D dx_d = 0.4 N s); 0.04:
    a tenth of that."""
    from opspace.sim.simulate import simulate

    built = _scenario(target_v_max=None, target_a_max=None, x_d=None).build()
    ctrl, step = built.controller, built.controller.step
    goal = ctrl.x_d + np.array([0.0, 0.01, 0.0])

    def stepped(meas):
        if abs(meas.t - 0.05) < 1e-9:
            ctrl.set_target(goal)
        return step(meas)

    ctrl.step = stepped
    res = simulate(built.plant, ctrl, 0.1, impedance=built.impedance)
    k = int(np.argmax(res.t >= 0.05 - 1e-9))
    dS = np.abs(res.signals["S"][k] - res.signals["S"][k - 1])
    assert np.max(dS) <= 0.1 * 40.0 * 0.01
    np.testing.assert_array_equal(ctrl.x_d, goal)
    assert ctrl.impedance_history() is not None


def test_without_changes_the_controller_takes_the_static_path():
    """No schedule, no limit, no step-API call: (4.3) as before (no history, no extra
    signals). docs/smooth-changes.md records the bit-for-bit comparison with the code without
    the changes."""
    built = _scenario(target_v_max=None, target_a_max=None, x_d=None).build()
    ctrl = built.controller
    assert not ctrl.configured_varying
    assert "imp_K" not in ctrl.signal_shapes()
    from opspace.sim.simulate import simulate

    simulate(built.plant, ctrl, 0.02)
    assert ctrl.impedance_history() is None


@pytest.mark.parametrize("controller, field", [
    ({"schedule": [{"type": "ramp", "t": 0.1}]}, "controller.schedule[0].K"),
    ({"schedule": [{"type": "ramp", "t": -1.0, "K": 300.0}]}, "controller.schedule[0].t"),
    ({"schedule": [{"type": "ramp", "t": 0.1, "K": [1.0, 2.0]}]},
     "controller.schedule[0].K"),
    ({"schedule": [{"t": 0.1, "K": 300.0}]}, "controller.schedule[0].type"),
    ({"target_a_max": None}, "controller.target_a_max"),
    ({"target_v_max": -1.0}, "controller.target_v_max"),
])
def test_bad_schedule_or_limit_is_a_one_line_error(controller, field):
    with pytest.raises(ScenarioError) as exc:
        _scenario(**controller).build()
    assert exc.value.field == field
    assert "\n" not in str(exc.value)


def test_step_api_refuses_bad_values():
    ctrl = _scenario().build().controller
    for kwargs, field in (({"K": [1.0, -2.0, 3.0]}, "K"), ({"K": "stiff"}, "K"),
                          ({"D": [1.0, 2.0]}, "D"), ({"K": 300.0, "ramp": -1.0}, "ramp")):
        with pytest.raises(ConfigError) as exc:
            ctrl.set_impedance(**kwargs)
        assert exc.value.field.endswith(field)
    with pytest.raises(ConfigError):
        ctrl.set_target([0.4, 0.1])


def test_scenario_schedule_is_the_step_api():
    """controller.schedule = [{type = "ramp", t = 0.05, K = 600, ramp = 0.05}] and
    set_impedance(K=600, ramp=0.05) at t = 0.05 s, after a 1 cm set_target: the same K(t)
    (one interpolator; to 1e-12 relative: the energy tank paces it by the state, and the API
    run takes the compiled constant-gain step until its set_target, the scheduled one the
    Python step throughout, so their states differ by rounding) and the same torques up to
    rounding (the scheduled controller runs the integral surface from the start, the other
    switches to it at the set_target; 1e-6 N m: rounding, far below the torques' own
    steps)."""
    from opspace.sim.simulate import simulate

    runs = {}
    for how in ("schedule", "api"):
        sched = [{"type": "ramp", "t": 0.05, "K": 600.0, "ramp": 0.05}] \
            if how == "schedule" else None
        built = _scenario(target_v_max=None, target_a_max=None, x_d=None, schedule=sched,
                          D=60.0).build()
        ctrl, step = built.controller, built.controller.step
        goal = ctrl.x_d + np.array([0.0, 0.01, 0.0])  # a deflection for K to act on

        def stepped(meas, ctrl=ctrl, step=step, how=how, goal=goal):
            if abs(meas.t - 0.02) < 1e-9:
                ctrl.set_target(goal)
            if how == "api" and abs(meas.t - 0.05) < 1e-9:
                ctrl.set_impedance(K=600.0, ramp=0.05)
            return step(meas)

        ctrl.step = stepped
        runs[how] = (simulate(built.plant, ctrl, 0.12), ctrl.impedance_history())
    (ra, ha), (rb, hb) = runs["schedule"], runs["api"]
    ka = ha[2][np.searchsorted(ha[0], hb[0])]
    np.testing.assert_allclose(ka, hb[2], rtol=1e-12, atol=0)
    assert np.all(hb[2][-1] > 300.0)  # the change is under way (the tank sets its pace)
    np.testing.assert_allclose(ra.tau_cmd, rb.tau_cmd, rtol=0, atol=1e-6)


# -- the history and the reset (review findings) -------------------------------------------
def test_the_history_is_found_behind_wrappers():
    from opspace.sim.simulate import impedance_history

    class Inner:
        def impedance_history(self):
            return "history"

    class Wrapper:  # ObservedWrench, the experiment: the controller they wrap is .inner
        def __init__(self, inner):
            self.inner = inner

    assert impedance_history(Wrapper(Wrapper(Inner()))) == "history"
    assert impedance_history(Wrapper(object())) is None


def _stepped(name: str, steps: int, each=None):
    from opspace.core.measurement import Measurement

    sc = Scenario(load_raw(name)[0])
    c = sc.build().controller
    q = np.asarray(sc.data["robot"]["q0"], dtype=float)
    c.reset(Measurement(t=0.0, q=q, qd=np.zeros(c.n)))
    for k in range(steps):
        if each is not None:
            each(c)
        c.step(Measurement(t=(k + 1) * sc.data["Ts"], q=q, qd=np.zeros(c.n)))
    return c, q


def test_re_setting_the_same_target_every_period_does_not_grow_the_history():
    # the runtime's task-error clip calls set_target every period: run-length history
    x_d = [None]

    def same(c):
        x_d[0] = x_d[0] if x_d[0] is not None else np.array(c.x_d, dtype=float)
        c.set_target(x_d[0])

    c, _ = _stepped("impedance_wrench", 60, same)
    assert len(c.impedance_history()[0]) == 1


def test_a_pending_set_target_is_taken_at_a_reset():
    from opspace.core.measurement import Measurement

    c, q = _stepped("impedance_wrench", 3)
    goal = np.array(c.x_d, dtype=float) + [0.01, 0.0, 0.0]
    c.set_target(goal)  # not taken yet: no step since
    c.reset(Measurement(t=0.0, q=q, qd=np.zeros(c.n)))
    np.testing.assert_array_equal(c.x_d, goal)
