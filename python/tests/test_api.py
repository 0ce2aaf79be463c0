"""Sample buffers, loading and saving, reconstruction and rendering through Python."""

import threading

import numpy as np
import pytest

import tlfr
from conftest import random_columns

FIELDS = ("x", "y", "u", "v", "t", "w", "dwdx", "dwdy", "radiance", "motion")


def make(columns, **extra):
    return tlfr.SampleBuffer.from_arrays(8, 4, coc=(-2.0, 0.5), **columns, **extra)


def test_properties(columns):
    buf = make(columns)
    assert (buf.width, buf.height, buf.len, len(buf)) == (8, 4, 96, 96)
    assert buf.coc == (-2.0, 0.5)
    assert buf.spp_range == (3, 3)
    assert buf.thin_lens is None
    arrays = buf.arrays()
    for name in FIELDS:
        np.testing.assert_array_equal(arrays[name], columns[name])
        np.testing.assert_array_equal(getattr(buf, name), columns[name])
    assert arrays["radiance"].shape == (96, 3) and arrays["x"].dtype == np.float32


@pytest.mark.parametrize("ext", ["tlfr", "bin"])
def test_save_load_round_trip_is_exact(tmp_path, columns, ext):
    lens = {"fov_y": 0.7, "focus_distance": 4.0, "lens_radius": 0.1}
    buf = make(columns, thin_lens=lens, albedo=columns["radiance"] * 0.5)
    path = tmp_path / f"buffer.{ext}"
    buf.save(path)
    back = tlfr.load(path)
    assert (back.width, back.height, back.coc) == (8, 4, (-2.0, 0.5))
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(back, name), columns[name])
    if ext == "tlfr":
        assert back.thin_lens == lens
        np.testing.assert_array_equal(back.channel("albedo"), columns["radiance"] * 0.5)


def test_text_round_trip(tmp_path, columns):
    buf = make(columns)
    buf.save(str(tmp_path / "buffer.txt"))
    back = tlfr.load(str(tmp_path / "buffer.txt"))
    for name in FIELDS:
        np.testing.assert_allclose(getattr(back, name), columns[name], rtol=1e-6, atol=1e-7)


def test_from_arrays_accepts_float64_and_lists(columns):
    as64 = {k: np.asarray(v, dtype=np.float64) for k, v in columns.items()}
    as64["t"] = as64["t"].tolist()
    buf = make(as64)
    np.testing.assert_array_equal(buf.t, columns["t"])


@pytest.mark.parametrize(
    "field, index, value, message",
    [
        ("x", 5, 8.25, "sample 5: field `x`"),
        ("y", 6, np.nextafter(np.float32(4), np.float32(5)), "sample 6: field `y`"),
        ("u", 7, 1.5, "sample 7: field `u`"),
        ("t", 0, -0.1, "sample 0: field `t`"),
        ("w", 11, np.nan, "sample 11: field `w`"),
    ],
)
def test_bad_values_name_sample_and_field(columns, field, index, value, message):
    columns[field][index] = value
    with pytest.raises(ValueError, match=message):
        make(columns)


def test_bad_shapes_name_the_field(columns):
    bad = dict(columns, radiance=columns["radiance"][:, :2])
    with pytest.raises(ValueError, match="field `radiance`: expected shape \\(N, 3\\)"):
        make(bad)
    bad = dict(columns, y=columns["y"][:-1])
    with pytest.raises(ValueError, match="`y` has 95 where the others have 96"):
        make(bad)
    # A short first array is the one blamed, not the next.
    bad = dict(columns, x=columns["x"][:-2])
    with pytest.raises(ValueError, match="`x` has 94 where the others have 96"):
        make(bad)
    with pytest.raises(ValueError, match="channel `normal`"):
        make(columns, normal=np.full((96, 3), np.inf))
    with pytest.raises(ValueError, match="thin_lens"):
        make(columns, thin_lens={"fov_y": 0.7, "focus_distance": -1.0, "lens_radius": 0.1})
    with pytest.raises(ValueError, match="width and height"):
        tlfr.SampleBuffer.from_arrays(0, 4, **columns)
    with pytest.raises(ValueError, match="1048576x1048576 pixels .* for 96 samples"):
        tlfr.SampleBuffer.from_arrays(1 << 20, 1 << 20, **columns)


def test_positions_on_the_far_edge_are_the_last_pixel(columns):
    columns["x"][-1] = 8.0
    columns["y"][-2] = 4.0
    buf = make(columns)
    assert buf.spp_range == (3, 3)
    assert buf.x[-1] == 8.0


