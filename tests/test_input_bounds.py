"""Every numeric input is typed and bounded: each numeric field of every scenario section and
of every controller type, and each numeric CLI option, driven with a negative, a zero, a
non-integer, non-finite, boolean and huge values.

The fields are enumerated from the schema declarations themselves (scenario.SECTIONS and
registry.CONTROLLERS), so a field added later is covered without touching this file. A
value a field does not allow must give exit 2, exactly one line on stderr, no traceback
and no output folder; a value it allows must not crash (no traceback, never exit 1).
"""

from __future__ import annotations

import argparse
import copy
import math

import pytest
import tomli_w

from opspace.cli.commands import _parser, main
from opspace.control.registry import CONTROLLERS
from opspace.core.schema import MAX_DELAY_STEPS, MAX_STEPS, Field, N
from opspace.sim.scenario import SECTIONS, _drop_none, catalogue, load_raw, load_scenario

BASE = "fig2_4a_id_exact"  # inverse dynamics, yumi_left, Ts = 1 ms: fast to build and run
TINY = "0.002"  # two control steps

# label -> (value for a float field, value for an int field)
VALUES = {
    "negative": (-3.0, -3),
    "zero": (0.0, 0),
    "non-integer": (2.5, 2.5),
    "nan": (math.nan, math.nan),
    "inf": (math.inf, math.inf),
    "-inf": (-math.inf, -math.inf),
    "boolean": (True, True),
    "huge": (1e300, 10**12),
    "huge-float": (1e300, 1e300),
    "beyond-float": (10**400, 10**400),  # a TOML integer no float can hold
    "toml-integer": (3, 3),  # fine for a float field (within its bounds)
}
NEVER_ALLOWED = ("nan", "inf", "-inf", "boolean", "beyond-float")
#: fields whose value sets an allocation or a loop count: a huge value must be refused
ALLOCATING = {"duration", "substeps", "plant.delay", "controller.delay_estimate"}
#: fields of which exactly one is given: setting one drops the other
EXCLUSIVE = {"x_final": "q_final", "q_final": "x_final"}


def _base_for(ctype: str | None) -> str:
    if ctype is None:
        return BASE
    for name, path in catalogue().items():
        if (load_raw(str(path))[0].get("controller") or {}).get("type") == ctype:
            return name
    raise AssertionError(f"no catalogue scenario uses controller type {ctype!r}")


def _cases():
    out = []
    for section, fields in SECTIONS.items():
        for f in fields:
            if f.numeric:
                out.append((section, f, None))
    for ctype, ct in CONTROLLERS.items():
        for f in ct.fields:
            if f.numeric:
                out.append(("controller", f, ctype))
    return out


CASES = _cases()


def _dotted(section: str, f: Field) -> str:
    return f"{section}.{f.name}" if section else f.name


def _scenario_with(section: str, f: Field, ctype: str | None, x) -> tuple[dict, int]:
    """The complete table of the field's base scenario with the field set to x (a vector
    field: broadcast, or every element x)."""
    data = copy.deepcopy(load_scenario(_base_for(ctype)).data)
    n = len(data["robot"]["q0"])
    if section in ("plant.filter", "model.filter"):  # a filter given as a table
        data[section.split(".")[0]]["filter"] = {"num": [1.0], "den": [0.01, 1.0]}
    node = data
    for k in section.split(".") if section else []:
        node = node[k]
    if f.kind == "vector" and not f.broadcast:
        L = n if f.length == N else (f.length or 1)
        x = [x] * L
    node[f.name] = x
    if section == "controller" and f.name in EXCLUSIVE:
        node.pop(EXCLUSIVE[f.name], None)
    return _drop_none(data), n


def _one_line(err: str) -> bool:
    return len(err.strip().splitlines()) == 1


