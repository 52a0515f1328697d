"""Every catalogue scenario, run at its full duration, ends as its description says: with a
verdict its ``expect`` field names (``ok`` unless it shows a failure on purpose), which is
what makes ``opspace run NAME`` exit 0."""

import pytest
from conftest import run_cached

from opspace.sim.scenario import catalogue, load_scenario
from opspace.sim.verdict import exit_code


@pytest.mark.parametrize("name", sorted(catalogue()))
def test_the_scenario_ends_as_its_description_says(name):
    expect = load_scenario(name).data["expect"]
    _, m, _ = run_cached(name)
    v = m["verdict"]
    assert v["verdict"] in expect, (v["verdict"], v["reasons"][:3])
    assert v["expected"] and v["exit_code"] == exit_code(v["verdict"], expect) == 0
