"""The showcase on held-out draws (tools/robust_report.py's stored study): its table in
docs/showcase.md is the stored one, its draws are the ones the code draws (seeds the tuning
never used), and a stored draw re-runs to its numbers."""

from __future__ import annotations

import json
import math
from pathlib import Path

from conftest import tool_module

from opspace.sim.scenario import load_raw
from opspace.studies.sweep import make_study, run_draw
from opspace.studies.tune import VALIDATION_SEED_OFFSET, draw_parts

ROOT = Path(__file__).resolve().parent.parent
STORED = json.loads((ROOT / "benchmarks" / "results" / "robust_validation.json").read_text())


def test_the_guide_shows_the_stored_table():
    rep = tool_module("robust_report")
    assert rep.table(STORED) in (ROOT / "docs" / "showcase.md").read_text(), (
        "docs/showcase.md's held-out table is stale: `python tools/robust_report.py`")


def test_the_held_out_draws_are_not_the_tuning_draws():
    rep = tool_module("robust_report")
    tuned = {k: json.loads(f.read_text()) for k, f in rep.TUNED.items()}
    tuning = {d["seed"] for t in tuned.values() for d in t["draws"] if d["seed"] is not None}
    assert {c["name"] for c in STORED["cases"]} >= set(tuned)
    for c in STORED["cases"]:
        assert c["seed"] == VALIDATION_SEED_OFFSET and c["draws"] >= 100
        held_out = set(range(c["seed"], c["seed"] + c["draws"]))
        assert not held_out & tuning
        assert c["gains"] == (tuned[c["name"]]["best_overrides"] if c["name"] in tuned else [])


def test_a_stored_draw_re_runs_to_its_numbers():
    """Draw 0 of the robust gains with a drawn target, re-run alone: its verdict, and its
    parts within the bounds tests/test_showcase.py gives the stick-slip's round-off."""
    c = next(c for c in STORED["cases"] if c["name"] == "robust" and c["target_box"] > 0)
    st = make_study("showcase", c["seed"], 1, c["gains"], target_box=c["target_box"])
    raw, src = load_raw("showcase")
    r = run_draw(raw, src, st.base_overrides + st.draw(0)["drawn"])
    assert r["verdict"] == "ok"
    p, was = draw_parts(r, (5, 6, 7)), c["draw0"]
    assert math.isclose(p["tracking"], was["tracking"], rel_tol=0.2)
    assert math.isclose(p["constraint"], was["constraint"], rel_tol=0.5)
    assert abs(p["chattering"] - was["chattering"]) < 0.2
