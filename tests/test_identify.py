"""Impedance identification (:mod:`opspace.sim.identify`, the run
:mod:`opspace.studies.impedance_study`) against independent references: the ideal impedance
model's exact response, where the answer is known, and a controller run whose applied wrench is
known, against the impedance asked."""

from __future__ import annotations

import json

import numpy as np
import pytest

from opspace.cli.common import OneLineErrorParser
from opspace.cli.identify import add_parser, cmd_identify
from opspace.core.errors import OpspaceError
from opspace.core.impedance import ImpedanceModel, ideal_response
from opspace.sim.identify import StepExcitation, fit_axis
from opspace.sim.metrics import compute_metrics
from opspace.studies.impedance_study import identify

# an impedance with three distinct coefficients (a swapped or mis-scaled one shows)
M_, D_, K_, XD = 2.0, 15.0, 60.0, 0.3


def synthetic(Ts: float, exc: StepExcitation, x0: float = 0.25):
    """The ideal model's response (DOP853, rtol 1e-10) to ``exc`` on a grid of ``Ts``."""
    imp = ImpedanceModel(M=np.array([M_]), D=np.array([D_]), K=np.array([K_]),
                         forcing=lambda t: K_ * XD + exc(t)[:1], coordinate="task",
                         idx=np.array([0]))
    t = np.arange(0.0, exc.duration, Ts)
    x, _ = ideal_response(imp, np.array([x0]), np.zeros(1), t)
    h = np.array([exc(tt)[0] for tt in t])
    return t, x[:, 0], h


@pytest.mark.parametrize("Ts", [1e-3, 4e-3])
def test_the_fit_recovers_the_ideal_model_exactly(Ts):
    # from an initial offset (a free response) and a force pulse with edges over 20 samples:
    # the integrated equation is exact up to the trapezoidal rule and central differences,
    # O((w Ts)^2) with the model's fastest pole w = 6.7 1/s (and the ramps' local error,
    # which cancels over each whole edge): far below 1e-3 at both periods
    exc = StepExcitation([0], np.array([3.0]), t_first=0.2, hold=1.0, rise=20 * Ts)
    t, x, h = synthetic(Ts, exc)
    c, x_e, r2, _ = fit_axis(t, x, h, XD)  # the target given
    np.testing.assert_allclose(c, [K_, D_, M_], rtol=1e-3)
    assert x_e is None and r2 > 1 - 1e-6
    c, x_e, r2, _ = fit_axis(t, x, h)  # the rest position fitted too: K x_e to 1e-3 as well
    np.testing.assert_allclose(c, [K_, D_, M_], rtol=1e-3)
    assert abs(x_e - XD) <= 1e-3 * XD and r2 > 1 - 1e-6


def test_a_wrong_target_or_a_sign_error_would_show():
    # the fit is not just a curve fit: with the target off by 1 cm the static balance
    # K (x - x_d) = h cannot hold, and K moves by far more than the 1e-3 above
    exc = StepExcitation([0], np.array([3.0]), t_first=0.2, hold=1.0, rise=0.02)
    t, x, h = synthetic(1e-3, exc)
    c, _, _, _ = fit_axis(t, x, h, XD + 0.01)
    assert abs(c[0] / K_ - 1) > 0.01
    # and the force's sign flipped: no positive stiffness explains the response
    c, _, _, _ = fit_axis(t, x, -h)
    assert not np.all(c > 0) or abs(c[0] / K_ - 1) > 0.5


def test_the_pulses_act_one_axis_at_a_time():
    exc = StepExcitation([0, 2], np.array([4.0, -3.0]), t_first=0.1, hold=0.5, rise=0.02)
    assert exc.duration == pytest.approx(2.1)
    np.testing.assert_allclose(exc(0.05), 0.0)
    np.testing.assert_allclose(exc(0.35), [4.0, 0, 0, 0, 0, 0])  # x on
    np.testing.assert_allclose(exc(0.85), 0.0)  # x released
    np.testing.assert_allclose(exc(1.35), [0, 0, -3.0, 0, 0, 0])  # z on
    np.testing.assert_allclose(exc(2.05), 0.0)


@pytest.fixture(scope="module")
def uncertain_x():
    """impedance_wrench as shipped (N_hat = 0.9 N, saturation SMC, the exact wrench
    measured), a 10 N pulse on x (K^-1 h = 5 cm), from 0.68 s (4 time constants), each
    phase as long."""
    return identify("impedance_wrench", axes=["x"])


def test_the_identified_stiffness_and_damping_are_the_ones_asked(uncertain_x):
    (f,) = uncertain_x.fits
    assert f.asked == {"K": 200.0, "D": 40.0, "M": 1.0}
    # within 5 %: the bound for "the impedance is shaped"; M, the least excited,
    # is checked on the exact model below
    assert abs(f.relative_error["K"]) <= 0.05
    assert abs(f.relative_error["D"]) <= 0.05
    # the measured response is the asked model's (the run applied the force: it moved)
    x = uncertain_x.x[:, 0]
    assert x.max() - x.min() > 0.5 * 10.0 / 200.0
    assert uncertain_x.fit_ideal[0] >= 0.95  # 1 - relative misfit; 5 %, the same bound
    # model-free: the known force over the displacement it caused by the end of the hold,
    # against the same ratio of the asked model's response (not quite settled): 5 %
    assert abs(uncertain_x.secant[0] / uncertain_x.secant_ideal[0] - 1) <= 0.05


