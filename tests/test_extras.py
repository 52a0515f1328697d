"""Optional features and their extras: the default install carries only what the default run
needs, under licences compatible with MIT; a feature whose extra is missing says, in one line
with exit 2, which extra to install (the missing package simulated by blocking its import)."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import pytest

from opspace.cli.commands import main

ROOT = Path(__file__).resolve().parents[1]


def _project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def test_the_default_install_has_no_gpl_package_and_the_optional_engines_are_extras():
    deps = " ".join(_project()["dependencies"])
    assert "quadprog" not in deps  # GPL-2.0
    assert "mujoco" not in deps and "franky" not in deps
    extras = _project()["optional-dependencies"]
    for extra, package in (("quadprog", "quadprog"), ("mujoco", "mujoco"),
                           ("franka", "franky-control"), ("tune", "optuna"),
                           ("sweep", "dask"), ("replay", "meshcat")):
        assert any(d.startswith(package) for d in extras[extra]), extra


@pytest.mark.parametrize("argv, blocked, extra", [
    (["run", "panda_smpc", "--set", 'controller.solver="quadprog"', "--set", "duration=0.01",
      "--no-plots"], "quadprog", "opspace[quadprog]"),
    (["run", "panda_smpc", "--set", 'plant.engine="mujoco"', "--set", "duration=0.01",
      "--no-plots"], "mujoco", "opspace[mujoco]"),
    (["tune", "panda_smpc", "--trials", "1"], "optuna", "opspace[tune]"),
    (["rt", "fr3_impedance", "--franka", "127.0.0.1"], "franky", "opspace[franka]"),
])
def test_a_feature_without_its_extra_names_it_in_one_line(monkeypatch, capsys, tmp_path,
                                                          argv, blocked, extra):
    monkeypatch.setitem(sys.modules, blocked, None)  # `import blocked` raises ImportError
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and extra in err[0], err


def test_the_extension_runs_with_the_pinocchio_it_was_built_against():
    """The runtime's Pinocchio is the build's (pyproject pins both); a mismatch is one line
    naming the version to install."""
    import pinocchio

    from opspace.core import native

    assert str(native._native.PINOCCHIO_VERSION) == pinocchio.__version__
    native.check_pinocchio("4.1.0", "4.1.0")
    with pytest.raises(native.PinocchioMismatch, match=r"pip install pin==4\.1\.0"):
        native.check_pinocchio("4.1.0", "3.7.0")
