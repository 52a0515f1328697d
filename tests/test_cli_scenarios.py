"""Scenario validation and the command line: one-line errors with exit code 2, the
catalogue, show/list, and a full run writing its files."""

import json
import tomllib

import numpy as np
import pytest
import tomli_w

from opspace.cli.commands import main
from opspace.sim.result import Result
from opspace.sim.scenario import Scenario, _drop_none, catalogue, load_scenario
from opspace.sim.verdict import EXIT_CODES, UNEXPECTED_OK

BASE = "fig2_4a_id_exact"


def _err(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    return code, err


@pytest.mark.parametrize("override, field, words", [
    ("bogus=1", "bogus", "unknown key"),
    ("plant.nonsense=3", "plant.nonsense", "unknown key"),
    ("robot.q0=[0.0, 0.1]", "robot.q0", "expected 7 values"),
    ("controller.kp=[1, 2, 3]", "controller.kp", "expected 7 values"),
    ("plant.wrench.value=[1, 2]", "plant.wrench.value", "expected 6 values"),
    ("Ts=0", "Ts", "between 1e-05 and 1 [s]"),
    ("Ts=-0.001", "Ts", "between 1e-05 and 1 [s]"),
    ("duration=-1", "duration", "> 0"),
    ("controller.kp=-5", "controller.kp", "> 0"),
    ("controller.kv=0", "controller.kv", "> 0"),
    ("controller.kp=[25, 25, 25, -1, 25, 25, 25]", "controller.kp", "> 0"),
    ("robot.name=nao", "robot.name", "one of"),
    ("controller.type=magic", "controller.type", "one of"),
    ("plant.filter=F9", "plant.filter", "one of"),
    ("plant.filter={num=[1.0], den=[1.0, -2.0]}", "plant.filter.den", "stable"),
    ("plant.delay=-1", "plant.delay", "integer between 0 and 1000"),
    ("plant.friction=3", "plant.friction", "true or false"),
    ("controller.q_final=[9, 0, 0, 0, 0, 0, 0]", "controller.q_final", "joint limits"),
    ("robot.q0=[0, 3, 0, 0, 0, 0, 0]", "robot.q0", "joint limits"),
    ("robot.task=[\"x\", \"w\"]", "robot.task", "distinct names"),
    ("robot.ee_frame=nowhere", "robot.ee_frame", "not in robot"),
    ("model.n_scale=0", "model.n_scale", "> 0"),
    ("plant.measurement.velocity=guess", "plant.measurement.velocity", "one of"),
    ("substeps=1.5", "substeps", "integer"),
    ("robot=3", "robot", "table"),
    ("Ts=0.5", "duration", "at least one control period"),
    ("Ts=1e-7", "Ts", "between 1e-05 and 1"),
    ("substeps=100000", "substeps", "integer between 1 and 1000"),
    ("plant.delay=100000000", "plant.delay", "control steps"),
    ('controller.type=["a"]', "controller.type", "one of"),
    ("plant.filter={num=[1.0], den=[nan, 1.0]}", "plant.filter.den", "finite number"),
    ("plant.wrench.t_off=0.0", "plant.wrench.t_off", "later than t_on"),
    ('name="a/../b"', "name", "letters, digits"),
    ('robot.urdf="/nonexistent.urdf"', "robot.urdf", "not a file"),
])
def test_bad_scenario_gives_one_line_error_and_exit_2(capsys, override, field, words):
    code, err = _err(capsys, ["run", BASE, "--duration", "0.01", "--set", override])
    assert code == 2
    assert "\n" not in err and "Traceback" not in err
    assert err.startswith(f"opspace: error: {field} = ")
    assert words in err


def test_unreachable_target(capsys, tmp_path):
    data = load_scenario(BASE).data
    del data["controller"]["q_final"]
    data["controller"]["x_final"] = [1.5, 0.0, 0.5]
    p = tmp_path / "far.toml"
    p.write_text(tomli_w.dumps(_drop_none(data)))
    code, err = _err(capsys, ["run", str(p), "--duration", "0.01"])
    assert code == 2
    assert "controller.x_final = [1.5, 0.0, 0.5]: unreachable by yumi_left" in err
    # and giving both targets is an error too
    code, err = _err(capsys, ["run", BASE, "--set", "controller.x_final=[0.4, 0.1, 0.5]"])
    assert code == 2 and "exactly one of q_final" in err


def test_bad_files_and_arguments(capsys, tmp_path):
    code, err = _err(capsys, ["run", "no_such_scenario"])
    assert code == 2 and "scenario = 'no_such_scenario'" in err and BASE in err
    bad = tmp_path / "bad.toml"
    bad.write_text("duration = = 3\n")
    code, err = _err(capsys, ["run", str(bad)])
    assert code == 2 and "not valid TOML" in err and "\n" not in err
    code, err = _err(capsys, ["run", BASE, "--set", "novalue"])
    assert code == 2 and "KEY=VALUE" in err


def test_show_prints_complete_toml_that_loads_back(capsys):
    assert main(["show", BASE]) == 0
    text = capsys.readouterr().out
    data = tomllib.loads(text)
    assert data["plant"]["delay"] == 0 and data["substeps"] == 2
    assert len(data["controller"]["kp"]) == 7
    assert Scenario(data).data == load_scenario(BASE).data


@pytest.mark.parametrize("name", ["fig4_1_smpc_posture", "contact_wall_press"])
def test_show_round_trips_lists_of_tables(capsys, name):
    """controller.tasks and plant.obstacles (lists of tables) print as inline tables that
    load back to the same scenario (they once printed as a bare string)."""
    assert main(["show", name]) == 0
    data = tomllib.loads(capsys.readouterr().out)
    assert Scenario(data).data == load_scenario(name).data


def test_show_prints_one_line_per_vector(capsys):
    """A 7-joint scenario's vectors each on one line; the text loads back as the same table."""
    for name in ("default", "fig4_5_smpc_delay_locked", BASE):
        assert main(["show", name, "--set", "plant.filter={num=[1.0], den=[0.01, 1.0]}"]) == 0
        text = capsys.readouterr().out
        lines = text.splitlines()
        assert not [ln for ln in lines if ln.rstrip().endswith(("[", ","))]
        sc = load_scenario(name, ["plant.filter={num=[1.0], den=[0.01, 1.0]}"])
        assert tomllib.loads(text) == _drop_none(sc.data)
        assert Scenario(tomllib.loads(text)).data == sc.data
        q0 = next(ln for ln in lines if ln.startswith("q0 = "))
        assert q0 == "q0 = " + str([float(x) for x in sc.data["robot"]["q0"]])
        assert "den = [0.01, 1.0]" in lines
    assert "locked_joints = [5, 6, 7]" in main_out(["show", "fig4_5_smpc_delay_locked"],
                                                   capsys).splitlines()


def main_out(argv, capsys) -> str:
    assert main(argv) == 0
    return capsys.readouterr().out


def test_default_names_the_default_scenario(capsys, tmp_path):
    from opspace.sim.scenario import DEFAULT_SCENARIO

    assert main_out(["show", "default"], capsys) == main_out(["show", DEFAULT_SCENARIO],
                                                             capsys)
    out = main_out(["run", "default", "--duration", "0.002", "--out", str(tmp_path),
                    "--quiet", "--no-plots"], capsys)
    assert out.startswith(f"scenario {DEFAULT_SCENARIO} ")
    listing = main_out(["list"], capsys)
    line = next(ln for ln in listing.splitlines() if ln.startswith(DEFAULT_SCENARIO))
    assert "`opspace run default`" in line


def test_list_names_every_catalogue_scenario(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in catalogue():
        assert name in out


@pytest.mark.parametrize("name", sorted(catalogue()))
def test_every_catalogue_scenario_runs_at_reduced_duration(name, tmp_path):
    # 50 ms is too short for the failures some scenarios show on purpose: an ok there is
    # the unexpected ok's exit code
    expected = 0 if "ok" in load_scenario(name).data["expect"] else UNEXPECTED_OK
    assert main(["run", name, "--duration", "0.05", "--out", str(tmp_path), "--quiet",
                 "--no-plots"]) == expected
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["success"] is True
    assert all(np.isfinite(m["chattering"]["tv_per_s"]))
    if "tracking" in m:
        assert all(np.isfinite(m["tracking"]["max_abs"]))
    assert Result.load(tmp_path).q.shape[0] >= 2


def test_smc_run_plots_sliding_variable_and_phase_plane(tmp_path):
    assert main(["run", "fig3_4_predictive_smc", "--duration", "0.05", "--out", str(tmp_path),
                 "--quiet"]) == 0
    for f in ("phase_plane.png", "signal_sigma.png", "torques.png", "errors.png"):
        assert (tmp_path / f).is_file(), f


def test_default_run_prints_metrics_and_writes_files(capsys, tmp_path):
    assert main(["run", "--duration", "0.2", "--out", str(tmp_path), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "impedance tracking error" in out and "controller step" in out
    assert str(tmp_path / "metrics.json") in out
    for f in ("result.npz", "result.json", "metrics.json", "scenario.toml", "joints.png",
              "errors.png", "torques.png", "task.png"):
        assert (tmp_path / f).is_file(), f
    # the saved scenario reproduces the run's settings
    assert tomllib.loads((tmp_path / "scenario.toml").read_text())["duration"] == 0.2


@pytest.mark.parametrize("override, field, words", [
    ('controller.solver="cplex"', "controller.solver", "one of daqp"),
    ("controller.locked_joints=[9]", "controller.locked_joints", "between 1 and 7"),
    ("controller.locked_joints=[5.5]", "controller.locked_joints", "between 1 and 7"),
    ("controller.M=[1, 2]", "controller.M", "expected 1 or 3 values"),
    ("controller.K=-1", "controller.K", "> 0"),
    ("controller.D=[10, 0, 10]", "controller.D", "> 0"),
    ("controller.D=1e6", "controller.D", "fastest pole is 1e+06 rad/s, above 1/Ts = 1000"),
    ("controller.K=1e8", "controller.K", "fastest pole is 1e+04 rad/s"),
    ("controller.M=1e-9", "controller.D", "lower D/M"),
    ("controller.x_d=[3.0, 0.0, 0.5]", "controller.x_d", "unreachable"),
    ('controller.null_space="foo"', "controller.null_space", "one of velocity"),
    ('controller.switching="tanh"', "controller.switching", "one of"),
    ('controller.formulation="magic"', "controller.formulation", "one of"),
    ("controller.W=0", "controller.W", "> 0"),
])
def test_bad_opspace_scenario_gives_one_line_error(capsys, override, field, words):
    code, err = _err(capsys, ["run", "--duration", "0.01", "--set", override])
    assert code == 2
    assert "\n" not in err and err.startswith(f"opspace: error: {field} = ")
    assert words in err


def test_urdf_problems_are_one_line_errors(capsys, tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("this is not xml")
    code, err = _err(capsys, ["run", BASE, "--set", f'robot.urdf="{bad}"'])
    assert code == 2 and err.startswith("opspace: error: robot.urdf = ") and "XML" in err
    planar = "src/opspace/robots/planar2.urdf"
    code, err = _err(capsys, ["run", BASE, "--set", f'robot.urdf="{planar}"'])
    assert code == 2 and err.startswith("opspace: error: robot.ee_frame = None")
    assert "'ee'" in err  # lists the URDF's links
    code, err = _err(capsys, ["run", BASE, "--set", f'robot.urdf="{planar}"', "--set",
                              'robot.ee_frame="ee"', "--set", "robot.q0=[0.1, 0.2]", "--set",
                              "controller.q_final=[0.3, 0.4]", "--set", "plant.friction=true"])
    assert code == 2 and "plant.friction = True" in err and "no friction model" in err


def test_bad_output_folder_is_refused_before_the_run(capsys, tmp_path):
    f = tmp_path / "afile"
    f.write_text("")
    code, err = _err(capsys, ["run", BASE, "--duration", "0.01", "--out", str(f)])
    assert code == 2 and err.startswith(f"opspace: error: --out = '{f}'")


@pytest.mark.parametrize("expect", [None, '["ok"]'])
def test_a_lost_run_keeps_its_result_and_exits_with_its_verdict(capsys, tmp_path, expect):
    """The 40 ms-delay scenario without prediction loses control: every file is written,
    the summary prints the verdict; the scenario expects that loss (its ``expect``), so it
    exits 0 and says so; told to expect ``ok``, the exit code is the verdict's (not 0)."""
    sets = [] if expect is None else ["--set", f"expect={expect}"]
    code = main(["run", "fig4_5_smpc_delay_40ms_no_prediction", "--out", str(tmp_path),
                 "--quiet", "--no-plots", *sets])
    out = capsys.readouterr().out
    v = json.loads((tmp_path / "metrics.json").read_text())["verdict"]
    assert v["verdict"] in ("diverged", "tracking_lost", "limits_hit", "constraint_violated")
    line = next(ln for ln in out.splitlines() if ln.startswith("verdict: "))
    assert line.startswith(f"verdict: {v['verdict']} (") and v["reasons"][0] in line
    if expect is None:
        assert code == v["exit_code"] == 0 and v["expected"]
        assert line.endswith("as this scenario expects (its expect field): exit 0")
    else:
        assert code == v["exit_code"] == EXIT_CODES[v["verdict"]] != 0
        assert not v["expected"] and "expects" not in line
    assert Result.load(tmp_path).q.shape[0] > 10


def test_an_ok_where_a_failure_is_expected_exits_7(capsys, tmp_path):
    assert main(["run", BASE, "--duration", "0.05", "--out", str(tmp_path), "--quiet",
                 "--no-plots", "--set", 'expect=["limits_hit"]']) == UNEXPECTED_OK
    assert ("verdict: ok - this scenario expects a failure (its expect field)"
            in capsys.readouterr().out.splitlines())


def _sabotaged(monkeypatch, after: int, what):
    """Make every built controller call ``what(meas, original_step)`` after ``after`` steps."""
    orig_build = Scenario.build

    def build(self):
        b = orig_build(self)
        step, calls = b.controller.step, {"n": 0}

        def sabotaged(meas):
            calls["n"] += 1
            return step(meas) if calls["n"] <= after else what(meas, step)

        b.controller.step = sabotaged
        return b

    monkeypatch.setattr(Scenario, "build", build)


def test_a_diverging_run_keeps_its_result_and_exits_3(capsys, monkeypatch, tmp_path):
    _sabotaged(monkeypatch, 20, lambda meas, step: step(meas) * np.nan)
    code = main(["run", BASE, "--duration", "0.1", "--out", str(tmp_path), "--quiet",
                 "--no-plots"])
    cap = capsys.readouterr()
    assert code == 3 == EXIT_CODES["diverged"]
    assert "verdict: diverged (non-finite torque command at t = " in cap.out
    assert "run stopped early" in cap.err and "Traceback" not in cap.err
    back = Result.load(tmp_path)
    assert not back.success and len(back.t) == 21
    assert json.loads((tmp_path / "metrics.json").read_text())["success"] is False


def _boom(meas, step):
    raise OverflowError("boom")


def test_an_exception_in_a_step_saves_then_shows_the_traceback_exit_1(capsys, monkeypatch,
                                                                      tmp_path):
    _sabotaged(monkeypatch, 20, _boom)
    code = main(["run", BASE, "--duration", "0.1", "--out", str(tmp_path), "--quiet",
                 "--no-plots"])
    cap = capsys.readouterr()
    assert code == 1 == EXIT_CODES["error"]
    assert "verdict: error (OverflowError: boom at t = " in cap.out
    assert "Traceback (most recent call last)" in cap.err
    assert cap.err.rstrip().endswith("OverflowError: boom")
    for f in ("result.npz", "result.json", "metrics.json", "scenario.toml"):
        assert (tmp_path / f).is_file(), f
    back = Result.load(tmp_path)
    assert len(back.t) == 20 and back.meta["events"][0]["kind"] == "error"


def test_debug_reraises_the_run_exception_after_saving(capsys, monkeypatch, tmp_path):
    _sabotaged(monkeypatch, 5, _boom)
    with pytest.raises(OverflowError, match="boom"):
        main(["run", BASE, "--duration", "0.1", "--out", str(tmp_path), "--quiet",
              "--no-plots", "--debug"])
    assert "Traceback" not in capsys.readouterr().err  # raised, not printed
    assert len(Result.load(tmp_path).t) == 5
    assert (tmp_path / "metrics.json").is_file()


def test_a_bug_outside_the_run_shows_its_traceback(capsys, monkeypatch, tmp_path):
    """Not a user mistake: its traceback and exit 1 (with --debug: it propagates); never a
    one-line 'error' nor a silent exit. Nothing is written."""
    def broken(self):
        raise RuntimeError("bug in a builder")

    monkeypatch.setattr(Scenario, "build", broken)
    out = tmp_path / "out"
    for cmd in (["run", BASE, "--out", str(out)], ["show", BASE]):
        assert main(cmd) == 1
        err = capsys.readouterr().err
        assert "Traceback (most recent call last)" in err
        assert err.rstrip().endswith("RuntimeError: bug in a builder")
        with pytest.raises(RuntimeError, match="bug in a builder"):
            main([*cmd, "--debug"])
    assert not out.exists()


def test_a_bug_in_the_metrics_still_saves_the_run(capsys, monkeypatch, tmp_path):
    import opspace.cli.commands as cli

    def broken(res):
        raise ZeroDivisionError("metrics bug")

    monkeypatch.setattr(cli, "compute_metrics", broken)
    assert main(["run", BASE, "--duration", "0.01", "--out", str(tmp_path), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and err.rstrip().endswith("ZeroDivisionError: metrics bug")
    assert len(Result.load(tmp_path).t) == 10 and (tmp_path / "scenario.toml").is_file()
    assert not (tmp_path / "metrics.json").exists()


def test_show_validates_like_run(capsys):
    """The builders' checks (reachability, lengths, solver names) apply to `show` too."""
    for override in ("controller.x_d=[3.0, 0.0, 0.5]", "controller.M=[1, 2]",
                     'controller.solver="cplex"', "controller.D=1e9"):
        assert main(["show", "default", "--set", override]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"opspace: error: {override.split('=')[0]} = "), err


def test_the_exit_code_is_the_verdicts(capsys, monkeypatch, tmp_path):
    import opspace.cli.commands as cli

    real = cli.compute_metrics

    def fake(res):
        m = real(res)
        m["verdict"] = {"verdict": "limits_hit", "exit_code": 5, "reasons": [
            "joint 3 hit its end stop at t = 1.23 s", "joint 4 went past its limit"]}
        return m

    monkeypatch.setattr(cli, "compute_metrics", fake)
    assert main(["run", BASE, "--duration", "0.01", "--out", str(tmp_path), "--quiet",
                 "--no-plots"]) == 5
    out = capsys.readouterr().out
    assert ("verdict: limits_hit (joint 3 hit its end stop at t = 1.23 s; joint 4 went past "
            "its limit)") in out.splitlines()


def test_a_good_run_says_ok_and_exits_0(capsys, tmp_path):
    assert main(["run", BASE, "--duration", "0.05", "--out", str(tmp_path), "--quiet",
                 "--no-plots"]) == 0
    assert "verdict: ok" in capsys.readouterr().out.splitlines()


def test_the_exit_codes_are_documented(capsys):
    import re

    import opspace.cli.commands as cli

    for argv in (["--help"], ["run", "--help"]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 0
        text = capsys.readouterr().out
        for doc in (text, cli.__doc__):
            for verdict, code in EXIT_CODES.items():
                assert re.search(rf"^\s+{code}\s+{verdict}\b", doc, re.M), (verdict, argv)
            assert re.search(r"^\s+2\s+bad input", doc, re.M)
            assert re.search(rf"^\s+{UNEXPECTED_OK}\s+unexpected ok", doc, re.M)
    assert 2 not in EXIT_CODES.values()


def test_argument_errors_are_one_line(capsys):
    for argv in (["run", "--duration", "abc"], ["run", "--bogus"], ["show"],
                 ["run", BASE, "--duration"], ["show", BASE, "extra"]):
        code = main(argv)
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1, (argv, err)
        assert err.startswith("opspace: error: ") and "--help" in err


def test_an_exception_inside_a_step_keeps_the_run(tmp_path):
    """A controller that raises mid-run: the simulation returns what it logged, with an
    'error' event naming the exception (never a lost result)."""
    from opspace.sim.simulate import simulate

    b = load_scenario(BASE, ["duration=0.05"]).build()
    orig, calls = b.controller.step, {"n": 0}

    def flaky(meas):
        calls["n"] += 1
        if calls["n"] > 20:
            raise OverflowError("boom")
        return orig(meas)

    b.controller.step = flaky
    res = simulate(b.plant, b.controller, 0.05)
    assert not res.success and "OverflowError: boom" in res.meta["message"]
    assert len(res.t) == 20


def test_options_without_the_subcommand_mean_run(tmp_path):
    assert main([BASE, "--duration", "0.01", "--out", str(tmp_path), "--quiet",
                 "--no-plots"]) == 0
    assert main(["--duration", "0.01", "--out", str(tmp_path / "d"), "--quiet",
                 "--no-plots"]) == 0


def test_metrics_name_their_axes(tmp_path):
    assert main(["run", "fig4_1_smpc_uncertain", "--duration", "0.02", "--out", str(tmp_path),
                 "--quiet", "--no-plots"]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["tracking"]["names"] == ["x", "y", "z"]
    assert all(np.isfinite(m["tracking"]["rms"]))