def test_load_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        tlfr.load(tmp_path / "missing.tlfr")
    # A missing v1.3 buffer is reported as the missing data file, not as its header.
    with pytest.raises(FileNotFoundError, match="missing.bin: "):
        tlfr.load(tmp_path / "missing.bin")
    (tmp_path / "folder.tlfr").mkdir()
    with pytest.raises(IsADirectoryError, match="folder.tlfr: is a directory"):
        tlfr.load(tmp_path / "folder.tlfr")
    with pytest.raises(ValueError, match="unknown sample-buffer extension"):
        tlfr.load(tmp_path / "buffer.xyz")
    (tmp_path / "junk.tlfr").write_bytes(b"not a sample buffer")
    with pytest.raises(ValueError, match="junk.tlfr"):
        tlfr.load(tmp_path / "junk.tlfr")


def test_box_reconstruction_is_the_pixel_mean(columns):
    buf = make(columns)
    image = tlfr.reconstruct(buf, method="box")
    assert image.shape == (4, 8, 3) and image.dtype == np.float32
    expected = columns["radiance"].reshape(4, 8, 3, 3).mean(axis=2)
    np.testing.assert_allclose(image, expected, rtol=1e-6)


def test_tent_reconstruction_borrows_from_the_neighbours(columns):
    buf = make(columns)
    tent = tlfr.reconstruct(buf, method="tent")
    box = tlfr.reconstruct(buf, method="box")
    assert tent.shape == box.shape and np.isfinite(tent).all()
    # Pixel (0, 0): the samples within 2 px of its centre, weighted by 1 - d / 2.
    x, y, radiance = columns["x"], columns["y"], columns["radiance"]
    weight = np.maximum(0.0, 1.0 - np.hypot(x - 0.5, y - 0.5) / 2.0)
    expected = (weight[:, None] * radiance).sum(axis=0) / weight.sum()
    np.testing.assert_allclose(tent[0, 0], expected, rtol=1e-5)
    # A tent wide enough to reach every sample smooths the image towards one colour.
    wide = tlfr.reconstruct(buf, method="tent", tent_radius=32.0)
    assert wide.std(axis=(0, 1)).max() < 0.5 * tent.std(axis=(0, 1)).min()
    with pytest.raises(ValueError, match="tent radius"):
        tlfr.reconstruct(buf, method="tent", tent_radius=0.0)


def test_frames_of_an_animation_move_on_and_frame_zero_is_the_scene():
    first = tlfr.render("dof_motion_toys", 2, 48, 27)
    assert np.array_equal(tlfr.render("dof_motion_toys", 2, 48, 27, frame=0).radiance,
                          first.radiance)
    later = tlfr.render("dof_motion_toys", 2, 48, 27, frame=3)
    assert later.radiance.shape == first.radiance.shape
    assert not np.array_equal(later.radiance, first.radiance)


def test_reconstruct_shape_dtype_and_stats():
    buf = tlfr.render("chairs", 2, 48, 27, seed=3)
    image, stats = tlfr.reconstruct(buf, rps=16, stats=True)
    assert image.shape == (27, 48, 3) and image.dtype == np.float32
    assert np.isfinite(image).all() and image.max() > 0
    assert stats["queries"] == 48 * 27 * 16 and stats["nominal_spp"] == 2


def test_reconstruction_on_a_gpu_agrees_with_the_cpu():
    # CI's lavapipe serves as the GPU.
    buf = tlfr.render("chairs", 2, 48, 27, seed=3)
    cpu, cpu_stats = tlfr.reconstruct(buf, rps=8, stats=True)
    gpu, gpu_stats = tlfr.reconstruct(buf, rps=8, stats=True, device="gpu")
    assert cpu_stats["device"] == "cpu" and gpu_stats["device"].startswith("gpu: ")
    assert gpu.shape == cpu.shape and np.isfinite(gpu).all()
    mse = float(np.mean((np.clip(gpu, 0, 1) - np.clip(cpu, 0, 1)) ** 2))
    assert mse <= 1e-6, mse
    assert np.array_equal(gpu, tlfr.reconstruct(buf, rps=8, device="gpu"))
    with pytest.raises(ValueError, match="cpu, gpu or auto"):
        tlfr.reconstruct(buf, device="tpu")
    shadowed = tlfr.render("shadows", 2, 48, 27, seed=3, shadow_spp=2)
    cpu = tlfr.reconstruct(shadowed, rps=8)
    gpu, gpu_stats = tlfr.reconstruct(shadowed, rps=8, stats=True, device="gpu")
    assert gpu_stats["device"].startswith("gpu: ") and np.isfinite(gpu).all()
    mse = float(np.mean((np.clip(gpu, 0, 1) - np.clip(cpu, 0, 1)) ** 2))
    assert mse <= 1e-6, mse