def test_the_enumeration_covers_every_section_and_controller():
    """Every sub-table of a section is itself a declared section (or the controller), every
    kind is known, every integer field has a maximum, every controller type with numeric
    fields has a catalogue scenario to start from."""
    for section, fields in SECTIONS.items():
        for f in fields:
            path = _dotted(section, f)
            assert f.kind in ("float", "int", "bool", "str", "vector", "strlist", "table",
                              "any", "tables"), path
            # a list of typed tables (plant.obstacles): its entries' fields are plain kinds,
            # their values refused in tests/test_contact.py (and controller.tasks' in
            # tests/test_scenario_tasks.py)
            for typ, item_fields in f.items:
                for g in item_fields:
                    assert g.kind in ("float", "int", "bool", "str", "vector"), \
                        f"{path}[{typ}].{g.name}"
                    assert g.kind != "int" or g.upper(7) is not None, f"{path}.{g.name}"
            if f.kind in ("table", "any") and path != "controller":
                assert path in SECTIONS or path in ("plant.filter", "model.filter"), path
    fields = [f for _, f, _ in CASES]
    assert all(f.upper(7) is not None for f in fields if f.kind == "int")
    for ctype, ct in CONTROLLERS.items():
        if any(f.numeric for f in ct.fields):
            _base_for(ctype)
    names = {_dotted(s, f) for s, f, _ in CASES}
    assert {"duration", "Ts", "substeps", "robot.q0", "plant.delay", "plant.filter.den",
            "plant.wrench.t_on", "plant.measurement.seed", "model.n_scale",
            "controller.kp", "controller.delay_estimate", "controller.locked_joints",
            "controller.Q1"} <= names
    assert len(CASES) > 50


@pytest.mark.parametrize("label", list(VALUES))
@pytest.mark.parametrize("section, f, ctype", CASES,
                         ids=[f"{c or 'top'}:{_dotted(s, f)}" for s, f, c in CASES])
def test_every_numeric_field(capsys, tmp_path, section, f, ctype, label):
    x = VALUES[label][1 if f.is_integer else 0]
    data, n = _scenario_with(section, f, ctype, x)
    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps(data))
    out = tmp_path / "out"
    dotted = _dotted(section, f)
    allowed = f.allows(x, n) and not (dotted in ALLOCATING and label.startswith("huge"))
    assert not (allowed and label in NEVER_ALLOWED), f"{dotted} allows {x!r}"
    if f.is_integer and label == "non-integer":
        assert not f.allows(x, n)
    if dotted in ALLOCATING and label.startswith("huge"):
        assert not f.allows(x, n) or dotted == "duration"  # duration: the steps cap
    if dotted == "duration":  # not overridden by --duration; allowed ones only shown
        argv = ["show", str(path)] if allowed else ["run", str(path), "--out", str(out)]
    else:
        argv = ["run", str(path), "--duration", TINY, "--out", str(out), "--quiet",
                "--no-plots"]
    code = main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    if not allowed or code == 2:  # refused (an allowed value may fail a cross-check)
        assert code == 2, (dotted, x, code, err)
        assert _one_line(err), err
        assert err.startswith("opspace: error: ")
        if not allowed:
            assert err.startswith(f"opspace: error: {dotted} = "), err
        assert not out.exists()
    else:
        assert code != 1, err


def test_huge_duration_and_controller_delay_are_refused_not_a_memory_error(capsys, tmp_path):
    out = tmp_path / "out"
    for args in (["--duration", "1e9"], ["--set", "duration=1e12"],
                 ["--set", f"duration={MAX_STEPS * 0.001 + 1}"],
                 ["--set", "controller.delay_estimate=1000000000000"],
                 ["--set", f"controller.delay_estimate={MAX_DELAY_STEPS + 1}"],
                 ["--set", "plant.delay=1000000000000"],
                 ["--set", "controller.delay_estimate=-2"]):
        code = main(["run", "fig3_4_predictive_smc", "--out", str(out), "--quiet", *args])
        err = capsys.readouterr().err
        assert code == 2 and _one_line(err) and "Traceback" not in err, (args, err)
        assert not out.exists()
    # exactly at the caps is fine (shown, not run)
    assert main(["show", "fig3_4_predictive_smc", "--set",
                 f"controller.delay_estimate={MAX_DELAY_STEPS}", "--set",
                 f"duration={MAX_STEPS * 0.001}"]) == 0
    capsys.readouterr()


def test_controller_delay_minus_one_means_the_plants(capsys):
    from opspace.sim.scenario import load_scenario as ls

    sc = ls("fig3_4_predictive_smc", ["plant.delay=3", "controller.delay_estimate=-1"])
    assert sc.build().controller.d == 3
    sc = ls("fig3_4_predictive_smc", ["plant.delay=3", "controller.delay_estimate=0"])
    assert sc.build().controller.d == 0


