"""Property: whatever state the robot reports, ``RuntimeSupervisor.period`` sends a torque
that is finite, within ``|tau_i| <= effort_max_i`` and within the torque-rate limit
``|tau_k - tau_{k-1}| <= torque_rate Ts`` per joint (``tau_{-1}`` = the supervisor's
``tau_prev`` before the first period), and its phase is ``control`` or ``safe_hold``
(``safe_hold`` from the first non-finite measurement or the first joint past an end stop on).

These are the runtime's last line of defence before a real arm, so they must hold on
*every* period, not only on the states a simulation produces. The states fed (>= 10^4 in
total, through the default scenario's 7-DOF YuMi controller) are the ones that break a
controller:

* uniformly random ``q`` within ``[q_min, q_max]``, and small drifts from the previous
  state (a plausible trajectory, so the controller stays in charge for many periods);
* ``q`` exactly at ``q_min`` / ``q_max`` and up to 0.1 rad beyond (past the 0.03 rad
  end-stop margin the monitor's ``end_stop`` fault takes the supervisor to its safe hold,
  whose torque must be limited too);
* near-singular YuMi poses with small perturbations: joint 2 = 0 (joints 1 and 3
  coaxial), joint 4 near 0 (straight elbow), joint 6 near 0 (wrist axes 5 and 7 aligned),
  alone and combined;
* joint velocities up to twice ``qd_max``;
* occasional NaN / inf entries in ``q`` or ``qd`` (the supervisor must still send a finite
  torque and hold);
* occasional non-fresh periods (the same measurement repeated, ``fresh=False``);
* a zero or a random (within ``effort_max``) previous command before the first period.

The controller is built once; each Hypothesis example runs a fresh supervisor on it:
``warmup(q0)``, ``start(Measurement(0, q0, 0))``, then ~20 periods stamped ``k Ts``.
Most examples relax only the supervisor's compute deadline: a controller step took
1.1-3.5 ms on the 2-core machine this was written on (over the 1 ms period), so with the
default deadline the monitor's ``missed_deadline`` fault would end every sequence in the
hold after four periods, and which code path runs would depend on the machine. A quarter
of the examples use the defaults unchanged (``RuntimeSupervisor(controller)``).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from opspace.core.measurement import Measurement
from opspace.runtime.limits import RuntimeLimits
from opspace.runtime.supervisor import RuntimeSupervisor
from opspace.sim.scenario import load_scenario

#: wall-clock timing over a real link: run alone on the machine (tools/run_tests)
pytestmark = pytest.mark.realtime

N_STEPS = 20  # periods per example
MAX_EXAMPLES = 560  # N_STEPS * MAX_EXAMPLES >= 10^4 periods with some room
MIN_STATES = 10_000
TOL = 1e-9
BEYOND = 0.1  # rad past the limits
SINGULAR_JOINTS = (1, 3, 5)  # 0-based: joints 2, 4 and 6 of the YuMi
#: every limit at its default except the compute deadline (module docstring)
RELAXED = RuntimeLimits(deadline=10.0)

#: what the property fed, over the whole module (the count is asserted at the end)
FED = {"states": 0, "fresh": 0, "non_finite": 0, "beyond_stop": 0, "control": 0,
       "safe_hold": 0, "examples": 0, "reasons": {}}


@pytest.fixture(scope="module")
def built():
    """The default scenario's controller and its model, built once (~12 ms), with the
    controller's target as built (restored before each example: the supervisor's
    task-error clip writes the clipped target into the shared controller)."""
    b = load_scenario(None).build()
    c = b.controller
    return c, b.belief, np.array(c.x_d, dtype=float, copy=True)


# -- strategies -----------------------------------------------------------------------------
# Hypothesis draws the structure of each example (the kinds of states, which joints sit at
# or past which limit, which entry is NaN/inf, which periods are stale) and one seed for
# the continuous values (uniform within their ranges, from numpy): drawing every float
# through Hypothesis costs ~70 ms per example, more than the controller itself. The
# strategies are built once (building them per draw doubles the cost again).
MARGIN = 0.03  # FaultLimits.end_stop_margin: past it the monitor's end_stop fires
KINDS = ["uniform"] * 3 + ["drift"] * 6 + ["limit", "singular"] * 2
KIND = {False: st.sampled_from(KINDS), True: st.sampled_from(KINDS + ["beyond"] * 2)}
START_KIND = st.sampled_from(["uniform", "uniform", "limit", "beyond", "singular"])
FRESH = st.sampled_from([True] * 9 + [False])
BAD = st.sampled_from([False] * 9 + [True])
SCALE = st.sampled_from([0.05, 1.0, 2.0])  # |qd| slow, up to qd_max, up to 2 qd_max
NEAR_ZERO = st.sampled_from(["zero", "random"])
SINGULAR = st.sets(st.sampled_from(SINGULAR_JOINTS), min_size=1)
ENTRY = st.tuples(st.sampled_from(["q", "qd"]), st.integers(0, 6),
                  st.sampled_from([math.nan, math.inf, -math.inf]))
AT_LIMIT = st.lists(st.tuples(st.integers(0, 6), st.booleans()), min_size=1, max_size=7)
PAST_LIMIT = st.lists(st.tuples(st.integers(0, 6), st.booleans(),
                                st.sampled_from(["random", MARGIN, BEYOND])),
                      min_size=1, max_size=7)
LIMITS = st.sampled_from([RELAXED, RELAXED, RELAXED, None])
HAZARD = st.sampled_from([None, "beyond", "bad"])
SEED = st.integers(0, 2**32 - 1)


def joint_positions(draw, kind: str, lo: np.ndarray, hi: np.ndarray, rng) -> np.ndarray:
    """``q`` (7,) of one ``kind``; "drift" gives the offset to the previous ``q``."""
    if kind == "drift":
        return rng.uniform(-0.02, 0.02, lo.size)
    q = rng.uniform(lo, hi)
    if kind == "limit":  # some joints exactly at a limit (at least one)
        for i, upper in draw(AT_LIMIT):
            q[i] = hi[i] if upper else lo[i]
    elif kind == "beyond":  # some joints past a limit by up to BEYOND (at least one)
        for i, upper, d in draw(PAST_LIMIT):
            d = rng.uniform(0.0, BEYOND) if d == "random" else d
            q[i] = hi[i] + d if upper else lo[i] - d
    elif kind == "singular":  # a subset of joints 2, 4, 6 at or near 0
        for i in sorted(draw(SINGULAR)):
            q[i] = 0.0 if draw(NEAR_ZERO) == "zero" else rng.uniform(-1e-3, 1e-3)
    return q


def step(draw, lo, hi, qd_max, rng, beyond: bool, bad: bool):
    """One period: (kind, q or its drift, qd, fresh, non-finite entry or None)."""
    if not draw(FRESH):
        return ("stale", None, None, False, None)
    kind = draw(KIND[beyond])
    q = joint_positions(draw, kind, lo, hi, rng)
    scale = draw(SCALE)
    qd = rng.uniform(-scale * qd_max, scale * qd_max)
    entry = draw(ENTRY) if bad and draw(BAD) else None
    return (kind, q, qd, True, entry)


@st.composite
def cases(draw, lo, hi, qd_max, effort_max):
    """One example: the start pose, the previous command, the limits and the periods.
    A third of the examples go past the end stops, a third have NaN/inf entries (either
    ends the controller's part of the sequence, so the rest stay within the limits)."""
    assert lo.size == 7  # the index strategies above are for the YuMi's 7 joints
    rng = np.random.default_rng(draw(SEED))
    q0 = joint_positions(draw, draw(START_KIND), lo, hi, rng)
    tau0 = rng.uniform(-effort_max, effort_max) if draw(st.booleans()) else None
    limits = draw(LIMITS)
    hazard = draw(HAZARD)
    seq = [step(draw, lo, hi, qd_max, rng, hazard == "beyond", hazard == "bad")
           for _ in range(N_STEPS)]
    return q0, tau0, limits, seq


# -- the property ---------------------------------------------------------------------------
def _run_case(built, case) -> None:
    c, m, x_d0 = built
    q0, tau0, limits, seq = case
    c.x_d = x_d0.copy()
    sup = RuntimeSupervisor(c) if limits is None else RuntimeSupervisor(c, limits)
    Ts = sup.Ts
    step_max = sup.limits.torque_rate * Ts
    effort_max = np.asarray(m.effort_max, dtype=float)
    sup.warmup(q0)
    meas = Measurement(t=0.0, q=q0.copy(), qd=np.zeros(c.n))
    sup.start(meas)
    if tau0 is not None:
        sup.tau_prev = tau0.copy()
    prev = np.array(sup.tau_prev, dtype=float, copy=True)
    assert prev.shape == (c.n,) and np.all(np.abs(prev) <= effort_max + TOL)
    q_last = q0.copy()  # the last finite q, the base of a drift
    held = False  # a non-finite or past-the-stop measurement has been seen
    for k, (kind, q, qd, fresh, bad) in enumerate(seq, start=1):
        if fresh:
            q = q_last + q if kind == "drift" else q.copy()
            q_last = q.copy()
            qd = qd.copy()
            if bad is not None:
                which, i, value = bad
                (q if which == "q" else qd)[i] = value
            meas = Measurement(t=k * Ts, q=q, qd=qd)
        # else: the same measurement again
        finite = bool(np.all(np.isfinite(meas.q)) and np.all(np.isfinite(meas.qd)))
        with np.errstate(invalid="ignore"):
            past = bool(np.any((meas.q < sup.monitor.lower) | (meas.q > sup.monitor.upper)))
        tau = sup.period(meas, fresh, t_start=time.perf_counter())
        tau = np.asarray(tau, dtype=float)
        where = f"period {k} ({kind}, fresh={fresh}), q={meas.q!r}, qd={meas.qd!r}"
        assert tau.shape == (c.n,), where
        assert np.all(np.isfinite(tau)), f"non-finite tau {tau!r} at {where}"
        assert np.all(np.abs(tau) <= effort_max + TOL), f"tau {tau!r} over effort_max at {where}"
        assert np.all(np.abs(tau - prev) <= step_max + TOL), \
            f"tau step {tau - prev!r} over {step_max} at {where}"
        assert sup.phase in ("control", "safe_hold"), where
        held = held or not finite or past
        if held:
            assert sup.phase == "safe_hold", f"phase {sup.phase!r} at {where}"
        FED["states"] += 1
        FED["fresh"] += fresh
        FED["non_finite"] += not finite
        FED["beyond_stop"] += past
        FED[sup.phase] += 1
        prev = tau.copy()
    FED["examples"] += 1
    if sup.reason is not None:
        FED["reasons"][sup.reason] = FED["reasons"].get(sup.reason, 0) + 1


def test_supervisor_torque_finite_and_limited(built):
    _, m, _ = built
    lo, hi = np.asarray(m.q_min, dtype=float), np.asarray(m.q_max, dtype=float)
    qd_max, effort_max = np.asarray(m.qd_max, dtype=float), np.asarray(m.effort_max, float)

    @settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(case=cases(lo, hi, qd_max, effort_max))
    def prop(case):
        _run_case(built, case)

    before = FED["states"]
    prop()
    fed = FED["states"] - before
    print(f"runtime property: {fed} states, {FED}")
    assert fed >= MIN_STATES, f"only {fed} states fed (< {MIN_STATES})"
