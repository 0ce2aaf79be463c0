"""Reconstructed features and ``reconstruct(..., denoise="oidn")``."""

import sys

import numpy as np
import pytest

import tlfr
from tlfr import metrics
from tlfr.denoise import NOISE_LIMIT, cross_validated, oidn, shading_share, within_noise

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
    features = tlfr.reconstruct_features(buffer, rps=8, shading_noise=True)
    assert set(features) == {"depth"}
    assert (features["depth"] >= columns["w"].min() - 1e-4).all()


pyoidn = pytest.importorskip("pyoidn")


def test_denoise_runs_oidn_on_the_image_with_the_reconstructed_features(spheres):
    image, stats = tlfr.reconstruct(spheres, 32, seed=3, stats=True, denoise="oidn")
    assert stats["queries"] == SIZE[0] * SIZE[1] * 32
    features = tlfr.reconstruct_features(spheres, rps=32, seed=3, shading_noise=True)
    for name in ("shading_noise", "sample_noise", "location_noise"):
        assert features[name].shape == (SIZE[1], SIZE[0], 3) and (features[name] >= 0).all()
    plain = tlfr.reconstruct(spheres, 32, seed=3)
    arguments = tlfr.denoise._arguments(spheres, (32,), {"seed": 3})
    limited, _ = tlfr.denoise._within_shading_noise(spheres, plain, arguments)
    limit = NOISE_LIMIT * np.sqrt(features["shading_noise"] + features["location_noise"])
    assert (np.abs(limited - plain) <= limit + 1e-6).all()
    assert not np.allclose(limited, plain, atol=1e-4)
    # The result moves from the limited image towards OIDN of tlfr's image alone.
    ends = np.stack([limited, oidn(plain)])
    assert (image >= ends.min(axis=0) - 1e-5).all() and (image <= ends.max(axis=0) + 1e-5).all()
    assert not np.allclose(image, limited, atol=1e-4)


def test_cross_validation_shares_follow_the_held_out_samples():
    rng = np.random.default_rng(7)
    truth = rng.random((40, 40, 3))
    folds, bases = [], []
    for _ in range(2):
        folds.append({"box": truth + rng.normal(0.0, 0.1, truth.shape),
                      "covered": np.ones((40, 40), bool)})
        bases.append(truth + rng.normal(0.0, 0.05, truth.shape))
    exact = cross_validated(bases, [truth, truth], folds)
    assert exact.shape == (40, 40) and exact.min() > 0.6 and exact.mean() > 0.9, exact
    wrong = [base + (base - truth) for base in bases]
    assert cross_validated(bases, wrong, folds).max() < 0.25
    assert (cross_validated(bases, bases, folds) == 0).all()
    unseen = [dict(fold, covered=np.zeros((40, 40), bool)) for fold in folds]
    assert (cross_validated(bases, [truth, truth], unseen) == 0).all()
    # One fold sees the left half of the image, the other the right: each share rests on
    # the fold that covers the window.
    left = np.zeros((40, 40), bool)
    left[:, :20] = True
    halves = [dict(folds[0], covered=left), dict(folds[1], covered=~left)]
    assert cross_validated(bases, [truth, wrong[1]], halves)[:, :5].min() > 0.6
    assert cross_validated(bases, [truth, wrong[1]], halves)[:, -5:].max() < 0.25


