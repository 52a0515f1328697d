"""Tests of the classical feedback linearisation of the 2-DOF arm with a first-order torque
filter (thesis section 5.2, eqs. 5.2-5.6): ``src/opspace/robots/planar2_fl.py``, generated
by ``tools/generate_planar2_fl.py``.

Robot + filter: ``q' = qd``, ``qd' = zeta = B^-1 (x3 - C qd - g)``,
``x3' = alpha tau - beta x3``; the law (5.6) must make ``qddd = v``.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from opspace.robots import load_robot, planar2
from opspace.robots.planar2_fl import classical_fl_torque, zeta

ROOT = Path(__file__).resolve().parents[1]
TOOL = ROOT / "tools" / "generate_planar2_fl.py"
SHIPPED = ROOT / "src" / "opspace" / "robots" / "planar2_fl.py"

#: Torque filter F1 of the thesis: alpha / (s + beta).
ALPHA, BETA = 74.93, 72.9
#: Per-joint filter (a second case: alpha, beta are diagonal in the law).
ALPHA_J, BETA_J = np.array([74.93, 40.0]), np.array([72.9, 35.0])
N_STATES = 50


def _load_tool() -> ModuleType:
    spec = importlib.util.spec_from_file_location("_generate_planar2_fl", TOOL)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def _random_state(rng: np.random.Generator):
    """q over a full turn, |qd| <= 3 rad/s (URDF limit 5), |x3| <= 30 N m (gravity torques
    of the default arm reach ~25 N m), |v| <= 100 rad/s^3."""
    q = rng.uniform(-np.pi, np.pi, 2)
    qd = rng.uniform(-3.0, 3.0, 2)
    x3 = rng.uniform(-30.0, 30.0, 2)
    v = rng.uniform(-100.0, 100.0, 2)
    return q, qd, x3, v


def _random_params(rng: np.random.Generator) -> planar2.Planar2Params:
    a1 = rng.uniform(0.2, 1.0)
    a2 = rng.uniform(0.2, 1.0)
    m1, m2 = rng.uniform(0.5, 10.0, 2)
    return planar2.Planar2Params(
        a1=a1, a2=a2, l1=rng.uniform(0.1, 0.9) * a1, l2=rng.uniform(0.1, 0.9) * a2,
        m1=m1, m2=m2, I1=m1 * a1**2 * rng.uniform(0.02, 0.2),
        I2=m2 * a2**2 * rng.uniform(0.02, 0.2), g0=rng.uniform(1.0, 10.0))


def _cases(rng: np.random.Generator):
    """(state, params, alpha, beta): default arm with the thesis filter, then random arms
    with the per-joint filter."""
    for k in range(N_STATES):
        if k < N_STATES // 2:
            yield _random_state(rng), planar2.DEFAULT, ALPHA, BETA
        else:
            yield _random_state(rng), _random_params(rng), ALPHA_J, BETA_J


# --- generated file ------------------------------------------------------------------------
def test_shipped_file_is_the_generated_one():
    sympy = pytest.importorskip(
        "sympy", reason="sympy (test extra) is needed to regenerate planar2_fl.py")
    src = _load_tool().generate()
    assert SHIPPED.read_text(encoding="utf-8") == src, (
        "src/opspace/robots/planar2_fl.py differs from the generator's output (sympy "
        f"{sympy.__version__}); regenerate with `python tools/generate_planar2_fl.py`")


def test_generated_module_does_not_need_sympy():
    text = SHIPPED.read_text(encoding="utf-8")
    assert "sympy" not in "".join(line for line in text.splitlines()
                                  if line.startswith(("import", "from")))
    assert text.startswith("# GENERATED FILE -- DO NOT EDIT.")


# --- zeta ----------------------------------------------------------------------------------
def test_zeta_is_the_forward_dynamics_of_the_closed_forms(rng):
    """zeta = B^-1 (x3 - C qd - g) from planar2.py, on the default and on random arms
    (catches a swapped parameter). Both are exact: 1e-12 relative (round-off of a few
    dozen operations on a well-conditioned 2x2 system)."""
    for (q, qd, x3, _), p, _, _ in _cases(rng):
        ref = np.linalg.solve(planar2.B(q, p),
                              x3 - planar2.C_christoffel(q, qd, p) @ qd - planar2.g(q, p))
        got = zeta(q, qd, x3, p)
        assert got.shape == (2,)
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


def test_zeta_defaults_to_the_default_arm():
    q, qd, x3 = np.array([-0.5, 1.0]), np.array([0.3, -0.2]), np.array([5.0, 1.0])
    np.testing.assert_array_equal(zeta(q, qd, x3), zeta(q, qd, x3, planar2.DEFAULT))


# --- the law makes qddd = v ----------------------------------------------------------------
def _flow(q, qd, x3, tau, p, alpha, beta):
    """State and its time derivative under the true ODE with tau held."""
    x = np.concatenate([q, qd, x3])
    xdot = np.concatenate([qd, zeta(q, qd, x3, p), alpha * tau - beta * x3])
    return x, xdot


def _jerk_fd(x, xdot, p, h=1e-5):
    """qddd = d zeta / dt along the flow: central difference of zeta at x +- h x' [s]."""
    def z(y):
        return zeta(y[:2], y[2:4], y[4:], p)
    return (z(x + h * xdot) - z(x - h * xdot)) / (2.0 * h)


