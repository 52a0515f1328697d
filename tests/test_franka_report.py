"""docs/runtime.md's Franka table is the one ``tools/franka_report.py`` renders from its stored
measurements (``benchmarks/results/franka.json``), and those hold what the tests against
franky-sim hold (``tests/test_franka_sim.py``)."""

from __future__ import annotations

import json

from conftest import tool_module


def _report():
    return tool_module("franka_report")


def test_the_guides_table_is_the_stored_measurements():
    mod = _report()
    stored = json.loads(mod.OUT.read_text())
    assert mod.docs_block(mod.doc_blocks.path(mod.BLOCK).read_text()) == mod.table(stored)


def test_the_stored_robot_runs_hold_the_tests_bounds():
    stored = json.loads(_report().OUT.read_text())
    smpc = stored["laws"]["smpc"]["robot"]
    assert smpc["ended"] == "completed" and smpc["update"]["rate_hz_median"] >= 500.0
    assert smpc["update"]["longest_gap_s"] < 0.025
    assert smpc["torque_steps"]["share"] <= 1e-3
    assert smpc["limits"]["runtime_rate"] == smpc["limits"]["robot_changed"] == 0
    assert smpc["simulated"]["ratio_rms"] <= 2.0
    k = stored["laws"]["smpc"]["robot_push"]["stiffness"]
    assert abs(k / 200.0 - 1.0) <= 0.10