def test_halves_split_every_pixel_between_the_folds(columns):
    # Stored out of pixel order: the halves follow each pixel's own order.
    order = np.random.default_rng(3).permutation(len(columns["x"]))
    shuffled = {name: values[order] for name, values in columns.items()}
    buffer = tlfr.SampleBuffer.from_arrays(8, 4, coc=(-2.0, 0.5), **shuffled)
    (fit_a, held_b), (fit_b, held_a) = tlfr.denoise._halves(buffer)
    assert len(fit_a) + len(fit_b) == len(buffer)
    assert held_b["buffer"] is fit_b and held_a["buffer"] is fit_a
    assert held_a["covered"].all() and held_b["covered"].all()
    together = np.sort(np.concatenate([fit_a.x, fit_b.x]))
    np.testing.assert_array_equal(together, np.sort(buffer.x))
    sizes = [np.bincount((fit.y.astype(int) * 8 + fit.x.astype(int)), minlength=32)
             for fit in (fit_a, fit_b)]
    # Three samples per pixel: the first two stored to the first fold on pixels of even
    # x + y, the last one on odd ones.
    even = (np.add.outer(np.arange(4), np.arange(8)) % 2 == 0).ravel()
    assert (sizes[0][even] == 2).all() and (sizes[0][~even] == 1).all()
    assert (sizes[0] + sizes[1] == 3).all()
    radiance = {tuple(r) for r in np.concatenate([fit_a.radiance, fit_b.radiance])}
    assert radiance == {tuple(r) for r in buffer.radiance}
    single = tlfr.SampleBuffer.from_arrays(
        8, 4, coc=(-2.0, 0.5), **{name: values[::3] for name, values in columns.items()})
    (_, held), _ = tlfr.denoise._halves(single)
    checker = np.add.outer(np.arange(4), np.arange(8)) % 2 == 1
    assert (held["covered"] == checker).all() or (held["covered"] == ~checker).all()


def test_box_is_averaged_in_only_where_it_sees_the_samples_own_rays(spheres, monkeypatch):
    calls = []
    real = tlfr.denoise._with_denoised_box
    monkeypatch.setattr(tlfr.denoise, "_with_denoised_box",
                        lambda *args: calls.append(1) or real(*args))
    lens = spheres.thin_lens
    tlfr.reconstruct(spheres, rps=4, denoise="oidn", focus_distance=lens["focus_distance"] * 2)
    assert len(calls) == 1
    tlfr.reconstruct(spheres, rps=4, denoise="oidn", aperture=lens["lens_radius"] / 2)
    assert len(calls) == 1
    shadowed = tlfr.render("shadows", 1, 24, 16, seed=1, shadow_spp=1)
    tlfr.reconstruct(shadowed, rps=4, denoise="oidn")
    assert len(calls) == 1
    tlfr.reconstruct(shadowed, rps=4, denoise="oidn", shadows=False)
    assert len(calls) == 2


def test_cross_validation_runs_only_where_box_sees_the_samples_own_rays(spheres, monkeypatch):
    calls = []
    real = tlfr.denoise._halves
    monkeypatch.setattr(tlfr.denoise, "_halves", lambda buffer: calls.append(1) or real(buffer))
    tlfr.reconstruct(spheres, rps=4, denoise="oidn")
    assert len(calls) == 1
    tlfr.reconstruct(spheres, rps=4, denoise="oidn", aperture=spheres.thin_lens["lens_radius"] / 2)
    shadowed = tlfr.render("shadows", 1, 24, 16, seed=1, shadow_spp=1)
    tlfr.reconstruct(shadowed, rps=4, denoise="oidn")
    assert len(calls) == 1


def test_denoising_an_overscanned_buffer_gives_its_display_window():
    buffer = tlfr.render("defocus_spheres", 2, 24, 16, seed=1, extra_channels=True, overscan=2)
    image = tlfr.reconstruct(buffer, rps=4, denoise="oidn")
    assert image.shape == (16, 24, 3) and np.isfinite(image).all()


def test_within_noise_moves_each_pixel_at_most_the_limit():
    image = np.zeros((1, 3, 3), np.float32)
    denoised = np.array([[[0.5] * 3, [-0.5] * 3, [0.01] * 3]], np.float32)
    variance = np.full((1, 3, 3), 0.01, np.float32)
    limit = tlfr.denoise.NOISE_LIMIT * 0.1
    np.testing.assert_allclose(within_noise(image, denoised, variance)[0, :, 0],
                               [limit, -limit, 0.01], rtol=1e-6)
    np.testing.assert_array_equal(within_noise(image, denoised, 0 * variance), image)


