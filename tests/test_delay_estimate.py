"""A delay estimate is never silently unused: ``controller.delay_estimate >= 1`` is refused
where nothing takes it (``prediction = "none"``, no filtered channel, no wrench observer),
allowed wherever something does, and the code that sets it programmatically (the runtime's
controller factory, the sweep's draws) sets it only there."""

from __future__ import annotations

import numpy as np
import pytest

from opspace.cli.commands import main
from opspace.control.config import (
    CONFIGS,
    JointSMCConfig,
    OpSpaceSMPCConfig,
    PredictionParams,
    uses_delay_estimate,
)
from opspace.core.errors import ConfigError, ScenarioError
from opspace.robots import load_robot
from opspace.sim.scenario import catalogue, load_scenario

#: the command that used to run with prediction "none", the estimate doing nothing
COMMAND = ["panda_smpc", "--set", "plant.delay=2", "--set", "controller.delay_estimate=2"]


def _refusal(name, overrides) -> ScenarioError:
    with pytest.raises(ScenarioError) as exc:
        load_scenario(name, overrides).build()
    return exc.value


def test_the_command_is_refused_in_one_line_with_exit_2(capsys, tmp_path):
    out = tmp_path / "run"
    assert main(["run", *COMMAND, "--out", str(out), "--quiet", "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("opspace: error: controller.delay_estimate = 2: "), err
    for words in ('controller.prediction = "none"', "-1 (the plant's) or 0", '"euler"',
                  '"zoh"'):
        assert words in err, (words, err)
    assert not out.exists()  # nothing written
    assert main(["show", *COMMAND]) == 2  # show validates like run
    assert capsys.readouterr().err == err


@pytest.mark.parametrize("scenario", ["panda_smpc", "fig3_2_delay_smc",
                                      "fig4_5_smpc_delay_no_prediction"])
@pytest.mark.parametrize("estimate", [1, 3])
def test_refused_with_prediction_none_on_each_controller_type(scenario, estimate):
    """opspace_smpc and joint_smc, both with torque_filter = "ignore" (their default)."""
    sc = load_scenario(scenario, [f"controller.delay_estimate={estimate}"])
    assert sc.data["controller"]["prediction"] == "none"
    err = _refusal(scenario, [f"controller.delay_estimate={estimate}"])
    assert err.field == "controller.delay_estimate" and err.value == estimate
    assert "\n" not in str(err)


@pytest.mark.parametrize("estimate", [-1, 0])
def test_minus_one_and_zero_stay_allowed_with_prediction_none(estimate):
    built = load_scenario("panda_smpc", ["plant.delay=2", f"controller.delay_estimate="
                                         f"{estimate}"]).build()
    assert built.controller.d == 0  # no prediction: the controller acts on the state now


@pytest.mark.parametrize("prediction", ["euler", "zoh"])
def test_prediction_with_the_estimate_builds_and_uses_it(prediction):
    built = load_scenario("panda_smpc", [*COMMAND[2::2], f'controller.prediction='
                                         f'"{prediction}"']).build()
    assert built.controller.d == 2
    built = load_scenario("panda_smpc", ["plant.delay=2", "controller.delay_estimate=3",
                                         'controller.prediction="euler"']).build()
    assert built.controller.d == 3  # the estimate, not the plant's delay


def test_allowed_where_a_filtered_channel_or_the_observer_takes_it():
    # a filtered channel (torque_filter = "fl") runs its model's delay line on the estimate
    sc = load_scenario("fig5_4_fl_smc", ["plant.delay=2", "controller.delay_estimate=2"])
    assert sc.data["controller"]["prediction"] == "none"
    built = sc.build()
    assert built.controller.channel.estimate.d == 2
    # the 3rd-order controllers always have one
    built = load_scenario("fig5_5_smc3", ["plant.delay=2", "controller.delay_estimate=2",
                                          'controller.prediction="none"']).build()
    assert built.controller.channel.estimate.d == 2
    # the wrench observer takes the estimate as its delay
    built = load_scenario("panda_smpc", [*COMMAND[2::2],
                                         'plant.measurement.wrench="observer"']).build()
    assert built.controller.delay == 2
    # the same without a channel or an observer: refused
    err = _refusal("fig5_4_fl_smc", ["plant.delay=2", "controller.delay_estimate=2",
                                     'controller.torque_filter="ignore"'])
    assert err.field == "controller.delay_estimate"


def test_from_python_the_config_is_refused_naming_its_keyword():
    model = load_robot("panda")
    q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    cfg = OpSpaceSMPCConfig(delay_estimate=2)
    with pytest.raises(ConfigError) as exc:
        cfg.build(model, Ts=0.001, q0=q0, plant_delay=2)
    assert str(exc.value).startswith("OpSpaceSMPCConfig.delay_estimate = 2: unused with "
                                     "OpSpaceSMPCConfig.prediction")
    ctrl = OpSpaceSMPCConfig(delay_estimate=2, prediction="euler").build(
        model, Ts=0.001, q0=q0, plant_delay=0)
    assert ctrl.d == 2
    with pytest.raises(ConfigError, match="JointSMCConfig.delay_estimate = 1"):
        JointSMCConfig(delay_estimate=1, q_final=q0.tolist()).build(model, Ts=0.001, q0=q0)


def test_uses_delay_estimate_for_every_controller_type():
    # every type with the field, and only those, can use it
    with_field = {t for t, c in CONFIGS.items() if issubclass(c, PredictionParams)}
    assert with_field >= {"joint_smc", "joint_smc3", "opspace_smpc", "opspace_smpc3"}
    assert "inverse_dynamics" not in with_field and "gravity_compensation" not in with_field
    for ctype in CONFIGS:
        sec = {"type": ctype, "delay_estimate": -1, "prediction": "euler"}
        assert uses_delay_estimate(sec) == (ctype in with_field)
    for ctype in ("joint_smc", "opspace_smpc"):
        none = {"type": ctype, "delay_estimate": -1, "prediction": "none",
                "torque_filter": "ignore"}
        assert not uses_delay_estimate(none)
        assert uses_delay_estimate({**none, "torque_filter": "fl"})
        assert uses_delay_estimate(none, wrench_observer=True)
    for ctype in ("joint_smc3", "opspace_smpc3"):
        assert uses_delay_estimate({"type": ctype, "delay_estimate": -1, "prediction": "none"})
    assert not uses_delay_estimate({"type": "inverse_dynamics"})
    assert not uses_delay_estimate({})  # the default type, inverse dynamics


def test_every_shipped_scenario_still_builds():
    for name in catalogue():
        load_scenario(name, ["duration=0.05"]).build()


def test_the_runtime_sets_the_estimate_only_where_it_is_used():
    from opspace.runtime.session import controller_factory

    sc = load_scenario("panda_smpc", ["plant.delay=2"])  # prediction none: ignored
    assert controller_factory(sc, ["plant.delay=2"])(3).d == 0
    sc = load_scenario("fig3_4_predictive_smc", ["plant.delay=2"])  # euler: taken
    assert controller_factory(sc, ["plant.delay=2"])(3).d == 3


def test_the_sweep_draws_the_estimate_only_where_it_is_used():
    from opspace.studies.sweep import draw_overrides

    keys = lambda data: [x.split("=")[0] for x in draw_overrides(data, 3, set())]  # noqa: E731
    used = load_scenario("fig4_14_smpc_friction").data  # prediction euler
    assert "controller.delay_estimate" in keys(used)
    unused = load_scenario("fig4_5_smpc_delay_no_prediction").data  # prediction none
    assert "controller.delay_estimate" not in keys(unused) and "plant.delay" in keys(unused)
    for seed in range(8):  # and every draw of it builds
        load_scenario("fig4_5_smpc_delay_no_prediction",
                      ["duration=0.05", *draw_overrides(unused, seed, set())]).build()
