"""`opspace sweep`: reproducible, resumable Monte-Carlo studies on Dask."""

from __future__ import annotations

import json
import sys

import pytest

from opspace.cli import commands as cli
from opspace.studies.sweep import DISTRIBUTIONS, draw_overrides

pytest.importorskip("distributed")

SCEN = "fig2_4b_id_uncertain"
BASE = ["sweep", SCEN, "--duration", "0.05", "--quiet"]


def _sweep(out, *extra) -> dict:
    code = cli.main([*BASE, "--out", str(out), *extra])
    assert code == 0
    return json.loads((out / "sweep.json").read_text())


def _table(summary: dict) -> dict:
    """sweep.json without its engine and timing fields."""
    return {k: v for k, v in summary.items() if k not in ("engine", "timing")}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    return out, _sweep(out, "--draws", "4", "--seed", "7", "--workers", "1")


def test_table_and_files(reference, capsys):
    out, s = reference
    assert s["draws"] == 4 and sum(s["verdicts"].values()) == 4
    assert s["engine"]["kind"] == "dask-local" and s["engine"]["workers"] == 1
    for name in ("tracking_max_abs", "tracking_rms", "torque_tv_per_s", "hf_share_max"):
        row = s["metrics"][name]
        assert row["n"] == 4 and row["p5"] <= row["p50"] <= row["p95"] <= row["max"]
    assert len(list((out / "draws").glob("draw_*.json"))) == 4
    assert len((out / "draws.csv").read_text().splitlines()) == 5
    assert (out / "plots" / "tracking_max_abs.png").stat().st_size > 1000
    w = s["worst"]
    assert w["seed"] == 7 + w["index"]
    assert w["command"].startswith(f"opspace run {SCEN} --set duration=0.05 --set model.")
    # the worst draw re-run alone gives the same metric
    from opspace import run_scenario

    res, _ = run_scenario(SCEN, w["overrides"])
    assert max(res.meta["metrics"]["tracking"]["max_abs"]) == w["tracking_max_abs"]


def test_same_seed_same_table(reference, tmp_path):
    _, s = reference
    again = _sweep(tmp_path, "--draws", "4", "--seed", "7", "--workers", "1", "--no-plots")
    assert _table(again) == _table(s)
    other = _sweep(tmp_path / "o", "--draws", "4", "--seed", "8", "--workers", "1",
                   "--no-plots")
    assert other["metrics"] != s["metrics"]


def test_interrupted_study_resumes(reference, tmp_path):
    _, s = reference
    first = _sweep(tmp_path, "--draws", "2", "--seed", "7", "--workers", "1", "--no-plots")
    assert first["timing"]["ran"] == 2
    # a crash while writing the 3rd draw: a half-written file is run again, not trusted
    (tmp_path / "draws" / "draw_000002.json").write_text('{"index": 2, "seed"')
    before = (tmp_path / "draws" / "draw_000000.json").read_text()
    done = _sweep(tmp_path, "--draws", "4", "--seed", "7", "--workers", "1", "--no-plots")
    assert done["timing"]["resumed"] == 2 and done["timing"]["ran"] == 2
    assert (tmp_path / "draws" / "draw_000000.json").read_text() == before  # not re-run
    assert _table(done) == _table(s)
    # all stored: nothing runs, the same table
    again = _sweep(tmp_path, "--draws", "4", "--seed", "7", "--no-plots")
    assert again["timing"]["ran"] == 0 and _table(again) == _table(s)


def test_two_workers_same_as_one(reference, tmp_path):
    ref_out, s = reference
    two = _sweep(tmp_path, "--draws", "4", "--seed", "7", "--workers", "2", "--no-plots")
    assert two["engine"]["workers"] == 2
    assert _table(two) == _table(s)
    for i in range(4):
        a = json.loads((ref_out / "draws" / f"draw_{i:06d}.json").read_text())
        b = json.loads((tmp_path / "draws" / f"draw_{i:06d}.json").read_text())
        assert a["scalars"] == b["scalars"] and a["drawn"] == b["drawn"]