def test_box_blend_can_be_left_out():
    buf = tlfr.render("chairs", 16, 48, 27, seed=3)
    combined = tlfr.reconstruct(buf, rps=16)
    alone = tlfr.reconstruct(buf, rps=16, box_blend=False)
    box = tlfr.reconstruct(buf, method="box")
    assert not np.array_equal(combined, alone)
    # Blended by weight, then corrected by the local bias box reveals: both move the image
    # from the locations' mean towards box.
    assert np.mean((combined - box) ** 2) < np.mean((alone - box) ** 2)


def test_reconstruct_options_are_checked(columns):
    buf = make(columns)
    with pytest.raises(ValueError, match="unknown method"):
        tlfr.reconstruct(buf, method="magic")
    with pytest.raises(ValueError, match="threads"):
        tlfr.reconstruct(buf, threads=0)
    with pytest.raises(ValueError, match="thin-lens"):
        tlfr.reconstruct(buf, aperture=0.2)
    with pytest.raises(ValueError, match="thin-lens"):
        tlfr.reconstruct(buf, focus_distance=2.0, aperture=0.2)
    pinhole = tlfr.SampleBuffer.from_arrays(8, 4, **columns)
    with pytest.raises(ValueError, match="neither thin-lens parameters nor a finite focus"):
        tlfr.reconstruct(pinhole, focus_distance=2.0)


def test_refocus_to_the_same_lens_changes_nothing_and_a_new_focus_does():
    buf = tlfr.render("foliage", 2, 48, 27, seed=1)
    lens = buf.thin_lens
    plain = tlfr.reconstruct(buf, rps=8)
    same = tlfr.reconstruct(
        buf, rps=8, focus_distance=lens["focus_distance"], aperture=lens["lens_radius"]
    )
    np.testing.assert_allclose(same, plain, atol=1e-6)
    refocused = tlfr.reconstruct(buf, rps=8, focus_distance=lens["focus_distance"] * 3)
    assert np.abs(refocused - plain).mean() > 1e-3
    pinhole = tlfr.reconstruct(buf, rps=8, aperture=0.0)
    assert np.abs(pinhole - plain).mean() > 1e-3
    # Refocusing moves the samples, so box integration of the moved samples refocuses too.
    box = tlfr.reconstruct(buf, method="box")
    assert np.abs(tlfr.reconstruct(buf, method="box", aperture=0.0) - box).mean() > 1e-3


def test_refocusing_matches_a_render_at_the_new_focus(tmp_path):
    """Chairs refocused to twice its focus distance against the preset rendered that way."""
    import json
    from pathlib import Path

    preset = Path(__file__).resolve().parents[2] / "crates/tlfr-render/scenes/chairs.json"
    if not preset.is_file():
        pytest.skip("needs the repository's scene files")
    scene = json.loads(preset.read_text())
    focus = scene["camera"]["focus_distance"] * 2
    scene["camera"]["focus_distance"] = focus
    path = tmp_path / "chairs_far.json"
    path.write_text(json.dumps(scene))
    buf = tlfr.render("chairs", 4, 80, 45, seed=2)
    reference = tlfr.render_reference(str(path), 256, 80, 45, seed=9)
    refocused = tlfr.reconstruct(buf, rps=32, focus_distance=focus)
    as_rendered = tlfr.reconstruct(buf, rps=32)
    # Measured: 26.5 dB refocused against 24.2 dB as rendered.
    assert tlfr.metrics.psnr(refocused, reference) > tlfr.metrics.psnr(as_rendered, reference) + 1.5


def test_results_do_not_depend_on_threads_and_run_concurrently():
    buf = tlfr.render("chairs", 2, 48, 27, seed=2)
    one = tlfr.reconstruct(buf, rps=8, threads=1)
    results = [None, None]

    def work(i):
        results[i] = tlfr.reconstruct(buf, rps=8, threads=2)

    workers = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    for r in results:
        np.testing.assert_array_equal(r, one)


def test_reconstruction_releases_the_interpreter():
    """Python code keeps running in the main thread while another thread reconstructs."""
    import time

    buf = tlfr.render("chairs", 4, 96, 54, seed=4)
    span = {}

    def work():
        span["start"] = time.perf_counter()
        tlfr.reconstruct(buf, rps=64)
        span["end"] = time.perf_counter()

    worker = threading.Thread(target=work)
    ticks = []
    worker.start()
    while worker.is_alive():
        ticks.append(time.perf_counter())
    worker.join()
    start, end = span["start"], span["end"]
    middle = [t for t in ticks if start + 0.1 * (end - start) < t < end - 0.1 * (end - start)]
    # Holding the lock for the whole call would leave the main thread no tick in the middle.
    assert len(middle) > 100


