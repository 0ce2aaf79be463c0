"""Metrics against values worked out by hand."""

import math

import numpy as np
import pytest

from tlfr import metrics


def test_psnr_and_relmse_known_values():
    ref = np.full((16, 16, 3), 0.5, dtype=np.float32)
    test = ref + np.float32(0.1)
    assert metrics.psnr(test, ref) == pytest.approx(20.0, abs=1e-4)
    assert metrics.relmse(test, ref) == pytest.approx(0.01 / (0.25 + 0.01), rel=1e-4)
    assert math.isinf(metrics.psnr(ref, ref))


def test_ssim_identical_is_one_and_noise_lowers_it():
    rng = np.random.default_rng(0)
    ref = rng.random((32, 32, 3)).astype(np.float32)
    assert metrics.ssim(ref, ref) == pytest.approx(1.0, abs=1e-6)
    noisy = np.clip(ref + rng.normal(scale=0.2, size=ref.shape), 0, 1)
    assert metrics.ssim(noisy, ref) < 0.9


def test_flip_identical_is_zero_and_grows_with_error():
    rng = np.random.default_rng(1)
    ref = rng.random((32, 32, 3)).astype(np.float32) * 0.8
    assert metrics.flip(ref, ref) == pytest.approx(0.0, abs=1e-6)
    small = metrics.flip(ref + 0.02, ref)
    large = metrics.flip(ref + 0.2, ref)
    assert 0.0 < small < large
    mean, error_map = metrics.flip_map(ref + 0.2, ref)
    assert error_map.shape == (32, 32) and mean == pytest.approx(error_map.mean(), rel=1e-3)


def test_shapes_are_checked():
    with pytest.raises(ValueError, match="sizes differ"):
        metrics.psnr(np.zeros((4, 4, 3)), np.zeros((4, 5, 3)))
    with pytest.raises(ValueError, match="H, W, 3"):
        metrics.relmse(np.zeros((4, 4)), np.zeros((4, 4)))
