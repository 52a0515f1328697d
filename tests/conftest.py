import numpy as np
import pytest

from opspace.robots import load_robot


@pytest.fixture(scope="session")
def yumi():
    return load_robot("yumi_left")


@pytest.fixture(scope="session")
def planar():
    return load_robot("planar2")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_state(model, rng, scale=1.0):
    lo, hi = model.q_min, model.q_max
    q = rng.uniform(np.maximum(lo, -2.0), np.minimum(hi, 2.0))
    qd = scale * rng.uniform(-1.0, 1.0, model.n)
    return q, qd


def run_cached(name, *overrides):
    """(result, metrics, built) of a scenario run, cached per session (shared with the
    claims, :func:`opspace.claims.run`)."""
    from opspace.claims import run

    return run(name, *overrides)


def joint_limit_states(L, q_min, q_max, seed: int = 11):
    """States (q, qd) for the joint-limit bounds' bit-for-bit tests: 3000 random ones inside
    and up to 0.2 rad beyond the limits, at the limits to 1e-12 every fifth, speeds over
    three decades; then nan and +-inf in q or qd (``L``: the JointLimits tested)."""
    rng = np.random.default_rng(seed)
    n = len(q_min)
    states = []
    for k in range(3000):
        q = rng.uniform(q_min - 0.2, q_max + 0.2)
        qd = rng.uniform(-1, 1, n) * rng.choice([0.01, 1.0, 3.0, 10.0])
        if k % 5 == 0:
            q = np.where(rng.random(n) < 0.5, L.q_max, L.q_min) + rng.choice(
                [0.0, 1e-12, -1e-12], n)
        states.append((q, qd))
    for v in (np.nan, np.inf, -np.inf):
        x = np.array([v, 0.0, 0.1, -0.1, v, 1.0, -1.0])[:n]
        states += [(np.zeros(n), x), (x, np.zeros(n))]
    return states
