"""The public API: ``import opspace`` gives the names a user needs, in ``opspace.__all__``,
imported on first use so that ``import opspace`` (which the CLI does) stays fast; the
README's example (a controller composed from tasks and constraints) runs as written there,
and so does docs/api.md's end-to-end example, :data:`EXAMPLE`."""

from __future__ import annotations

import importlib
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import opspace

#: every public name and the module it comes from (the test's own list, so that a name
#: dropped from or added to opspace.__all__ is a decision, not an accident)
PUBLIC = {
    "load_robot": "opspace.robots", "ROBOTS": "opspace.robots",
    "RobotModel": "opspace.core.model",
    "Plant": "opspace.plant", "Wrench": "opspace.plant", "TorqueFilter": "opspace.plant",
    "MeasurementOptions": "opspace.plant", "Measurement": "opspace.plant",
    "InverseDynamicsController": "opspace.control.inverse_dynamics",
    "JointSMC": "opspace.control.joint_smc", "OpSpaceSMPC": "opspace.control.opspace_smpc",
    "JointSMC3": "opspace.control.joint_smc3",
    "OpSpaceSMPC3": "opspace.control.opspace_smpc3",
    "FeedbackLinearization": "opspace.control.feedback_linearization",
    "LinearOuterLoop": "opspace.control.outer_loop",
    "FilteredTorqueChannel": "opspace.control.filtered_channel",
    "ImpedanceTask3": "opspace.control.tasks",
    "CONTROLLERS": "opspace.control.registry", "JointReference": "opspace.control.reference",
    "ImpedanceTask": "opspace.control.tasks", "JointVelocityTask": "opspace.control.tasks",
    "PostureTask": "opspace.control.tasks", "JointAccelerationTask": "opspace.control.tasks",
    "OrientationHold": "opspace.control.constraints",
    "LockedJoints": "opspace.control.constraints",
    "JointLimitBounds": "opspace.control.constraints",
    "TaskStack": "opspace.control.stack", "JointLimits": "opspace.control.joint_limits",
    "make_switching": "opspace.control.switching",
    "ImpedanceModel": "opspace.core.impedance",
    "simulate": "opspace.sim.simulate", "run_scenario": "opspace.sim.simulate",
    "Result": "opspace.sim.result",
    "load_scenario": "opspace.sim.scenario", "Scenario": "opspace.sim.scenario",
    "compute_metrics": "opspace.sim.metrics",
    "assess": "opspace.sim.verdict", "EXIT_CODES": "opspace.sim.verdict",
}


def test_all_is_the_public_list():
    assert len(set(opspace.__all__)) == len(opspace.__all__)
    config = {n for n in opspace.__all__
              if getattr(getattr(opspace, n), "__module__", "") == "opspace.control.config"}
    assert set(opspace.__all__) == {*PUBLIC, "__version__", *config}
    assert set(opspace.__all__) <= set(dir(opspace))


@pytest.mark.parametrize("name", sorted(PUBLIC))
def test_each_name_is_the_object_of_its_module(name):
    module = importlib.import_module(PUBLIC[name])
    assert getattr(opspace, name) is getattr(module, name)


def test_config_classes_are_exported_when_there_are_any():
    """The controller configurations of :mod:`opspace.control.config` (when that module
    exists): every class it defines whose name ends in ``Config`` is public."""
    try:
        config = importlib.import_module("opspace.control.config")
    except ModuleNotFoundError:
        pytest.skip("opspace.control.config does not exist (yet)")
    names = [n for n, v in vars(config).items() if isinstance(v, type) and n.endswith("Config")
             and v.__module__ == config.__name__]
    assert names
    for n in names:
        assert n in opspace.__all__ and getattr(opspace, n) is getattr(config, n), n


def test_version_and_unknown_names():
    from importlib.metadata import version

    assert opspace.__version__ == version("opspace")
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        opspace.simulat  # noqa: B018 - the attribute access is the test
    ns: dict = {}
    exec("from opspace import *", ns)  # noqa: S102 - star import of the public names
    assert {k for k in ns if not k.startswith("__")} | {"__version__"} == set(opspace.__all__)


def test_simulate_is_the_function_after_its_module_is_imported():
    """``opspace.simulate`` is the function, also once its module ``opspace.sim.simulate``
    is imported (as the command line does)."""
    code = textwrap.dedent("""
        import opspace, sys
        from opspace.sim.simulate import run_scenario
        import opspace.cli.commands
        assert callable(opspace.simulate), opspace.simulate
        assert opspace.simulate is sys.modules["opspace.sim.simulate"].simulate
        from opspace import simulate
        assert simulate is opspace.simulate
    """)
    subprocess.run([sys.executable, "-c", code], check=True)


