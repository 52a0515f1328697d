"""Feedback linearisation of robot + first-order torque filter (thesis 5.11-5.14)
against independent references: finite differences in time, the true ODE's flow, the
classical Lie-derivative law on the 2-DOF arm's closed forms.

Tolerances. The references are fourth-order central differences
``(-f(2h) + 8 f(h) - 8 f(-h) + f(-2h)) / 12h`` with ``h = 1e-5`` s: truncation ``O(h^4)``
(negligible), rounding ``~ macheps |f| / h ~ 1e-11 |f|``, times ``cond(B) ~ 4e3`` on the YuMi
where ``f`` involves ``B^-1``. Errors are measured relative to the largest component of the
compared vector; measured on these seeds: <= 3e-9 for everything exact (the analytic method,
the model's rate methods, the numerical method without friction). Tolerance there: 1e-7
(30x margin, yet 1e6 times below a 10% model error).

The numerical method's own central difference (``eps = 1e-6`` s) has an ``O(eps^2)``
truncation error, largest on the friction's Stribeck curve (third derivative ``a^3 (ts -
tc) exp(-a |qd|) qdd^3``): on the YuMi's joint 7 at ``qd = -0.04`` rad/s, ``qdd = 8`` rad/s^2
it is 1.8e-7 N m/s in the rate terms (5e-9 relative), which the wrist's ``1.2e-4 kg m^2``
inertia turns into 1.5e-3 rad/s^3 of jerk, 2.6e-5 of ``|v| = 50``. Tolerance for that case:
1e-4 in jerk; in the rate terms (torque units) 1e-7 holds for every case.
Equations: docs/equations.md §11.2.
"""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from opspace.control.feedback_linearization import METHODS, FeedbackLinearization
from opspace.robots import load_robot, planar2

ALPHA, BETA = 74.93, 72.9  # the thesis's F1(s) = 74.93 / (s + 72.9)
H = 1e-5  # step [s] of the reference finite differences


def d_dt(f, h=H):
    """Fourth-order central difference of ``f(t)`` at ``t = 0``."""
    return (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)


