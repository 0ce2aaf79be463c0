"""Reconstructed features and ``reconstruct(..., denoise="oidn")``."""

import sys

import numpy as np
import pytest

import tlfr
from tlfr import metrics
from tlfr.denoise import oidn

SIZE = (96, 54)


def box_channel(buffer, name):
    """Each pixel's mean of a per-sample channel: the features without reconstruction."""
    w, h = buffer.width, buffer.height
    index = buffer.y.astype(np.int64) * w + buffer.x.astype(np.int64)
    values = buffer.channel(name)
    sums = np.zeros((w * h, values.shape[1]))
    np.add.at(sums, index, values)
    counts = np.bincount(index, minlength=w * h)[:, None]
    return (sums / np.maximum(counts, 1)).reshape(h, w, -1)


@pytest.fixture(scope="module")
def spheres():
    return tlfr.render("defocus_spheres", 4, *SIZE, seed=1, extra_channels=True)


def test_reconstructed_albedo_is_closer_to_the_reference_than_its_box_average(spheres):
    reference = box_channel(tlfr.render("defocus_spheres", 256, *SIZE, seed=2,
                                        extra_channels=True), "albedo")
    features = tlfr.reconstruct_features(spheres, rps=64, seed=1)
    assert set(features) == {"albedo", "normal", "depth"}
    assert features["albedo"].shape == (SIZE[1], SIZE[0], 3)
    assert features["depth"].shape == (SIZE[1], SIZE[0])
    assert features["albedo"].dtype == np.float32 and (features["depth"] > 0).all()
    lengths = np.linalg.norm(features["normal"], axis=2)
    assert np.all((lengths == 0) | (np.abs(lengths - 1) < 1e-4))
    tlfr_error = np.mean((features["albedo"] - reference) ** 2)
    box_error = np.mean((box_channel(spheres, "albedo") - reference) ** 2)
    # Measured 9 times lower.
    assert 4 * tlfr_error < box_error, (tlfr_error, box_error)


def test_features_without_the_channels_are_the_depth_alone(columns):
    buffer = tlfr.SampleBuffer.from_arrays(8, 4, coc=(-2.0, 0.5), **columns)
    features = tlfr.reconstruct_features(buffer, rps=8)
    assert set(features) == {"depth"}
    assert (features["depth"] >= columns["w"].min() - 1e-4).all()


pyoidn = pytest.importorskip("pyoidn")


def test_denoise_runs_oidn_on_the_image_with_the_reconstructed_features(spheres):
    image, stats = tlfr.reconstruct(spheres, 32, seed=3, stats=True, denoise="oidn")
    assert stats["queries"] == SIZE[0] * SIZE[1] * 32
    features = tlfr.reconstruct_features(spheres, rps=32, seed=3)
    plain = tlfr.reconstruct(spheres, 32, seed=3)
    expected = oidn(plain, features["albedo"], features["normal"], clean_aux=True)
    np.testing.assert_allclose(image, expected, atol=1e-5)
    assert not np.allclose(image, plain, atol=1e-3)


def test_denoising_removes_the_shading_noise_of_soft_shadows():
    reference = tlfr.render_reference("shadows", 256, *SIZE, seed=5)
    buffer = tlfr.render("shadows", 4, *SIZE, seed=1, extra_channels=True)
    plain = metrics.psnr(tlfr.reconstruct(buffer, rps=32), reference)
    denoised = metrics.psnr(tlfr.reconstruct(buffer, rps=32, denoise="oidn"), reference)
    # Measured 31.4 dB against 29.8 for tlfr alone.
    assert denoised > plain + 1.0, (plain, denoised)


def test_denoise_refuses_what_it_cannot_do(columns, spheres, monkeypatch):
    bare = tlfr.SampleBuffer.from_arrays(8, 4, coc=(-2.0, 0.5), **columns)
    with pytest.raises(ValueError, match="no albedo or normal channel"):
        tlfr.reconstruct(bare, denoise="oidn")
    with pytest.raises(ValueError, match='needs method="tlfr"'):
        tlfr.reconstruct(spheres, method="box", denoise="oidn")
    with pytest.raises(ValueError, match="unknown denoise"):
        tlfr.reconstruct(spheres, denoise="bm3d")
    monkeypatch.setitem(sys.modules, "pyoidn", None)
    with pytest.raises(ImportError, match=r"pip install tlfr\[oidn\]"):
        tlfr.reconstruct(spheres, rps=4, denoise="oidn")
