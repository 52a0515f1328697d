"""The impedance shaped with the observer's wrench, against independent
references: the phantom-force closed form (:func:`opspace.studies.observer_study.phantom_stiffness`)
against the momentum observer's own residual at rest; the stiffness a force step reveals on
the default controller against the ideal impedance model's response to the same step."""

from __future__ import annotations

import numpy as np
import pytest

from opspace.control.momentum_observer import MomentumObserver
from opspace.control.observed_wrench import ObservedWrench
from opspace.control.opspace_smpc import OpSpaceSMPC
from opspace.sim.scenario import REFERENCE_SCENARIO, load_scenario
from opspace.studies.observer_study import (
    CONDITIONS,
    STEP,
    STUDY_Q0,
    T_STEP,
    observer_static_wrench,
    overrides,
    phantom_stiffness,
    step_run,
    study_position,
)

TS = 1e-3


@pytest.fixture(scope="module")
def models():
    """(truth, belief) of the default scenario without friction: ``N_hat = 0.9 N``."""
    b = load_scenario(REFERENCE_SCENARIO, overrides("model_error", "observer")).build()
    return b.truth, b.belief


def observer_at_rest(truth, belief, q, seconds=0.5):
    """The momentum observer on ``belief`` after ``seconds`` at rest at ``q``, given the
    torque that holds the truth there (its gravity)."""
    obs = MomentumObserver(belief, K_O=50.0, friction=False)
    qd = np.zeros(belief.n)
    obs.reset(q, qd)
    tau = truth.gravity(q)
    for _ in range(int(seconds / TS)):
        obs.update(q, qd, tau, TS)
    return obs


def test_the_observer_at_rest_reports_the_static_wrench_of_the_closed_form(models):
    truth, belief = models
    q = np.asarray(STUDY_Q0)
    obs = observer_at_rest(truth, belief, q)
    # 0.5 s at K_O = 50 1/s: the residual's lag has decayed to e^-25 of its step
    ref = observer_static_wrench(truth, belief, q)
    assert np.abs(obs.wrench(q) - ref).max() <= 1e-6 * np.abs(ref).max()
    # and it is not zero: 10 % of the gravity torque, the model's error
    assert np.abs(obs.r + 0.1 * truth.gravity(q)).max() <= 1e-6 * np.abs(truth.gravity(q)).max()


def test_the_phantom_stiffness_is_the_observers_own_wrench_change_along_the_motion(models):
    truth, belief = models
    q = np.asarray(STUDY_Q0)
    K_ph = phantom_stiffness(truth, belief, q)
    Jp = np.linalg.pinv(belief.kinematics(q).J)
    h0 = observer_at_rest(truth, belief, q).wrench(q)[:3]
    dx = 1e-3  # [m] per axis: the gravity torque is smooth; its curvature over 1 mm is ~1e-3
    for i in range(3):
        qi = q + Jp[:, i] * dx  # the hand moved by dx along axis i, its orientation kept
        dh = observer_at_rest(truth, belief, qi).wrench(qi)[:3] - h0
        # the observer, simulated, against the closed form's linearisation: 2 % of the
        # column (the second-order term over 1 mm and the observer's e^-25 lag)
        assert np.abs(-dh / dx - K_ph[:, i]).max() <= 0.02 * np.abs(K_ph[:, i]).max()


def test_the_phantom_stiffness_is_proportional_to_the_model_error(models):
    truth, _ = models
    q = np.asarray(STUDY_Q0)
    assert np.abs(phantom_stiffness(truth, truth, q)).max() == 0.0  # an exact model
    k10 = phantom_stiffness(truth, truth.perturbed(n_scale=0.9), q)
    k5 = phantom_stiffness(truth, truth.perturbed(n_scale=0.95), q)
    # linear in (1 - rho): h_ph = J^+T (1 - rho) (g(q_b) - g(q)); up to the differences'
    # round-off (eps = 1e-6 on a ~1e-1 wrench: ~1e-9 relative, 1e-6 leaves room)
    assert np.abs(k10 - 2.0 * k5).max() <= 1e-6 * np.abs(k10).max()
    # at the study pose the default's 10 % model error makes z softer by more than the
    # K = 8 N/m asked: K + K_ph has a negative eigenvalue (why the run is lost)
    assert np.linalg.eigvalsh(8.0 * np.eye(3) + 0.5 * (k10 + k10.T)).min() < 0.0


