"""Result files, metrics and the ideal impedance response against closed forms."""

import json

import numpy as np

from opspace.core.impedance import ImpedanceModel, ideal_response
from opspace.sim.metrics import compute_metrics, high_frequency_share, total_variation_rate
from opspace.sim.result import Result
from opspace.sim.scenario import load_scenario
from opspace.sim.simulate import simulate


def test_ideal_response_matches_closed_form():
    # critically damped: x'' + 2w x' + w^2 (x - xd) = 0 -> x = xd + (x0-xd)(1 + w t) e^{-wt}
    w, xd = 3.0, np.array([0.5])
    imp = ImpedanceModel(M=np.ones(1), D=np.array([2 * w]), K=np.array([w * w]),
                         forcing=lambda t: w * w * xd, coordinate="task", idx=np.array([0]))
    t = np.linspace(0, 3, 301)
    x, xdot = ideal_response(imp, np.zeros(1), np.zeros(1), t)
    exact = xd + (0 - xd) * (1 + w * t[:, None]) * np.exp(-w * t[:, None])
    np.testing.assert_allclose(x, exact, atol=1e-9)
    # and a static force h on a spring: K^-1 h
    imp2 = ImpedanceModel(M=np.ones(1), D=np.array([10.0]), K=np.array([8.0]),
                          forcing=lambda t: np.array([4.0]), coordinate="task",
                          idx=np.array([0]))
    x2, _ = ideal_response(imp2, np.zeros(1), np.zeros(1), np.linspace(0, 20, 11))
    np.testing.assert_allclose(x2[-1], 0.5, atol=1e-8)


def test_chattering_metrics_on_known_signals():
    Ts = 0.001
    t = np.arange(0, 1, Ts)
    sq = np.sign(np.sin(2 * np.pi * 5 * t))[:, None]  # 5 Hz square wave, amplitude 1
    tv = total_variation_rate(sq, 1.0)
    assert abs(tv[0] - 2 * 2 * 5) <= 2.0  # 10 jumps of size 2 per second (+- edge effects)
    lo = np.sin(2 * np.pi * 2 * t)[:, None]
    hi = np.sin(2 * np.pi * 50 * t)[:, None]
    assert high_frequency_share(lo, Ts, 10.0)[0] < 1e-6
    assert high_frequency_share(hi, Ts, 10.0)[0] > 1 - 1e-6
    both = lo + hi
    np.testing.assert_allclose(high_frequency_share(both, Ts, 10.0), 0.5, atol=1e-6)


def test_result_save_load_roundtrip(tmp_path):
    sc = load_scenario("fig2_4a_id_exact", ["duration=0.05"])
    b = sc.build()
    res = simulate(b.plant, b.controller, 0.05, impedance=b.impedance, meta={"name": sc.name})
    npz, js = res.save(tmp_path)
    back = Result.load(tmp_path)
    for k in ("t", "q", "qd", "tau_cmd", "tau_m", "pose", "wrench", "ctrl_time"):
        np.testing.assert_array_equal(getattr(back, k), getattr(res, k))
    np.testing.assert_array_equal(back.reference["x_ref"], res.reference["x_ref"])
    np.testing.assert_array_equal(back.signals["q_d"], res.signals["q_d"])
    assert json.loads(js.read_text())["name"] == "fig2_4a_id_exact"
    m = compute_metrics(back)
    assert m["tracking"]["coordinate"] == "joint" and len(m["tracking"]["rms"]) == 7


def test_divergence_is_a_result_not_a_crash():
    """A controller producing NaN stops the run with success False and keeps the log."""
    sc = load_scenario("fig2_4a_id_exact", ["duration=0.05"])
    b = sc.build()
    orig = b.controller.step
    calls = {"n": 0}

    def bad(meas):
        calls["n"] += 1
        return orig(meas) * (np.nan if calls["n"] > 10 else 1.0)

    b.controller.step = bad
    res = simulate(b.plant, b.controller, 0.05)
    assert not res.success and "non-finite" in res.meta["message"]
    assert len(res.t) == 11
