"""The torque-filter bandwidth sweep: where each controller loses the
impedance. The bounds are :data:`opspace.studies.bandwidth.RMS_LOST`'s (a quarter of the 0.22 m
motion the impedance prescribes, see there)."""

from __future__ import annotations

import json
import math

import pytest

from opspace.studies.bandwidth import (
    DEFAULT_CUTOFFS,
    RMS_LOST,
    Row,
    bandwidth_sweep,
    lowest_holding_cutoff,
    table,
)

LOW, HIGH = 5.0, 1000.0  # rad/s: the ends of the default grid


def _row(controller, cutoff, rms, verdict="ok"):
    return Row(controller, cutoff, 1.0, rms, 2 * rms, 1.0, 0.0, verdict)


@pytest.fixture(scope="module")
def coarse():
    """The unaware and the FL controller at both ends of the grid, 1 s runs, 2 workers
    (measured: unaware 0.22 m rms at 5 rad/s, 1.2 cm at 1000; FL 0.24 mm at 5)."""
    return bandwidth_sweep([LOW, HIGH], ["smpc_ignore", "smpc_fl"], duration=1.0, workers=2,
                           progress=False)


def test_the_unaware_controller_loses_the_impedance_at_a_low_cutoff(coarse):
    cell = {(r.controller, r.cutoff): r for r in coarse}
    low = cell["smpc_ignore", LOW]
    assert not low.holds and low.rms_err > RMS_LOST, low.why_lost
    # the filter's doing: on a fast filter the same controller holds it
    assert cell["smpc_ignore", HIGH].holds, cell["smpc_ignore", HIGH].why_lost


def test_the_fl_controller_holds_where_the_unaware_one_is_lost(coarse):
    cell = {(r.controller, r.cutoff): r for r in coarse}
    assert not cell["smpc_ignore", LOW].holds
    fl = cell["smpc_fl", LOW]
    assert fl.holds and fl.rms_err < RMS_LOST, fl.why_lost
    assert lowest_holding_cutoff(coarse) == {"smpc_ignore": HIGH, "smpc_fl": LOW}


def test_rows_are_sorted_reproducible_and_serialisable(coarse):
    assert [(r.controller, r.cutoff) for r in coarse] == [
        ("smpc_ignore", LOW), ("smpc_ignore", HIGH), ("smpc_fl", LOW), ("smpc_fl", HIGH)]
    back = [Row.from_dict(json.loads(json.dumps(r.to_dict(), allow_nan=False)))
            for r in coarse]
    assert [(b.controller, b.cutoff, b.rms_err, b.holds) for b in back] == [
        (r.controller, r.cutoff, r.rms_err, r.holds) for r in coarse]
    assert coarse[0].command.startswith("opspace run fig5_7_smpc_fl --set duration=1.0 "
                                        "--set 'plant.filter={num = [5.0], den = [1.0, 5.0]}'")
    t = table(coarse)
    assert "| **holds from** | **1000 rad/s** | **5 rad/s** |" in t


def test_lowest_holding_cutoff_on_synthetic_rows():
    lost, ok = 10 * RMS_LOST, RMS_LOST / 10
    rows = [
        # holds everywhere
        _row("a", 1, ok), _row("a", 10, ok), _row("a", 100, ok),
        # holds from 10 on
        _row("b", 1, lost), _row("b", 10, ok), _row("b", 100, ok),
        # holds at 1 by chance, lost at 10: from 100 on only
        _row("c", 1, ok), _row("c", 10, lost), _row("c", 100, ok),
        # lost at the highest cutoff: nowhere
        _row("d", 1, ok), _row("d", 10, ok), _row("d", 100, lost),
        # diverged (non-finite) or a verdict other than ok is lost, whatever the error
        _row("e", 1, math.nan, "diverged"), _row("e", 10, ok, "constraint_violated"),
        _row("e", 100, ok),
        # the bound itself is lost (rms >= RMS_LOST)
        _row("f", 10, RMS_LOST), _row("f", 100, RMS_LOST * 0.999),
    ]
    rows.reverse()  # order does not matter
    assert lowest_holding_cutoff(rows) == {"f": 100, "e": 100, "d": None, "c": 100, "b": 10,
                                           "a": 1}
    assert lowest_holding_cutoff([]) == {}
    assert "rms error" in _row("b", 1, lost).why_lost
    assert _row("e", 1, math.nan, "diverged").why_lost.startswith("diverged")


@pytest.mark.parametrize(("kw", "name"), [
    ({"cutoffs": [5.0, 0.0]}, "cutoffs"),
    ({"cutoffs": [-1.0]}, "cutoffs"),
    ({"cutoffs": [math.inf]}, "cutoffs"),
    ({"cutoffs": [math.nan]}, "cutoffs"),
    ({"cutoffs": []}, "cutoffs"),
    ({"cutoffs": ["fast"]}, "cutoffs"),
    ({"cutoffs": [5.0, 5.0]}, "cutoffs"),
    ({"controllers": ["pid"]}, "controllers"),
    ({"controllers": []}, "controllers"),
    ({"duration": 0.0}, "duration"),
    ({"duration": -1.0}, "duration"),
    ({"workers": 0}, "workers"),
])
def test_bad_input_is_a_value_error_naming_it(kw, name):
    with pytest.raises(ValueError, match=name):
        bandwidth_sweep(**kw, progress=False)


def test_the_default_grid():
    assert DEFAULT_CUTOFFS[0] == LOW and DEFAULT_CUTOFFS[-1] == HIGH
    assert len(DEFAULT_CUTOFFS) == 8 and list(DEFAULT_CUTOFFS) == sorted(DEFAULT_CUTOFFS)


@pytest.mark.slow
def test_full_sweep():
    """The default grid at full duration (about 2 min on 2 cores). Measured: the unaware
    controller lost (0.2-0.3 m rms) up to 22.7 rad/s and holding (0.9-1.0 cm) from 48.4 on;
    FL (0.2 mm) and the 3rd-order SMPC (1-3 mm) hold at every cutoff."""
    rows = bandwidth_sweep(workers=2, progress=False)
    low = lowest_holding_cutoff(rows)
    assert low["smpc_fl"] == LOW and low["smpc3"] == LOW
    assert low["smpc_ignore"] is not None and low["smpc_ignore"] > LOW
    lost = [r for r in rows if r.controller == "smpc_ignore" and r.cutoff < low["smpc_ignore"]]
    assert lost and all(not r.holds for r in lost)
