"""The 3rd-order, filter-aware controllers (thesis chapter 5) against independent
references: the discrete channel law through the filter's exact zero-order-hold step, the
3rd-order ideal impedance against closed forms, JointSMC3 / OpSpaceSMPC3 in closed loop
against our own ``solve_ivp`` of ``P e''' + Q e'' + R e' + T e = 0``, the predictive path
with a known delay, and the one-line errors of a filter-aware scenario.

References: the filter ``F1 = alpha / (s + beta)`` is ``x3' = alpha tau - beta x3``, so with
``tau`` held over ``[0, Ts]`` (derived here, not taken from the code)::

    x3(Ts) = a x3(0) + (1 - a) (alpha / beta) tau,   a = exp(-beta Ts).

The rate terms ``Bd qdd + Nd`` are the time derivative of Pinocchio's RNEA along the motion
at a fixed ``qdd``, by a 4th-order central difference (not the model's analytic
derivatives). The ideal responses are this file's own DOP853 solves (rtol 1e-11) of the
thesis's equations from the run's initial state, with ``e''(0) = 0`` (the arm starts at rest,
held by a channel in steady state).
Equations: docs/equations.md §11, §12.
"""

import subprocess
import sys
import tomllib

import numpy as np
import pinocchio as pin
import pytest
from conftest import run_cached
from scipy.integrate import solve_ivp

from opspace.control.config import BuildContext, check_impedance3
from opspace.control.filtered_channel import FilteredTorqueChannel
from opspace.core.errors import ScenarioError
from opspace.core.impedance import ImpedanceModel, ideal_response
from opspace.core.torque_filter import F1
from opspace.robots import load_robot
from opspace.sim.scenario import CATALOGUE, load_scenario

ALPHA, BETA = 74.93, 72.9  # F1(s) = 74.93 / (s + 72.9), docs/equations.md §3.2
H = 1e-5  # [s] step of the reference central differences


def zoh_filter_step(x3, tau, Ts, alpha=ALPHA, beta=BETA):
    """``x3`` after one period of ``x3' = alpha tau - beta x3`` with ``tau`` held."""
    a = np.exp(-beta * Ts)
    return a * x3 + (1.0 - a) * (alpha / beta) * tau


def rate_terms_reference(m, q, qd, qdd):
    """``d/dt [B(q) qdd + N(q, qd)]`` at fixed qdd along ``q(t), qd(t)``: 4th-order central
    difference of Pinocchio's RNEA (truncation O(H^4), rounding ~1e-11 relative)."""
    def f(t):
        return pin.rnea(m.model, m.data, q + t * qd + 0.5 * t * t * qdd, qd + t * qdd, qdd)

    return (-f(2 * H) + 8 * f(H) - 8 * f(-H) + f(-2 * H)) / (12 * H)


def mass_matrix_reference(m, q):
    B = pin.crba(m.model, m.data, q)
    return np.triu(B) + np.triu(B, 1).T


def third_order_response(P, Q, R, T, e0, ed0, t):
    """``e(t)`` (K, m) of ``P e''' + Q e'' + R e' + T e = 0`` per coordinate from
    ``(e0, ed0, 0)``: our own DOP853 solve."""
    out = []
    for i in range(len(e0)):
        def rhs(_, z, i=i):
            return [z[1], z[2], -(Q[i] * z[2] + R[i] * z[1] + T[i] * z[0]) / P[i]]

        sol = solve_ivp(rhs, (t[0], t[-1]), [e0[i], ed0[i], 0.0], method="DOP853",
                        t_eval=t, rtol=1e-11, atol=1e-13)
        assert sol.success
        out.append(sol.y[0])
    return np.array(out).T


def catalogue_controller(name):
    return tomllib.loads((CATALOGUE / f"{name}.toml").read_text())["controller"]


