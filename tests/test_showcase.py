"""The showcase: its stored 200-draw Monte-Carlo study against the showcase's Monte-Carlo
targets, docs/showcase.md's part of it, and that the stored study is the current scenario's.

The default run's targets are claim S (``tests/test_claims.py::test_showcase``); the study
itself takes ~20 min on two cores, so it is stored by ``tools/showcase_report.py`` and checked
here: that it ran the scenario as it is now, that two of its draws re-run to the same
metrics, and that the guide shows it.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
from conftest import tool_module
from doc_numbers import agree

from opspace.sim.scenario import load_raw, load_scenario
from opspace.studies.sweep import run_draw, scalars

ROOT = Path(__file__).resolve().parent.parent
STORED = ROOT / "benchmarks" / "results" / "showcase" / "sweep.json"


def _report():
    return tool_module("showcase_report")


@pytest.fixture(scope="module")
def stored() -> dict:
    return json.loads(STORED.read_text())


def test_the_stored_study_ran_the_scenario_as_it_is(stored):
    now = json.loads(json.dumps(load_scenario("showcase").data))
    assert stored["scenario_data"] == now, ("the showcase changed since its study: re-run "
                                            "`python tools/showcase_report.py --write-docs`")
    assert stored["scenario_name"] == "showcase" and stored["base_overrides"] == []
    assert stored["draws"] == 200


def test_the_stored_study_meets_the_monte_carlo_targets(stored):
    t = _report().MC_TARGETS
    assert stored["ok_share"] >= t["ok_share"], stored["verdicts"]
    assert stored["metrics"]["tracking_max_abs"]["p95"] <= t["tracking_p95"]


def test_two_stored_draws_re_run_to_their_metrics(stored):
    """The stored study is what the code computes: draw 0 and the worst draw, re-run alone,
    give their stored verdicts and metrics. On the machine that stored them the run is
    identical; the wrist's stick-slip makes the held angle and the torque's spectrum
    sensitive to the last bits of another machine's arithmetic, so the bounds are those of
    the same run, not of the digits: the tracking error within 20 %, the held angle within
    50 %, the share of power above 10 Hz within 0.2."""
    from opspace.studies.sweep import make_study

    raw, src = load_raw("showcase")
    with (ROOT / "benchmarks" / "results" / "showcase" / "draws.csv").open() as fh:
        rows = {int(r["index"]): r for r in csv.DictReader(fh)}
    st = make_study("showcase", stored["seed"], stored["draws"], [])
    for i in sorted({0, stored["worst"]["index"]}):
        r = run_draw(raw, src, st.draw(i)["drawn"])
        s = scalars(r["metrics"])
        assert r["verdict"] == rows[i]["verdict"]
        assert math.isclose(s["tracking_max_abs"], float(rows[i]["tracking_max_abs"]),
                            rel_tol=0.2), i
        assert math.isclose(s["orientation_max_dev"], float(rows[i]["orientation_max_dev"]),
                            rel_tol=0.5), i
        assert abs(s["hf_share_max"] - float(rows[i]["hf_share_max"])) < 0.2, i


def test_the_guide_shows_the_stored_study(stored):
    rep = _report()
    part = rep.between(rep.DOC.read_text(), rep.BEGIN, rep.END)
    assert part == rep.mc_table(stored), (
        f"{rep.DOC.name}'s showcase table is stale: `python tools/showcase_report.py "
        "--docs-only`")


def test_the_guide_shows_the_default_run():
    from opspace.studies.claims import showcase

    rep = _report()
    part = rep.between(rep.DOC.read_text(), rep.RUN_BEGIN, rep.RUN_END)
    diffs = agree(part, rep.run_part(showcase()))  # up to the printed digits' rounding
    assert not diffs, (f"{rep.DOC.name}'s showcase run is stale: `python "
                       f"tools/showcase_report.py --docs-only`: {diffs}")
