"""The fast control step against the reference step (issue 12): the same torques to 1e-10 on
the states of every scenario in the catalogue.

The reference is the slow, general path each fast path replaces, kept in the code and used
only here: :func:`reference_mode` turns every fast path of a controller off (today: the task
stack's closed-form clip for an identity task under bounds, whose reference is the full QP
chain through daqp). A scenario's run with its own (fast) controller gives the measurements;
a second controller, built from the same scenario in reference mode, steps on the same
measurements (open loop: both see exactly the same inputs), and the torques must agree to
1e-10 (relative to the torques' scale, floored at 1 N m): the closed form is exact, and daqp
stops at its own optimality tolerance, far below that.
"""

from __future__ import annotations

import numpy as np
import pytest

from opspace.control.stack import TaskStack
from opspace.scenario import catalogue, load_scenario
from opspace.simulate import simulate

STEPS = 150  # control periods per scenario (0.15 s at 1 ms): past the start transients
TOL = 1e-10


def _stacks(obj, seen=None, depth=0):
    """Every TaskStack reachable from ``obj`` through attributes, lists and dicts."""
    seen = set() if seen is None else seen
    if id(obj) in seen or depth > 6:
        return []
    seen.add(id(obj))
    if isinstance(obj, TaskStack):
        return [obj]
    out = []
    if isinstance(obj, list | tuple):
        items = obj
    elif isinstance(obj, dict):
        items = list(obj.values())
    elif hasattr(obj, "__dict__") and type(obj).__module__.startswith("opspace"):
        items = list(vars(obj).values())
    else:
        return []
    for v in items:
        out += _stacks(v, seen, depth + 1)
    return out


def reference_mode(controller):
    """Turn off every fast path of ``controller`` (in place); returns the number turned
    off."""
    k = 0
    for st in _stacks(controller):
        if st.closed_form:
            st.closed_form = False
            k += 1
    return k


def _recorded(name: str):
    """(scenario data, measurements, torques) of the first STEPS periods of ``name``."""
    sc = load_scenario(name, [])
    Ts = sc.data["Ts"]
    b = sc.build()
    meas, orig = [], b.plant.measure

    def rec():
        m = orig()
        meas.append(m)
        return m

    b.plant.measure = rec
    res = simulate(b.plant, b.controller, STEPS * Ts)
    return sc, meas, res.tau_cmd[:len(meas) - 1]


FAST = []  # the scenarios in which a fast path was on (filled as the test runs)


@pytest.mark.parametrize("name", sorted(catalogue()))
def test_fast_step_matches_the_reference_step(name):
    sc, meas, tau_fast = _recorded(name)
    ref = sc.build().controller
    n_off = reference_mode(ref)
    tau_ref = []
    ref.reset(meas[0])  # simulate() resets on one measurement, then steps on the next ones
    for m in meas[1:]:
        tau_ref.append(ref.step(m))
    tau_ref = np.array(tau_ref)
    k = min(len(tau_ref), len(tau_fast))
    assert k >= STEPS // 2, f"{name}: only {k} steps"
    scale = max(1.0, float(np.abs(tau_ref[:k]).max()))
    err = float(np.abs(tau_fast[:k] - tau_ref[:k]).max())
    assert err <= TOL * scale, f"{name}: fast vs reference torque {err:.3g} N m ({n_off} off)"
    if n_off:
        FAST.append(name)


def test_the_closed_form_is_on_where_it_applies():
    """The joint-space SMC with joint limits (fig3_4's predictive SMC) runs the closed form:
    the comparison above is not vacuous."""
    b = load_scenario("fig3_4_predictive_smc", []).build()
    assert reference_mode(b.controller) >= 1