def rel_err(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


def sample(model, rng):
    """A random state (q [rad], qd [rad/s], qdd [rad/s^2]) within the joint limits."""
    q = rng.uniform(np.maximum(model.q_min, -2.0), np.minimum(model.q_max, 2.0))
    return q, rng.uniform(-1.0, 1.0, model.n), rng.uniform(-3.0, 3.0, model.n)


@pytest.fixture(scope="module")
def robots():
    return {(name, fr): load_robot(name, with_friction=fr)
            for name in ("planar2", "yumi_left") for fr in (False, True)}


# -- (a) the model's rate methods --------------------------------------------------------
@pytest.mark.parametrize("belief", [{}, {"n_scale": 0.9}, {"mass_scale": 1.2},
                                    {"n_scale": 0.9, "mass_scale": 1.2}])
def test_dynamics_rate_against_time_derivative(robots, belief):
    rng = np.random.default_rng(1)
    m = robots["yumi_left", False].perturbed(**belief)
    for _ in range(10):
        q, qd, qdd = sample(m, rng)
        ref = d_dt(lambda t, q=q, qd=qd, qdd=qdd: m.inverse_dynamics(
            q + t * qd + 0.5 * t * t * qdd, qd + t * qdd, qdd))
        got = m.dynamics_rate(q, qd, qdd)
        assert rel_err(got, ref) < 1e-7


def test_dynamics_rate_scalings_and_rest(robots):
    """n_scale scales only N's rate; a mass scale scales all of it (B and N, gravity too);
    at rest (qd = 0) both Bd and Nd vanish."""
    rng = np.random.default_rng(2)
    truth = robots["yumi_left", False]
    md, dd = truth.model, truth.data
    for _ in range(5):
        q, qd, qdd = sample(truth, rng)
        rate = truth.dynamics_rate(q, qd, qdd)
        # Nd by its own finite difference of pin.nonLinearEffects along the motion
        Nd = d_dt(lambda t, q=q, qd=qd, qdd=qdd: pin.nonLinearEffects(
            md, dd, q + t * qd, qd + t * qdd))
        got = truth.perturbed(n_scale=0.9).dynamics_rate(q, qd, qdd)
        np.testing.assert_allclose(got - rate, -0.1 * Nd, atol=1e-7 * np.abs(rate).max())
        got = truth.perturbed(mass_scale=1.2).dynamics_rate(q, qd, qdd)
        np.testing.assert_allclose(got, 1.2 * rate, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(truth.dynamics_rate(q, np.zeros(truth.n), qdd), 0.0,
                                   atol=1e-12)


def test_friction_rate_and_forward_dynamics(robots):
    rng = np.random.default_rng(3)
    m = robots["yumi_left", True]
    eta = np.linspace(0.1, 0.7, m.n)  # the shipped robots have eta = 0; test the term too
    m = m.replace(friction=dataclasses.replace(m.friction_params, eta=eta))
    belief = m.perturbed(n_scale=0.9, mass_scale=1.2)
    for _ in range(10):
        q, qd, qdd = sample(m, rng)
        ref = d_dt(lambda t, q=q, qd=qd, qdd=qdd: m.friction_torque(
            q + t * qd + 0.5 * t * t * qdd, qd + t * qdd))
        assert rel_err(m.friction_rate(q, qd, qdd), ref) < 1e-7
        tau = rng.uniform(-5.0, 5.0, m.n)
        for b in (m, belief):
            qdd_b = b.forward_dynamics(q, qd, tau)
            np.testing.assert_allclose(b.inverse_dynamics(q, qd, qdd_b), tau, atol=1e-9)
    assert not np.any(robots["yumi_left", False].friction_rate(q, qd, qdd))


# -- (b) the key property: the closed loop realises qddd = v on an exact model -------------
def true_acceleration(m, x, friction):
    """x2' of the true ODE, ``B^-1 (x3 - N - tau_f)``, from Pinocchio's CRBA and NLE and the
    friction model directly (not through the code under test)."""
    q, qd, x3 = np.split(x, 3)
    M = pin.crba(m.model, m.data, q)
    M = np.triu(M) + np.triu(M, 1).T
    rhs = x3 - pin.nonLinearEffects(m.model, m.data, q, qd)
    if friction:
        rhs = rhs - m.friction.torque(q, qd)
    return np.linalg.solve(M, rhs)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("friction", [False, True])
@pytest.mark.parametrize("name", ["planar2", "yumi_left"])
def test_closed_loop_realises_jerk_v(robots, name, friction, method):
    truth = robots[name, friction]
    rng = np.random.default_rng(4)
    fl = FeedbackLinearization(truth, ALPHA, BETA, method=method, friction=friction)
    tol = 1e-4 if (friction and method == "numerical") else 1e-7  # see the module docstring
    for k in range(10):
        q, qd, qdd = sample(truth, rng)
        v = rng.uniform(-50.0, 50.0, truth.n)  # e.g. 4000 1/s^3 times a 1 cm error
        if k % 2:  # a consistent state from x3: qdd = acceleration(q, qd, x3)
            # (gravity and friction held, plus a torque of a few rad/s^2 per joint's inertia)
            x3 = (pin.computeGeneralizedGravity(truth.model, truth.data, q)
                  + truth.friction_torque(q, qd)
                  + np.diag(truth.mass_matrix(q)) * rng.uniform(-3.0, 3.0, truth.n))
            qdd = fl.acceleration(q, qd, x3)
        else:  # ... or from qdd: x3 = B qdd + N + tau_f
            x3 = truth.inverse_dynamics(q, qd, qdd) + truth.friction_torque(q, qd)
        x = np.concatenate([q, qd, x3])
        np.testing.assert_allclose(true_acceleration(truth, x, friction), qdd,
                                   atol=1e-9 * np.abs(qdd).max())
        tau = fl.torque(q, qd, qdd, x3, v)
        xdot = np.concatenate([qd, qdd, ALPHA * tau - BETA * x3])  # tau held
        jerk = d_dt(lambda t, x=x, xdot=xdot: true_acceleration(truth, x + t * xdot, friction))
        assert rel_err(jerk, v) < tol, (k, jerk, v)


def test_per_joint_filter_coefficients(robots):
    """alpha, beta as (n,) arrays: each joint's own filter."""
    truth = robots["planar2", True]
    rng = np.random.default_rng(5)
    alpha, beta = np.array([74.93, 40.0]), np.array([72.9, 35.0])
    fl = FeedbackLinearization(truth, alpha, beta, friction=True)
    q, qd, qdd = sample(truth, rng)
    x3 = truth.inverse_dynamics(q, qd, qdd) + truth.friction_torque(q, qd)
    v = rng.uniform(-50.0, 50.0, truth.n)
    x = np.concatenate([q, qd, x3])
    xdot = np.concatenate([qd, qdd, alpha * fl.torque(q, qd, qdd, x3, v) - beta * x3])
    jerk = d_dt(lambda t: true_acceleration(truth, x + t * xdot, True))
    assert rel_err(jerk, v) < 1e-7


def test_classical_lie_derivative_law_agrees_on_planar2(robots):
    """Thesis 5.6 (the classical method) on the closed forms of the 2-DOF arm, Jacobians of
    zeta = B^-1 (x3 - N - tau_f) by central differences: the same torque as the simplified
    law (they must agree on an exact model)."""
    truth = robots["planar2", True]
    p = planar2.Planar2Params()
    fr = truth.friction

    def zeta(x):
        q, qd, x3 = np.split(x, 3)
        N = planar2.C_thesis(q, qd, p) @ qd + planar2.g(q, p)
        return np.linalg.solve(planar2.B(q, p), x3 - N - fr.torque(q, qd))

    def jac(x, h=1e-6):
        cols = []
        for i in range(x.size):
            e = np.zeros(x.size)
            e[i] = h
            cols.append((zeta(x + e) - zeta(x - e)) / (2 * h))
        return np.array(cols).T

    rng = np.random.default_rng(6)
    fl = FeedbackLinearization(truth, ALPHA, BETA, friction=True)
    for _ in range(5):
        q, qd, qdd = sample(truth, rng)
        x3 = truth.inverse_dynamics(q, qd, qdd) + truth.friction_torque(q, qd)
        v = rng.uniform(-50.0, 50.0, 2)
        x = np.concatenate([q, qd, x3])
        z, Jz = zeta(x), jac(x)
        La3 = Jz[:, :2] @ qd + Jz[:, 2:4] @ z + Jz[:, 4:] @ (-BETA * x3)
        tau_classical = planar2.B(q, p) @ (v - La3) / ALPHA
        tau = fl.torque(q, qd, qdd, x3, v)
        assert rel_err(tau, tau_classical) < 1e-6


# -- (c) analytic vs numerical ---------------------------------------------------------------
@pytest.mark.parametrize("friction", [False, True])
@pytest.mark.parametrize("belief", [{}, {"n_scale": 0.9, "mass_scale": 1.2}])
def test_analytic_and_numerical_agree(robots, friction, belief):
    m = robots["yumi_left", friction].perturbed(**belief)
    rng = np.random.default_rng(7)
    a = FeedbackLinearization(m, ALPHA, BETA, "analytic", friction=friction)
    n = FeedbackLinearization(m, ALPHA, BETA, "numerical", friction=friction)
    tol = 1e-7
    for _ in range(20):
        q, qd, qdd = sample(m, rng)
        assert rel_err(n.rate_terms(q, qd, qdd), a.rate_terms(q, qd, qdd)) < tol
        x3, v = rng.uniform(-5.0, 5.0, m.n), rng.uniform(-50.0, 50.0, m.n)
        assert rel_err(n.torque(q, qd, qdd, x3, v), a.torque(q, qd, qdd, x3, v)) < tol


# -- (d) n_scale is honoured -------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_n_scale_is_honoured(robots, method):
    """A belief with n_scale 0.9: rate terms differ from the truth's by exactly -0.1 Nd
    (Bd qdd unchanged), the torque by -0.1 Nd / alpha, the acceleration by 0.1 B^-1 N."""
    truth = robots["yumi_left", False]
    belief = truth.perturbed(n_scale=0.9)
    md, dd = truth.model, truth.data
    ft = FeedbackLinearization(truth, ALPHA, BETA, method)
    fb = FeedbackLinearization(belief, ALPHA, BETA, method)
    rng = np.random.default_rng(8)
    for _ in range(5):
        q, qd, qdd = sample(truth, rng)
        Nd = d_dt(lambda t, q=q, qd=qd, qdd=qdd: pin.nonLinearEffects(
            md, dd, q + t * qd, qd + t * qdd))
        scale = np.abs(ft.rate_terms(q, qd, qdd)).max()
        np.testing.assert_allclose(fb.rate_terms(q, qd, qdd) - ft.rate_terms(q, qd, qdd),
                                   -0.1 * Nd, atol=1e-7 * scale)
        x3, v = rng.uniform(-5.0, 5.0, truth.n), rng.uniform(-50.0, 50.0, truth.n)
        np.testing.assert_allclose(fb.torque(q, qd, qdd, x3, v) - ft.torque(q, qd, qdd, x3, v),
                                   -0.1 * Nd / ALPHA, atol=1e-7 * scale / ALPHA)
        N = pin.nonLinearEffects(md, dd, q, qd)
        np.testing.assert_allclose(
            fb.acceleration(q, qd, x3) - ft.acceleration(q, qd, x3),
            np.linalg.solve(truth.mass_matrix(q), 0.1 * N), rtol=1e-8, atol=1e-8)


def test_friction_flag_uses_the_belief_friction(robots):
    m = robots["yumi_left", True]
    rng = np.random.default_rng(9)
    q, qd, qdd = sample(m, rng)
    x3 = rng.uniform(-5.0, 5.0, m.n)
    with_f = FeedbackLinearization(m, ALPHA, BETA, friction=True)
    without = FeedbackLinearization(m, ALPHA, BETA, friction=False)
    np.testing.assert_allclose(with_f.rate_terms(q, qd, qdd) - without.rate_terms(q, qd, qdd),
                               m.friction_rate(q, qd, qdd), atol=1e-10)
    np.testing.assert_allclose(
        with_f.acceleration(q, qd, x3),
        without.acceleration(q, qd, x3 - m.friction_torque(q, qd)), atol=1e-10)


# -- (e) errors ----------------------------------------------------------------------------
def test_bad_arguments(robots):
    m = robots["planar2", False]
    with pytest.raises(ValueError, match="analytic.*numerical"):
        FeedbackLinearization(m, ALPHA, BETA, method="symbolic")
    with pytest.raises(ValueError, match="alpha"):
        FeedbackLinearization(m, 0.0, BETA)
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        FeedbackLinearization(m, [1.0, 2.0, 3.0], BETA)
    with pytest.raises(ValueError, match="no friction"):
        FeedbackLinearization(m, ALPHA, BETA, friction=True)
    with pytest.raises(ValueError, match="eps"):
        FeedbackLinearization(m, ALPHA, BETA, method="numerical", eps=0.0)