def _jerk_scale(q, x3, tau, v, p, alpha, beta):
    """Size of the terms that cancel in qddd: B^-1 alpha tau, B^-1 beta x3 and v."""
    binv = np.linalg.inv(planar2.B(q, p))
    return (np.abs(binv @ (alpha * tau)).max() + np.abs(binv @ (beta * x3)).max()
            + np.abs(v).max())


#: qddd from the central difference of zeta with h = 1e-5 s: truncation O(h^2) ~ 1e-10 and
#: round-off ~ eps |zeta| / h ~ 1e-11, relative to the size of the cancelling terms
#: (alpha B^-1 tau reaches 1e4 rad/s^3 while v is ~1e2); observed <= 1e-9. 1e-6 leaves margin
#: and is still ~1e4 times smaller than the error of a torque off by 0.1 % (checked below).
JERK_RTOL = 1e-6


def test_classical_law_gives_qddd_equal_v(rng):
    for (q, qd, x3, v), p, alpha, beta in _cases(rng):
        tau = classical_fl_torque(q, qd, x3, v, alpha, beta, p)
        assert tau.shape == (2,)
        x, xdot = _flow(q, qd, x3, tau, p, alpha, beta)
        jerk = _jerk_fd(x, xdot, p)
        scale = _jerk_scale(q, x3, tau, v, p, alpha, beta)
        np.testing.assert_allclose(jerk, v, rtol=0, atol=JERK_RTOL * scale)


def test_jerk_check_detects_a_slightly_wrong_torque(rng):
    """The finite-difference check is sharp: 0.1 % torque error fails it by far."""
    (q, qd, x3, v), p, alpha, beta = next(_cases(rng))
    tau = classical_fl_torque(q, qd, x3, v, alpha, beta, p) * 1.001
    x, xdot = _flow(q, qd, x3, tau, p, alpha, beta)
    err = np.abs(_jerk_fd(x, xdot, p) - v).max()
    assert err > 100 * JERK_RTOL * _jerk_scale(q, x3, tau, v, p, alpha, beta)


def test_scalar_filter_equals_per_joint_filter(rng):
    q, qd, x3, v = _random_state(rng)
    np.testing.assert_array_equal(classical_fl_torque(q, qd, x3, v, ALPHA, BETA),
                                  classical_fl_torque(q, qd, x3, v, [ALPHA] * 2, [BETA] * 2))


