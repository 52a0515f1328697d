"""The momentum observer against independent references: on the own plant with a known
external wrench on the flange and the plant's own torque, the residual is the first-order
lag of ``J^T h`` (the plant's applied joint torque, computed here from the wrench), and the
wrench recovered from it is the wrench applied; with model error its bias is bounded."""

from __future__ import annotations

import numpy as np
import pytest

from opspace.control.momentum_observer import MomentumObserver
from opspace.core.joint_gains import default_gains
from opspace.plant.plant import Plant, Wrench
from opspace.sim.scenario import load_scenario

TS = 1e-3
K_O = 50.0  # [1/s]: a 20 ms time constant
H = np.array([1.0, -2.0, -4.0, 0.05, 0.1, -0.05])  # [N, N m], on from T_ON
T_ON = 0.1


@pytest.fixture(scope="module")
def truth():
    return load_scenario("fig4_14_smpc_friction").build().truth  # the YuMi with friction


def run(plant_model, observer_model, periods=600, q0=0.3):
    """A PD + gravity hold of the plant under the wrench; the observer on
    ``observer_model`` sees the state and the plant's mean motor torque of each period.
    Returns the residuals and the first-order lag of the true ``J^T h``, both (K, n)."""
    p = Plant(plant_model, TS, wrench=Wrench(H, t_on=T_ON), q0=np.full(plant_model.n, q0))
    p.reset()
    obs = MomentumObserver(observer_model, K_O=K_O)
    obs.reset(p.q, p.qd)
    q_hold = p.q.copy()
    # a joint PD that is stable when sampled at TS on every joint (the light wrist too)
    kp, kd, _ = default_gains(plant_model, q_hold, omega=10.0, integral_ratio=0.0, Ts=TS)
    ref = np.zeros(p.n)
    pole = 1.0 - K_O * TS  # the discrete lag of the rectangle rule
    rs, refs = [], []
    for _ in range(periods):
        tau = plant_model.gravity(p.q) + kp * (q_hold - p.q) - kd * p.qd
        t_ext = plant_model.kinematics(p.q).J.T @ (H if p.t >= T_ON - 1e-12 else np.zeros(6))
        p.advance(tau)
        rs.append(obs.update(p.q, p.qd, p.tau_m, TS).copy())
        ref = pole * ref + (1.0 - pole) * t_ext
        refs.append(ref.copy())
    return np.array(rs), np.array(refs), obs, p


@pytest.mark.parametrize("friction", [False, True])
def test_the_residual_is_the_first_order_lag_of_the_external_torque(truth, friction):
    model = truth if friction else truth.replace(friction=None)
    r, ref, _, _ = run(model, model)
    peak = np.abs(ref).max()
    # 2 % of the peak: the rectangle rule over a 1 ms period and the wrench's joint torque
    # taken at the period's start while the arm moves within it (measured 1.1 %)
    assert np.abs(r - ref).max() <= 0.02 * peak
    # before the wrench (and the period ending at T_ON, whose last RK4 stage already sees
    # it) the residual is zero up to the integration error
    assert np.abs(r[: int(round(T_ON / TS)) - 1]).max() <= 1e-3 * peak


def test_the_lag_has_the_gain_K_O(truth):
    model = truth.replace(friction=None)
    r, _, _, p = run(model, model, periods=140)
    k_on = int(round(T_ON / TS))
    t_ext = model.kinematics(np.full(model.n, 0.3)).J.T @ H  # at the pose held
    j = int(np.argmax(np.abs(t_ext)))
    # the first full period under the wrench: the residual rises by K_O Ts of the step
    # (the lag's first step; 10 %: the arm has begun to move, the step started within the
    # period before)
    rise = (r[k_on + 1, j] - r[k_on, j]) / (t_ext[j] - r[k_on, j])
    assert abs(rise - K_O * TS) <= 0.1 * K_O * TS
    # 30 ms (1.5 time constants) later it has reached 1 - e^-1.5 = 78 % within 5 %
    frac = r[k_on + 30, j] / t_ext[j]
    assert abs(frac - (1 - (1 - K_O * TS) ** 30)) <= 0.05


def test_the_wrench_is_recovered(truth):
    model = truth.replace(friction=None)
    _, _, obs, p = run(model, model)
    h = obs.wrench(p.q)
    # the force within 2 % of |f| after 10 time constants (the lag has settled to e^-10)
    assert np.abs(h[:3] - H[:3]).max() <= 0.02 * np.linalg.norm(H[:3])


def test_with_model_error_the_bias_is_bounded(truth):
    belief = truth.perturbed(n_scale=0.9, friction_scale=0.95)
    r, ref, _, _ = run(truth, belief)
    k_on = int(round(T_ON / TS))
    bias = np.abs(r[:k_on - 1]).max()  # before the wrench: the model error alone
    g = np.abs(truth.gravity(np.full(truth.n, 0.3))).max()
    # N_hat = 0.9 N: the gravity model is 10 % off; held still, the residual carries that
    # error (0.1 |g|), the 5 % friction error adds at most its share; bounded by 12 % of the
    # largest gravity torque
    assert bias <= 0.12 * g
    assert np.abs(r - ref).max() <= 0.12 * g + 0.02 * np.abs(ref).max()


def test_update_before_reset_and_bad_gain_are_refused(truth):
    with pytest.raises(ValueError, match="K_O"):
        MomentumObserver(truth, K_O=0.0)
    with pytest.raises(RuntimeError, match="before reset"):
        MomentumObserver(truth).update(np.zeros(7), np.zeros(7), np.zeros(7), TS)
