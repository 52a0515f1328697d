"""The thesis's claims (docs/claims.md's table), asserted on the figures of
:mod:`opspace.studies.claims`.

Each claim's checks carry their bounds and the reasons for them; a claim's required checks
must hold. A check with ``required=False`` is the thesis's statement where it does not
reproduce here; its failure makes the claim "partly reproduced" (asserted, so that the
guide's status changes when the measurement does). The guide's table must equal the report
(``tools/claims_report.py``) up to the rounding of its printed digits.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from doc_numbers import agree

from opspace.studies import claims

ROOT = Path(__file__).resolve().parent.parent
_CACHE: dict = {}


def claim(cid: str) -> claims.Claim:
    if cid not in _CACHE:
        _CACHE[cid] = claims.CLAIMS[cid]()
    return _CACHE[cid]


def assert_required(c: claims.Claim) -> None:
    bad = c.failing(required=True)
    assert not bad, f"{c.id}: " + "; ".join(str(ch) for ch in bad)


#: the claims that do not fully reproduce here, with the check that falls short (docs/claims.md)
PARTLY = {"C2": {"sigmoid / saturation steady TV",
                 "near the limit: sigmoid / saturation TV (40% less)"},
          "C8": {"1 ms, no prediction: max error"},
          "C10": {"joints 1-4 TV smoothed / plain STA (20% less)"},
          "C11": {"rms error FL / no FL (evidently)"},
          "C12": {"torque TV 4-step / 2-step"},
          "C13": {"3rd-order rms / 2nd-order through FL"},
          "C15": {"with the friction compensated: every state to DONE",
                  "with the friction compensated: locked joints, max deviation"},
          # (its wrist checks are not required: their share moves with round-off,
          # claims.showcase's docstring; measured 0.093 / 0.12 / 0.081 on the compiled run)
          "S": {"torque power above 10 Hz, joint 6"}}
# (C10's "smoothed / plain < 1" is within 1% of its bound here: marginal, not pinned)


@pytest.mark.parametrize("cid", list(claims.CLAIMS))
def test_claim_required_checks_hold_and_status_is_as_stated(cid):
    c = claim(cid)
    assert_required(c)
    short = {ch.name for ch in c.failing(required=False)}
    marginal = {ch.name for ch in c.checks if ch.marginal and not ch.required}
    assert short - marginal == PARTLY.get(cid, set()) - marginal, (cid, [str(ch) for ch in
                                                                       c.checks])
    if short - marginal:  # a pinned check falls short: the claim is partly reproduced
        assert c.status == "partly reproduced"
    elif marginal:  # only unpinned checks can fall short: either status, as they fall
        assert c.status in ("reproduced", "partly reproduced")
    else:
        assert c.status == "reproduced"


def test_c1():
    """Exact model: the error goes to zero; 0.9 N: a non-decaying offset."""
    f = claim("C1").figures
    assert f["exact_final"] < 1e-6 and f["unc_final"] > 1e-2 and f["unc_decay"] > 0.9


def test_c2():
    """sign -> saturation cuts chattering by > 1000x with tracking kept; the sigmoid is
    smoother than saturation only near the stability limit."""
    f = claim("C2").figures
    assert f["tv_sign"] > 1e3 * f["tv_sat"]
    assert f["near_sig"] < f["near_sat"] and f["near_sign"] > 100 * f["near_sat"]


def test_c3():
    f = claim("C3").figures
    assert f["tv_sta"] < f["tv_sign"] / 50 and f["t_conv"] < 1.5


def test_c4():
    f = claim("C4").figures
    assert f["ismc_sigma0"] < 1e-12 and f["std_err"] > 10 * f["ismc_err"]


def test_c5():
    f = claim("C5").figures
    assert f["p2p_min"] > 0.01 and f["sustained"] < 0.3 and f["no_delay"] < 1e-5


def test_c6():
    f = claim("C6").figures
    assert f["s_ratio"] > 10 and f["e_ratio"] > 10


def test_joint_limits():
    assert_required(claim("limits"))


def test_exact():
    assert_required(claim("exact"))


def test_shaping():
    assert claim("shaping").figures["dev"] < 0.02


def test_c7():
    f = claim("C7").figures
    assert f["with"] < 0.01 and f["without"] > 10 * f["with"]


def test_c8():
    """At a 40 ms delay prediction keeps control that is otherwise lost."""
    f = claim("C8").figures
    assert f["lost40"] > 0.3 and f["pred40"] < 0.06 and f["lost40"] > 10 * f["pred40"]


def test_delay_without_prediction_at_1ms_puts_a_limit_cycle_on_the_torque():
    """Not the thesis's loss of control (it does not reproduce at Ts = 1 ms), but what the
    2 ms delay does without prediction: the torque variation >= 10x the predictive one's,
    tracking kept (< 1 cm)."""
    f = claim("C8").figures
    assert f["tv_nopred1"] > 10 * f["tv_pred1"]
    assert f["nopred1"] < 0.01 and f["pred1"] < 0.01


def test_c9():
    f = claim("C9").figures
    assert max(f["err_418"], f["err_419"], f["err_simpl"]) < 0.01 and f["sigma_tail"] < 1e-3


def test_c10():
    f = claim("C10").figures
    assert f["tv_fr"] > 20 * f["tv_nofr"] and f["err_w20"] < 0.75 * f["err_w2"]
    assert f["tv4_w20"] > f["tv4_w2"]



def test_c11():
    """With the filter, FL + SMC tracks better than the same SMC without FL, at no more than
    twice the torque variation (the thesis's "evidently" factor 2 is short: PARTLY)."""
    f = claim("C11").figures
    assert f["ratio"] < 1.0 and f["max_fl"] < 1e-2 and f["tv_fl"] < 2 * f["tv_no"]


def test_c12():
    """4-step prediction of a 4-step delay: closer to the manifold, constraints better kept
    (its torque varies more: PARTLY)."""
    f = claim("C12").figures
    assert f["sig4"] < 0.5 * f["sig2"] and f["held4"] < f["held2"] and f["max4"] < 5e-3


def test_c13():
    """3rd order: tracks (1 cm), beats the filter-unaware 2nd order, a smoother torque than
    2nd order through FL, but not its tracking (PARTLY); friction degrades it."""
    f = claim("C13").figures
    assert f["max3"] < 0.01 and f["rms3"] < f["rms_ignore"] and f["tv3"] < f["tv2"]
    assert f["rms_fr"] > f["rms3"]
    # why controller.fl_friction_rate is off by default (docs/filtered-channel.md): with the
    # friction's rate in the linearisation the torque varies an order of magnitude more
    assert f["tv_fr_rate"] > 10 * f["tv_fr"]


def test_c14():
    """The F1 design stays stable on the F2 plant, 2nd and 3rd order; the 2nd order tracks
    to its 1 cm (the 3rd order's 2 cm is reported, not required: see the claim's text)."""
    f = claim("C14").figures
    assert f["ok2"] == 1.0 and f["ok3"] == 1.0 and f["max2"] < 0.01



def test_default_f2():
    """The default scenario is the filter-aware one because it gives the better run on the
    F2 plant; the friction's rate in the linearisation loses it (why it is off)."""
    f = claim("F2").figures
    assert f["max_fl"] < f["max_ig"] and f["rms_fl"] < f["rms_ig"] and f["ok_fl"] == 1.0
    assert f["rate_ok"] == 0.0 or f["rate_max"] > f["max_fl"]



def test_showcase():
    """Issue 13's targets hold on the showcase's default run (its required checks, asserted
    by the parametrised test above), and the tuned gains improve on the thesis's gains on
    the same plant (the reference, yumi_f2_smpc_fl) in each target's metric."""
    f = claim("S").figures
    ref, m, _ = claims.run("yumi_f2_smpc_fl")
    assert max(f["track_x"], f["track_y"], f["track_z"]) < claims.max_err(ref)
    assert max(f[k] for k in f if k.startswith("held_")) < max(
        m["constraints"]["orientation_max_dev"])
    assert max(f[f"hf_{j}"] for j in claims.WRIST) < max(
        m["chattering"]["hf_share"][j - 1] for j in claims.WRIST)


def test_c15():
    """Joint 6 is fixed as on the thesis's arm. Without the friction compensation the
    experiment runs every state to DONE, hands over and back without a torque step beyond
    the torque-rate limit (an abrupt switch does exceed it), tracks x, y, z, holds the locked
    joints; slower poles suffer more from friction. With the thesis's compensation a locked
    joint breaks away and the experiment stops in a safe hold (PARTLY: the row says why)."""
    f = claim("C15").figures
    assert f["fixed_dev"] == 0.0
    assert f["all_states"] == 1.0 and f["jump_handover"] < 1.0 and f["jump_return"] < 1.0
    assert f["jump_abrupt"] > f["jump_handover"]
    assert f["rms"] < 0.25 * f["move"] and f["degrade_slow"] > f["degrade_fast"]
    assert f["locked"] < 0.1
    # the part that does not reproduce, as the row states it: a slip, then the safe hold
    assert f["th_done"] == 0.0 and f["th_locked"] > 0.1 and f["th_slip_joint"] >= 5
    assert f["th_creep"] < f["qd_th"] and f["th_wind_to"] > f["th_wind_from"]
    # the cause the row names: the same compensation without the delay prediction holds
    assert f["np_done"] == 1.0 and f["np_locked"] < 0.1 and f["np_rms"] < 0.25 * f["move"]


# -- the guide's table -----------------------------------------------------------------------
def test_number_comparison_detects_a_change_beyond_rounding():
    assert agree("a 0.031 b 2.8e4 c", "a 0.032 b 2.9e4 c") == []
    assert agree("a 0.031 b", "a 0.034 b") == ["0.031 vs 0.034"]
    assert agree("a 0.031 b", "a 0.031 c") != []


def test_docs_claims_table_matches_the_report():
    spec = importlib.util.spec_from_file_location("claims_report",
                                                  ROOT / "tools" / "claims_report.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    shown = mod.docs_table((ROOT / "docs" / "claims.md").read_text())
    report = claims.table([claim(cid) for cid in claims.CLAIMS])
    diffs = agree(shown, report)
    assert not diffs, ("docs/claims.md's claims table is stale; regenerate it with "
                       f"`python tools/claims_report.py --write-docs`: {diffs[:5]}")
