"""The friction compensation law (opspace.control.friction_compensation) against closed forms
and the belief's own friction model (opspace.core.friction)."""

import numpy as np
import pytest

from opspace.control.friction_compensation import FrictionCompensation, smooth_friction
from opspace.core.friction import FrictionModel
from opspace.robots import load_robot


@pytest.fixture(scope="module")
def params():
    return load_robot("yumi_left").friction_params


def test_model_mode_is_the_belief_friction_model_exactly(params):
    rng = np.random.default_rng(0)
    fc, fm = FrictionCompensation(params, "model"), FrictionModel(params)
    for _ in range(20):
        q, qd = rng.uniform(-1, 1, 7), rng.uniform(-0.05, 0.05, 7)
        assert np.array_equal(fc.torque(q, qd, rng.normal(size=7)), fm.torque(q, qd))


def test_desired_mode_reads_the_planned_velocity_not_the_predicted(params):
    fc = FrictionCompensation(params, "desired", band=0.05)
    q, v = np.zeros(7), np.full(7, 0.3)
    a = fc.torque(q, np.full(7, -1.0), v)
    b = fc.torque(q, np.full(7, 5.0), v)
    assert np.array_equal(a, b)
    assert np.all(a > 0)  # the planned motion's friction, whatever was predicted
    with pytest.raises(ValueError, match="planned velocity"):
        fc.torque(q, v)


def test_smooth_law_slope_at_zero_is_ts_over_band(params):
    band = np.full(7, 0.05)
    q, e = np.zeros(7), 1e-7
    slope = (smooth_friction(params, q, np.full(7, e), band)
             - smooth_friction(params, q, np.full(7, -e), band)) / (2 * e)
    # d/dv [ts tanh(v / band) + kv v] at 0 = ts / band + kv (the exp term's kink is odd x odd)
    assert np.allclose(slope, params.ts / band + params.kv, rtol=1e-5)


def test_smooth_law_equals_4_20_outside_the_band_within_the_tanh_bound(params):
    fm = FrictionModel(params)
    band = np.full(7, 0.02)
    q = np.linspace(-0.5, 0.5, 7)
    for speed in (0.05, 0.1, 0.5, 2.0):
        for sgn in (1.0, -1.0):
            v = np.full(7, sgn * speed)
            diff = np.abs(smooth_friction(params, q, v, band) - fm.torque(q, v))
            bound = params.ts * (1 - np.tanh(speed / band)) + 1e-12
            assert np.all(diff <= bound)


def test_smooth_law_is_odd_in_velocity_and_bounded(params):
    band = np.full(7, 0.05)
    q = np.zeros(7)  # eta (q + q0) = 0 for the YuMi
    for v in np.linspace(-1, 1, 41):
        vv = np.full(7, v)
        t = smooth_friction(params, q, vv, band)
        assert np.allclose(t, -smooth_friction(params, q, -vv, band))
        assert np.all(np.abs(t) <= params.ts + params.kv * abs(v) + 1e-12)


def test_no_friction_model_adds_nothing_and_bad_arguments_are_refused(params):
    assert np.array_equal(FrictionCompensation(None, "desired").torque(
        np.zeros(7), np.ones(7), np.ones(7)), np.zeros(7))
    with pytest.raises(ValueError, match="one of model, desired"):
        FrictionCompensation(params, "smooth")
    with pytest.raises(ValueError, match="> 0"):
        FrictionCompensation(params, "desired", band=0.0)


# -- in the controllers -------------------------------------------------------------------
def test_the_scenario_default_is_the_thesis_compensation_at_the_predicted_velocity():
    from opspace.sim.scenario import load_scenario

    c = load_scenario("fig4_14_smpc_friction").build().controller
    assert c.friction_compensation.velocity == "model"
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, qd = rng.uniform(-1, 1, 7), rng.uniform(-0.05, 0.05, 7)
        assert np.array_equal(c.friction_compensation.torque(q, qd, rng.normal(size=7)),
                              c.model.friction_torque(q, qd))


@pytest.mark.parametrize("name, overrides, field", [
    # the filtered channel linearises at the predicted state: no planned velocity there
    ("yumi_f2_smpc_fl", ["controller.friction_velocity='desired'"],
     "controller.friction_velocity"),
    ("fig2_9_smc_sta", ["controller.friction_compensation=true",
                        "controller.friction_velocity='desired'"],
     "controller.friction_velocity"),
    # a channel with friction needs a model of it (once a misleading model.filter error)
    ("yumi_f2_smpc_fl", ["model.friction='none'"], "controller.friction_compensation"),
    ("fig4_14_smpc_friction", ["controller.friction_band=0"], "controller.friction_band"),
])
def test_bad_friction_settings_are_one_line_errors(name, overrides, field):
    from opspace.core.errors import ScenarioError
    from opspace.sim.scenario import load_scenario

    with pytest.raises(ScenarioError) as e:
        load_scenario(name, overrides).build()
    assert str(e.value).startswith(field) and "\n" not in str(e.value)


def test_the_planned_velocity_compensation_does_not_chatter_where_the_predicted_one_does():
    """fig4_14_smpc_friction (C10: 0.9 N, delay 2, friction with its 5 % model error): the
    wrist joints 5 and 7 chatter bang-bang under the compensation at the predicted velocity
    (measured: 75-78 % of their torque power above 10 Hz over 3 s); evaluated at the planned
    velocity the compensation is a feed-forward. Bound: the wrist's share at least halved (the
    chatter is the compensation's own: without its feedback it must largely go), the run ok
    and its tracking no worse (measured over 3 s: 0.78 -> 0.12, 33 -> 20 mm)."""
    from opspace.sim.simulate import run_scenario

    runs = {v: run_scenario("fig4_14_smpc_friction", ["duration=1.5",
                                                      f"controller.friction_velocity='{v}'"]
                            )[0].meta["metrics"] for v in ("model", "desired")}
    wrist = [4, 6]
    hf = {v: max(m["chattering"]["hf_share"][j] for j in wrist) for v, m in runs.items()}
    assert hf["model"] > 0.3  # the chatter is there to be removed
    assert hf["desired"] <= 0.5 * hf["model"]
    assert runs["desired"]["verdict"]["verdict"] == "ok"
    assert max(runs["desired"]["tracking"]["max_abs"]) <= max(runs["model"]["tracking"]["max_abs"])