# -- 1. the discrete channel law -------------------------------------------------------------
@pytest.mark.parametrize("name", ["planar2", "yumi_left"])
@pytest.mark.parametrize("Ts", [1e-3, 4e-3])
def test_discrete_law_realises_the_commanded_change_of_x3_over_one_period(name, Ts):
    """Over one ZOH period through the exact filter step, ``torque_for_jerk`` moves x3 by
    exactly ``Ts (B v + Bd qdd + Nd)`` (the FL law's rate ``x3' = B v + ...`` as a mean over
    the period); the continuous law (``discrete=False``) falls short of it by the factor
    ``(1 - a) / (beta Ts)``: 3.56 % for F1 at 1 ms (``beta Ts / 2 = 3.645 %`` to first
    order), on every component."""
    m = load_robot(name, with_friction=False)  # exact belief: n_scale 1
    rng = np.random.default_rng(7)
    disc = FilteredTorqueChannel(m, Ts, F1)
    cont = FilteredTorqueChannel(m, Ts, F1, discrete=False)
    bT = BETA * Ts
    ratio = (1.0 - np.exp(-bT)) / bT  # the continuous law's share of the target
    for _ in range(5):
        q = rng.uniform(np.maximum(m.q_min, -2.0), np.minimum(m.q_max, 2.0))
        qd, qdd = rng.uniform(-1.0, 1.0, m.n), rng.uniform(-3.0, 3.0, m.n)
        v = rng.uniform(-50.0, 50.0, m.n)
        x3 = pin.rnea(m.model, m.data, q, qd, qdd)  # the filtered torque that gives qdd
        target = Ts * (mass_matrix_reference(m, q) @ v + rate_terms_reference(m, q, qd, qdd))
        tau = disc.torque_for_jerk(q, qd, qdd, x3, v)
        got = zoh_filter_step(x3, tau, Ts) - x3
        # relative to the largest component: measured <= 5e-11 (the rounding of the
        # reference's central difference, macheps |RNEA| / H); 1e-9 is a 20x margin, and
        # 4e7 times below the continuous law's 3.6 % shortfall
        tol = 1e-9 * np.abs(target).max()
        np.testing.assert_allclose(got, target, rtol=0, atol=tol)
        tau_c = cont.torque_for_jerk(q, qd, qdd, x3, v)
        got_c = zoh_filter_step(x3, tau_c, Ts) - x3
        np.testing.assert_allclose(got_c, ratio * target, rtol=0, atol=tol)
    if Ts == 1e-3:
        assert 1.0 - ratio == pytest.approx(0.0355802, abs=1e-7)
    # the shortfall is beta Ts / 2 to first order: |1 - ratio - bT/2| <= (bT)^2 / 6
    assert abs((1.0 - ratio) - bT / 2) <= bT * bT / 6


def test_discrete_law_tends_to_the_continuous_law_as_Ts_shrinks():
    """``tau_discrete - tau_continuous = O(Ts)``: 100x smaller Ts, ~100x smaller gap."""
    m = load_robot("planar2", with_friction=False)
    q, qd, qdd, v = (np.array(a) for a in ([-0.5, 1.0], [0.3, -0.2], [1.0, 2.0], [20.0, -5.0]))
    x3 = pin.rnea(m.model, m.data, q, qd, qdd)
    gaps = []
    for Ts in (1e-3, 1e-5):
        tau_d = FilteredTorqueChannel(m, Ts, F1).torque_for_jerk(q, qd, qdd, x3, v)
        tau_c = FilteredTorqueChannel(m, Ts, F1, discrete=False).torque_for_jerk(
            q, qd, qdd, x3, v)
        gaps.append(np.abs(tau_d - tau_c).max() / np.abs(tau_c).max())
    assert 0 < gaps[1] < gaps[0] < 0.05
    assert gaps[0] / gaps[1] == pytest.approx(100.0, rel=0.05)  # first order in Ts


# -- 2. the 3rd-order ideal impedance --------------------------------------------------------
def _homogeneous_basis(poles_mult):
    """Functions ``phi_j(t)`` and their first two derivatives for the roots with
    multiplicities ``[(p, 1 or 2), ...]``: ``e^{pt}`` and ``t e^{pt}``."""
    fs = []
    for p, mult in poles_mult:
        fs.append((lambda t, p=p: np.exp(p * t), lambda t, p=p: p * np.exp(p * t),
                   lambda t, p=p: p * p * np.exp(p * t)))
        if mult == 2:
            fs.append((lambda t, p=p: t * np.exp(p * t),
                       lambda t, p=p: (1 + p * t) * np.exp(p * t),
                       lambda t, p=p: (2 * p + p * p * t) * np.exp(p * t)))
    return fs


