"""FaultMonitor (opspace.experiment.faults): each check fires exactly at its threshold."""

from __future__ import annotations

import math

import numpy as np
import pytest

from opspace.experiment.faults import (
    ALL_FAULT_KINDS,
    CHECK_ORDER,
    FAULT_KINDS,
    LIMIT_REASONS,
    Fault,
    FaultLimits,
    FaultMonitor,
)

N = 3
TS = 0.001
EFFORT = np.array([10.0, 20.0, 5.0])
QMIN = np.array([-1.0, -2.0, -0.5])
QMAX = np.array([1.0, 2.0, 0.5])
Z = np.zeros(N)


def monitor(**limits) -> FaultMonitor:
    return FaultMonitor(TS, EFFORT, QMIN, QMAX, FaultLimits(**limits))


def ok_call(m: FaultMonitor, k: int, **kw):
    """One check at period k with everything nominal unless overridden."""
    args = dict(meas_q=Z, meas_qd=Z, fresh=True, tau=Z, sigma=None, compute_time=None,
                at_end_stop=False)
    args.update(kw)
    return m.check(k * TS, **args)


def test_kinds_and_order():
    assert set(CHECK_ORDER) == set(FAULT_KINDS) and len(CHECK_ORDER) == len(FAULT_KINDS)
    assert "timeout" in ALL_FAULT_KINDS and "timeout" not in FAULT_KINDS
    assert set(LIMIT_REASONS) == {f for f in FaultLimits.__dataclass_fields__}
    with pytest.raises(ValueError, match="kind"):
        Fault("bogus", 0.0)
    f = Fault("end_stop", 1.5, "joint 2")
    assert f.as_dict() == {"kind": "end_stop", "t": 1.5, "detail": "joint 2"}
    assert "end_stop" in str(f) and "joint 2" in str(f)


def test_nominal_is_quiet():
    m = monitor()
    for k in range(2000):
        assert ok_call(m, k, sigma=np.full(4, 0.05), compute_time=0.5 * TS) is None
    assert m.first_fault is None


# -- non-finite ---------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("where", ["meas_q", "meas_qd"])
def test_non_finite_measurement(where, bad):
    m = monitor()
    v = Z.copy()
    v[1] = bad
    f = ok_call(m, 7, **{where: v})
    assert f is not None and f.kind == "non_finite_measurement" and f.t == 7 * TS
    assert "[1]" in f.detail


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_command(bad):
    m = monitor()
    tau = Z.copy()
    tau[2] = bad
    f = ok_call(m, 0, tau=tau)
    assert f.kind == "non_finite_command" and "tau[2]" in f.detail


def test_non_finite_measurement_has_priority_over_command():
    m = monitor()
    f = ok_call(m, 0, meas_q=np.full(N, np.nan), tau=np.full(N, np.nan))
    assert f.kind == "non_finite_measurement"


# -- torque saturation --------------------------------------------------------------------
def test_saturation_fires_after_more_than_n_periods():
    m = monitor(saturation_time=0.05)  # N = 50 periods
    assert m.saturation_periods == 50
    tau = np.array([0.0, -20.0, 0.0])  # joint 1 exactly at -effort_max
    for k in range(50):
        assert ok_call(m, k, tau=tau) is None, k
    f = ok_call(m, 50, tau=tau)  # the 51st consecutive saturated period
    assert f.kind == "torque_saturation" and "joint 1" in f.detail and f.t == 50 * TS


def test_saturation_counter_resets_and_is_per_joint():
    m = monitor(saturation_time=0.005)  # N = 5
    a = np.array([10.0, 0.0, 0.0])
    b = np.array([0.0, 20.0, 0.0])
    k = 0
    for _ in range(20):  # alternate joints: no joint saturated more than 5 in a row
        for tau in (a,) * 5 + (b,) * 5:
            assert ok_call(m, k, tau=tau) is None
            k += 1
    for _ in range(5):
        assert ok_call(m, k, tau=a) is None
        k += 1
    assert ok_call(m, k, tau=Z) is None  # a break resets
    k += 1
    for _ in range(5):
        assert ok_call(m, k, tau=a) is None
        k += 1
    assert ok_call(m, k, tau=a).kind == "torque_saturation"


def test_saturation_fraction():
    m = monitor(saturation_time=0.0)  # N = 0: the first saturated period is a fault
    assert ok_call(m, 0, tau=np.array([0.998 * 10, 0, 0])) is None
    assert ok_call(m, 1, tau=np.array([0.999 * 10, 0, 0])).kind == "torque_saturation"


