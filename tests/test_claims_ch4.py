"""Operational-space SMPC on the YuMi arm (thesis chapter 4): accuracy on the exact model,
impedance shaping, claims C7-C10, QP residuals and the infeasible-QP fallback.

Each run is a catalogue scenario (3 s simulated, 1-3 s of wall time)."""

import numpy as np
import pytest
from conftest import run_cached

from opspace.control.qp import QP
from opspace.metrics import total_variation_rate, tracking_error
from opspace.plant import Measurement
from opspace.scenario import load_scenario

run = run_cached


def max_err(res):
    return float(np.abs(tracking_error(res)).max())


def rms_err(res):
    return float(np.sqrt(np.mean(tracking_error(res) ** 2)))


def tv4(res):
    """Torque total variation per second, first four joints summed [N m/s]."""
    return float(total_variation_rate(res.tau_cmd[:, :4], len(res.t) * res.Ts).sum())


def tv_all(res):
    return float(total_variation_rate(res.tau_cmd, len(res.t) * res.Ts).sum())


def test_exact_model_follows_the_ideal_impedance_and_holds_the_orientation():
    """Exact model, no delay, no friction: RMS of x - x_ref < 1e-4 m (sub-millimetre; measured
    ~2e-5 m) and the held Euler angles stay within 1e-3 rad of their start."""
    res, m, _ = run("fig4_1_smpc_uncertain", "model.n_scale=1.0")
    assert res.success
    assert rms_err(res) < 1e-4
    assert max(m["constraints"]["orientation_max_dev"]) < 1e-3


def test_the_impedance_is_really_shaped_by_a_constant_wrench():
    """A constant force h at the flange (from t = 0.5 s): the steady-state displacement is
    K^-1 h per axis within 2% (with N_hat = 0.9 N and SMC)."""
    res, _, b = run("impedance_wrench")
    sc = load_scenario("impedance_wrench")
    K = np.asarray(sc.data["controller"]["K"], dtype=float)
    h = np.asarray(sc.data["plant"]["wrench"]["value"][:3])
    disp = res.pose[-1, :3] - res.pose[0, :3]
    np.testing.assert_allclose(disp, h / K, rtol=0.02)


def test_c7_smc_keeps_the_error_small_under_model_error():
    """N_hat = 0.9 N: with SMC the max impedance error is < 1 cm; the same controller without
    SMC (switching "none") is at least 10x worse."""
    with_smc, _, _ = run("fig4_1_smpc_uncertain")
    without, _, _ = run("fig4_1_smpc_uncertain", 'controller.switching="none"')
    assert max_err(with_smc) < 0.01
    assert max_err(without) > 10 * max_err(with_smc)


def test_c8_predictive_smpc_tracks_with_delay_and_locked_joints_stay():
    """2-step delay, 0.9 N, joints 5-7 locked: predictive SMPC tracks (max error < 1 cm) with
    the locked joints within 5e-3 rad of their start; without prediction the delay puts a
    limit cycle on the torque (total variation >= 10x; measured ~12x). The thesis's *loss of
    tracking* without prediction does not reproduce here (see the README)."""
    pred, mp, _ = run("fig4_5_smpc_delay_locked")
    nopred, _, _ = run("fig4_5_smpc_delay_no_prediction")
    assert pred.success and max_err(pred) < 0.01
    assert max(mp["constraints"]["locked_max_dev"]) < 5e-3
    assert tv_all(nopred) > 10 * tv_all(pred)


def test_c8_at_a_40ms_delay_prediction_keeps_control_that_is_otherwise_lost():
    """Ts = 20 ms, d = 2 (a 40 ms delay): without prediction the arm leaves (the run diverges
    or its error exceeds 0.3 m); predictive SMPC tracks (max error < 6 cm, > 10x smaller than
    without up to the divergence) and keeps the locked joints within 0.15 rad."""
    pred, mp, _ = run("fig4_5_smpc_delay_40ms")
    nopred, _, _ = run("fig4_5_smpc_delay_40ms_no_prediction")
    assert pred.success and max_err(pred) < 0.06
    assert max(mp["constraints"]["locked_max_dev"]) < 0.15
    lost = np.abs(nopred.pose[:, :3] - nopred.reference["x_ref"]).max()
    assert (not nopred.success) or lost > 0.3
    assert lost > 10 * max_err(pred)


@pytest.mark.parametrize("name", ["fig4_8_null_space_velocity", "fig4_8_null_space_one_step",
                                  "fig4_11_simplified_surface"])