def test_the_study_runs_the_default_controller_at_the_study_pose():
    b = load_scenario(REFERENCE_SCENARIO, overrides("model_error", "observer")).build()
    assert isinstance(b.controller, ObservedWrench)
    inner = b.controller.inner
    assert isinstance(inner, OpSpaceSMPC) and inner.channel is not None  # FL through F1
    assert np.allclose(inner.K, 8.0) and np.allclose(inner.D, 10.0)
    assert np.allclose(inner.x_d, study_position(), atol=1e-12)
    assert b.belief.n_scale == pytest.approx(0.9) and b.plant.delay.d == 0
    assert np.allclose(b.plant.wrench.value[:3], STEP)
    with pytest.raises(ValueError, match="condition = 'nope'"):
        overrides("nope", "observer")
    with pytest.raises(ValueError, match="rows = 'moment'"):
        ObservedWrench(inner, rows="moment")
    assert set(CONDITIONS) == {"exact", "model_error", "friction", "delay", "default"}


def test_a_unit_dc_filter_model_passes_a_held_torque_and_the_f1_model_does_not():
    b = load_scenario(REFERENCE_SCENARIO, overrides("exact", "observer")).build()
    F1 = b.controller.filter_model
    tau = np.linspace(-3.0, 3.0, 7)
    for dc, expected in (("model", 74.93 / 72.9), ("unit", 1.0)):
        ow = ObservedWrench(b.controller.inner, delay=0, filter_model=F1, filter_dc=dc)
        ow.applied.filter.reset(np.zeros(7))
        for _ in range(500):  # 0.5 s: F1's pole 72.9 1/s has decayed to e^-36
            ow.applied.filter.push(tau)
        assert np.allclose(ow.applied.filter.x3_now, expected * tau, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="filter_dc = 'half'"):
        ObservedWrench(b.controller.inner, filter_model=F1, filter_dc="half")


def test_with_an_exact_model_the_observer_follows_the_ideal_step_response_on_the_default():
    # the default controller, 1 s after the step: the response with the observer's wrench
    # against the ideal impedance's response to the same step (the observer's filter model
    # at unit DC gain)
    run = step_run("exact", "observer", duration=T_STEP + 1.0)
    t, dx, dx_ideal = np.asarray(run.t), np.asarray(run.dx), np.asarray(run.dx_ideal)
    after = t > 0.0
    assert after.sum() >= 40  # the second after the step is there (20 ms apart)
    # the required 5 %, of each axis's steady displacement h / K (measured 1.6 %: the
    # observer's 20 ms lag; the exact sensor 0.4 %)
    h_over_k = np.abs(np.asarray(STEP) / 8.0)
    assert np.all(np.abs(dx[after] - dx_ideal[after]).max(axis=0) <= 0.05 * h_over_k)


def test_with_an_exact_model_the_observer_reveals_the_stiffness_asked_on_the_default():
    # the observer's filter model at unit DC gain ("observer"): the plant's F2 passes a
    # held torque as it is
    run = step_run("exact", "observer")
    assert run.verdict == "ok"
    # the required bound: the revealed stiffness within 5 % of the one asked, per axis,
    # against the ideal impedance's response to the same step at the same time
    assert np.abs(np.asarray(run.k_ratio) - 1.0).max() <= 0.05


@pytest.mark.slow
def test_with_the_default_model_error_the_observer_loses_the_soft_impedance():
    # partly: the required 5 % does not hold with N_hat = 0.9 N on K = 8 N/m. The claim this
    # project makes instead is the closed form's: K + K_ph has a negative eigenvalue at the
    # study pose (test above), so the hand runs away under the phantom force. Asserted: the
    # run is not "ok" and the hand has left the impedance's ideal response by more than the
    # whole step's displacement.
    run = step_run("model_error", "observer")
    assert run.verdict != "ok"
    dx, dx_ideal = np.asarray(run.dx), np.asarray(run.dx_ideal)
    assert np.abs(dx - dx_ideal).max() > np.abs(np.asarray(STEP) / 8.0).max()
