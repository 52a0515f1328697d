"""Extra tasks composed by name from a scenario: ``controller.tasks = [{type =
"posture", ...}]`` of an opspace_smpc controller, validated like any scenario field and built
into the QP's task stack (:data:`opspace.control.tasks.TASKS`)."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
import tomli_w
from conftest import run_cached

from opspace.cli.commands import main
from opspace.control.config import OpSpaceSMPCConfig, config_from_section
from opspace.control.tasks import TASKS, PostureTask
from opspace.core.errors import ConfigError
from opspace.robots import load_robot
from opspace.sim.metrics import tracking_error
from opspace.sim.scenario import _drop_none, load_raw, load_scenario

BASE, POSTURE = "fig4_1_smpc_uncertain", "fig4_1_smpc_posture"


def _q_p():
    return np.asarray(load_raw(POSTURE)[0]["controller"]["tasks"][0]["q_p"])


def test_the_posture_scenario_is_the_base_plus_one_task():
    base, post = (dict(load_raw(n)[0]) for n in (BASE, POSTURE))
    ctrl = dict(post["controller"])
    tasks = ctrl.pop("tasks")
    assert ctrl == base["controller"] and post["robot"] == base["robot"]
    assert post["model"] == base["model"] and post["Ts"] == base["Ts"]
    assert [t["type"] for t in tasks] == ["posture"]
    stack = load_scenario(POSTURE).build().controller.stack
    assert [type(t).__name__ for t in stack.tasks] == ["ImpedanceTask", "JointVelocityTask",
                                                       "PostureTask"]
    assert [t.priority for t in stack.tasks] == [1, 2, 2]


def test_a_posture_task_pulls_the_null_space_not_the_task():
    """Position task (3) + orientation hold (3) leave one null-space direction on the 7-joint
    arm; q_p is the base run's end posture moved 0.6 rad along it. With the posture task the
    arm ends within 0.05 rad of q_p (measured 0.021; without: 0.60), while the task-space
    tracking error (max and rms) stays within 10% of the base run's (measured -2.5% max,
    +0.6% rms), the orientation hold within 15 mrad and no joint limit is violated."""
    q_p = _q_p()
    (r0, _, _), (r1, m1, _) = run_cached(BASE), run_cached(POSTURE)
    d0, d1 = (float(np.linalg.norm(r.q[-1] - q_p)) for r in (r0, r1))
    assert d0 > 0.5 and d1 < 0.05 and d1 < 0.1 * d0, (d0, d1)
    e0, e1 = tracking_error(r0), tracking_error(r1)
    mx0, mx1 = np.abs(e0).max(), np.abs(e1).max()
    rms0, rms1 = np.sqrt(np.mean(e0**2)), np.sqrt(np.mean(e1**2))
    assert abs(mx1 / mx0 - 1) < 0.1 and abs(rms1 / rms0 - 1) < 0.1, (mx0, mx1, rms0, rms1)
    assert max(m1["constraints"]["orientation_max_dev"]) < 0.015
    assert m1["constraints"].get("limit_violations", 0) == 0
    assert m1["verdict"]["verdict"] == "ok"


def _show(capsys, *sets):
    code = main(["show", BASE, *(a for s in sets for a in ("--set", s))])
    cap = capsys.readouterr()
    return code, cap.err


@pytest.mark.parametrize("value, starts, words", [
    ('[{type="postur"}]', "controller.tasks[0].type = 'postur'", "one of posture"),
    ('[{kp=1.0}]', "controller.tasks[0].type = None", "one of posture"),
    ('[{type="posture", kpp=1.0}]', "controller.tasks[0].kpp = 1.0", "unknown key; known "
     "keys here: type, priority, weight, q_p, kp, kd"),
    ('[{type="posture"}, {type="posture", kp=-1.0}]', "controller.tasks[1].kp = -1.0",
     "> 0"),
    ('[{type="posture", priority=1}]', "controller.tasks[0].priority = 1", "between 2 and"),
    ('[{type="posture", weight=1e9}]', "controller.tasks[0].weight = 1000000000.0", "<= "),
    ('[{type="posture", q_p=[0.1, 0.2]}]', "controller.tasks[0].q_p = [0.1, 0.2]",
     "expected 7 values"),
    ('[{type="posture", q_p=9.0}]', "controller.tasks[0].q_p = [9.0", "joint limits"),
    ('[{type="posture", kp=1e8}]', "controller.tasks[0].kp = 100000000.0", "fastest pole"),
    ('{type="posture"}', "controller.tasks = {'type': 'posture'}", "list of tables"),
    ('["posture"]', "controller.tasks = ['posture']", "list of tables"),
])
def test_a_bad_entry_is_a_one_line_error_naming_it(capsys, value, starts, words):
    code, err = _show(capsys, f"controller.tasks={value}")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith(f"opspace: error: {starts}") and words in err, err


def test_the_scenario_shows_and_round_trips(capsys):
    code = main(["show", POSTURE])
    out = capsys.readouterr().out
    assert code == 0 and "posture" in out
    cfg = load_scenario(POSTURE).build().controller.config
    assert config_from_section({"type": "opspace_smpc", **cfg.to_dict()}) == cfg


def test_tasks_from_python():
    """The same keys from Python: validated entries held canonically (hashable, read-only),
    errors as ConfigError naming the entry, the built stack has the task."""
    a = OpSpaceSMPCConfig(tasks=[{"type": "posture", "kp": 30, "q_p": [0.1]}],
                          hold_orientation=False)
    b = OpSpaceSMPCConfig(tasks=({"type": "posture", "kp": 30.0, "q_p": 0.1},),
                          hold_orientation=False)
    assert a == b and hash(a) == hash(b) and a.tasks[0]["q_p"] == 0.1
    assert dict(a.tasks[0]) == {"type": "posture", "priority": 2, "weight": 1e-4,
                                "q_p": 0.1, "kp": 30.0, "kd": 10.0}
    with pytest.raises(TypeError):
        a.tasks[0]["kp"] = 1.0
    assert dataclasses.replace(a, W=30.0).tasks == a.tasks
    with pytest.raises(ConfigError, match=r"^OpSpaceSMPCConfig\.tasks\[0\]\.kd = -1\.0: "):
        OpSpaceSMPCConfig(tasks=[{"type": "posture", "kd": -1.0}])
    ctrl = a.build(load_robot("yumi_left"), Ts=0.001, q0=np.zeros(7))
    post = [t for t in ctrl.stack.tasks if isinstance(t, PostureTask)]
    assert len(post) == 1 and post[0].kp == 30.0 and np.allclose(post[0].q_p, 0.1)


# -- every numeric key of every task type, like tests/test_input_bounds.py -----------------
VALUES = {"negative": (-3.0, -3), "zero": (0.0, 0), "non-integer": (2.5, 2.5),
          "nan": (math.nan, math.nan), "inf": (math.inf, math.inf), "boolean": (True, True),
          "huge": (1e300, 10**12), "beyond-float": (10**400, 10**400), "one": (1.0, 3)}
NESTED = [(t, f) for t, tt in TASKS.items() for f in tt.fields if f.numeric]


def test_every_task_type_declares_its_keys():
    assert "posture" in TASKS and NESTED
    for name, tt in TASKS.items():
        assert tt.name == name and [f.name for f in tt.fields][:2] == ["priority", "weight"]
        for f in tt.fields:
            assert f.doc and (f.kind != "int" or f.upper(7) is not None), (name, f.name)


@pytest.mark.parametrize("label", list(VALUES))
@pytest.mark.parametrize("ttype, f", NESTED, ids=[f"{t}.{f.name}" for t, f in NESTED])
def test_every_numeric_task_key(capsys, tmp_path, ttype, f, label):
    x = VALUES[label][1 if f.is_integer else 0]
    data = _drop_none(copy.deepcopy(load_scenario(BASE).data))
    data["controller"]["tasks"] = [{"type": ttype, f.name: x}]
    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps(data))
    out = tmp_path / "out"
    code = main(["run", str(path), "--duration", "0.002", "--out", str(out), "--quiet",
                 "--no-plots"])
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    if not f.allows(x, 7) or code == 2:  # refused (an allowed value may fail a cross-check)
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert err.startswith(f"opspace: error: controller.tasks[0].{f.name} = "), err
        assert not out.exists()
    else:
        assert code == 0, err