def test_c9_each_null_space_surface_tracks_and_converges(name):
    """Each surface (delay + 0.9 N, STA): max impedance error < 1 cm, |sigma| over the last
    20% below 1e-3 (converged), orientation held within 0.02 rad."""
    res, m, _ = run(name)
    assert max_err(res) < 0.01
    assert np.abs(res.signals["sigma"][-len(res.t) // 5:]).max() < 1e-3
    assert max(m["constraints"]["orientation_max_dev"]) < 0.02


def test_c9_the_null_space_surfaces_perform_alike():
    """The three surfaces' max errors are of the same order: within a factor 10 of each other
    (measured 1.2-7.3 mm, a 6x spread: "alike" only in order of magnitude, see the README)."""
    errs = [max_err(run(n)[0]) for n in ("fig4_8_null_space_velocity",
                                         "fig4_8_null_space_one_step",
                                         "fig4_11_simplified_surface")]
    assert max(errs) < 10 * min(errs)


def test_c10_friction_adds_chattering_and_higher_gain_trades_smoothness_for_tracking():
    """Default scenario (delay, 0.9 N, friction with a 5% model error, STA W = 2): the torque
    variation is > 20x that of the same controller without friction; raising W to 20
    reduces the max error (by > 25%) and increases the variation of the first four joints."""
    fr, _, _ = run("fig4_14_smpc_friction")
    nofr, _, _ = run("fig4_14_smpc_friction", "plant.friction=false", 'model.friction="none"',
                     "controller.friction_compensation=false")
    assert fr.success
    assert tv_all(fr) > 20 * tv_all(nofr)
    hi, _, _ = run("fig4_14_smpc_friction", "controller.W=20")
    assert max_err(hi) < 0.75 * max_err(fr)
    assert tv4(hi) > tv4(fr)


def test_c10_smoothed_sta_gives_smoother_torques():
    """Smoothed (sigmoid, delta = 0.1) STA vs STA on the friction scenario: lower torque
    variation on the first four joints (the thesis's fig. 4.16). Measured: only ~3% lower."""
    sta, _, _ = run("fig4_14_smpc_friction")
    smooth, _, _ = run("fig4_16_smooth_sta_friction")
    assert tv4(smooth) < tv4(sta)


def test_qp_residuals_of_the_controller_are_small():
    """The controller's QP at a mid-run state: the solution satisfies the equality rows
    (orientation hold) to 1e-9 and the KKT stationarity check to 1e-6 relative."""
    sc = load_scenario("fig4_1_smpc_uncertain", ['controller.formulation="normal"'])
    b = sc.build()
    ctrl = b.controller
    q = np.array([0.1, -0.5, 0.1, 0.6, 0.1, 0.2, 0.1])
    qd = np.linspace(-0.2, 0.2, 7)
    ctrl.reset(Measurement(0.0, q, qd))
    ctrl.step(Measurement(0.0, q, qd))
    qp: QP = ctrl.qp
    x = ctrl.signals["v_eq"]
    eq = qp.is_equality
    assert eq.sum() == 3
    np.testing.assert_allclose(qp.A[eq] @ x, qp.lbA[eq], atol=1e-9)
    chk = qp.check(x)
    assert chk["stationarity_signed"] <= 1e-6 * chk["scale"]


def test_infeasible_constraints_fall_back_with_an_event_and_finite_torques():
    """Orientation hold (3 rows) + joints 1-5 locked (5 rows) on 7 joints is over-determined:
    the QP is infeasible once anything moves. The run completes, every torque is finite, and
    the fallback is reported as events."""
    res, m, _ = run("fig4_1_smpc_uncertain", "controller.locked_joints=[1, 2, 3, 4, 5]",
                    "duration=0.5")
    assert res.success
    assert np.all(np.isfinite(res.tau_cmd))
    kinds = {e["kind"] for e in res.meta["events"]}
    assert "qp_fallback" in kinds
    assert res.signals["qp_fallback"].max() == 1.0


def test_hierarchical_formulation_has_the_weighted_optimum():
    """The well-conditioned hierarchical QP (impedance rows as equalities, identity Hessian)
    and the thesis's 1e10-weighted QP solved in factored form give the same v_eq (to 1e-6
    relative) on random states with orientation hold, and the same whole run (q to 1e-8)."""
    rng = np.random.default_rng(7)
    builds = {f: load_scenario("fig4_1_smpc_uncertain", [f'controller.formulation="{f}"'])
              .build() for f in ("hierarchical", "factored")}
    for _ in range(20):
        q = rng.uniform(-0.8, 0.8, 7)
        qd = rng.uniform(-0.5, 0.5, 7)
        out = {}
        for f, b in builds.items():
            c = b.controller
            c.reset(Measurement(0.0, q, qd))
            c.step(Measurement(0.0, q, qd))
            out[f] = c.signals["v_eq"].copy()
        scale = 1 + np.abs(out["factored"]).max()
        assert np.abs(out["hierarchical"] - out["factored"]).max() < 1e-6 * scale
    a = run("fig4_1_smpc_uncertain")[0]
    b = run("fig4_1_smpc_uncertain", 'controller.formulation="factored"')[0]
    assert np.abs(a.q - b.q).max() < 1e-8
