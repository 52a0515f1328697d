"""Joint-space SMC runs beyond the claims (those are in test_claims.py)."""

import numpy as np
from conftest import run_cached


def test_predictive_smc_controller_is_finite_and_reports_no_qp_events():
    res, m, _ = run_cached("fig3_4_predictive_smc")
    assert res.success, res.meta["message"]
    assert np.all(np.isfinite(res.tau_cmd))
    assert m["events"] == 0
