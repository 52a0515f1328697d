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