# -- end stop -----------------------------------------------------------------------------
def test_end_stop_exact_boundary():
    m = monitor()  # margin 0.03
    up = QMAX + 0.03
    lo = QMIN - 0.03
    assert ok_call(m, 0, meas_q=np.where([True, False, False], up, 0.0)) is None
    assert ok_call(m, 1, meas_q=np.where([False, False, True], lo, 0.0)) is None
    q = np.array([0.0, 0.0, np.nextafter(up[2], np.inf)])
    f = ok_call(m, 2, meas_q=q)
    assert f.kind == "end_stop" and "joint 2" in f.detail and "upper" in f.detail
    q = np.array([np.nextafter(lo[0], -np.inf), 0.0, 0.0])
    f = ok_call(m, 3, meas_q=q)
    assert f.kind == "end_stop" and "joint 0" in f.detail and "lower" in f.detail


def test_end_stop_flag_and_infinite_limits():
    m = monitor()
    assert ok_call(m, 0, at_end_stop=True).kind == "end_stop"
    m = FaultMonitor(TS, EFFORT, -np.inf, np.inf)  # unlimited joints (scalar limits)
    assert ok_call(m, 0, meas_q=np.full(N, 1e6)) is None


# -- sliding variable ---------------------------------------------------------------------
def test_sigma_bound_exact():
    m = monitor(sigma_max=2.0)
    assert ok_call(m, 0, sigma=np.array([2.0, 0.0])) is None  # ||sigma|| == bound
    f = ok_call(m, 1, sigma=np.array([np.nextafter(2.0, 3.0), 0.0]))
    assert f.kind == "sliding_divergence" and "sigma_max" in f.detail


def test_sigma_none_and_non_finite():
    m = monitor()
    for k in range(100):
        assert ok_call(m, k, sigma=None) is None
    assert ok_call(m, 100, sigma=np.array([np.nan])).kind == "sliding_divergence"
    assert ok_call(m, 101, sigma=np.array([np.inf, 0.0])).kind == "sliding_divergence"
    assert ok_call(m, 102, sigma=np.array([])) is None  # an empty sigma has norm 0


def test_sigma_growth_exactly_at_window():
    m = monitor(sigma_growth_window=0.01, sigma_growth_factor=10.0, sigma_growth_floor=1.0)
    W = m.growth_periods
    assert W == 10
    vals = np.geomspace(0.2, 2.0, W + 1)  # exactly factor 10 over W periods
    for k in range(W):
        assert ok_call(m, k, sigma=[vals[k]]) is None, k
    f = ok_call(m, W, sigma=[vals[W]])  # the (W+1)-th rising sample completes the window
    assert f is not None and f.kind == "sliding_divergence" and "rose" in f.detail


def test_sigma_growth_not_triggered_below_factor_floor_or_with_a_dip():
    kw = dict(sigma_growth_window=0.01, sigma_growth_factor=10.0, sigma_growth_floor=1.0)
    m = monitor(**kw)
    vals = np.geomspace(0.2, 1.99, 11)  # factor < 10
    assert all(ok_call(m, k, sigma=[v]) is None for k, v in enumerate(vals))
    m = monitor(**kw)
    vals = np.geomspace(0.01, 0.5, 11)  # factor > 10 but ends below the floor
    assert all(ok_call(m, k, sigma=[v]) is None for k, v in enumerate(vals))
    m = monitor(**kw)
    vals = list(np.geomspace(0.2, 2.0, 11))
    vals[5] = vals[4]  # one period not strictly rising breaks the run
    assert all(ok_call(m, k, sigma=[v]) is None for k, v in enumerate(vals))
    m = monitor(**kw)  # growing from exactly zero (ISMC) beyond the floor is divergence
    vals = [0.0] + list(np.linspace(0.1, 1.0, 10))
    assert [ok_call(m, k, sigma=[v]) for k, v in enumerate(vals)][-1] is not None


def test_sigma_none_clears_the_growth_window():
    m = monitor(sigma_growth_window=0.01, sigma_growth_factor=10.0, sigma_growth_floor=1.0)
    vals = np.geomspace(0.2, 2.0, 11)
    for k in range(10):
        assert ok_call(m, k, sigma=[vals[k]]) is None
    assert ok_call(m, 10, sigma=None) is None
    assert ok_call(m, 11, sigma=[vals[10]]) is None
    assert m.sigma_rising == 0