def test_with_an_exact_model_the_mass_is_the_one_asked_too():
    ident = identify("impedance_wrench", ["model.n_scale=1.0"], axes=["z"],
                     amplitude=[4.0])
    (f,) = ident.fits
    # the required 5 % on every coefficient, with the controller's model exact
    assert max(abs(v) for v in f.relative_error.values()) <= 0.05


def test_the_metric_fits_the_runs_own_wrench(uncertain_x):
    m = compute_metrics(uncertain_x.result)["identified_impedance"]
    (a,) = m["axes"]  # only x had a force
    assert a["axis"] == "x" and a["asked"]["K"] == 200.0
    # over the whole run (the arm at rest at its target before the pulse): the required 5 %
    assert abs(a["relative_error"]["K"]) <= 0.05
    assert abs(a["target_m"] - uncertain_x.fits[0].target) < 1e-12


def test_no_metric_without_a_force():
    from opspace.sim.simulate import run_scenario

    res, _ = run_scenario("impedance_wrench", ["duration=0.05", "plant.wrench.value=0.0"])
    assert "identified_impedance" not in res.meta["metrics"]


def _args(argv):
    p = OneLineErrorParser(prog="opspace")
    sub = p.add_subparsers(dest="command")
    add_parser(sub)
    return p.parse_args(["identify", *argv])


def test_the_cli_prints_and_writes_the_table(tmp_path, capsys):
    a = _args(["impedance_wrench", "--axes", "y", "--hold", "0.3", "--out", str(tmp_path),
               "--quiet"])
    assert cmd_identify(a) == 0
    out = capsys.readouterr().out
    assert "identified" in out and "asked" in out
    data = json.loads((tmp_path / "identify.json").read_text())
    (ax,) = data["axes"]
    assert ax["axis"] == "y" and ax["asked"]["K"] == 200.0
    assert (tmp_path / "identify.png").stat().st_size > 0


@pytest.mark.parametrize("argv, field", [
    (["impedance_wrench", "--axes", "q"], "--axes"),
    (["impedance_wrench", "--axes", "x,x"], "--axes"),
    (["impedance_wrench", "--amplitude", "abc"], "--amplitude"),
    (["impedance_wrench", "--amplitude", "1,2"], "--amplitude"),  # 3 axes
    (["fig2_4a_id_exact"], "controller.type"),  # a joint-space controller
    (["impedance_wrench", "--set", "controller.K=-1"], "controller.K"),
])
def test_bad_input_is_one_line_naming_the_field(argv, field, tmp_path):
    a = _args([*argv, "--out", str(tmp_path / "o"), "--no-plots", "--quiet"])
    with pytest.raises(OpspaceError) as e:
        cmd_identify(a)
    msg = str(e.value)
    assert "\n" not in msg and field in msg
    assert not (tmp_path / "o").exists()  # nothing written


def test_a_bad_option_value_is_a_usage_error():
    with pytest.raises(OpspaceError) as e:
        _args(["--hold", "-1"])
    assert "\n" not in str(e.value) and "--hold" in str(e.value)


@pytest.mark.slow
def test_on_the_mujoco_plant_the_pulses_act_and_the_stiffness_is_the_one_asked():
    # the other engine reads plant.wrench through xfrc_applied: the pulse must move the arm
    # (half its K^-1 h at least) and the stiffness must be the asked one to the required 5 %
    ident = identify("impedance_wrench", ["plant.engine='mujoco'"], axes=["x"], hold=0.4)
    (f,) = ident.fits
    x = ident.x[:, 0]
    assert x.max() - x.min() > 0.5 * 10.0 / 200.0
    assert abs(f.relative_error["K"]) <= 0.05


@pytest.mark.slow
def test_without_the_wrench_measured_the_smc_rejects_the_force():
    # plant.measurement.wrench = none: the force is an unknown disturbance that the sliding
    # mode rejects, so the arm yields far less than K^-1 h: an apparent stiffness (force
    # over displacement) above 5 times the one asked (measured: about 20 times)
    ident = identify("impedance_wrench", ["plant.measurement.wrench='none'"], axes=["x"],
                     hold=0.4)
    assert ident.secant[0] > 5 * 200.0



def test_a_run_too_short_for_the_fit_keeps_its_metrics():
    """13 steps of a 3rd-order run with a force: too few samples for its 5 coefficients; the
    fit is left out, the metrics (and the verdict) are there (once a ValueError lost them)."""
    from opspace.sim.simulate import run_scenario

    res, _ = run_scenario("fig5_13_smpc3", ["duration=0.013",
                                            "plant.wrench.value=[1.0, 0, 0, 0, 0, 0]"])
    m = res.meta["metrics"]
    assert "verdict" in m and "identified_impedance" not in m


def test_a_failed_identification_run_is_kept_and_exits_1(tmp_path, capsys, monkeypatch):
    """A run that fails (here: made to report a divergence) is not bad input: its result is
    saved in OUT and the exit code is 1, with one line on stderr."""
    import opspace.studies.impedance_study as study

    real = study.simulate

    def failing(*args, **kwargs):
        res = real(*args, **kwargs)
        res.meta.update(success=False, message="plant state diverged at t = 0.1 s")
        return res

    monkeypatch.setattr(study, "simulate", failing)  # the run's simulate
    a = _args(["impedance_wrench", "--axes", "y", "--hold", "0.2", "--out", str(tmp_path),
               "--quiet", "--no-plots"])
    assert cmd_identify(a) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "diverged" in err
    assert (tmp_path / "result.npz").is_file() and not (tmp_path / "identify.json").exists()