def test_render_and_reference():
    assert "butterflies" in tlfr.preset_names()
    buf = tlfr.render("shadows", 2, 32, 18, extra_channels=True)
    assert buf.len == 32 * 18 * 2 and buf.spp_range == (2, 2)
    assert {"albedo", "normal"} <= set(buf.channel_names)
    assert buf.channel("normal").shape == (buf.len, 3)
    assert buf.channel("missing") is None
    wide = tlfr.render("shadows", 2, 32, 18, overscan=3)
    assert (wide.width, wide.height, wide.display_window) == (38, 24, (3, 3, 32, 18))
    assert buf.display_window is None
    assert tlfr.reconstruct(wide, rps=2).shape == (18, 32, 3)
    ref = tlfr.render_reference("shadows", 8, 32, 18)
    assert ref.shape == (18, 32, 3) and ref.dtype == np.float32
    with pytest.raises(ValueError, match="unknown scene"):
        tlfr.render("no-such-scene", 1)
    with pytest.raises(ValueError):
        tlfr.render("chairs", 0)


def test_a_shadow_light_field_gives_soft_shadows_and_survives_a_round_trip(tmp_path):
    buf = tlfr.render("shadows", 4, 128, 72, seed=1, shadow_spp=4)
    assert buf.has_shadow_field and "shadow field 128x72" in repr(buf)
    assert {"albedo", "normal", "direct"} <= set(buf.channel_names)
    assert not tlfr.render("shadows", 1, 16, 16).has_shadow_field
    shadowed = tlfr.reconstruct(buf, rps=32)
    unshadowed = tlfr.reconstruct(buf, rps=32, shadows=False)
    reference = tlfr.render_reference("shadows", 256, 128, 72, seed=1000)
    brute_force = tlfr.render("shadows", 4, 128, 72, seed=1)
    box = tlfr.reconstruct(brute_force, method="box")
    # The camera samples traced no shadow rays: only the light field darkens the shadows, and
    # with it the image beats box integration of brute-force samples at the same rays.
    psnr = {name: tlfr.metrics.psnr(image, reference)
            for name, image in (("7d", shadowed), ("none", unshadowed), ("box", box))}
    assert psnr["7d"] > psnr["box"] + 1.5 and psnr["7d"] > psnr["none"] + 5.0, psnr
    path = tmp_path / "shadowed.tlfr"
    buf.save(path)
    again = tlfr.load(path)
    assert again.has_shadow_field
    np.testing.assert_array_equal(tlfr.reconstruct(again, rps=32), shadowed)
    for bad in ("shadowed.bin", "shadowed.txt"):
        with pytest.raises(ValueError, match="only .tlfr files hold"):
            buf.save(tmp_path / bad)
    with pytest.raises(ValueError, match="no spatial index"):
        buf.save(tmp_path / "indexed.tlfr", index_tile=16)
    with pytest.raises(ValueError, match="shadows=False"):
        tlfr.reconstruct(buf, method="box")
    assert tlfr.reconstruct(buf, method="box", shadows=False).shape == (72, 128, 3)
    with pytest.raises(ValueError, match="shadow_grid needs shadow_spp"):
        tlfr.render("shadows", 1, 16, 16, shadow_grid=(8, 8))
    with pytest.raises(ValueError, match="no area light"):
        tlfr.render("texture_checker", 1, 16, 16, shadow_spp=1)


def test_the_lens_integral_helps_a_textured_wall_far_out_of_focus():
    buf = tlfr.render("defocus_pebbles", 4, 160, 90, seed=1)
    reference = tlfr.render_reference("defocus_pebbles", 256, 160, 90, seed=1000)
    plain = tlfr.reconstruct(buf, rps=32, lens_integral=False)
    lens = tlfr.reconstruct(buf, rps=32)
    gain = tlfr.metrics.psnr(lens, reference) - tlfr.metrics.psnr(plain, reference)
    assert gain > 2.0, gain
    # Refocused samples are reconstructed by their locations alone.
    refocused = tlfr.reconstruct(buf, rps=8, focus_distance=3.0)
    unused = tlfr.reconstruct(buf, rps=8, focus_distance=3.0, lens_integral=False)
    assert np.array_equal(refocused, unused)
