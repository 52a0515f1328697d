"""The dynamics identification's parts (opspace.studies.dynamics_id, opspace.studies.excitation,
opspace.core.identified_model), each against an independent reference: the plant's friction
model, Pinocchio's inverse dynamics and mass matrix, the planar arm's closed-form base
parameters, exact recovery from noise-free data, the intervals' coverage over seeds."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from opspace.core.errors import ScenarioError
from opspace.core.identified_model import IdentifiedModel, read
from opspace.robots import ROBOTS, load_robot
from opspace.studies.dynamics_id import (
    DynamicsRegressor,
    base_parameters,
    consistency,
    consistent_parameters,
    estimate,
    pseudo_inertia,
)
from opspace.studies.excitation import (
    ExcitationLimits,
    FourierExcitation,
    design_excitation,
    violation,
)


def _truth(name="yumi_left", armature=True):
    """A robot with friction and (optionally) armature: the truth of the synthetic data."""
    r = load_robot(name)
    fr = ROBOTS[name].friction
    if fr is not None:
        r = r.replace(friction=fr)
    if armature:
        r = r.replace(armature=np.linspace(0.05, 0.01, r.n))
    return r


def _states(r, m, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(r.q_min, r.q_max, size=(m, r.n))
    qd = rng.uniform(-1, 1, size=(m, r.n)) * r.qd_max * 0.5
    qd[: m // 4] *= 0.005  # some inside the friction's linear band
    qdd = rng.normal(scale=3.0, size=(m, r.n))
    return q, qd, qdd


def _torque(r, q, qd, qdd):
    """The model's own torque: B qdd (Pinocchio's CRBA, the armature on its diagonal) plus
    N (Pinocchio's nonlinear effects) plus the plant's friction model."""
    out = []
    for a, b, c in zip(q, qd, qdd, strict=True):
        out.append(r.mass_matrix(a) @ c + r.nonlinear_effects(a, b) + r.friction_torque(a, b))
    return np.array(out)


def test_friction_columns_reproduce_the_plants_friction_model():
    r = _truth()
    reg = DynamicsRegressor(r)
    q, qd, _ = _states(r, 200, 1)
    fb = reg.friction_basis(qd)  # (m, n, 3)
    fr = r.friction_params
    levels = np.stack([fr.tc, fr.ts, fr.kv], axis=1)  # (n, 3)
    got = np.einsum("mnk,nk->mn", fb, levels)
    want = np.array([r.friction.torque(a, b) for a, b in zip(q, qd, strict=True)])
    assert np.abs(got - want).max() < 1e-12


@pytest.mark.parametrize("name", ["yumi_left", "panda", "planar2"])
def test_regressor_times_parameters_is_the_models_torque(name):
    r = _truth(name)
    reg = DynamicsRegressor(r)
    q, qd, qdd = _states(r, 30, 2)
    Y = reg.rows(q, qd, qdd)
    got = Y @ reg.parameters(r)
    want = _torque(r, q, qd, qdd)
    assert np.abs(got - want).max() < 1e-9 * max(1.0, np.abs(want).max())


@pytest.mark.parametrize("name", ["yumi_left", "panda", "planar2"])
def test_base_parameters_reproduce_every_torque(name):
    """``Y pi = Y_b beta`` at states the base parameters were not derived from, for random
    parameter vectors (so not only for the robot's own)."""
    r = _truth(name)
    reg = DynamicsRegressor(r)
    bp = base_parameters(reg, r.q_min, r.q_max, r.qd_max, seed=0)
    q, qd, qdd = _states(r, 40, 7)
    Y = reg.stacked(q, qd, qdd)
    rng = np.random.default_rng(3)
    for _ in range(3):
        pi = rng.normal(size=reg.p)
        assert np.allclose(Y @ pi, bp.columns(Y) @ bp.of(pi), rtol=0, atol=1e-9 *
                           np.abs(Y @ pi).max())
    Yb = bp.columns(Y)
    # and no fewer would do (rank of the column-normalised base regressor)
    assert np.linalg.matrix_rank(Yb / np.linalg.norm(Yb, axis=0)) == bp.r


def test_planar_arm_has_the_closed_form_number_of_base_parameters():
    """A 2R arm with parallel joint axes: its rigid bodies have 6 base parameters (the
    first body's inertia about the axis with the second's mass at the link length, the two
    first moments in the plane of each body, the second body's inertia about its axis:
    Khalil & Dombre, 2002, ch. 14) - and the armature adds one (the second joint's; the
    first merges into the first body's inertia about the same axis), friction 3 per joint."""
    r = _truth("planar2")
    reg = DynamicsRegressor(r)
    bp = base_parameters(reg, r.q_min, r.q_max, r.qd_max, seed=0)
    rigid_and_armature = sum(1 for i in bp.independent if i < reg.friction.start)
    assert rigid_and_armature == 6 + 1
    assert bp.r == 6 + 1 + 3 * 2


def _fourier_samples(r, seed=0, m=300, period=8.0):
    rng = np.random.default_rng(seed)
    L = 4
    x = rng.normal(size=2 * r.n * (L - 1)) * 0.15
    exc = FourierExcitation.from_free(x, np.clip(np.zeros(r.n), r.q_min, r.q_max), L, period)
    t = np.linspace(0, period, m, endpoint=False)
    return exc.sample(t)


def test_noise_free_data_give_the_base_parameters_exactly():
    """The regressor route on exact data: the estimate is the truth's base parameters to
    ~1e-8, and the consistent model predicts the truth's torque at new states."""
    truth = _truth()
    prior = truth.perturbed(mass_scale=0.8).replace(armature=np.zeros(truth.n),
                                                    friction=truth.friction_params.scaled(0.7))
    reg = DynamicsRegressor(prior)
    bp = base_parameters(reg, prior.q_min, prior.q_max, prior.qd_max)
    q, qd, qdd = _fourier_samples(truth)
    tau = _torque(truth, q, qd, qdd)
    est = estimate(bp.columns(reg.rows(q, qd, qdd)).reshape(-1, bp.r), tau.ravel(), truth.n)
    beta_true = bp.of(reg.parameters(truth))
    assert np.abs(est.beta - beta_true).max() <= 1e-8 * np.abs(beta_true).max()
    proj = consistent_parameters(reg, bp, est.beta, reg.parameters(prior), std=est.std)
    assert proj.consistency.ok
    ident = reg.model_of(prior, proj.pi)
    q2, qd2, qdd2 = _states(truth, 20, 11)
    want = _torque(truth, q2, qd2, qdd2)
    got = _torque(ident, q2, qd2, qdd2)
    assert np.abs(got - want).max() <= 1e-7 * np.abs(want).max()


def test_intervals_cover_the_truth_as_stated_over_seeds():
    """Torque-sensor noise (white, per joint its own std): over 60 seeds, the 99 % intervals
    hold the truth's base parameters on >= 95 % of the (seed, parameter) pairs, and the
    intervals are not wider than stated: the 1-sigma ones hold 55-80 % (68 % stated)."""
    truth = _truth()
    reg = DynamicsRegressor(truth)
    bp = base_parameters(reg, truth.q_min, truth.q_max, truth.qd_max)
    q, qd, qdd = _fourier_samples(truth, m=400)
    A = bp.columns(reg.rows(q, qd, qdd)).reshape(-1, bp.r)
    tau = _torque(truth, q, qd, qdd)
    beta_true = bp.of(reg.parameters(truth))
    sig = np.linspace(0.02, 0.08, truth.n)
    inside99, inside1s = [], []
    for seed in range(60):
        noisy = tau + np.random.default_rng(seed).normal(size=tau.shape) * sig
        est = estimate(A, noisy.ravel(), truth.n)
        lo, hi = est.interval(0.99)
        inside99.append((lo <= beta_true) & (beta_true <= hi))
        inside1s.append(np.abs(est.beta - beta_true) <= est.std)
        assert np.allclose(est.sigma, sig, rtol=0.25)  # the weights' noise levels found
    assert np.mean(inside99) >= 0.95
    assert 0.55 <= np.mean(inside1s) <= 0.80


def test_consistency_of_bodies():
    """The pseudo-inertia test: a point mass and a solid box are consistent; a negative
    mass, and an inertia breaking the triangle inequality, are not."""
    box = pin.Inertia.FromBox(2.0, 0.1, 0.2, 0.3).toDynamicParameters()
    assert np.linalg.eigvalsh(pseudo_inertia(box))[0] > 0
    bad_mass = box.copy()
    bad_mass[0] = -1.0
    assert np.linalg.eigvalsh(pseudo_inertia(bad_mass))[0] < 0
    bad_tri = box.copy()
    bad_tri[4], bad_tri[6], bad_tri[9] = 1.0, 0.1, 0.1  # Ixx > Iyy + Izz
    assert np.linalg.eigvalsh(pseudo_inertia(bad_tri))[0] < 0


def test_projection_of_a_noisy_estimate_is_physical():
    """A short noisy record leaves some base parameters where no body can be: the
    projection still returns consistent parameters close to the estimate (within a few of
    its standard deviations)."""
    truth = _truth()
    prior = truth.perturbed(mass_scale=1.1).replace(armature=np.zeros(truth.n))
    reg = DynamicsRegressor(prior)
    bp = base_parameters(reg, prior.q_min, prior.q_max, prior.qd_max)
    q, qd, qdd = _fourier_samples(truth, m=60)
    tau = _torque(truth, q, qd, qdd) + np.random.default_rng(0).normal(size=(60, 7)) * 0.3
    est = estimate(bp.columns(reg.rows(q, qd, qdd)).reshape(-1, bp.r), tau.ravel(), 7)
    proj = consistent_parameters(reg, bp, est.beta, reg.parameters(prior), std=est.std)
    assert proj.consistency.ok
    assert np.all(consistency(reg, proj.pi).body_min_eig > 0)
    assert np.median(np.abs(proj.beta_residual) / est.std) < 3.0


def test_fourier_excitation_starts_at_rest_and_its_derivatives_are_its_own():
    rng = np.random.default_rng(0)
    q0 = np.array([0.1, -0.2, 0.3])
    exc = FourierExcitation.from_free(rng.normal(size=2 * 3 * 4), q0, 5, 6.0)
    q, qd, qdd = exc.sample([0.0])
    assert np.allclose(q[0], q0, atol=1e-14) and np.allclose(qd[0], 0, atol=1e-14)
    assert np.allclose(qdd[0], 0, atol=1e-12)
    t = np.linspace(0.3, 5.7, 50)
    h = 1e-5
    qp, qdp, _ = exc.sample(t + h)
    qm, qdm, _ = exc.sample(t - h)
    q, qd, qdd = exc.sample(t)
    assert np.allclose((qp - qm) / (2 * h), qd, atol=1e-7)
    assert np.allclose((qdp - qdm) / (2 * h), qdd, atol=1e-6)
    q6, _, _ = exc.sample(t + 6.0)
    assert np.allclose(q6, q, atol=1e-12)  # periodic
    assert np.allclose(FourierExcitation.from_free(exc.free(), q0, 5, 6.0).a, exc.a)


def test_the_designed_excitation_is_better_conditioned_and_within_its_limits():
    r = _truth("planar2", armature=False)
    reg = DynamicsRegressor(r)
    bp = base_parameters(reg, r.q_min, r.q_max, r.qd_max)
    lim = ExcitationLimits(q_min=r.q_min + 0.2, q_max=r.q_max - 0.2, qd_max=0.5 * r.qd_max,
                           tau_max=0.5 * r.effort_max)

    def cond(q, qd, qdd):
        return np.linalg.cond(bp.columns(reg.stacked(q, qd, qdd)))

    def torque(q, qd, qdd):
        return np.array([r.inverse_dynamics(a, b, c) for a, b, c in zip(q, qd, qdd,
                                                                         strict=True)])

    one = design_excitation(np.zeros(2), lim, cond, torque, harmonics=3, period=5.0,
                            starts=1, max_iter=0)
    best = design_excitation(np.zeros(2), lim, cond, torque, harmonics=3, period=5.0,
                             starts=2, max_iter=40)
    assert best.feasible
    assert best.condition < one.condition
    t = np.linspace(0, 5.0, 2000)
    assert np.max(violation(best.excitation, lim, t, torque)) <= 0.02


def test_model_file_round_trip(tmp_path):
    truth = _truth()
    reg = DynamicsRegressor(truth)
    pi = reg.parameters(truth)
    ident = IdentifiedModel(robot="yumi_left", joints=truth.joint_names,
                            bodies=pi[reg.rigid].reshape(-1, 10), armature=truth.armature,
                            friction=truth.friction_params)
    path = ident.write(tmp_path / "model.toml", header="a test")
    back = read(path).apply(load_robot("yumi_left"))
    q, qd, qdd = _states(truth, 5, 4)
    assert np.allclose(_torque(back, q, qd, qdd), _torque(truth, q, qd, qdd), atol=1e-12)


def test_model_file_errors_name_the_field(tmp_path):
    with pytest.raises(ScenarioError, match="model.file"):
        read(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text('format = "something else"\n')
    with pytest.raises(ScenarioError, match="format"):
        read(bad)