def test_import_is_lazy_and_fast():
    """``import opspace`` imports none of the heavy dependencies (Pinocchio, SciPy, NumPy
    take > 1 s together on the reference machine) and takes well under the ~1 s budget of
    the issue; the bound is 0.5 s, some 100x what it measures (~5 ms), so a loaded CI
    machine does not fail it while an eager import (> 1 s) does."""
    code = ("import sys, opspace; heavy = [m for m in ('numpy', 'scipy', 'pinocchio', "
            "'opspace.core.model') if m in sys.modules]; print(','.join(heavy))")
    out = subprocess.run([sys.executable, "-X", "importtime", "-c", code],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
    cumulative = [int(line.split("|")[1]) for line in out.stderr.splitlines()
                  if line.rstrip().endswith("| opspace")]
    assert len(cumulative) == 1 and cumulative[0] < 500_000, out.stderr[-2000:]  # us


ROOT = Path(__file__).resolve().parents[1]

#: docs/api.md's example (section "The reference scenario, built by hand"); the test runs
#: exactly this text and checks that the guide shows it
EXAMPLE = """\
import numpy as np
import opspace

Ts, q0 = 0.001, np.zeros(7)
robot = opspace.load_robot("yumi_left")              # ABB YuMi left arm, with joint friction
robot = robot.replace(R_ref=robot.kinematics(q0).R)  # Euler angles relative to the start
belief = robot.perturbed(n_scale=0.9, friction_scale=0.95)  # the controller's own model
F2 = ((-24.42, 2.486e4), (1.0, 304.3, 2.486e4))      # the YuMi's torque filter (num, den)
F1 = ((74.93,), (1.0, 72.9))                         # the controller's first-order model of it
plant = opspace.Plant(robot, Ts, delay=2, q0=q0,     # the truth: 2-step delay, then F2
                      torque_filter=opspace.TorqueFilter(*F2, robot.n))
channel = opspace.FilteredTorqueChannel(belief, Ts, F1, delay=2, friction=True)

task = [0, 1, 2]                                     # x, y, z of the end-effector
M, D, K = np.ones(3), np.full(3, 10.0), np.full(3, 8.0)
x_d = np.array([0.4, 0.1, 0.5])                      # target [m]
controller = opspace.OpSpaceSMPC(
    belief, Ts, task, M, D, K, x_d,
    switching=opspace.make_switching("sta", belief.n, Ts, u_g=3.5, v_g=2.5, W=2.0),
    limits=opspace.JointLimits(belief.q_min, belief.q_max, belief.qd_max, 20.0, Ts,
                               margin=0.02),
    delay=2, prediction="euler", friction_compensation=True,
    channel=channel)                                 # qdd_d tracked through F1 by FL
ideal = opspace.ImpedanceModel(M=M, D=D, K=K, forcing=lambda t: K * x_d,
                               coordinate="task", idx=task)

res = opspace.simulate(plant, controller, 0.5, impedance=ideal)
metrics = opspace.compute_metrics(res)
verdict = opspace.assess(res, metrics)
print(verdict["verdict"], f"max error {max(metrics['tracking']['max_abs']):.2g} m")  # ok ...
"""


def test_the_guide_shows_the_example():
    assert EXAMPLE in (ROOT / "docs" / "api.md").read_text()


def test_the_guides_example_runs_and_is_the_reference_scenario(capsys):
    ns: dict = {}
    exec(EXAMPLE, ns)  # noqa: S102 - the guide's text, verbatim
    res, metrics, verdict = ns["res"], ns["metrics"], ns["verdict"]
    assert verdict["verdict"] == "ok", verdict["reasons"]
    assert verdict == metrics["verdict"]
    assert capsys.readouterr().out.startswith("ok max error ")
    assert res.t.shape == (500,) and res.meta["success"]
    # it is the reference scenario built by hand (with the plant's default integrator
    # sub-steps): the same run, bit for bit (the same operations on the same numbers; the
    # ideal response is an ODE solve with the same inputs, so it is identical too)
    ref, built = opspace.run_scenario(
        "yumi_f2_smpc_fl", ["duration=0.5", f"substeps={ns['plant'].substeps}"])
    for key in ("q", "qd", "tau_cmd", "tau_m", "pose"):
        np.testing.assert_array_equal(getattr(res, key), getattr(ref, key), key)
    np.testing.assert_array_equal(res.reference["x_ref"], ref.reference["x_ref"])
    assert ns["plant"].model is not ns["controller"].model


def _readme_python() -> str:
    """The README's one Python block (its tour's API example), as the README shows it."""
    blocks = re.findall(r"^```python\n(.*?)^```$", (ROOT / "README.md").read_text(),
                        re.MULTILINE | re.DOTALL)
    assert len(blocks) == 1, f"the README has {len(blocks)} Python blocks, expected 1"
    return blocks[0]


def test_the_readme_example_composes_a_controller_and_runs(capsys):
    """The README's example builds the op-space SMPC from task and constraint objects (the
    stack it prints holds them, in priority order) and runs 1 s of closed loop to `ok`."""
    ns: dict = {}
    exec(compile(_readme_python(), "README example", "exec"), ns)  # noqa: S102
    out = capsys.readouterr().out.splitlines()
    stack = ns["controller"].stack
    names = [type(t).__name__ for t in stack.tasks + stack.constraints]
    assert out[0] == str(names)
    assert names == ["ImpedanceTask", "JointVelocityTask", "PostureTask", "LockedJoints",
                     "OrientationHold"]
    assert [type(b).__name__ for b in stack.bounds] == ["JointLimitBounds"]
    assert out[1].startswith("ok "), out
    assert ns["res"].meta["success"] and ns["plant"].model is not ns["controller"].model