def test_ideal_response_of_order3_matches_closed_forms():
    """``ideal_response`` with P solves ``P x''' + M x'' + D x' + K x = f`` (M, D, K the
    thesis's Q, R, T) from ``(x0, xd0, xdd0 = 0)``. Coordinate 0: the thesis's 5.4.3
    ``1, 4, 5, 2`` = ``(s + 1)^2 (s + 2)`` (a double pole), constant force ``T x_d + h``;
    coordinate 1: ``0.5, 3, 5.5, 3`` = ``0.5 (s + 1)(s + 2)(s + 3)``, force ``T x_d + A sin
    w t`` (particular solution by the transfer function at ``j w``)."""
    P, Q, R, T = (np.array(a) for a in ([1.0, 0.5], [4.0, 3.0], [5.0, 5.5], [2.0, 3.0]))
    x_d, h, A, w = np.array([0.4, -0.2]), 0.3, 0.7, 2.5
    x0, xd0 = np.array([0.1, 0.3]), np.array([-0.2, 0.5])

    def forcing(t):
        return T * x_d + np.array([h, A * np.sin(w * t)])

    imp = ImpedanceModel(M=Q, D=R, K=T, forcing=forcing, coordinate="task",
                         idx=np.arange(2), P=P)
    t = np.linspace(0.0, 6.0, 601)
    x, xd = ideal_response(imp, x0, xd0, t)

    # particular solutions (x_p, x_p', x_p'') as functions of t
    xs = (T[0] * x_d[0] + h) / T[0]
    Hjw = 1.0 / (P[1] * (1j * w) ** 3 + Q[1] * (1j * w) ** 2 + R[1] * 1j * w + T[1])
    parts = [
        (lambda t: xs + 0 * t, lambda t: 0 * t, lambda t: 0 * t),
        (lambda t: x_d[1] + A * np.imag(Hjw * np.exp(1j * w * t)),
         lambda t: A * np.imag(1j * w * Hjw * np.exp(1j * w * t)),
         lambda t: A * np.imag(-w * w * Hjw * np.exp(1j * w * t))),
    ]
    bases = [_homogeneous_basis([(-1.0, 2), (-2.0, 1)]),
             _homogeneous_basis([(-1.0, 1), (-2.0, 1), (-3.0, 1)])]
    for i in range(2):
        np.testing.assert_allclose(np.roots([P[i], Q[i], R[i], T[i]]).real.min(),
                                   -2.0 if i == 0 else -3.0, atol=1e-6)  # the stated poles
        fs, xp = bases[i], parts[i]
        Mx = np.array([[f[k](0.0) for f in fs] for k in range(3)])
        rhs = np.array([x0[i] - xp[0](0.0), xd0[i] - xp[1](0.0), 0.0 - xp[2](0.0)])
        c = np.linalg.solve(Mx, rhs)
        x_cf = xp[0](t) + sum(cj * f[0](t) for cj, f in zip(c, fs, strict=True))
        xd_cf = xp[1](t) + sum(cj * f[1](t) for cj, f in zip(c, fs, strict=True))
        # the solver runs at rtol 1e-10, atol 1e-12 on O(1) states: 1e-8 is a 100x margin
        np.testing.assert_allclose(x[:, i], x_cf, rtol=0, atol=1e-8)
        np.testing.assert_allclose(xd[:, i], xd_cf, rtol=0, atol=1e-8)
    # and the steady state of the constant-force coordinate is (T x_d + h) / T
    assert x[-1, 0] == pytest.approx(xs, abs=0.05)  # e^-6 * 6 ~ 0.015 left at t = 6


# -- 3. JointSMC3 on the 2-DOF arm -----------------------------------------------------------
SMC3 = "fig5_5_smc3"
SMC3_EXACT = ("duration=1.5", "model.n_scale=1.0", 'controller.switching="none"')


def _joint_error(res, built):
    """``q - q_ideal`` (K, 2): against our own solve with the controller's P, Q, R, T, which
    must be the scenario file's."""
    c, spec = built.controller, catalogue_controller(SMC3)
    for k in "PQRT":
        np.testing.assert_allclose(getattr(c, k), np.broadcast_to(spec[k], (2,)), rtol=0)
    qf = np.asarray(spec["q_final"])  # a step reference: e = q - q_final
    e_ideal = third_order_response(c.P, c.Q, c.R, c.T, res.q[0] - qf, res.qd[0], res.t)
    # the library's own reference (attached by simulate) agrees with ours
    np.testing.assert_allclose(res.reference["x_ref"], qf + e_ideal, rtol=0, atol=1e-8)
    return res.q - qf - e_ideal


