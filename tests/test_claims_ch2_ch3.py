"""Claims C2-C6 (thesis chapters 2-3, joint-space SMC on the YuMi arm with N_hat = 0.9 N)
and the joint-limit promise, measured with the metrics of SPEC section 6.

Each run is the catalogue scenario at its full duration (3 s, a few seconds of wall time)."""

import numpy as np
import pytest
from conftest import run_cached

from opspace.metrics import total_variation_rate, tracking_error
from opspace.scenario import load_scenario


def run(name, *overrides):
    res, m, _ = run_cached(name, *overrides)
    assert res.success, res.meta["message"]
    return res, m


def steady_tv(res, frac=0.5):
    """Total variation of the torque per second over the last ``frac`` of the run, summed
    over joints [N m/s]: chattering once the transient is over."""
    k = int(len(res.t) * (1 - frac))
    return float(total_variation_rate(res.tau_cmd[k:], frac * len(res.t) * res.Ts).sum())


def max_err(res):
    return float(np.abs(tracking_error(res)).max())


def test_c2_switching_functions_reduce_chattering_and_keep_tracking():
    """sign -> saturation: steady-state torque variation falls by > 1000x; saturation ->
    sigmoid: no further *increase* beyond 10% (the thesis claims a further decrease; here both
    are already chatter-free, see the README). Tracking kept: max impedance error < 0.02 rad
    for all three (vs 0.34 rad of the same move with a reaching phase, C4)."""
    sign, sat, sig = (run(f"fig2_8{c}")[0] for c in ("a_smc_sign", "b_smc_saturation",
                                                   "c_smc_sigmoid"))
    tv = [steady_tv(r) for r in (sign, sat, sig)]
    assert tv[0] > 1000 * tv[1]
    assert tv[2] < 1.1 * tv[1]
    for r in (sign, sat, sig):
        assert max_err(r) < 0.02


def test_c2_sigmoid_smoother_than_saturation_when_the_loop_is_near_its_limit():
    """Where saturation and sigmoid do differ: a thin boundary layer (delta = 0.05) and a
    2-step torque delay put the linear loop near its stability limit; then the sigmoid's
    whole-run torque variation is < 0.8x the saturation's (at least 20% less; measured
    0.62x), and sign's is > 100x either."""
    ov = ("plant.delay=2", "controller.delta=0.05")
    tvs = {}
    for sw in ("sign", "saturation", "sigmoid"):
        r, m = run("fig3_2_delay_smc", f'controller.switching="{sw}"', *ov)
        tvs[sw] = sum(m["chattering"]["tv_per_s"])
    assert tvs["sigmoid"] < 0.8 * tvs["saturation"]
    assert tvs["sign"] > 100 * tvs["saturation"]


def test_c3_sta_smoother_than_sign_with_finite_time_convergence():
    """STA: steady-state torque variation < 1/50 of the sign function's; started off the
    surface (no integral correction), |sigma| < 1e-4 on every joint from some t < 1.5 s on."""
    sign = run("fig2_8a_smc_sign")[0]
    sta = run("fig2_9_smc_sta")[0]
    assert steady_tv(sta) < steady_tv(sign) / 50
    reach = run("fig2_9_smc_sta", "controller.ismc=false")[0]
    s = np.abs(reach.signals["sigma"])
    assert s[0].min() > 1.0  # starts far from the surface
    bad = np.where(~(s < 1e-4).all(axis=1))[0]
    t_conv = (bad[-1] + 1) * reach.Ts
    assert t_conv < 1.5


def test_c4_ismc_has_no_reaching_phase():
    """ISMC: |sigma(0)| < 1e-12 and max impedance error < 0.01 rad; standard SMC: |sigma(0)|
    = Cb |e(0)| (> 1) and a reaching phase with max error > 0.1 rad (> 10x ISMC's)."""
    ismc, std = run("fig2_10b_ismc")[0], run("fig2_10a_smc_reaching")[0]
    assert np.abs(ismc.signals["sigma"][0]).max() < 1e-12
    assert np.abs(std.signals["sigma"][0]).min() > 1.0
    assert max_err(ismc) < 0.01
    assert max_err(std) > 0.1 and max_err(std) > 10 * max_err(ismc)


def test_c5_delay_with_standard_smc_gives_a_sustained_limit_cycle():
    """2-step delay, no prediction: sigma's peak-to-peak over the last 20% is > 0.01 on every
    joint and within 30% of its value over 40-60% of the run (sustained, not decaying);
    without the delay the same controller's is < 1e-5."""
    res, m = run("fig3_2_delay_smc")
    p2p_tail = np.array(m["limit_cycle"]["sigma_tail_peak_to_peak"])
    k0, k1 = int(0.4 * len(res.t)), int(0.6 * len(res.t))
    mid = res.signals["sigma"][k0:k1]
    p2p_mid = mid.max(axis=0) - mid.min(axis=0)
    assert p2p_tail.min() > 0.01
    np.testing.assert_allclose(p2p_tail, p2p_mid, rtol=0.3)
    _, m0 = run("fig3_2_delay_smc", "plant.delay=0")
    assert max(m0["limit_cycle"]["sigma_tail_peak_to_peak"]) < 1e-5


def test_c6_predictive_smc_removes_the_limit_cycle():
    """Predictive SMC on the same 2-step delay: steady-state peak-to-peak of sigma and of the
    tracking error each at least 10x smaller than without prediction, on every joint."""
    _, m_std = run("fig3_2_delay_smc")
    _, m_pred = run("fig3_4_predictive_smc")
    s_std = np.array(m_std["limit_cycle"]["sigma_tail_peak_to_peak"])
    s_pred = np.array(m_pred["limit_cycle"]["sigma_tail_peak_to_peak"])
    assert np.all(s_pred * 10 <= s_std)
    e_std = np.array(m_std["tracking"]["tail_peak_to_peak"])
    e_pred = np.array(m_pred["tracking"]["tail_peak_to_peak"])
    assert np.all(e_pred * 10 <= e_std)


def test_joint_limit_stops_the_joint_inside_its_limit():
    """Joint 2 driven at its upper limit (0.759 rad) by an underdamped impedance: it stays
    below q_max - margin (+1e-3), |qd| <= qd_max (+1%), |qdd| <= qdd_max (+10%: the realised
    acceleration differs from the command by the model error and the zero-order hold). The
    same move without limits overshoots past the limit (so the test can fail)."""
    res, _ = run("fig5_12_joint_limits")
    sc = load_scenario("fig5_12_joint_limits")
    b = sc.build()
    qmax, qdmax = b.truth.q_max, b.truth.qd_max
    margin, amax = sc.data["controller"]["limit_margin"], 20.0
    assert np.all(res.q <= qmax - margin + 1e-3)
    assert np.all(np.abs(res.qd) <= 1.01 * qdmax)
    qdd = np.diff(res.qd, axis=0) / res.Ts
    assert np.abs(qdd[5:]).max() <= 1.1 * amax
    assert res.q[:, 1].max() > qmax[1] - margin - 5e-3  # it did go to the limit
    free, _ = run("fig5_12_joint_limits", "controller.joint_limits=false")
    assert free.q[:, 1].max() > qmax[1]


@pytest.mark.parametrize("name", ["fig3_4_predictive_smc"])
def test_predictive_smc_controller_is_finite_and_reports_no_qp_events(name):
    res, m = run(name)
    assert np.all(np.isfinite(res.tau_cmd))
    assert m["events"] == 0
