"""Controller configurations as typed, validated objects.

Like python-control's keyword-argument test, every keyword of every controller type is
enumerated from the configuration classes themselves (:data:`opspace.control.config.CONFIGS`,
whose schema is the scenario's, :data:`opspace.control.registry.CONTROLLERS`), so a keyword
added later is covered without touching this file. Each keyword is (a) accepted with its
default, (b) refused when misspelt or unknown, (c) refused when of the wrong type, each
refusal a one-line :class:`ConfigError` naming the keyword. A catalogue scenario's
configuration equals the one written in Python with the file's values, and both build
controllers with bit-identical torques.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from opspace.control.config import (
    CONFIGS,
    ControllerConfig,
    InverseDynamicsConfig,
    JointSMCConfig,
    OpSpaceSMPCConfig,
    config_from_section,
)
from opspace.control.registry import CONTROLLERS
from opspace.core.errors import ConfigError, ScenarioError
from opspace.core.measurement import Measurement
from opspace.core.schema import Field
from opspace.robots import load_robot
from opspace.sim.scenario import catalogue, load_raw, load_scenario

KEYWORDS = [(ctype, f) for ctype, cls in CONFIGS.items() for f in cls.schema()]
IDS = [f"{ctype}.{f.name}" for ctype, f in KEYWORDS]


def _refused(cls, name, value, words=""):
    with pytest.raises(ConfigError) as err:
        cls(**{name: value})
    msg = str(err.value)
    assert msg.startswith(f"{cls.__name__}.{name} = "), msg
    assert "\n" not in msg and words in msg, msg
    assert isinstance(err.value, TypeError) and isinstance(err.value, ValueError)
    return msg


def test_the_schema_is_the_configs():
    """One source of truth: the registry's fields are the config classes' (names, defaults,
    bounds, docs, order), and every controller type has a config class."""
    assert set(CONFIGS) == set(CONTROLLERS)
    for ctype, ct in CONTROLLERS.items():
        cls = CONFIGS[ctype]
        assert ct.config is cls and ct.fields == cls.schema() and ct.doc == cls.doc
        assert [f.name for f in dataclasses.fields(cls)] == [f.name for f in ct.fields]
        for f in ct.fields:
            assert isinstance(f, Field) and f.doc, (ctype, f.name)
    assert len(KEYWORDS) > 50


@pytest.mark.parametrize("ctype, f", KEYWORDS, ids=IDS)
def test_every_keyword_is_accepted_with_its_default(ctype, f):
    cls = CONFIGS[ctype]
    cfg = cls(**{f.name: f.default})
    assert cfg == cls()
    assert cfg.to_dict()[f.name] == cls().to_dict()[f.name]


@pytest.mark.parametrize("ctype, f", KEYWORDS, ids=IDS)
def test_every_keyword_misspelt_is_refused_by_name(ctype, f):
    cls = CONFIGS[ctype]
    name = f.name
    typos = {name + "_", name[:-1] + name[-1] * 2, name.swapcase(),
             name[1:] if len(name) > 2 else name + "x"}
    for typo in typos - {g.name for g in cls.schema()}:
        with pytest.raises(ConfigError) as err:
            cls(**{typo: f.default})
        msg = str(err.value)
        assert msg.startswith(f"{cls.__name__}.{typo} = ") and "unknown keyword" in msg, msg
        assert "\n" not in msg and name in msg  # the known keywords are listed
    with pytest.raises(ConfigError, match="unknown keyword; "):
        cls(**{"not_a_keyword": 1})


#: values of the wrong type for each kind of keyword
WRONG_TYPES = {
    "float": ["1.0", True, [1.0], None, {"a": 1}],
    "int": [1.5, "1", True, None, [1]],
    "bool": [1, 0, "true", None, [True]],
    "str": [1, True, None, ["step"], b"step"],
    "vector": ["1.0", True, [1.0, "a"], [True], {"a": 1}, [[1.0]], math.nan, [math.inf]],
    "tables": ["posture", 1.0, True, None, {"type": "posture"}, [1.0], ["posture"]],
}


@pytest.mark.parametrize("ctype, f", KEYWORDS, ids=IDS)
def test_every_keyword_of_the_wrong_type_is_refused_by_name(ctype, f):
    cls = CONFIGS[ctype]
    for value in WRONG_TYPES[f.kind]:
        if value is None and f.optional:
            continue
        _refused(cls, f.name, value)
    if f.choices:
        _refused(cls, f.name, f.choices[0] + "x", "one of ")
    if f.is_integer:
        _refused(cls, f.name, [2.5] if f.kind == "vector" else 2.5, "integer")
    lo, strict = f.lower()
    if lo is not None and not f.also:
        bad = lo if strict else lo - 1
        _refused(cls, f.name, [bad] if f.kind == "vector" and not f.broadcast else bad)


def test_a_misspelt_choice_fails_instead_of_falling_back():
    _refused(OpSpaceSMPCConfig, "formulation", "hirarchical",
             "one of hierarchical, factored, normal")
    _refused(JointSMCConfig, "prediction", "Euler", "one of none, euler, zoh")
    _refused(OpSpaceSMPCConfig, "solver", "cplex", "one of daqp")


def test_keywords_only_and_values_held_canonically():
    with pytest.raises(ConfigError, match="keyword arguments only"):
        OpSpaceSMPCConfig(1.0)
    a = OpSpaceSMPCConfig(K=[200] * 3, W=20, locked_joints=np.array([5, 6]))
    assert a.K == (200.0, 200.0, 200.0) and a.W == 20.0 and a.locked_joints == (5, 6)
    assert isinstance(a.W, float) and all(isinstance(j, int) for j in a.locked_joints)
    assert OpSpaceSMPCConfig(K=[200.0]) == OpSpaceSMPCConfig(K=200) != a
    assert hash(a) == hash(OpSpaceSMPCConfig(K=(200.0,) * 3, W=20.0, locked_joints=[5, 6]))
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.K = 1.0  # type: ignore[misc]
    with pytest.raises(ConfigError, match=r"OpSpaceSMPCConfig\.W = "):
        dataclasses.replace(a, W=-1.0)  # a variant is validated too
    assert dataclasses.replace(a, W=30.0).W == 30.0


def test_the_robot_dependent_checks_name_the_keyword_at_build():
    robot = load_robot("yumi_left")
    q0 = np.zeros(7)
    cases = [
        (JointSMCConfig(), "JointSMCConfig.q_final = None: give exactly one"),
        (JointSMCConfig(q_final=0.1, smc_K=[50.0] * 6), "smc_K = [50.0, 50.0, 50.0, 50.0, "
         "50.0, 50.0]: expected 7 values, got 6"),
        (InverseDynamicsConfig(q_final=[9.0] + [0.0] * 6), "q_final = [9.0, 0.0"),
        (OpSpaceSMPCConfig(K=[200.0] * 4, hold_orientation=False), "K = [200.0, 200.0, 200.0,"
         " 200.0]: expected 1 or 3 values"),
        (OpSpaceSMPCConfig(locked_joints=[8], hold_orientation=False), "between 1 and 7"),
        (OpSpaceSMPCConfig(K=1e8, hold_orientation=False), "fastest pole"),
    ]
    for cfg, words in cases:
        with pytest.raises(ConfigError) as err:
            cfg.build(robot, Ts=0.001, q0=q0)
        assert words in str(err.value) and "\n" not in str(err.value), str(err.value)
    for kw, words in [({"Ts": 0.0}, "Ts = 0.0"), ({"Ts": 0.001, "q0": [0.0]}, "q0 = [0.0]"),
                      ({"Ts": 0.001, "task": ["x", "w"]}, "task = ['x', 'w']"),
                      ({"Ts": 0.001, "plant_delay": -1}, "plant_delay = -1")]:
        kw.setdefault("q0", q0)
        with pytest.raises(ConfigError, match=words.replace("[", r"\[").replace(".", r"\.")):
            InverseDynamicsConfig(q_final=0.1).build(robot, **kw)


def _catalogue_cases():
    out = []
    for name, path in catalogue().items():
        section = dict(load_raw(str(path))[0].get("controller") or {})
        out.append((name, section))
    return out


@pytest.mark.parametrize("name, section", _catalogue_cases(), ids=[c[0] for c in
                                                                   _catalogue_cases()])
def test_a_catalogue_scenarios_config_equals_the_one_written_in_python(name, section):
    """The configuration the scenario builds (``controller.config``) equals the config class
    called with the file's values, and its round trip through the scenario section."""
    built = load_scenario(name).build()
    cfg = built.controller.config
    ctype = section.pop("type", "inverse_dynamics")
    cls = CONFIGS[ctype]
    assert isinstance(cfg, cls) and cfg == cls(**section)
    assert config_from_section({"type": ctype, **cfg.to_dict()}) == cfg


