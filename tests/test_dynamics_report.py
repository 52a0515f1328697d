"""docs/dynamics-identification.md's tables are the ones ``tools/dynamics_report.py`` renders
from its stored measurements (``benchmarks/results/dynamics_id.json``), and those hold what
``tests/test_dynamics_identification.py`` asserts on the same functions."""

from __future__ import annotations

import json

import numpy as np
from conftest import tool_module
from test_dynamics_identification import GRAVITY_BOUND, STIFFNESS_BOUND


def _report():
    return tool_module("dynamics_report")


def test_the_guides_tables_are_the_stored_measurements():
    mod = _report()
    stored = json.loads(mod.OUT.read_text())
    assert mod.docs_block(mod.doc_blocks.path(mod.BLOCK).read_text()) == mod.table(stored)


def test_the_stored_runs_hold_the_tests_bounds():
    stored = json.loads(_report().OUT.read_text())
    for name, run in stored["runs"].items():
        assert run["consistent"], name
        assert run["gravity_error"] <= GRAVITY_BOUND, name
    assert stored["runs"]["yumi_left_encoder_noise"]["gravity_in_interval"] >= 0.95
    obs = stored["observer"]
    assert np.all(np.abs(np.asarray(obs["identified"]["k_ratio"]) - 1) <= STIFFNESS_BOUND)
    assert np.max(np.abs(np.asarray(obs["prior"]["k_ratio"]) - 1)) > STIFFNESS_BOUND
