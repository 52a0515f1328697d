"""Scenario validation and the command line: one-line errors with exit code 2, the
catalogue, show/list, and a full run writing its files."""

import json
import tomllib

import numpy as np
import pytest
import tomli_w

from opspace.cli import main
from opspace.result import Result
from opspace.scenario import Scenario, _drop_none, catalogue, load_scenario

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
    ("Ts=0", "Ts", "> 0"),
    ("Ts=-0.001", "Ts", "> 0"),
    ("duration=-1", "duration", "> 0"),
    ("controller.kp=-5", "controller.kp", "> 0"),
    ("controller.kv=0", "controller.kv", "> 0"),
    ("controller.kp=[25, 25, 25, -1, 25, 25, 25]", "controller.kp", "> 0"),
    ("robot.name=nao", "robot.name", "one of"),
    ("controller.type=magic", "controller.type", "one of"),
    ("plant.filter=F9", "plant.filter", "one of"),
    ("plant.filter={num=[1.0], den=[1.0, -2.0]}", "plant.filter.den", "stable"),
    ("plant.delay=-1", "plant.delay", ">= 0"),
    ("plant.friction=3", "plant.friction", "true or false"),
    ("controller.q_final=[9, 0, 0, 0, 0, 0, 0]", "controller.q_final", "joint limits"),
    ("robot.q0=[0, 3, 0, 0, 0, 0, 0]", "robot.q0", "joint limits"),
    ("robot.task=[\"x\", \"w\"]", "robot.task", "distinct names"),
    ("robot.ee_frame=nowhere", "robot.ee_frame", "not in robot"),
    ("model.n_scale=0", "model.n_scale", "> 0"),
    ("plant.measurement.velocity=guess", "plant.measurement.velocity", "one of"),
    ("substeps=1.5", "substeps", "integer"),
    ("robot=3", "robot", "table"),
    ("Ts=10", "duration", "at least one control period"),
    ("Ts=1e-7", "Ts", ">= 1e-5"),
    ("substeps=100000", "substeps", "<= 1000"),
    ("plant.delay=100000000", "plant.delay", "control steps"),
    ('controller.type=["a"]', "controller.type", "one of"),
    ("plant.filter={num=[1.0], den=[nan, 1.0]}", "plant.filter.den", "finite numbers"),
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
    assert data["plant"]["delay"] == 0 and data["substeps"] == 4
    assert len(data["controller"]["kp"]) == 7
    assert Scenario(data).data == load_scenario(BASE).data


def test_list_names_every_catalogue_scenario(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in catalogue():
        assert name in out


@pytest.mark.parametrize("name", sorted(catalogue()))
def test_every_catalogue_scenario_runs_at_reduced_duration(name, tmp_path):
    assert main(["run", name, "--duration", "0.05", "--out", str(tmp_path), "--quiet",
                 "--no-plots"]) == 0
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
    ("controller.K=-1", "controller.K", "positive-definite"),
    ("controller.D=[10, 0, 10]", "controller.D", "positive-definite"),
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


def test_a_diverging_run_keeps_its_result_and_exits_3(capsys, tmp_path):
    """The 40 ms-delay scenario without prediction diverges: exit 3, every file written, the
    saved result holds the run up to the divergence and says why it stopped."""
    code = main(["run", "fig4_5_smpc_delay_40ms_no_prediction", "--out", str(tmp_path),
                 "--quiet", "--no-plots"])
    assert code == 3
    err = capsys.readouterr().err
    assert "run stopped early" in err
    back = Result.load(tmp_path)
    assert not back.success and "diverged" in back.meta["message"]
    assert 10 < len(back.t) < 150  # stopped before the 3 s (150 steps) end
    assert json.loads((tmp_path / "metrics.json").read_text())["success"] is False


def test_an_exception_inside_a_step_keeps_the_run(tmp_path):
    """A controller that raises mid-run: the simulation returns what it logged, with an
    'error' event naming the exception (never a lost result)."""
    from opspace.simulate import simulate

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