@pytest.mark.parametrize("name", ["fig2_4b_id_uncertain", "fig3_4_predictive_smc",
                                  "fig4_6_smpc_delay_orientation", "impedance_wrench"])
def test_a_controller_built_from_python_is_the_scenarios(name):
    """Built from Python (same belief model, Ts, q0, task, delay), the controller gives the
    scenario's torques bit for bit on the same measurements."""
    sc = load_scenario(name)
    built = sc.build()
    raw = dict(load_raw(name)[0]["controller"])
    cls = CONFIGS[raw.pop("type")]
    d = sc.data
    mine = cls(**raw).build(built.controller.model, Ts=d["Ts"], q0=d["robot"]["q0"],
                            task=d["robot"]["task"], plant_delay=d["plant"]["delay"])
    theirs = built.controller
    rng = np.random.default_rng(0)
    q0 = np.asarray(d["robot"]["q0"])
    for ctrl in (mine, theirs):
        ctrl.reset(Measurement(0.0, q0, np.zeros(len(q0)), np.zeros(6)))
    for k in range(30):
        q = q0 + 0.01 * rng.standard_normal(len(q0))
        m = Measurement(k * d["Ts"], q, 0.1 * rng.standard_normal(len(q0)),
                        rng.standard_normal(6))
        np.testing.assert_array_equal(mine.step(m), theirs.step(m))


def test_a_scenario_error_is_still_the_schemas_one_line():
    """From a scenario section, errors name ``controller.<key>`` exactly as the schema does
    (a ScenarioError, exit code 2 in the CLI), not the class."""
    with pytest.raises(ScenarioError) as err:
        config_from_section({"type": "opspace_smpc", "formulation": "hirarchical"})
    assert str(err.value) == ("controller.formulation = 'hirarchical': one of hierarchical, "
                              "factored, normal")
    with pytest.raises(ScenarioError, match=r"^controller\.formulaton = 'x': unknown key"):
        config_from_section({"type": "opspace_smpc", "formulaton": "x"})
    with pytest.raises(ScenarioError, match=r"^controller\.type = 'magic'"):
        config_from_section({"type": "magic"})
    assert issubclass(ConfigError, ScenarioError) and ControllerConfig.schema() == ()