# -- missed deadline ----------------------------------------------------------------------
def test_consecutive_misses_exact():
    m = monitor(max_consecutive_misses=3, miss_fraction=1.0)  # only the run rule
    late = 1.5 * TS
    for k in range(3):
        assert ok_call(m, k, compute_time=late) is None
    f = ok_call(m, 3, compute_time=late)
    assert f.kind == "missed_deadline" and "in a row" in f.detail
    m = monitor(max_consecutive_misses=3, miss_fraction=1.0)
    assert ok_call(m, 0, compute_time=TS) is None  # == deadline is not a miss
    for k in range(1, 4):
        assert ok_call(m, k, compute_time=np.nextafter(TS, 1.0)) is None
    assert ok_call(m, 4, compute_time=np.nextafter(TS, 1.0)) is not None


def test_miss_fraction_over_window_exact():
    m = monitor(max_consecutive_misses=1000, miss_fraction=0.1, miss_window=0.1)
    assert m.miss_window_periods == 100 and m.misses_allowed == 10
    late, k = 2 * TS, 0
    for i in range(100):  # 10 misses spread in the first 100 periods: allowed
        assert ok_call(m, k, compute_time=late if i % 10 == 0 else 0.0) is None
        k += 1
    # the window slides: period 100 pushes out period 0 (a miss), so a miss now is still 10
    assert ok_call(m, k, compute_time=late) is None
    k += 1
    assert m.misses_in_window == 10
    f = ok_call(m, k, compute_time=late)  # 11 in the last 100
    assert f.kind == "missed_deadline" and "of the last" in f.detail


def test_custom_deadline_and_unmeasured():
    m = monitor(deadline=0.5 * TS, max_consecutive_misses=0, miss_fraction=1.0)
    assert ok_call(m, 0, compute_time=0.5 * TS) is None
    assert ok_call(m, 1, compute_time=None) is None
    assert ok_call(m, 2, compute_time=0.6 * TS).kind == "missed_deadline"


# -- link ---------------------------------------------------------------------------------
def test_link_lost_exact_and_priority():
    m = monitor(link_timeout=0.01)  # N = 10
    assert m.link_periods == 10
    for k in range(10):
        assert ok_call(m, k, fresh=False) is None
    assert ok_call(m, 10, fresh=True) is None  # a fresh one resets
    for k in range(11, 21):
        assert ok_call(m, k, fresh=False) is None
    f = ok_call(m, 21, fresh=False, tau=np.full(N, np.nan))
    assert f.kind == "link_lost"  # first in CHECK_ORDER, before the non-finite command
    assert m.first_fault is f


def test_reset_clears_counters():
    m = monitor(link_timeout=0.002)
    for k in range(3):
        ok_call(m, k, fresh=False)
    assert m.first_fault is not None
    m.reset()
    assert m.first_fault is None and m.stale_count == 0
    assert ok_call(m, 0, fresh=False) is None


# -- validation ---------------------------------------------------------------------------
@pytest.mark.parametrize("field,value", [
    ("saturation_time", -0.1), ("saturation_fraction", 0.0), ("saturation_fraction", 1.5),
    ("end_stop_margin", math.nan), ("sigma_max", 0.0), ("sigma_growth_factor", 1.0),
    ("sigma_growth_window", 0.0), ("deadline", 0.0), ("max_consecutive_misses", -1),
    ("max_consecutive_misses", 2.5), ("miss_fraction", 1.1), ("link_timeout", "x"),
    ("sigma_max", True),
])
def test_limits_validation(field, value):
    with pytest.raises(ValueError, match=field) as e:
        FaultLimits(**{field: value})
    assert repr(value)[:3] in str(e.value) or str(value) in str(e.value)


def test_monitor_validation():
    with pytest.raises(ValueError, match="Ts"):
        FaultMonitor(0.0, EFFORT, QMIN, QMAX)
    with pytest.raises(ValueError, match="effort_max"):
        FaultMonitor(TS, [1.0, -1.0], [0, 0], [1, 1])
    with pytest.raises(ValueError, match="q_max"):
        FaultMonitor(TS, EFFORT, QMIN, [1.0, 2.0])
    with pytest.raises(ValueError, match="q_min"):
        FaultMonitor(TS, EFFORT, QMAX, QMIN)
    m = monitor()
    with pytest.raises(ValueError, match="tau"):
        ok_call(m, 0, tau=np.zeros(N + 1))