def test_joint_smc3_exact_model_follows_the_ideal_3rd_order_response():
    """Exact belief (n_scale 1, filter model = plant filter F1, no delay), no switching: the
    joints follow ``P e''' + Q e'' + R e' + T e = 0`` from a 0.5 rad step. What is left is
    the sampled loop's O(Ts) error (jerk held over Ts, backward-difference acceleration):
    measured max 1.73e-4 / 2.69e-4 rad (joints 1, 2) at Ts = 1 ms, below ``Ts max |qd|``
    (2.7e-4 / 3.7e-4 rad); bound 5e-4 rad (1e-3 of the step). That it is the discretisation,
    not a modelling error, is shown by its first-order convergence: at Ts = 2 ms the error
    doubles (measured ratio 2.0; bound 1.6..2.4)."""
    res, _, built = run_cached(SMC3, *SMC3_EXACT)
    assert res.success, res.meta["message"]
    e = _joint_error(res, built)
    err1 = np.abs(e).max(axis=0)
    assert np.all(err1 < 5e-4), err1
    assert np.all(err1 > 1e-6)  # (a real run: the ideal is not the logged state itself)
    res2, _, built2 = run_cached(SMC3, *SMC3_EXACT, "Ts=0.002")
    err2 = np.abs(_joint_error(res2, built2)).max(axis=0)
    assert np.all((1.6 < err2 / err1) & (err2 / err1 < 2.4)), err2 / err1


def test_joint_smc3_underestimated_N_with_sta_still_follows():
    """The scenario as shipped: ``N_hat = 0.9 N`` and STA switching. The 10 % error of N
    enters the jerk channel as a disturbance; the STA's integral state needs a few hundred
    ms to build it up, so sigma leaves 0 (to 0.12 on joint 1) and the error grows during
    that reaching phase, then sigma is held at ~1e-5 and the error decays with the desired
    dynamics. Measured max 4.4e-3 / 9.1e-4 rad, last 0.3 s 7.2e-4 / 4.4e-5 rad, sigma there
    9e-6: bounds 1e-2 rad (2 % of the step) over the run, 2e-3 rad over the last 0.3 s,
    sigma < 1e-3 there. Without switching the same run drifts away (measured max 2.1e-2
    rad, still growing; sigma stuck at 0.17): 4.8x the STA's max error, bound > 3x."""
    res, _, built = run_cached(SMC3, "duration=1.5")
    assert res.success, res.meta["message"]
    e = _joint_error(res, built)
    assert np.all(np.abs(e).max(axis=0) < 1e-2)
    assert np.all(np.abs(e[-300:]).max(axis=0) < 2e-3)
    assert np.all(np.abs(res.signals["sigma"][-300:]).max(axis=0) < 1e-3)
    res0, _, built0 = run_cached(SMC3, "duration=1.5", 'controller.switching="none"')
    e0 = _joint_error(res0, built0)
    assert np.abs(e0).max() > 3 * np.abs(e).max()


# -- 4. OpSpaceSMPC3 on the YuMi -------------------------------------------------------------
SMPC3 = "fig5_13_smpc3"
SMPC3_EXACT = ("duration=1.5", "model.n_scale=1.0", 'controller.switching="none"')


def _task_error(res, built):
    """``x - x_ideal`` (K, 3) of ``P x''' + Q x'' + R x' + T (x - x_d) = 0`` (h = 0) from
    the run's initial pose and task velocity; P, Q, R, T and x_d from the scenario file."""
    spec = catalogue_controller(SMPC3)
    c = built.controller
    P, Q, R, T = (np.full(3, float(spec[k])) for k in "PQRT")
    for k, val in zip("PQRT", (P, Q, R, T), strict=True):
        np.testing.assert_allclose(getattr(c, k), val, rtol=0)
    x_d = np.asarray(spec["x_d"])
    x = res.pose[:, :3]
    xd0 = built.truth.kinematics(res.q[0], res.qd[0]).J[:3] @ res.qd[0]
    e_ideal = third_order_response(P, Q, R, T, x[0] - x_d, xd0, res.t)
    np.testing.assert_allclose(res.reference["x_ref"], x_d + e_ideal, rtol=0, atol=1e-8)
    return x - x_d - e_ideal


