"""The Mitsuba 3 adapter: lens and motion conventions, and reconstruction quality."""

import numpy as np
import pytest

import tlfr

mi = pytest.importorskip("mitsuba")
tm = pytest.importorskip("tlfr.mitsuba")

MOTION = np.array([0.3, 0.1, -0.2])


@pytest.fixture(scope="module")
def scene():
    return tm.load(tm.cornell_box(48, 48, aperture_radius=0.25, focus_distance=3.0, max_depth=2))


@pytest.fixture(scope="module")
def moving(scene):
    return tm.sample_scene(scene, 2, seed=3, camera_motion=MOTION)


def world_points(buf, frame):
    """Inverts tlfr's lens model: each sample's surface point, lens centres and lens points."""
    c0, c1 = buf.coc
    w = buf.w.astype(np.float64)
    coc = c0 / w + c1
    u, v = buf.u.astype(np.float64), buf.v.astype(np.float64)
    px = buf.x - coc * u
    py = buf.y - coc * v
    k = frame.pixels_per_unit
    centre = frame.origin + buf.t[:, None].astype(np.float64) * MOTION
    cam_x = (px - buf.width / 2) * w / k
    cam_y = (py - buf.height / 2) * w / k
    world = centre + np.outer(cam_x, frame.right) + np.outer(cam_y, frame.down)
    world += np.outer(w, frame.forward)
    lens = centre + frame.aperture_radius * (np.outer(u, frame.right) + np.outer(v, frame.down))
    return world, lens, centre


def test_coc_constants_follow_the_thin_lens_formula(scene, moving):
    frame = tm.camera_frame(scene.sensors()[0])
    assert frame.aperture_radius == pytest.approx(0.25)
    c0, c1 = moving.coc
    assert c0 / 3.0 + c1 == pytest.approx(0.0, abs=1e-9)  # in focus at 3.0
    assert c1 == pytest.approx(0.25 * frame.pixels_per_unit / 3.0, rel=1e-9)
    assert moving.thin_lens["lens_radius"] == pytest.approx(0.25)


def test_samples_sit_at_pinhole_projection_plus_coc_times_lens_position(scene, moving):
    """x, y = pinhole(P) + coc(w) (u, v): the point rebuilt that way is where the ray from
    the lens point (u, v) really hits the scene."""
    frame = tm.camera_frame(scene.sensors()[0])
    world, lens, _ = world_points(moving, frame)
    assert np.abs(moving.u).max() > 0.9  # the whole lens is sampled
    seen = moving.w < 100.0
    d = world - lens
    dist = np.linalg.norm(d, axis=1)
    d /= dist[:, None]
    hit = hit_distances(scene, lens[seen], d[seen])
    np.testing.assert_allclose(hit, dist[seen], rtol=2e-3, atol=2e-3)


def hit_distances(scene, origins, directions):
    """Distance to the first hit along each ray: one wavefront in vectorised variants, one
    ray at a time in scalar ones."""
    if mi.variant().startswith("scalar"):
        rays = (mi.Ray3f(mi.Point3f(*map(float, o)), mi.Vector3f(*map(float, d)))
                for o, d in zip(origins, directions))
        return np.array([float(scene.ray_intersect(ray).t) for ray in rays])
    ray = mi.Ray3f(mi.Point3f(*origins.T), mi.Vector3f(*directions.T))
    return np.array(scene.ray_intersect(ray).t).reshape(-1)


def test_image_orientation_red_wall_on_the_left(moving):
    albedo = moving.channel("albedo")
    red = (albedo[:, 0] > 2 * albedo[:, 1]) & (moving.w < 100)
    green = (albedo[:, 1] > 2 * albedo[:, 0]) & (moving.w < 100)
    assert red.sum() > 50 and green.sum() > 50
    assert moving.x[red].mean() < moving.width / 2 < moving.x[green].mean()


def test_motion_vectors_move_points_with_the_camera(scene, moving):
    """Reprojected to t = 0 with the motion vector, each point lands where the camera at
    t = 0 sees it."""
    frame = tm.camera_frame(scene.sensors()[0])
    world, _, _ = world_points(moving, frame)
    c0, c1 = moving.coc
    w = moving.w.astype(np.float64)
    p = np.stack([moving.x, moving.y], axis=1) - (c0 / w + c1)[:, None] * np.stack(
        [moving.u, moving.v], axis=1
    )
    hom = np.concatenate([p * w[:, None], w[:, None]], axis=1)
    at0 = hom - moving.t[:, None] * moving.motion
    cam0 = frame.to_camera(world, frame.origin[None, :])
    expected = frame.project(cam0)
    seen = w < 100.0
    np.testing.assert_allclose(at0[seen, 2], cam0[seen, 2], rtol=1e-4)
    np.testing.assert_allclose(at0[seen, :2] / at0[seen, 2:], expected[seen], atol=2e-3)
    assert np.abs(moving.motion[:, 0]).max() > 1.0


