"""The wrench estimated by the controller's momentum observer (``plant.measurement.wrench =
"observer"``) against the wrench the plant applies and the impedance asked: the steady
displacement under a constant force is ``K^-1 h`` (the stiffness a force step reveals),
without any wrench sensor."""

from __future__ import annotations

import numpy as np
import pytest

from opspace.control.observed_wrench import ObservedWrench
from opspace.sim.metrics import compute_metrics
from opspace.sim.scenario import load_scenario
from opspace.sim.simulate import run_scenario, simulate
from opspace.sim.verdict import assess

# the force acts from 0.5 s; the impedance (M 1, D 40, K 200: slowest pole 6.1 1/s) has
# settled to e^-6 of its step 1 s later
OBSERVER = ["plant.measurement.wrench='observer'", "duration=1.5"]


def stiffness_ratio(res):
    """Steady displacement over ``K^-1 h`` per axis (1: the stiffness asked)."""
    sc = res.meta["scenario"]
    K = np.asarray(sc["controller"]["K"], dtype=float)
    h = np.asarray(sc["plant"]["wrench"]["value"][:3])
    return (res.pose[-1, :3] - res.pose[0, :3]) / (h / K)


def test_the_scenario_builds_the_observer_and_the_sensor_gives_no_wrench():
    built = load_scenario("impedance_wrench", OBSERVER).build()
    assert isinstance(built.controller, ObservedWrench)
    built.plant.reset()
    assert built.plant.measure().h is None


@pytest.mark.parametrize("channel", [
    [],  # no delay, no filter
    ["plant.delay=2", "controller.prediction='euler'", "plant.filter='F1'",
     "model.filter='plant'"],  # the torque through a 2-step delay and the F1 filter
])
def test_with_an_exact_model_the_observer_reveals_the_stiffness_asked(channel):
    res, _ = run_scenario("impedance_wrench", [*OBSERVER, "model.n_scale=1.0", *channel])
    # within 5 % on every axis: the bound for the impedance shaped with the
    # estimated wrench (measured 1e-4)
    assert np.abs(stiffness_ratio(res) - 1.0).max() <= 0.05
    h_est = res.signals["h_est"]
    t = res.t
    # before the force (t_on = 0.5 s): nothing, to 1 % of the 5.4 N force (the model is
    # exact: only the integration's error is left)
    force = np.linalg.norm(res.meta["scenario"]["plant"]["wrench"]["value"][:3])
    assert np.abs(h_est[(t > 0.15) & (t < 0.5)][:, :3]).max() <= 0.01 * force
    # at the end: the force applied, to 1 %
    h = np.asarray(res.meta["scenario"]["plant"]["wrench"]["value"][:3])
    assert np.abs(h_est[-1, :3] - h).max() <= 0.01 * force


def test_with_a_small_model_error_the_stiffness_is_still_within_5_percent():
    # N_hat = 0.99 N: the residual carries 1 % of N; taken at the start as a bias, what is
    # left as the arm moves stays small (measured: 1.8 % on z)
    res, _ = run_scenario("impedance_wrench", [*OBSERVER, "model.n_scale=0.99"])
    assert np.abs(stiffness_ratio(res) - 1.0).max() <= 0.05


def test_with_the_force_rows_only_the_thesis_model_error_keeps_the_run():
    # N_hat = 0.9 N: with the whole wrench the run ends in the end stops
    # (docs/forces-and-contact.md); handing the controller the force rows only, the moments'
    # phantom no longer reaches the torque
    sc = load_scenario("impedance_wrench", ["plant.measurement.wrench='observer'",
                                            "duration=3.0"])
    b = sc.build()
    ctrl = ObservedWrench(b.controller.inner, K_O=50.0, bias_time=0.1, rows="force")
    res = simulate(b.plant, ctrl, 3.0, impedance=b.impedance,
                   meta={"name": sc.name, "scenario": sc.data})
    assert assess(res, compute_metrics(res))["verdict"] == "ok"
    assert np.abs(res.signals["h_est"][:, 3:]).max() == 0.0  # no moment handed over
    # the hand gives way along the force on every axis (the phantom force's share of the
    # displacement is not claimed here: see tests/test_observer_study.py)
    h = np.asarray(sc.data["plant"]["wrench"]["value"][:3])
    assert np.all((res.pose[-1, :3] - res.pose[0, :3]) * h > 0)