def test_opspace_smpc3_exact_model_tracks_the_ideal_task_impedance():
    """Exact belief (n_scale 1, F1 known), no delay, no friction, no switching: the end
    effector follows the thesis's 5.4.3 impedance (1, 4, 5, 2) toward a target 0.22 m away
    (6 cm covered in 1.5 s: double pole at -1 rad/s). Measured
    max 4.6e-5 / 4.7e-5 / 6.7e-5 m (x, y, z), rms 2.3e-5 / 3.1e-5 / 2.8e-5 m over 1.5 s: the
    sampled loop's O(Ts) error (about ``Ts max |x'|``, max |x'| = 0.054 m/s), accumulated
    along the slow double pole at -1 rad/s. Bounds 1.5e-4 m max, 7e-5 m rms (2x margin)."""
    res, _, built = run_cached(SMPC3, *SMPC3_EXACT, "plant.delay=0")
    assert res.success, res.meta["message"]
    assert not res.meta["scenario"]["plant"]["friction"]
    e = _task_error(res, built)
    assert np.all(np.abs(e).max(axis=0) < 1.5e-4), np.abs(e).max(axis=0)
    assert np.all(np.sqrt(np.mean(e**2, axis=0)) < 7e-5)
    # the move is real (slow poles: 6 cm of the 0.22 m to x_d in 1.5 s), 400x the error
    assert np.linalg.norm(res.pose[-1, :3] - res.pose[0, :3]) > 0.05


# -- 6. prediction through the delayed channel ----------------------------------------------
def test_opspace_smpc3_prediction_compensates_a_two_step_delay_exact_model():
    """Plant delay 2, exact model, no switching (the delay is the only imperfection):
    predicting the state 2 steps ahead (5.27) keeps the error at the no-delay level (bound
    1.5e-4 m, as above; measured 9.0e-5 m max norm, 9.2e-5 m with no delay at all);
    without prediction each jerk acts on a
    2-step-old state, a lag ``d Ts`` the loop never removes, and the error keeps growing
    along the slow impedance pole (measured 9.0e-4 m at 1.5 s): bound >= 5x."""
    with_p, _, b_p = run_cached(SMPC3, *SMPC3_EXACT, "controller.delay_estimate=2")
    without, _, b_0 = run_cached(SMPC3, *SMPC3_EXACT, "controller.delay_estimate=0")
    assert with_p.success and without.success
    assert with_p.meta["scenario"]["plant"]["delay"] == 2
    assert b_p.controller.d == 2 and b_0.controller.d == 0
    e_p = np.linalg.norm(_task_error(with_p, b_p), axis=1).max()
    e_0 = np.linalg.norm(_task_error(without, b_0), axis=1).max()
    assert e_p < 1.5e-4, e_p
    assert e_0 > 5 * e_p, (e_0, e_p)


def test_opspace_smpc3_tracks_with_and_without_prediction():
    """The scenario as shipped (delay 2, ``N_hat = 0.9 N``, smoothed STA with W = 2000),
    with and without the 2-step prediction: both track within 1 cm (the C13 claim's bound;
    measured max 5.8e-3 m with prediction, 2.1e-3 m without; rms 3.6e-3 / 1.7e-3 m), and
    with the prediction the QP never falls back.

    This test used to find the prediction lowering the rms error (4.0e-3 against 9.0e-3
    m). That came from the QP: daqp failed the weighted step 2 on most of the infeasible
    steps, and the chain let the orientation hold give way or took its last resort (261
    fallback episodes without prediction, 63 with it). Since step 2 is solved in closed
    form (``TaskStack._step_two``) the run without prediction keeps its constraints (10
    episodes left where the closed form needs the QP) and tracks better than the one with
    it. The prediction's benefit under this delay is not reproduced here (docs/claims.md, C13)."""
    with_p, _, b_p = run_cached(SMPC3, "duration=1.5", "controller.delay_estimate=2")
    without, _, b_0 = run_cached(SMPC3, "duration=1.5", "controller.delay_estimate=0")
    assert with_p.success and without.success
    e_p = np.linalg.norm(_task_error(with_p, b_p), axis=1)
    e_0 = np.linalg.norm(_task_error(without, b_0), axis=1)
    assert e_p.max() < 0.01 and e_0.max() < 0.01, (e_p.max(), e_0.max())
    assert not [e for e in with_p.meta["events"] if e["kind"] == "qp_fallback"]


# -- 5. errors -------------------------------------------------------------------------------
FILTER_AWARE = [("fig5_7_smpc_fl", "opspace_smpc"), (SMC3, "joint_smc3"),
                (SMPC3, "opspace_smpc3")]


def _scenario_error(name, *overrides) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        load_scenario(name, list(overrides)).build()
    msg = str(info.value)
    assert "\n" not in msg
    return info.value