def test_bad_inputs_are_refused():
    z2 = np.zeros(2)
    with pytest.raises(ValueError, match="alpha"):
        classical_fl_torque(z2, z2, z2, z2, 0.0, BETA)
    with pytest.raises(ValueError, match="beta"):
        classical_fl_torque(z2, z2, z2, z2, ALPHA, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="q"):
        zeta(np.zeros(3), z2, z2)


# --- agreement with the simplified method (5.11)-(5.14) ------------------------------------
#: Both sides are exact on the same model (closed forms vs Pinocchio's RNEA and its analytic
#: derivatives); observed ~1e-15. 1e-9 relative to the size of the terms of
#: alpha tau = B v + Bd qdd + Nd + beta x3 (round-off, not approximation).
AGREE_RTOL = 1e-9


def _torque_scale(model, q, qd, qdd, x3, v, alpha, beta):
    terms = (model.mass_matrix(q) @ v, model.dynamics_rate(q, qd, qdd), beta * x3)
    return max(np.abs(t).max() for t in terms) / np.min(np.abs(alpha))


@pytest.fixture(scope="module")
def planar_exact():
    """The planar2 URDF model without friction (the classical method has none)."""
    return load_robot("planar2", with_friction=False)


@pytest.mark.parametrize("alpha, beta", [(ALPHA, BETA), (ALPHA_J, BETA_J)],
                         ids=["scalar", "per_joint"])
def test_classical_equals_simplified_formula_from_rnea_derivatives(planar_exact, rng,
                                                                   alpha, beta):
    """Reference independent of opspace.control: the simplified law (5.14) written out,
    ``tau = (B v + Bd qdd + Nd + beta x3) / alpha`` at ``qdd = zeta``, with ``Bd qdd + Nd``
    from RobotModel.dynamics_rate (Pinocchio's analytic RNEA derivatives)."""
    m = planar_exact
    for _ in range(N_STATES):
        q, qd, x3, v = _random_state(rng)
        qdd = zeta(q, qd, x3)
        ref = (m.mass_matrix(q) @ v + m.dynamics_rate(q, qd, qdd) + beta * x3) / alpha
        got = classical_fl_torque(q, qd, x3, v, alpha, beta)
        scale = _torque_scale(m, q, qd, qdd, x3, v, alpha, beta)
        np.testing.assert_allclose(got, ref, rtol=0, atol=AGREE_RTOL * scale)


#: The thesis's numerical variant (central differences along the motion, the module's default
#: step h = 1e-6 s): rounding ~ macheps |B qdd + N| / h ~ 1e-10 and truncation O(h^2) ~ 1e-12
#: relative to the same terms; observed ~4e-11. 1e-7 leaves margin.
NUMERICAL_RTOL = 1e-7


@pytest.mark.parametrize("method, rtol", [("analytic", AGREE_RTOL),
                                          ("numerical", NUMERICAL_RTOL)])
@pytest.mark.parametrize("alpha, beta", [(ALPHA, BETA), (ALPHA_J, BETA_J)],
                         ids=["scalar", "per_joint"])
def test_classical_equals_simplified_method(planar_exact, rng, alpha, beta, method, rtol):
    """opspace.control.feedback_linearization at ``qdd = acceleration(q, qd, x3)`` gives the
    classical torque on the exact model: to rounding with the analytic RNEA derivatives (the
    default), to the finite-difference error with the numerical method."""
    from opspace.control.feedback_linearization import FeedbackLinearization

    fl = FeedbackLinearization(planar_exact, alpha, beta, method=method)
    for _ in range(N_STATES):
        q, qd, x3, v = _random_state(rng)
        qdd = fl.acceleration(q, qd, x3)
        np.testing.assert_allclose(qdd, zeta(q, qd, x3), rtol=0,
                                   atol=1e-12 * max(1.0, np.abs(qdd).max()))
        got = fl.torque(q, qd, qdd, x3, v)
        ref = classical_fl_torque(q, qd, x3, v, alpha, beta)
        scale = _torque_scale(planar_exact, q, qd, qdd, x3, v, alpha, beta)
        np.testing.assert_allclose(got, ref, rtol=0, atol=rtol * scale)