def _numeric_options():
    p = _parser()
    subs = next(a for a in p._actions if a.dest == "command").choices
    out = []
    for cmd, sp in subs.items():
        for a in sp._actions:
            if a.option_strings and a.type is not None:
                out.append((cmd, a.option_strings[-1]))
    return out


def test_the_numeric_cli_options_are_found():
    assert ("run", "--duration") in _numeric_options()


TEXTS = ["-3", "0", "-0.0", "2.5", "nan", "inf", "-inf", "1e300", "1e400", "abc", "true", ""]
#: commands whose accepted values start a long run: only their refused values are run here
#: (an accepted one would start a real-time loop, an identification or a tuning study);
#: tests/test_runtime.py, tests/test_identify.py, tests/test_dynamics_identification.py and
#: tests/test_tune.py run them
REALTIME = ("serve", "rt", "identify", "identify-dynamics", "tune")


def _accepts(cmd: str, opt: str, text: str) -> bool:
    sp = next(a for a in _parser()._actions if a.dest == "command").choices[cmd]
    action = next(a for a in sp._actions if opt in a.option_strings)
    try:
        action.type(text)
    except (argparse.ArgumentTypeError, TypeError, ValueError):
        return False
    return True


@pytest.mark.parametrize("cmd, opt, text", [
    (cmd, opt, text) for cmd, opt in _numeric_options() for text in TEXTS
    if cmd not in REALTIME or not _accepts(cmd, opt, text)])
def test_every_numeric_cli_option(capsys, tmp_path, cmd, opt, text):
    out = tmp_path / "out"
    argv = [cmd, BASE, f"{opt}={text}"]
    if cmd == "run":
        argv += ["--out", str(out), "--quiet", "--no-plots"]
    code = main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    try:
        good = math.isfinite(float(text)) and float(text) > 0 and float(text) < 1e6
    except ValueError:
        good = False
    if good and cmd not in REALTIME:  # (a long command here was given a refused one)
        assert code == 0, err
    else:
        assert code == 2 and _one_line(err), err
        assert opt in err or "duration" in err
        assert not out.exists()


def test_empty_and_unparseable_files_name_the_file(capsys, tmp_path):
    for text in ("", "\n# only a comment\n", "duration = = 3\n", "[robot\n"):
        p = tmp_path / "s.toml"
        p.write_text(text)
        code = main(["run", str(p), "--out", str(tmp_path / "out")])
        err = capsys.readouterr().err
        assert code == 2 and _one_line(err) and str(p) in err, err
        assert not (tmp_path / "out").exists()
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe\x00garbage")
    code = main(["show", str(p)])
    err = capsys.readouterr().err
    assert code == 2 and _one_line(err) and str(p) in err


def test_absurd_toml_values_are_one_line_errors(capsys, tmp_path):
    digits = "1" + "0" * 5000  # beyond Python's int-to-str limit
    deep = "[" * 5000 + "]" * 5000
    p = tmp_path / "s.toml"
    for text in (digits, deep):
        p.write_text(f"duration = {text}\n")
        for argv in (["show", BASE, "--set", f"duration={text}"], ["show", str(p)]):
            code = main(argv)
            err = capsys.readouterr().err
            assert code == 2 and _one_line(err) and "Traceback" not in err, err[-300:]
            assert len(err) < 600


def test_bad_urdf_parser_noise_stays_off_the_terminal(capfd, tmp_path):
    """Valid XML, broken URDF: urdfdom/pinocchio print from C++ to file descriptor 2; the
    user sees one line only (capfd sees the real descriptor)."""
    bad = tmp_path / "broken.urdf"
    bad.write_text('<robot name="r"><link name="a"/><joint name="j" type="revolute">'
                   '<parent link="a"/><child link="nowhere"/><axis xyz="0 0 1"/>'
                   '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>')
    code = main(["show", BASE, "--set", f'robot.urdf="{bad}"', "--set",
                 'robot.ee_frame="a"'])
    cap = capfd.readouterr()
    assert code == 2
    assert _one_line(cap.err) and cap.err.startswith("opspace: error: robot.urdf = "), cap.err
    assert "Traceback" not in cap.err and cap.out == ""