def test_bad_arguments():
    with pytest.raises(ValueError, match="spp"):
        tm.sample_scene(tm.cornell_box(16, 16), 0)
    with pytest.raises(ValueError, match="camera_motion"):
        tm.sample_scene(tm.cornell_box(16, 16), 1, camera_motion=(1.0, 2.0))


def test_tlfr_from_4_spp_beats_box_at_32_spp_on_the_cornell_box():
    """Against Mitsuba's own 1024-spp render of a strongly defocused Cornell box."""
    scene = tm.load(tm.cornell_box(160, 160, aperture_radius=0.25, focus_distance=3.0, max_depth=4))
    reference = tm.render_reference(scene, 1024, seed=7)
    sparse = tm.sample_scene(scene, 4, seed=1)
    dense = tm.sample_scene(scene, 32, seed=2)
    ours = tlfr.reconstruct(sparse, rps=128)
    brute = tlfr.reconstruct(dense, method="box")
    mse = lambda image: float(((image - reference) ** 2).mean())  # noqa: E731
    assert ours.shape == reference.shape == (160, 160, 3)
    assert mse(ours) < mse(brute)


SCALAR_SCRIPT = """
import sys, numpy as np, mitsuba as mi
mi.set_variant("scalar_rgb")
from tlfr import mitsuba as tm
scene = tm.load(tm.cornell_box(12, 12, aperture_radius=0.25, focus_distance=3.0, max_depth=2))
buf = tm.sample_scene(scene, 2, seed=5, camera_motion=[0.3, 0.1, -0.2])
np.savez(sys.argv[1], **buf.arrays(), coc=np.array(buf.coc))
"""


def test_scalar_variant_samples_the_same_geometry(tmp_path):
    """The one-ray-at-a-time path of scalar variants agrees with the vectorised one."""
    import subprocess
    import sys

    out = tmp_path / "scalar.npz"
    subprocess.run([sys.executable, "-c", SCALAR_SCRIPT, str(out)], check=True, timeout=300)
    scalar = np.load(out)
    scene = tm.load(tm.cornell_box(12, 12, aperture_radius=0.25, focus_distance=3.0, max_depth=2))
    vector = tm.sample_scene(scene, 2, seed=5, camera_motion=MOTION).arrays()
    np.testing.assert_allclose(scalar["coc"], tm.camera_frame(scene.sensors()[0]).coc(), rtol=1e-6)
    for name in ("x", "y", "u", "v", "t", "w", "motion", "normal"):
        np.testing.assert_allclose(scalar[name], vector[name], rtol=1e-4, atol=1e-4, err_msg=name)


def test_llvm_probe_survives_an_aborting_backend(monkeypatch, capfd):
    """A backend that aborts the probe's process leaves this one running on scalar_rgb, with
    one warning line naming the package to install; the verdict is kept for child processes."""
    monkeypatch.delenv(tm.LLVM_ENV, raising=False)
    monkeypatch.setattr(tm, "_PROBE", "import os; os.abort()")
    assert tm._llvm_works() is False
    warning = capfd.readouterr().err
    assert warning.count("\n") == 1 and "libllvm19" in warning and "scalar_rgb" in warning
    assert tm.os.environ[tm.LLVM_ENV] == "0"
    monkeypatch.setattr(tm, "_PROBE", "raise SystemExit(0)")
    assert tm._llvm_works() is False  # the verdict stands without a new probe
    monkeypatch.delenv(tm.LLVM_ENV)
    assert tm._llvm_works() is True
    assert capfd.readouterr().err == ""


CHOSEN_SCRIPT = """
from tlfr import mitsuba as tm
variant = tm.set_variant()
scene = tm.load(tm.cornell_box(8, 8, max_depth=2))
assert tm.sample_scene(scene, 1).len == 64
print(variant)
"""


def test_the_chosen_variant_samples_a_scene_without_aborting(tmp_path):
    """Whatever LLVM this machine has, the default choice of variant works."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != tm.LLVM_ENV}
    proc = subprocess.run([sys.executable, "-c", CHOSEN_SCRIPT], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split()[-1] in ("llvm_ad_rgb", "scalar_rgb")
