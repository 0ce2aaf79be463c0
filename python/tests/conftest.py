"""Shared fixtures of the tlfr Python tests."""

import numpy as np
import pytest


def random_columns(width=8, height=4, spp=3, seed=0):
    """Valid sample columns in pixel order for a width x height image."""
    rng = np.random.default_rng(seed)
    n = width * height * spp
    pixel = np.repeat(np.arange(width * height), spp)
    r = np.sqrt(rng.random(n))
    phi = rng.random(n) * 2 * np.pi
    return dict(
        x=(pixel % width + rng.random(n) * 0.999).astype(np.float32),
        y=(pixel // width + rng.random(n) * 0.999).astype(np.float32),
        u=(r * np.cos(phi)).astype(np.float32),
        v=(r * np.sin(phi)).astype(np.float32),
        t=rng.random(n).astype(np.float32),
        w=(1.0 + 5.0 * rng.random(n)).astype(np.float32),
        radiance=rng.random((n, 3)).astype(np.float32),
        motion=rng.normal(size=(n, 3)).astype(np.float32) * 0.1,
        dwdx=rng.normal(size=n).astype(np.float32),
        dwdy=rng.normal(size=n).astype(np.float32),
    )


@pytest.fixture
def columns():
    return random_columns()
