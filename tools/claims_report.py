"""Print the measured numbers behind the README's claims table.

    .venv/bin/python tools/claims_report.py

Runs each claim's catalogue scenarios at full duration and prints the metrics the tests in
``tests/test_claims_*.py`` assert on (the tests hold the thresholds; this prints the values).
"""

from __future__ import annotations

import numpy as np

from opspace.metrics import total_variation_rate, tracking_error
from opspace.scenario import load_scenario
from opspace.simulate import run_scenario


def run(name, *overrides):
    res, _ = run_scenario(name, overrides)
    return res, res.meta["metrics"]


def steady_tv(res, frac=0.5):
    k = int(len(res.t) * (1 - frac))
    return float(total_variation_rate(res.tau_cmd[k:], frac * len(res.t) * res.Ts).sum())


def fmt(a):
    return "[" + ", ".join(f"{x:.2g}" for x in np.atleast_1d(a)) + "]"


def main() -> None:
    ex, mex = run("fig2_4a_id_exact")
    un, mun = run("fig2_4b_id_uncertain")
    print(f"C1 exact: final |e| max {max(mex['tracking']['final_abs']):.2g} rad, "
          f"transient max {max(mex['tracking']['max_abs']):.2g} rad; 0.9N: final |e| "
          f"{fmt(mun['tracking']['final_abs'])} rad")
    rows = {}
    for n in ("fig2_8a_smc_sign", "fig2_8b_smc_saturation", "fig2_8c_smc_sigmoid",
              "fig2_9_smc_sta", "fig2_10a_smc_reaching", "fig2_10b_ismc"):
        r, m = run(n)
        rows[n] = (r, m)
        print(f"{n}: steady torque TV {steady_tv(r):.3g} N m/s, max |e| "
              f"{np.abs(tracking_error(r)).max():.3g} rad, |sigma(0)| max "
              f"{np.abs(r.signals['sigma'][0]).max():.3g}")
    r, _ = run("fig2_9_smc_sta", "controller.ismc=false")
    s = np.abs(r.signals["sigma"])
    bad = np.where(~(s < 1e-4).all(axis=1))[0]
    print(f"C3 STA from |sigma(0)| up to {s[0].max():.3g}: |sigma| < 1e-4 from "
          f"t = {(bad[-1] + 1) * r.Ts:.3f} s on")
    for n in ("fig3_2_delay_smc", "fig3_4_predictive_smc"):
        _, m = run(n)
        print(f"{n}: sigma tail p2p {fmt(m['limit_cycle']['sigma_tail_peak_to_peak'])}, "
              f"error tail p2p {fmt(m['tracking']['tail_peak_to_peak'])} rad, "
              f"torque TV {sum(m['chattering']['tv_per_s']):.3g} N m/s")
    r, _ = run("fig5_12_joint_limits")
    b = load_scenario("fig5_12_joint_limits").build()
    print(f"joint limits: max q2 {r.q[:, 1].max():.4f} (limit {b.truth.q_max[1]:.4f}), max "
          f"|qd2| {np.abs(r.qd[:, 1]).max():.4f} (limit {b.truth.qd_max[1]:.4f}), max |qdd| "
          f"{np.abs(np.diff(r.qd, axis=0)[5:]).max() / r.Ts:.2f} (limit 20)")
    r, _ = run("fig5_12_joint_limits", "controller.joint_limits=false")
    print(f"  without limits: max q2 {r.q[:, 1].max():.3f}")
    chapter4()


def tv(res, joints=slice(None)):
    return float(total_variation_rate(res.tau_cmd[:, joints], len(res.t) * res.Ts).sum())


def err(res):
    e = tracking_error(res)
    return float(np.abs(e).max()), float(np.sqrt(np.mean(e**2)))


def chapter4() -> None:
    r, m = run("fig4_1_smpc_uncertain", "model.n_scale=1.0")
    print(f"exact model: max/rms error {err(r)[0]:.2g}/{err(r)[1]:.2g} m, orientation dev "
          f"{fmt(m['constraints']['orientation_max_dev'])} rad")
    r, _ = run("impedance_wrench")
    sc = load_scenario("impedance_wrench")
    h = np.asarray(sc.data["plant"]["wrench"]["value"][:3])
    K = np.asarray(sc.data["controller"]["K"])
    print(f"wrench: displacement / (K^-1 h) = {fmt((r.pose[-1, :3] - r.pose[0, :3]) / (h / K))}")
    for label, ov in (("C7 SMC", ()), ("C7 no SMC", ('controller.switching="none"',))):
        r, m = run("fig4_1_smpc_uncertain", *ov)
        print(f"{label}: max/rms error {err(r)[0]:.3g}/{err(r)[1]:.3g} m, orientation dev "
              f"{fmt(m['constraints']['orientation_max_dev'])} rad")
    for n in ("fig4_5_smpc_delay_locked", "fig4_5_smpc_delay_no_prediction",
              "fig4_5_smpc_delay_40ms", "fig4_5_smpc_delay_40ms_no_prediction"):
        r, m = run(n)
        print(f"C8 {n}: max/rms error {err(r)[0]:.3g}/{err(r)[1]:.3g} m, torque TV "
              f"{tv(r):.3g} N m/s, locked dev {fmt(m['constraints']['locked_max_dev'])} rad")
    for n in ("fig4_8_null_space_velocity", "fig4_8_null_space_one_step",
              "fig4_11_simplified_surface"):
        r, m = run(n)
        tail = np.abs(r.signals["sigma"][-len(r.t) // 5:]).max()
        print(f"C9 {n}: max/rms error {err(r)[0]:.3g}/{err(r)[1]:.3g} m, |sigma| tail max "
              f"{tail:.2g}, orientation dev {fmt(m['constraints']['orientation_max_dev'])}")
    for label, n, ov in (("friction", "fig4_14_smpc_friction", ()),
                         ("no friction", "fig4_14_smpc_friction",
                          ("plant.friction=false", 'model.friction="none"',
                           "controller.friction_compensation=false")),
                         ("W = 20", "fig4_14_smpc_friction", ("controller.W=20",)),
                         ("smoothed STA", "fig4_16_smooth_sta_friction", ())):
        r, _ = run(n, *ov)
        print(f"C10 {label}: max error {err(r)[0]:.3g} m, torque TV all {tv(r):.4g}, "
              f"joints 1-4 {tv(r, slice(0, 4)):.4g} N m/s")


if __name__ == "__main__":
    main()