def test_shading_share_is_the_share_of_box_noise_that_shading_explains():
    rng = np.random.default_rng(4)
    image = np.zeros((40, 40, 3))
    box = image + rng.normal(0.0, 0.1, image.shape)
    for sample_noise, expected in ((0.04, 1.0), (0.02, 0.5), (0.0, 0.0)):
        share = shading_share(image, box, np.full(image.shape, sample_noise), spp=4)
        assert share.shape == (40, 40) and (0 <= share).all() and (share <= 1).all()
        assert abs(share.mean() - expected) < 0.05, (sample_noise, share.mean())
    assert (shading_share(image, image, np.full(image.shape, 0.01), spp=4) == 1).all()


def test_denoising_keeps_what_noise_free_shading_reconstructs():
    reference = tlfr.render_reference("texture_waves", 256, *SIZE, seed=5)
    buffer = tlfr.render("texture_waves", 16, *SIZE, seed=1, extra_channels=True)
    plain = tlfr.reconstruct(buffer, rps=32)
    features = tlfr.reconstruct_features(buffer, rps=32)
    unlimited = oidn(plain, features["albedo"], features["normal"], clean_aux=True)
    denoised = tlfr.reconstruct(buffer, rps=32, denoise="oidn")
    scores = [metrics.psnr(image, reference) for image in (plain, unlimited, denoised)]
    # Measured: tlfr 31.83 dB, OIDN on it 31.27, denoised 31.80.
    assert scores[2] > scores[0] - 0.05 and scores[2] > scores[1] + 0.3, scores


def test_cross_validation_takes_what_oidn_gets_right_beyond_the_shading_noise():
    reference = tlfr.render_reference("defocus_pebbles", 256, *SIZE, seed=5)
    buffer = tlfr.render("defocus_pebbles", 16, *SIZE, seed=1, extra_channels=True)
    plain = tlfr.reconstruct(buffer, rps=32)
    arguments = tlfr.denoise._arguments(buffer, (), {"rps": 32})
    limited, _ = tlfr.denoise._within_shading_noise(buffer, plain, arguments)
    denoised = tlfr.reconstruct(buffer, rps=32, denoise="oidn")
    scores = [metrics.psnr(image, reference) for image in (plain, limited, denoised)]
    # Measured: tlfr 34.72 dB, within the shading noise 34.64, cross-validated 35.96.
    assert scores[2] > max(scores[:2]) + 0.8, scores


def test_denoising_removes_the_shading_noise_of_soft_shadows():
    reference = tlfr.render_reference("shadows", 256, *SIZE, seed=5)
    buffer = tlfr.render("shadows", 4, *SIZE, seed=1, extra_channels=True)
    plain = metrics.psnr(tlfr.reconstruct(buffer, rps=32), reference)
    denoised = metrics.psnr(tlfr.reconstruct(buffer, rps=32, denoise="oidn"), reference)
    # Measured 32.6 dB against 30.2 for tlfr alone.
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


def test_denoising_path_traced_samples_beats_oidn_on_either_image():
    tm = pytest.importorskip("tlfr.mitsuba")
    scene = tm.load(tm.cornell_box(128, 128))
    reference = tm.render_reference(scene, 512, seed=2)
    buffer = tm.sample_scene(scene, 4, seed=1)
    box = tlfr.reconstruct(buffer, method="box")
    averaged = oidn(box, box_channel(buffer, "albedo"), box_channel(buffer, "normal"))
    features = tlfr.reconstruct_features(buffer, rps=64)
    plain = tlfr.reconstruct(buffer, rps=64)
    on_tlfr = oidn(plain, features["albedo"], features["normal"], clean_aux=True)
    denoised = tlfr.reconstruct(buffer, rps=64, denoise="oidn")
    scores = [metrics.psnr(image, reference) for image in (averaged, on_tlfr, denoised)]
    # Measured: OIDN +averaged albedo/normal 36.08 dB, OIDN on tlfr's image 35.02,
    # denoise="oidn" 36.74 (the reference's own noise caps all three).
    assert scores[2] > scores[0] + 0.3 and scores[2] > scores[1] + 1.0, scores