def test_process_pool_fallback_without_dask(reference, tmp_path, monkeypatch, capsys):
    _, s = reference
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` fails
    pool = _sweep(tmp_path, "--draws", "4", "--seed", "7", "--workers", "2", "--no-plots")
    assert pool["engine"]["kind"] == "process-pool"
    assert "Dask is not installed" in capsys.readouterr().out
    assert _table(pool) == _table(s)


def test_draws_are_seeded_and_stated():
    from opspace.sim.scenario import load_scenario

    data = load_scenario("fig4_14_smpc_friction").data  # delay 2, friction on and scaled
    a, b = draw_overrides(data, 3, set()), draw_overrides(data, 3, set())
    assert a == b
    keys = [x.split("=")[0] for x in a]
    assert keys == ["model.n_scale", "model.mass_scale", "model.friction_scale",
                    "controller.delay_estimate", "plant.delay", "plant.measurement.noise_q",
                    "plant.measurement.noise_qd", "plant.measurement.seed"]
    for d in DISTRIBUTIONS:
        v = float(dict(x.split("=") for x in a)[d.key])
        assert (d.args[0] <= v <= d.args[1]) if d.kind == "uniform" else v in (2, 3)
    pinned = draw_overrides(data, 3, {"model.n_scale"})
    assert pinned[1:] == [x for x in a if not x.startswith("model.n_scale")][1:]
    assert cli._parser().format_help()  # the help builds
    text = cli._parser()._subparsers._group_actions[0].choices["sweep"].format_help()
    for d in DISTRIBUTIONS:
        assert d.key in text


@pytest.mark.parametrize("args", [
    ["--draws", "0"], ["--draws", "100001"], ["--draws", "2.5"], [],
    ["--draws", "2", "--workers", "0"], ["--draws", "2", "--seed", "-1"],
    ["--draws", "2", "--set", "model.n_scale=-1"], ["--draws", "2", "--duration", "nan"],
])
def test_bad_arguments_exit_2_with_one_line(args, tmp_path, capsys):
    assert cli.main(["sweep", SCEN, "--out", str(tmp_path / "x"), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("opspace: error:") and err.count("\n") == 1
    assert not (tmp_path / "x").exists()


def test_bad_scenario_and_foreign_folder_exit_2(reference, capsys):
    out, _ = reference
    assert cli.main(["sweep", "no_such_scenario", "--draws", "2"]) == 2
    # a folder holding another study (other seed) is refused, not mixed
    assert cli.main([*BASE, "--draws", "2", "--seed", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and "other settings" in err[1]


@pytest.mark.parametrize("text", ["-3", "0", "-0.0", "2.5", "nan", "inf", "-inf", "1e300",
                                  "1e400", "abc", "true", ""])
@pytest.mark.parametrize("opt", ["--draws", "--seed", "--workers", "--duration"])
def test_every_numeric_sweep_option(opt, text, tmp_path, capsys):
    """Like tests/test_input_bounds.py's check of every numeric option of `run`; sweep's
    are checked by opspace.studies.sweep (integers for draws, seed, workers)."""
    argv = ["sweep", SCEN, "--out", str(tmp_path / "x"), "--quiet", "--no-plots",
            f"{opt}={text}"]
    if opt != "--draws":
        argv += ["--draws", "1", "--duration" if opt != "--duration" else "--seed", "0.01"
                 if opt != "--duration" else "0"]
    code = cli.main(argv)
    err = capsys.readouterr().err
    good = opt == "--seed" and text in ("0",) or opt == "--duration" and text == "2.5"
    if good:
        assert code == 0, err
    else:
        assert code == 2 and err.count("\n") == 1 and opt.strip("-") in err, err
        assert not (tmp_path / "x").exists()


def test_a_target_box_moves_only_the_target_and_keeps_the_plants():
    """``target_box``: the draw's plant is the same as without it (the offsets are drawn
    after every other value), the target's x, y, z rows each move within the box, the held
    angles do not; a pinned target or a scenario without a task-space target is refused."""
    from opspace.core.errors import UsageError
    from opspace.sim.scenario import load_scenario
    from opspace.studies.sweep import make_study, target_rows

    data = load_scenario("showcase").data
    x_d = data["controller"]["x_d"]
    rows = target_rows(data)
    assert rows and all(data["robot"]["task"][i] in ("x", "y", "z") for i in rows)
    moved = []
    for seed in range(20):
        plain, boxed = draw_overrides(data, seed, set()), draw_overrides(data, seed, set(), 0.05)
        assert boxed[:-1] == plain and boxed[-1].startswith("controller.x_d=")
        new = json.loads(boxed[-1].split("=", 1)[1])
        assert all(abs(new[i] - x_d[i]) <= 0.05 + 1e-9 for i in rows)
        assert all(new[i] == x_d[i] for i in range(len(x_d)) if i not in rows)
        moved.append(max(abs(new[i] - x_d[i]) for i in rows))
    assert max(moved) > 0.03  # it does spread over the box
    assert draw_overrides(data, 3, {"controller.x_d"}, 0.05) == draw_overrides(
        data, 3, {"controller.x_d"})
    st = make_study("showcase", 0, 2, ["duration=0.1"], target_box=0.05)
    assert st.params()["target_box"] == 0.05
    assert "target_box" not in make_study("showcase", 0, 2, ["duration=0.1"]).params()
    with pytest.raises(UsageError, match="--target-box"):
        make_study("showcase", 0, 2, ["controller.x_d=[0.4, 0.1, 0.5]"], target_box=0.05)
    with pytest.raises(UsageError, match="--target-box.*no task-space target"):
        make_study("fig2_4a_id_exact", 0, 2, [], target_box=0.05)
    with pytest.raises(UsageError, match="--target-box"):
        make_study("showcase", 0, 2, [], target_box=0.5)


@pytest.mark.parametrize("text", ["-0.01", "0.3", "nan", "abc"])
def test_a_bad_target_box_is_one_line(text, tmp_path, capsys):
    assert cli.main(["sweep", "showcase", "--draws", "1", "--target-box", text,
                     "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--target-box" in err and not (tmp_path / "x").exists()
