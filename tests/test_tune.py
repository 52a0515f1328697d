"""`opspace tune`: Optuna gain tuning over a common Monte-Carlo set."""

from __future__ import annotations

import json
import math

import pytest

from opspace.cli import commands as cli
from opspace.cli.tune import main as tune_main
from opspace.control.switching import SWITCHING_NAMES
from opspace.sim.scenario import load_raw, load_scenario
from opspace.studies.sweep import draw_overrides, run_draw
from opspace.studies.tune import (
    _SWITCHING_SPACE,
    CAPS,
    DEFAULT_WEIGHTS,
    default_space,
    draw_parts,
    trial_cost,
)

pytest.importorskip("optuna")

SCEN = "fig4_1_smpc_posture"  # saturation SMC + held orientation: smc_K, delta, l1, l2
BASE = [SCEN, "--draws", "2", "--duration", "0.1", "--quiet"]


def _tune(out, *extra) -> dict:
    assert tune_main([*BASE, "--out", str(out), *extra]) == 0
    return json.loads((out / "tune.json").read_text())


def _complete(summary: dict) -> list[dict]:
    return [t for t in summary["trials"] if t["state"] == "COMPLETE"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny")
    return out, _tune(out, "--trials", "3")


def test_best_is_the_minimum_and_recomputes_from_best_toml(tiny):
    out, s = tiny
    done = _complete(s)
    assert len(done) == 3 and s["complete"] == 3
    costs = [t["cost"] for t in done]
    assert s["best"]["cost"] == min(costs)
    # trial 0 is the scenario's own gains (the baseline the best is compared with)
    own = load_scenario(SCEN).data["controller"]
    assert done[0]["baseline"] and s["baseline"]["number"] == 0
    for k, v in done[0]["params"].items():
        ref = own[k][0] if isinstance(own[k], list) else own[k]
        assert v == pytest.approx(ref, rel=1e-12)
    # every trial's cost is the sum of its stated parts
    for t in done:
        assert t["cost"] == pytest.approx(math.fsum(t["parts"].values()), rel=1e-12)
    # best.toml is the full scenario with the best gains ...
    best = out / "best.toml"
    sc = load_scenario(str(best))
    for k, v in s["best"]["params"].items():
        held = sc.data["controller"][k]
        assert all(x == v for x in held) if isinstance(held, list) else held == v
    # ... and a fresh run of it on the same draws gives the best trial's cost. The draws
    # depend on the plant and model only, so drawn from best.toml they are the stored ones
    # (common random numbers); the simulation is deterministic and the gains round-trip
    # exactly through repr/TOML, so only summation order could differ (rel 1e-12).
    raw, src = load_raw(str(best))
    parts = []
    for spec in s["draws"]:
        assert draw_overrides(sc.data, spec["seed"], set()) == spec["drawn"]
        parts.append(draw_parts(run_draw(raw, src, spec["drawn"])))
    cost, weighted = trial_cost(parts, DEFAULT_WEIGHTS)
    assert cost == pytest.approx(s["best"]["cost"], rel=1e-12, abs=1e-12)
    assert weighted == pytest.approx(s["best"]["parts"], rel=1e-12, abs=1e-12)
    # `opspace run OUT/best.toml` takes it
    assert cli.main(["run", str(best), "--out", str(out / "run"), "--no-plots",
                     "--quiet"]) == 0


def test_plot_written(tiny):
    out, s = tiny
    assert (out / "plots" / "tune_cost.png").stat().st_size > 1000


def test_resume_continues_the_same_study(tmp_path):
    a = _tune(tmp_path / "a", "--trials", "2", "--no-plots")
    b = _tune(tmp_path / "a", "--trials", "4", "--no-plots")
    first, cont = _complete(a), _complete(b)
    assert len(first) == 2 and len(cont) == 4
    assert [t["params"] for t in cont[:2]] == [t["params"] for t in first]
    assert [t["cost"] for t in cont[:2]] == [t["cost"] for t in first]
    # nothing more to do: the same command again runs no trial
    c = _tune(tmp_path / "a", "--trials", "4", "--no-plots")
    assert c["timing"]["ran"] == 0 and len(_complete(c)) == 4
    # trial k is sampled with a seed of its own: an uninterrupted study is the same
    fresh = _complete(_tune(tmp_path / "b", "--trials", "4", "--no-plots"))
    assert [t["params"] for t in fresh] == [t["params"] for t in cont]
    # the stored study refuses other settings, in one line
    assert tune_main([*BASE, "--out", str(tmp_path / "a"), "--trials", "4",
                      "--seed", "1"]) == 2


def test_cost_closed_form():
    """The cost formula on hand-made draws (COST_HELP), including a failed draw's caps."""
    ok = {"verdict": "ok", "metrics": {
        "tracking": {"max_abs": [0.01, 0.02, 0.005]},
        "chattering": {"hf_share": [0.1, math.inf, 0.3]},
        "constraints": {"orientation_max_dev": [0.05, 0.01], "locked_max_dev": [0.2]}}}
    p = draw_parts(ok)
    assert p == {"tracking": 0.02, "constraint": 0.2, "chattering": 1.0, "verdict": 0.0}
    failed = draw_parts({"verdict": "error", "metrics": None})
    assert failed == CAPS
    w = {"tracking": 100.0, "constraint": 10.0, "chattering": 1.0, "verdict": 100.0}
    cost, parts = trial_cost([p, failed], w)
    assert parts["tracking"] == pytest.approx(100 * (0.02 + 1.0) / 2)
    assert parts["constraint"] == pytest.approx(10 * (0.2 + math.pi) / 2)
    assert parts["chattering"] == pytest.approx(1.0)
    assert parts["verdict"] == pytest.approx(50.0)
    assert cost == pytest.approx(51.0 + 5 * (0.2 + math.pi) + 1.0 + 50.0)


def test_default_spaces():
    assert set(_SWITCHING_SPACE) == set(SWITCHING_NAMES)  # every switching function
    sta = default_space(load_scenario("fig4_14_smpc_friction").data)
    assert [p.name for p in sta] == ["W", "u_g", "v_g", "l1", "l2"]
    joint = default_space(load_scenario("fig2_9_smc_sta").data)
    assert [p.name for p in joint] == ["W", "u_g", "v_g"]  # no constraint poles
    assert all(p.low > 0 for p in sta + joint if p.log)


def _space(tmp_path, text):
    f = tmp_path / "space.toml"
    f.write_text(text)
    return ["--space", str(f)]


@pytest.mark.parametrize("extra, names", [
    (["--trials", "0"], "--trials"),
    (["--trials", "x"], "--trials"),
    (["--trials", "2", "--draws", "0"], "--draws"),
    (["--trials", "2", "--seed", "-1"], "--seed"),
    (["--trials", "2", "--workers", "0"], "--workers"),
    (["--trials", "2", "--duration", "nan"], "--duration"),
    (["--trials", "2", "--weight", "speed=1"], "--weight.speed"),
    (["--trials", "2", "--weight", "tracking=-1"], "--weight.tracking"),
    (["--trials", "2", "--weight", "tracking=abc"], "--weight"),
    (["--trials", "2", "--set", "controller.smc_K=5.0"], "controller.smc_K"),
    (["--trials", "2", "--set", "plant.delay=-3"], "plant.delay"),
    (["--trials", "2", "--storage", "nonsense"], "--storage"),
    (["--trials", "2", "--bogus"], "--bogus"),
    (["--trials", "2", "SPACE:[space]\nM = {low = 1.0, high = 2.0}"], "space.M"),
    (["--trials", "2", "SPACE:[space]\nWW = {low = 1.0, high = 2.0}"], "space.WW"),
    (["--trials", "2", "SPACE:[space]\nW = {low = 2.0, high = 1.0}"], "space.W.high"),
    (["--trials", "2", "SPACE:[space]\nW = {low = 0.0, high = 1.0, log = true}"],
     "space.W.low"),
    (["--trials", "2", "SPACE:[space]\nW = {low = -1.0, high = 1.0}"], "space.W.low"),
    (["--trials", "2", "SPACE:[space]\nW = {low = 1.0}"], "space.W.high"),
    (["--trials", "2", "SPACE:[weights]\ntracking = true"], "weights.tracking"),
    (["--trials", "2", "SPACE:[spaces]\n"], "spaces"),
    (["--trials", "2", "SPACE:[targets]\nverdict = 0.5"], "targets.verdict"),
    (["--trials", "2", "SPACE:[targets]\nconstraint = 0.0"], "targets.constraint"),
    (["--trials", "2", "SPACE:[targets]\nchattering = 2.0"], "targets.chattering"),
    (["--trials", "2", "SPACE:[targets]\ntracking = \"5 mm\""], "targets.tracking"),
])
def test_bad_options_one_line(tmp_path, capsys, extra, names):
    if extra[-1].startswith("SPACE:"):
        extra = extra[:-1] + _space(tmp_path, extra[-1][6:])
    out = tmp_path / "out"
    assert tune_main([*BASE, "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("opspace: error:") and "\n" not in err and names in err, err
    assert not out.exists()  # bad input writes nothing, not even the folder


def test_no_default_space_is_one_line(tmp_path, capsys):
    # inverse dynamics: its gains kp, kv are the impedance it is judged against
    assert tune_main(["fig2_4a_id_exact", "--trials", "1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "controller.type" in err and "--space" in err and "\n" not in err


def test_space_file_and_weights(tmp_path):
    """A --space file's range and weights are what the study uses (and record)."""
    extra = _space(tmp_path, "[space]\ndelta = {low = 0.05, high = 0.5, log = true}\n"
                             "[weights]\nchattering = 0.0\n")
    s = _tune(tmp_path / "o", "--trials", "2", "--no-plots", "--weight", "verdict=7", *extra)
    assert [p["name"] for p in s["settings"]["space"]] == ["delta"]
    assert s["settings"]["weights"] == {**DEFAULT_WEIGHTS, "chattering": 0.0,
                                        "verdict": 7.0}
    for t in _complete(s):
        assert 0.05 <= t["params"]["delta"] <= 0.5 and t["parts"]["chattering"] == 0.0


@pytest.mark.slow
def test_engine_gives_the_serial_cost(tmp_path):
    """The draws of a trial through the sweep's Dask engine give the serial cost."""
    pytest.importorskip("distributed")
    a = _complete(_tune(tmp_path / "serial", "--trials", "2", "--no-plots"))
    b = _complete(_tune(tmp_path / "dask", "--trials", "2", "--no-plots", "--workers", "2"))
    assert [t["params"] for t in a] == [t["params"] for t in b]
    assert [t["cost"] for t in a] == pytest.approx([t["cost"] for t in b], rel=1e-12)


def test_interrupted_study_continues(tmp_path, monkeypatch, capsys):
    """Ctrl-C inside a trial: exit 130, the complete trials are kept (the interrupted one
    is marked failed) and the same command continues the study."""
    from opspace.studies import sweep

    real, calls = sweep.run_draw, []

    def interrupted_third_draw(*args):
        calls.append(args)
        if len(calls) == 3:  # trial 1's first draw (trial 0 ran draws 1 and 2)
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(sweep, "run_draw", interrupted_third_draw)
    out = tmp_path / "o"
    assert tune_main([*BASE, "--out", str(out), "--trials", "3", "--no-plots"]) == 130
    assert "run the same command again" in capsys.readouterr().err
    s = json.loads((out / "tune.json").read_text())
    assert [t["state"] for t in s["trials"]] == ["COMPLETE", "FAIL"] and s["interrupted"]
    monkeypatch.setattr(sweep, "run_draw", real)
    s2 = _tune(out, "--trials", "3", "--no-plots")
    done = _complete(s2)
    assert len(done) == 3 and done[0]["params"] == _complete(s)[0]["params"]


def test_an_engine_failure_leaves_outputs_of_the_stored_trials(tmp_path, monkeypatch, capsys):
    """The engine fails in the second trial: exit 1 with a one-line error, and tune.json /
    best.toml describe the stored study (the first, complete trial), not an earlier call's;
    the same command then continues."""
    from opspace.studies import sweep, tune

    real, calls = tune.evaluate, []

    def failing_second_trial(*args, **kw):
        calls.append(args)
        if len(calls) == 2:
            raise sweep.EngineError("the scheduler went away")
        return real(*args, **kw)

    out = tmp_path / "o"
    out.mkdir()
    (out / "tune.json").write_text('{"stale": true}\n')
    monkeypatch.setattr(tune, "evaluate", failing_second_trial)
    assert tune_main([*BASE, "--out", str(out), "--trials", "3", "--no-plots"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "scheduler went away" in err and "tune.json" in err
    s = json.loads((out / "tune.json").read_text())
    assert "stale" not in s and s["failed"] == "the scheduler went away"
    assert [t["state"] for t in s["trials"]] == ["COMPLETE", "FAIL"]
    assert (out / "best.toml").is_file()
    monkeypatch.setattr(tune, "evaluate", real)
    assert len(_complete(_tune(out, "--trials", "3", "--no-plots"))) == 3


# -- gains of some joints only: FIELD[i,j,...] ---------------------------------------------
def test_joint_indexed_gains_set_only_their_joints(tmp_path):
    """``W[5,6,7]`` and ``W[1,2,3,4]`` tune the wrist's and the arm's STA gains apart: a
    trial's overrides are one W vector with each entry's joints replaced (the others kept
    from the scenario), the baseline is the scenario's own value per group, and the run
    gets exactly that vector."""
    from opspace.studies.tune import gain_overrides, make_tuning

    space = _space(tmp_path, '[space]\n"W[5,6,7]" = {low = 10.0, high = 3000.0, log = true}\n'
                             '"u_g" = {low = 0.5, high = 5.0}\n')[1]
    tn = make_tuning("fig4_14_smpc_friction", 0, 1, [], space)
    assert [(p.field, p.joints) for p in tn.space] == [("W", (5, 6, 7)), ("u_g", None)]
    assert tn.baseline is None  # the scenario's W = 2 is below the wrist range's 10
    got = tn.overrides({"W[5,6,7]": 300.0, "u_g": 2.0})
    assert got == ["controller.u_g=2.0",
                   "controller.W=[2.0, 2.0, 2.0, 2.0, 300.0, 300.0, 300.0]"]
    sc = load_scenario("fig4_14_smpc_friction", got)
    assert sc.data["controller"]["W"] == [2.0, 2.0, 2.0, 2.0, 300.0, 300.0, 300.0]
    # two groups of one field, the scenario's per-joint vector as the rest
    c = {"W": [10.0, 15.0, 15.0, 5.0, 5.0, 5.0, 5.0]}
    from opspace.studies.tune import Param
    sp = (Param("W[1,2]", 1.0, 50.0), Param("W[7]", 1.0, 50.0))
    assert gain_overrides(sp, {"W[1,2]": 20.0, "W[7]": 40.0}, c, 7) == [
        "controller.W=[20.0, 20.0, 15.0, 5.0, 5.0, 5.0, 40.0]"]
    assert c["W"] == [10.0, 15.0, 15.0, 5.0, 5.0, 5.0, 5.0]  # not changed in place
    # the baseline of a group is the scenario's value when the group's joints agree
    space2 = _space(tmp_path, '[space]\n"W[1,2,3,4]" = {low = 1.0, high = 50.0}\n'
                              '"W[5,6,7]" = {low = 1.0, high = 50.0}\n')[1]
    tn2 = make_tuning("fig4_14_smpc_friction", 0, 1, [], space2)
    assert tn2.baseline == {"W[1,2,3,4]": 2.0, "W[5,6,7]": 2.0}
    assert tn2.overrides(tn2.baseline) == ["controller.W=[2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0]"]


@pytest.mark.parametrize("entry, says", [
    ('"W[0]"', "1..7"), ('"W[8]"', "1..7"), ('"W[5,5]"', "distinct"), ('"W[]"', "1..7"),
    ('"W[x]"', "FIELD[i,j,...]"), ('"W[5, 6]"', "'W[5,6]'"), ('"W[5"', "FIELD[i,j,...]"),
    ('"u_g[1]"', "one number"), ('"WW[1]"', "not a field"), ('"K[1]"', "not tunable"),
])
def test_joint_indexed_gain_errors_are_one_line(tmp_path, capsys, entry, says):
    extra = _space(tmp_path, f"[space]\n{entry} = {{low = 1.0, high = 2.0}}\n")
    out = tmp_path / "out"
    assert tune_main(["fig4_14_smpc_friction", "--draws", "1", "--duration", "0.1", "--quiet",
                      "--trials", "1", "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("opspace: error:") and "\n" not in err and says in err, err
    assert not out.exists()


def test_a_fixed_length_vector_is_tuned_element_by_element(tmp_path):
    """``k_fl`` (the outer loop's k0, k1, k2: three gains, no broadcast) is tuned as
    ``k_fl[i]``: the trial's override is the scenario's vector with that element replaced,
    and the scenario built from it has exactly that vector."""
    from opspace.studies.tune import make_tuning

    space = _space(tmp_path, '[space]\n"k_fl[3]" = {low = 40.0, high = 300.0, log = true}\n')[1]
    tn = make_tuning("fig5_7_smpc_fl", 0, 1, [], space)
    assert [(p.field, p.joints) for p in tn.space] == [("k_fl", (3,))]
    base = load_scenario("fig5_7_smpc_fl").data["controller"]["k_fl"]
    assert tn.baseline == {"k_fl[3]": base[2]}
    got = tn.overrides({"k_fl[3]": 150.0})
    assert got == [f"controller.k_fl={[*map(float, base[:2]), 150.0]!r}"]
    assert load_scenario("fig5_7_smpc_fl", got).data["controller"]["k_fl"] == [
        *base[:2], 150.0]


@pytest.mark.parametrize("entry, says", [
    ('"k_fl"', "k_fl[i] (i in 1..3)"), ('"k_fl[4]"', "elements in 1..3"),
    ('"k_fl[0]"', "elements in 1..3"),
])
def test_element_indexed_gain_errors_are_one_line(tmp_path, capsys, entry, says):
    extra = _space(tmp_path, f"[space]\n{entry} = {{low = 1.0, high = 2.0}}\n")
    out = tmp_path / "out"
    assert tune_main(["fig5_7_smpc_fl", "--draws", "1", "--duration", "0.1", "--quiet",
                      "--trials", "1", "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("opspace: error:") and "\n" not in err and says in err, err
    assert not out.exists()


def test_overlapping_joint_groups_are_refused(tmp_path, capsys):
    extra = _space(tmp_path, '[space]\nW = {low = 1.0, high = 2.0}\n'
                             '"W[5,6,7]" = {low = 1.0, high = 2.0}\n')
    assert tune_main(["fig4_14_smpc_friction", "--trials", "1", "--quiet", "--out",
                      str(tmp_path / "o"), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert "W[5,6,7]" in err and "overlap" in err and "\n" not in err


def test_a_joint_indexed_study_runs_and_its_best_toml_has_the_vector(tmp_path):
    extra = _space(tmp_path, '[space]\n"W[5,6,7]" = {low = 10.0, high = 100.0, log = true}\n')
    out = tmp_path / "o"
    assert tune_main(["fig4_14_smpc_friction", "--draws", "1", "--duration", "0.05",
                      "--quiet", "--no-plots", "--trials", "2", "--out", str(out),
                      *extra]) == 0
    s = json.loads((out / "tune.json").read_text())
    best = s["best"]["params"]["W[5,6,7]"]
    W = load_scenario(str(out / "best.toml")).data["controller"]["W"]
    assert W == [2.0, 2.0, 2.0, 2.0, best, best, best]


# -- the chattering part over some joints: --chattering-joints --------------------------------
def test_chattering_joints_take_the_max_over_those_joints_only():
    hf = [0.9, 0.1, 0.2, 0.95, 0.05, 0.3, 0.15]
    result = {"metrics": {"chattering": {"hf_share": hf}}, "verdict": "ok"}
    assert draw_parts(result)["chattering"] == 0.95
    assert draw_parts(result, (5, 6, 7))["chattering"] == 0.3
    assert draw_parts(result, (5,))["chattering"] == 0.05
    # a lost draw (no metrics) counts as the cap, with or without joints
    assert draw_parts({"metrics": None, "verdict": "diverged"}, (5, 6, 7))["chattering"] == \
        CAPS["chattering"]


def test_chattering_joints_are_recorded_and_checked(tmp_path, capsys):
    out = tmp_path / "o"
    assert tune_main([*BASE, "--out", str(out), "--trials", "1", "--no-plots",
                      "--chattering-joints", "5,6,7"]) == 0
    s = json.loads((out / "tune.json").read_text())
    assert s["settings"]["chattering_joints"] == [5, 6, 7]
    # the same study without the option is another study (its settings differ)
    assert tune_main([*BASE, "--out", str(out), "--trials", "2", "--no-plots"]) == 2
    assert "chattering_joints" in capsys.readouterr().err
    for bad, says in (("0,5", "1..7"), ("5,5", "distinct"), ("8", "1..7"), ("a,b", "I,J")):
        assert tune_main([*BASE, "--out", str(tmp_path / "x"), "--trials", "1",
                          "--chattering-joints", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("opspace: error:") and "\n" not in err and says in err, err
        assert not (tmp_path / "x").exists()


def test_targets_cost_only_their_excess():
    """With [targets], a part costs w_k * mean_i max(x_ik - t_k, 0) (COST_HELP)."""
    a = {"tracking": 0.004, "constraint": 0.03, "chattering": 0.05, "verdict": 0.0}
    b = {"tracking": 0.008, "constraint": 0.01, "chattering": 0.25, "verdict": 1.0}
    w = {"tracking": 200.0, "constraint": 50.0, "chattering": 10.0, "verdict": 100.0}
    t = {"tracking": 0.005, "constraint": 0.02, "chattering": 0.1}
    cost, parts = trial_cost([a, b], w, t)
    assert parts["tracking"] == pytest.approx(200 * (0 + 0.003) / 2)
    assert parts["constraint"] == pytest.approx(50 * (0.01 + 0) / 2)
    assert parts["chattering"] == pytest.approx(10 * (0 + 0.15) / 2)
    assert parts["verdict"] == pytest.approx(50.0)  # the verdict has no target
    assert cost == pytest.approx(0.3 + 0.25 + 0.75 + 50.0)
    # every target met costs nothing; without targets the sum is the plain one
    assert trial_cost([a], w, {"tracking": 1.0, "constraint": 1.0, "chattering": 1.0})[0] == 0
    assert trial_cost([a, b], w, None) == trial_cost([a, b], w)
    assert trial_cost([a, b], w, {})[0] == pytest.approx(
        200 * 0.006 + 50 * 0.02 + 10 * 0.15 + 50.0)


def test_targets_are_recorded_and_used(tmp_path, capsys):
    extra = _space(tmp_path, "[space]\ndelta = {low = 0.05, high = 0.5, log = true}\n"
                             "[targets]\nchattering = 1.0\nconstraint = 0.5\n")
    out = tmp_path / "o"
    s = _tune(out, "--trials", "2", "--no-plots", *extra)
    assert s["settings"]["targets"] == {"chattering": 1.0, "constraint": 0.5}
    for t in _complete(s):  # a share never exceeds 1: the chattering part costs nothing
        assert t["parts"]["chattering"] == 0.0
        assert t["parts"]["constraint"] == pytest.approx(
            10.0 * max(t["raw"]["constraint"] - 0.5, 0.0), abs=1e-12)
    # the same study without the targets is another study (its settings differ)
    assert tune_main([*BASE, "--out", str(out), "--trials", "3", "--no-plots",
                      *_space(tmp_path, "[space]\ndelta = {low = 0.05, high = 0.5, "
                              "log = true}\n")]) == 2
    assert "targets" in capsys.readouterr().err


def test_the_statistic_over_the_draws():
    """``mean``, ``p90`` (NumPy's linear 90th percentile) and ``max`` of each part's values
    (its excess with a target), closed forms on four hand-made draws."""
    from opspace.studies.tune import over_draws

    parts = [{"tracking": t, "constraint": 0.0, "chattering": 0.0, "verdict": v}
             for t, v in ((0.001, 0.0), (0.002, 0.0), (0.003, 0.0), (0.010, 1.0))]
    w = {"tracking": 100.0, "constraint": 10.0, "chattering": 1.0, "verdict": 100.0}
    for stat, track, verdict in (("mean", 0.004, 0.25), ("max", 0.010, 1.0),
                                 ("p90", 0.003 + 0.7 * 0.007, 0.7)):
        cost, weighted = trial_cost(parts, w, statistic=stat)
        assert weighted["tracking"] == pytest.approx(100 * track)
        assert weighted["verdict"] == pytest.approx(100 * verdict)
    _, weighted = trial_cost(parts, w, {"tracking": 0.0025}, statistic="max")
    assert weighted["tracking"] == pytest.approx(100 * 0.0075)
    assert over_draws([3.0], "p90") == 3.0
    with pytest.raises(ValueError, match="statistic"):
        over_draws([1.0], "median")


def test_nominal_statistic_and_validation_run_and_are_recorded(tmp_path):
    """``--nominal`` adds the scenario's own run to every trial (index -1, nothing drawn),
    ``--statistic`` and ``--target-box`` are the study's settings, ``--validate N`` runs the
    best gains on N draws whose seeds the tuning never used, with targets in the box."""
    from opspace.studies.tune import VALIDATION_SEED_OFFSET

    s = _tune(tmp_path / "t", "--trials", "2", "--nominal", "--statistic", "max",
              "--target-box", "0.02", "--validate", "3")
    st = s["settings"]
    assert st["statistic"] == "max" and st["nominal"] and st["target_box"] == 0.02
    assert s["draws"][0] == {"index": -1, "seed": None, "drawn": []}
    assert [d["seed"] for d in s["draws"][1:]] == [0, 1]
    assert all(d["drawn"][-1].startswith("controller.x_d=") for d in s["draws"][1:])
    v = s["validation"]
    assert v["seed"] == VALIDATION_SEED_OFFSET and v["draws"] == 3
    assert v["target_box"] == 0.02 and 0.0 <= v["ok_share"] <= 1.0
    best = s["best_overrides"]
    assert v["base_overrides"][-len(best):] == best
    for part in ("tracking", "constraint", "chattering"):
        row = v["parts"][part]
        assert row["p50"] <= row["p95"] <= row["max"]
    drawn = [json.loads(p.read_text()) for p in sorted((tmp_path / "t" / "validation" /
                                                        "draws").glob("*.json"))]
    assert [d["seed"] for d in drawn] == [VALIDATION_SEED_OFFSET + i for i in range(3)]
    # the same command again resumes both: nothing new is run
    again = _tune(tmp_path / "t", "--trials", "2", "--nominal", "--statistic", "max",
                  "--target-box", "0.02", "--validate", "3")
    assert again["validation"]["parts"] == v["parts"]


@pytest.mark.parametrize("extra, names", [
    (["--statistic", "median"], "--statistic"), (["--target-box", "1.0"], "--target-box"),
    (["--validate", "-1"], "--validate"), (["--validate", "x"], "--validate")])
def test_bad_robust_options_one_line(tmp_path, capsys, extra, names):
    out = tmp_path / "out"
    assert tune_main([*BASE, "--out", str(out), "--trials", "1", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("opspace: error:") and "\n" not in err and names in err, err
    assert not out.exists()
