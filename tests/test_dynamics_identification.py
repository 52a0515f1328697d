"""The identification procedure end to end (opspace.studies.dynamics_study, `opspace
identify-dynamics`): on the own plant the identified gravity torque is the truth's to 0.5 %
(noise-free) and inside its interval (encoder noise), the model predicts the torque of a
motion it never saw as well as the truth does, and the momentum observer on it reveals the
stiffness asked where the prior's 10 % model error does not."""

from __future__ import annotations

import json

import numpy as np
import pytest

from opspace.cli.commands import main
from opspace.core.identified_model import read
from opspace.sim.scenario import load_scenario
from opspace.studies.dynamics_study import LEVEL, identify_dynamics
from opspace.studies.observer_study import step_run

#: the issue's own bound on the identified gravity torque from noise-free data (RMS relative)
GRAVITY_BOUND = 0.005
#: the observer's revealed stiffness with the identified model: within 5 % of the asked
STIFFNESS_BOUND = 0.05
#: a realistic encoder's noise [rad] (a 19-bit encoder's step is 1.2e-5 rad)
ENCODER_NOISE = 1e-5


@pytest.fixture(scope="module")
def yumi(tmp_path_factory):
    ident = identify_dynamics("yumi_left")
    path = ident.model_file().write(tmp_path_factory.mktemp("ident") / "model.toml")
    return ident, path


def test_noise_free_gravity_is_the_truths(yumi):
    ident, _ = yumi
    assert ident.design.feasible
    assert ident.gravity_error is not None and ident.gravity_error <= GRAVITY_BOUND
    assert ident.projection.consistency.ok


def test_the_identified_model_predicts_an_unseen_motion(yumi):
    """On the validation motion (never fitted) the identified model's torque error is the
    truth's own (what the data's processing leaves) to 10 % + 1 mN m per joint, and below the
    prior's on every joint."""
    ident, _ = yumi
    rid, rpr, rtr = ident.rms["identified"], ident.rms["prior"], ident.rms["truth"]
    assert np.all(rid <= 1.1 * rtr + 1e-3), (rid, rtr)
    assert np.all(rid < rpr), (rid, rpr)


def test_noisy_encoder_gravity_within_its_interval():
    ident = identify_dynamics("yumi_left", [f"plant.measurement.noise_q={ENCODER_NOISE}"])
    assert ident.gravity_in_interval is not None
    # the 99 % intervals of the gravity torque hold the truth's on >= 95 % of the
    # validation motion's (sample, joint) pairs
    assert LEVEL == 0.99 and ident.gravity_in_interval >= 0.95
    assert ident.gravity_error <= GRAVITY_BOUND


def test_observer_stiffness_with_the_identified_model(yumi):
    """The observer study's step (K = 8 N/m, the reference controller, its wrench from the
    momentum observer): with the prior's 10 % error the revealed stiffness is far off on
    some axis; on the identified model it is within 5 % on every axis."""
    _, path = yumi
    prior = step_run("model_error", "observer")
    ident = step_run("model_error", "observer",
                     extra=(f"model.file='{path}'", "model.n_scale=1.0"))
    assert np.max(np.abs(np.asarray(prior.k_ratio) - 1.0)) > STIFFNESS_BOUND
    assert np.all(np.abs(np.asarray(ident.k_ratio) - 1.0) <= STIFFNESS_BOUND), ident.k_ratio
    assert ident.verdict == "ok"


def test_scenario_model_file_is_the_belief(yumi):
    ident, path = yumi
    sc = load_scenario("yumi_f2_smpc_fl", [f"model.file='{path}'", "model.n_scale=1.0",
                                           "model.friction_scale=1.0",
                                           "model.friction='identified'"])
    built = sc.build()
    q = np.asarray(sc.data["robot"]["q0"])
    assert np.allclose(built.belief.gravity(q), ident.identified.gravity(q), atol=1e-12)
    assert built.belief.friction_params.source.startswith("identified")
    assert np.allclose(built.belief.friction_params.tc, read(path).friction.tc)


@pytest.mark.parametrize("args, field", [
    (["model.friction='identified'"], "model.friction"),
    (["model.file='no/such/model.toml'"], "model.file"),
])
def test_model_file_errors_are_one_line(args, field, capsys):
    code = main(["run", "yumi_f2_smpc_fl", "--duration", "0.01",
                 *[x for a in args for x in ("--set", a)]])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and field in err


def test_cli_on_the_panda_writes_the_model_table_and_plot(tmp_path, capsys):
    """The command as a user runs it (short excitation), on the Panda (no friction model)."""
    out = tmp_path / "out"
    code = main(["identify-dynamics", "panda", "--out", str(out), "--harmonics", "3",
                 "--period", "6", "--periods", "1", "--quiet"])
    text = capsys.readouterr().out
    assert code == 0
    assert "condition number" in text and "panda_joint7" in text
    for f in ("model.toml", "identification.json", "validation.png"):
        assert (out / f).is_file()
    doc = json.loads((out / "identification.json").read_text())
    assert doc["excitation"]["condition_number"] > 1
    assert doc["consistency"]["ok"]
    model = read(out / "model.toml")
    assert model.joints == doc["joints"]


@pytest.mark.parametrize("args, word", [
    (["--harmonics", "1"], "--harmonics"),
    (["--speed", "2"], "--speed"),
    (["--set", "plant.delay=-1"], "plant.delay"),
])
def test_cli_bad_input_is_one_line(args, word, tmp_path, capsys):
    code = main(["identify-dynamics", "yumi_left", "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and word in err
    assert not (tmp_path / "o").exists()