@pytest.mark.parametrize("name, ctype", FILTER_AWARE)
def test_filter_aware_controller_without_a_filter_model_names_model_filter(name, ctype):
    assert load_scenario(name).data["controller"]["type"] == ctype
    if ctype == "opspace_smpc":
        assert load_scenario(name).data["controller"]["torque_filter"] == "fl"
    exc = _scenario_error(name, 'plant.filter="none"')  # model.filter = "plant" (default)
    assert exc.field == "model.filter"
    assert str(exc).startswith("model.filter = 'none': ")
    assert "filter model" in str(exc)
    # an explicit model.filter = "none" is the same mistake
    assert _scenario_error(name, 'model.filter="none"').field == "model.filter"


@pytest.mark.parametrize("name, ctype", FILTER_AWARE)
@pytest.mark.parametrize("flt", ['"F2"', "{num = [1.0], den = [1.0, 2.0, 1.0]}"])
def test_second_order_filter_model_is_refused_naming_model_filter(name, ctype, flt):
    exc = _scenario_error(name, f"model.filter={flt}")
    assert exc.field == "model.filter"
    assert "first-order" in str(exc) and "alpha / (s + beta)" in str(exc)


@pytest.mark.parametrize("name", [SMC3, SMPC3])
def test_a_first_order_filter_model_is_what_the_controller_linearises(name):
    """model.filter given as a table {num, den}: the channel's alpha, beta are its own
    (here beside a plant with F1: a deliberate model mismatch)."""
    built = load_scenario(name, ["model.filter={num = [140.0], den = [2.0, 100.0]}"]).build()
    ch = built.controller.channel
    assert (ch.alpha, ch.beta) == (70.0, 50.0)
    np.testing.assert_array_equal(built.plant.filter.den, F1[1])  # the plant keeps F1


def test_check_impedance3_rejects_non_hurwitz_naming_the_field():
    ctx = BuildContext(q0=np.zeros(3), Ts=1e-3, path="controller")
    ok = dict(P=[1.0, 1.0, 1.0], Q=[4.0, 4.0, 4.0], R=[5.0, 5.0, 5.0], T=[2.0, 2.0, 2.0])
    check_impedance3(ctx, tuple("PQRT"), *(np.array(ok[k]) for k in "PQRT"), ok)
    # coordinate 2: Q R = 1 < P T = 2 (s^3 + s^2 + s + 2: a right-half-plane pair)
    bad = dict(ok, Q=[4.0, 4.0, 1.0], R=[5.0, 5.0, 1.0])
    with pytest.raises(ScenarioError) as info:
        check_impedance3(ctx, tuple("PQRT"), *(np.array(bad[k]) for k in "PQRT"), bad)
    assert info.value.field == "controller.Q"
    assert "Hurwitz" in str(info.value) and "coordinate 2" in str(info.value)
    # the same through the scenarios of both 3rd-order controllers
    exc = _scenario_error(SMPC3, "controller.Q=1.0", "controller.R=1.0")
    assert exc.field == "controller.Q" and "Hurwitz: Q R > P T" in str(exc)
    # joint 2 of fig5_5: Q R = 0.01 * 4.08 < P T = 0.02 * 4
    exc = _scenario_error(SMC3, "controller.Q=[4.08, 0.01]")
    assert exc.field == "controller.Q" and "coordinate 1" in str(exc)


@pytest.mark.parametrize("PQRT", [(1.0, 1.0, 2.0, 2.0), (1.0, 2.0, 3.0, 6.0)])
def test_check_impedance3_rejects_the_marginal_case(PQRT):
    """``Q R = P T``: ``(s + Q/P)(P s^2 + R)``, an undamped pair; Hurwitz needs ``>``.
    (np.roots gives the pair's real part -4.9e-16 for the first, +3.7e-16 for the second:
    the sign of the computed roots cannot decide it; the coefficients do.)"""
    ctx = BuildContext(q0=np.zeros(1), Ts=1e-3, path="controller")
    vals = dict(zip("PQRT", PQRT, strict=True))
    with pytest.raises(ScenarioError, match="Hurwitz"):
        check_impedance3(ctx, tuple("PQRT"), *(np.array([v]) for v in PQRT), vals)


def test_cli_second_order_filter_model_is_a_one_line_error(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "opspace", "run", SMPC3, "--set", 'model.filter="F2"',
         "--duration", "0.01", "--out", str(tmp_path / "out"), "--quiet", "--no-plots"],
        capture_output=True, text=True, timeout=120)
    err = proc.stderr.strip()
    assert proc.returncode == 2, (proc.returncode, err)
    assert "Traceback" not in err and "\n" not in err, err
    assert err.startswith("opspace: error: model.filter = ")
    assert "first-order" in err
    assert not (tmp_path / "out").exists()
