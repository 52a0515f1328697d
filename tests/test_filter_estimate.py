"""The controller's model of the torque channel (delay + filter) against the plant's own
delay line and filter driven by the same commands (an independent implementation of the
same timing), and the first-order form the feedback linearisation takes from it."""

import numpy as np
import pytest

from opspace.control.filter_estimate import FilterEstimate
from opspace.core.torque_filter import F1, F2, TorqueFilter
from opspace.plant.delay import DelayLine


def _plant_channel(num, den, n, d, Ts, hold, cmds):
    """Filtered torque at the start of every period, as the plant produces it."""
    line = DelayLine(n, d)
    filt = TorqueFilter(num, den, n)
    u0 = hold / filt.dc_gain
    line.reset(u0)
    filt.reset(u0)
    out = []
    for tau in cmds:
        u = line.push(tau)
        out.append(filt.output(u))  # at the period's start (strictly proper: no u)
        filt.advance(u, Ts)
    return np.array(out)


@pytest.mark.parametrize("flt", [F1, F2])
@pytest.mark.parametrize("d", [0, 1, 2, 4])
def test_now_and_prediction_match_the_plant_channel(flt, d, rng):
    n, Ts, N = 3, 0.001, 60
    hold = rng.normal(size=n) * 5
    cmds = rng.normal(size=(N, n)) * 10
    truth = _plant_channel(*flt, n, d, Ts, hold, cmds)
    est = FilterEstimate(*flt, n, Ts, delay=d)
    est.reset(hold)
    for k in range(N):
        np.testing.assert_allclose(est.x3_now, truth[k], rtol=1e-12, atol=1e-12)
        if k + d < N:
            np.testing.assert_allclose(est.predict(), truth[k + d], rtol=1e-12, atol=1e-12)
        est.push(cmds[k])


def test_steady_state_at_reset_holds_the_given_torque():
    est = FilterEstimate(*F1, 2, 0.001, delay=2)
    est.reset(np.array([3.0, -1.0]))
    np.testing.assert_allclose(est.x3_now, [3.0, -1.0], rtol=1e-12)
    np.testing.assert_allclose(est.predict(), [3.0, -1.0], rtol=1e-12)


def test_first_order_form():
    assert FilterEstimate(*F1, 1, 0.001).first_order == (74.93, 72.9)
    assert FilterEstimate((2.0,), (2.0, 10.0), 1, 0.001).first_order == (1.0, 5.0)
    assert FilterEstimate(*F2, 1, 0.001).first_order is None
