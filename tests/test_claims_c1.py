"""Claim C1 (thesis fig. 2.4): inverse dynamics + joint impedance tracks with the exact
model; with N_hat = 0.9 N the error never goes to zero."""

import numpy as np
import pytest

from opspace.metrics import compute_metrics, tracking_error
from opspace.scenario import load_scenario
from opspace.simulate import simulate


def _run(name):
    sc = load_scenario(name)
    b = sc.build()
    res = simulate(b.plant, b.controller, sc.data["duration"], impedance=b.impedance)
    return res, compute_metrics(res)


@pytest.fixture(scope="module")
def exact():
    return _run("fig2_4a_id_exact")


@pytest.fixture(scope="module")
def uncertain():
    return _run("fig2_4b_id_uncertain")


def test_c1_exact_model_error_goes_to_zero(exact):
    """Final |q - q_ref| < 1e-6 rad on every joint (transient: O(Ts) from the zero-order
    hold, < 1e-2 rad)."""
    res, m = exact
    assert max(m["tracking"]["final_abs"]) < 1e-6
    assert max(m["tracking"]["max_abs"]) < 1e-2


def test_c1_uncertain_model_error_stays(uncertain, exact):
    """With 0.9 N the error settles at a non-zero offset: the final error exceeds 1e-2 rad
    on some joint, is > 1000x the exact model's, and does not decay over the last second."""
    res, m = uncertain
    final = np.array(m["tracking"]["final_abs"])
    assert final.max() > 1e-2
    assert final.max() > 1000 * max(exact[1]["tracking"]["final_abs"])
    e = np.abs(tracking_error(res))
    one_s = int(1.0 / res.Ts)
    assert e[-1].max() > 0.9 * e[-one_s].max()
