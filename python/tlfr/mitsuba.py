"""Sample buffers from Mitsuba 3 scenes.

:func:`sample_scene` traces any Mitsuba 3 scene whose first sensor is a ``thinlens`` or
``perspective`` camera at chosen (x, y, u, v, t) through ``sensor.sample_ray``, takes the
radiance from the scene's own integrator (``integrator.sample``), the camera-space depth and
the albedo / normal channels from ``scene.ray_intersect``, and derives the circle of
confusion from the sensor, so the result reconstructs with :func:`tlfr.reconstruct`.

Conventions (tlfr's, see ``tlfr_core::camera``): camera space has X along increasing pixel
x, Y along increasing pixel y (down) and Z = w along the view axis; a lens position (u, v)
on the unit disk is the camera-space point ``aperture_radius * (u, v, 0)``, so a sample lands
at its pinhole projection plus ``coc(w) * (u, v)`` with ``coc(w) = C0 / w + C1``.

Motion: Mitsuba 3.9 has no shape motion, so the only motion supported is a linear camera
translation over the shutter (``camera_motion``, world units from t = 0 to t = 1), which
moves every ray origin with its sample's time; the motion vectors are exact for it. The
``llvm_ad_rgb`` variant is used when Dr.Jit's LLVM backend is available and works (all
samples of a chunk as one wavefront), else ``scalar_rgb``, which traces one sample at a time
(correct but slow: use it for small images only).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from . import _tlfr

#: Largest number of samples traced as one wavefront.
CHUNK = 1 << 20
#: Depth given to samples whose ray leaves the scene.
BACKGROUND_DEPTH = 1.0e4


#: Environment variable holding whether ``llvm_ad_rgb`` works here (``1``) or not (``0``):
#: set by the probe of :func:`set_variant` for this process and the processes it starts, or
#: beforehand to skip the probe.
LLVM_ENV = "TLFR_MITSUBA_LLVM"
#: Longest wait for the probe (it compiles a few kernels).
PROBE_TIMEOUT = 300

#: What the probe runs in a child interpreter: the calls :func:`sample_scene` and references
#: make, on a tiny scene. An LLVM that Dr.Jit loads but cannot compile its kernels with (such
#: as LLVM 14 or 15: "Cannot select: fminimum") aborts the process, hence the child.
_PROBE = """
import mitsuba as mi
mi.set_variant("llvm_ad_rgb")
from tlfr import mitsuba as tm
scene = tm.load(tm.cornell_box(8, 8, max_depth=3))
tm.sample_scene(scene, 1, camera_motion=[0.1, 0.0, 0.0])
mi.render(scene, spp=1)
"""


def _llvm_works() -> bool:
    """Whether the ``llvm_ad_rgb`` variant runs here, probed once in a child interpreter (the
    verdict is kept in :data:`LLVM_ENV`). Prints one line when it does not."""
    verdict = os.environ.get(LLVM_ENV)
    if verdict in ("0", "1"):
        return verdict == "1"
    try:
        probe = subprocess.run(
            [sys.executable, "-c", _PROBE],
            cwd=tempfile.gettempdir(),
            capture_output=True,
            text=True,
            timeout=PROBE_TIMEOUT,
        )
        works = probe.returncode == 0
        why = f"exit status {probe.returncode}" if probe.returncode >= 0 else (
            f"killed by signal {-probe.returncode}"
        )
    except subprocess.TimeoutExpired:
        works, why = False, f"no answer in {PROBE_TIMEOUT} s"
    os.environ[LLVM_ENV] = "1" if works else "0"
    if not works:
        print(
            f"warning: tlfr.mitsuba: Mitsuba's llvm_ad_rgb variant fails on this machine "
            f"({why}; Dr.Jit needs a newer LLVM, e.g. Debian's libllvm19: "
            f"apt-get install libllvm19), using scalar_rgb (slower)",
            file=sys.stderr,
        )
    return works


def set_variant() -> str:
    """Selects a Mitsuba variant unless one is already set: ``llvm_ad_rgb`` when Dr.Jit's LLVM
    backend is present and works (probed once in a child process, see :data:`LLVM_ENV`),
    else ``scalar_rgb``. Returns the variant in use."""
    import mitsuba as mi

    if mi.variant() is not None:
        return mi.variant()
    import drjit as dr

    llvm = "llvm_ad_rgb" in mi.variants() and dr.has_backend(dr.JitBackend.LLVM)
    mi.set_variant("llvm_ad_rgb" if llvm and _llvm_works() else "scalar_rgb")
    return mi.variant()


def load(scene) -> "object":
    """A loaded ``mi.Scene`` from a scene dict (after :func:`set_variant`); scenes pass through."""
    import mitsuba as mi

    set_variant()
    return mi.load_dict(scene) if isinstance(scene, dict) else scene


def cornell_box(
    width: int = 160,
    height: int = 160,
    aperture_radius: float = 0.25,
    focus_distance: float = 3.0,
    max_depth: int = 6,
) -> dict:
    """Mitsuba's Cornell box (``mi.cornell_box()``) with a thin-lens sensor (by default focused
    on the front edge of the short box, with a wide aperture that blurs the back wall), a box
    pixel filter and the given film size and path depth."""
    import mitsuba as mi

    set_variant()
    scene = mi.cornell_box()
    sensor = scene["sensor"]
    sensor["type"] = "thinlens"
    sensor["aperture_radius"] = aperture_radius
    sensor["focus_distance"] = focus_distance
    sensor["film"]["width"] = width
    sensor["film"]["height"] = height
    sensor["film"]["rfilter"] = {"type": "box"}
    scene["integrator"] = {"type": "path", "max_depth": max_depth}
    return scene


@dataclass
class CameraFrame:
    """A Mitsuba sensor in tlfr's camera conventions."""

    width: int
    height: int
    origin: np.ndarray
    right: np.ndarray
    down: np.ndarray
    forward: np.ndarray
    #: Pixels per unit of image plane at distance 1 (tlfr's K).
    pixels_per_unit: float
    aperture_radius: float
    focus_distance: float
    shutter: tuple

    @property
    def fov_y(self) -> float:
        """Field of view across the shorter image side, in radians."""
        return 2.0 * math.atan(min(self.width, self.height) / (2.0 * self.pixels_per_unit))

    def coc(self) -> tuple:
        """``(C0, C1)`` by the thin-lens formula of ALGORITHM.md."""
        if self.aperture_radius <= 0.0:
            return (0.0, 0.0)
        focus = self.focus_distance
        focal = 1.0 / (1.0 + 1.0 / focus)
        c1 = self.aperture_radius * focal / (focus - focal) * self.pixels_per_unit
        return (-c1 * focus, c1)

    def to_camera(self, points: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """World points (N, 3) relative to per-sample lens centres (N, 3) in camera space."""
        rel = points - origin
        return np.stack([rel @ self.right, rel @ self.down, rel @ self.forward], axis=1)

    def project(self, camera_points: np.ndarray) -> np.ndarray:
        """Pinhole pixel positions (N, 2) of camera-space points."""
        z = camera_points[:, 2]
        x = self.width / 2 + self.pixels_per_unit * camera_points[:, 0] / z
        y = self.height / 2 + self.pixels_per_unit * camera_points[:, 1] / z
        return np.stack([x, y], axis=1)


def _scalar(value) -> float:
    return float(np.asarray(value).reshape(-1)[0])


def _shutter(sensor) -> tuple:
    """Open and close times; a zero-length Mitsuba shutter (the default) reads as [0, 1]."""
    open_, duration = float(sensor.shutter_open()), float(sensor.shutter_open_time())
    return (open_, open_ + duration) if duration > 0.0 else (0.0, 1.0)


def camera_frame(sensor) -> CameraFrame:
    """The tlfr camera frame of a Mitsuba ``thinlens`` or ``perspective`` sensor."""
    import mitsuba as mi

    params = mi.traverse(sensor)
    keys = set(params.keys())
    if "x_fov" not in keys:
        raise ValueError(
            f"sensor {sensor.class_().name() if hasattr(sensor, 'class_') else sensor}: "
            "only perspective and thinlens sensors are supported"
        )
    film = sensor.film()
    width, height = (int(v) for v in np.asarray(film.crop_size()).reshape(-1)[:2])
    offset = np.asarray(film.crop_offset()).reshape(-1)[:2]
    if np.any(offset != 0) or tuple(np.asarray(film.size()).reshape(-1)[:2]) != (width, height):
        raise ValueError("films with a crop window are not supported")
    matrix = np.asarray(sensor.world_transform().matrix, dtype=np.float64).reshape(-1, 4, 4)[0]
    # Mitsuba's camera space: +X left, +Y up, +Z forward; tlfr's: right, down, forward.
    left, up, forward = (matrix[:3, i] / np.linalg.norm(matrix[:3, i]) for i in range(3))
    x_fov = math.radians(_scalar(params["x_fov"]))
    aperture = _scalar(params["aperture_radius"]) if "aperture_radius" in keys else 0.0
    focus = _scalar(params["focus_distance"]) if "focus_distance" in keys else 1.0
    return CameraFrame(
        width=width,
        height=height,
        origin=matrix[:3, 3].copy(),
        right=-left,
        down=-up,
        forward=forward,
        pixels_per_unit=width / (2.0 * math.tan(x_fov / 2.0)),
        aperture_radius=aperture,
        focus_distance=focus,
        shutter=_shutter(sensor),
    )


def _stratified_2d(rng: np.random.Generator, pixels: int, n: int) -> np.ndarray:
    """(pixels, n, 2) points in [0, 1)^2: a jittered grid when n is a square, else n-rooks,
    in a random order per pixel."""
    k = math.isqrt(n)
    if k * k == n:
        cells = np.arange(n)
        base = np.stack([cells % k, cells // k], axis=1)[None].repeat(pixels, axis=0)
        pts = (base + rng.random((pixels, n, 2))) / k
    else:
        rows = rng.permuted(np.tile(np.arange(n), (pixels, 1)), axis=1)
        cols = rng.permuted(np.tile(np.arange(n), (pixels, 1)), axis=1)
        pts = (np.stack([rows, cols], axis=2) + rng.random((pixels, n, 2))) / n
    order = rng.permuted(np.tile(np.arange(n), (pixels, 1)), axis=1)
    return np.take_along_axis(pts, order[..., None], axis=1)


def _stratified_1d(rng: np.random.Generator, pixels: int, n: int) -> np.ndarray:
    strata = rng.permuted(np.tile(np.arange(n), (pixels, 1)), axis=1)
    return (strata + rng.random((pixels, n))) / n


def sample_points(width: int, height: int, spp: int, seed: int = 0) -> dict:
    """Stratified sample positions in pixel order (row, column, sample): film position in
    [0, 1)^2 (``film``, (N, 2)), aperture sample in [0, 1)^2 (``aperture``), time (``t``),
    each dimension pair stratified per pixel and decorrelated by random permutations."""
    rng = np.random.default_rng(seed)
    pixels = width * height
    xy = _stratified_2d(rng, pixels, spp)
    lens = _stratified_2d(rng, pixels, spp)
    t = _stratified_1d(rng, pixels, spp)
    py, px = np.divmod(np.arange(pixels), width)
    film = np.empty((pixels, spp, 2))
    film[..., 0] = (px[:, None] + xy[..., 0]) / width
    film[..., 1] = (py[:, None] + xy[..., 1]) / height
    return {
        "film": film.reshape(-1, 2),
        "aperture": lens.reshape(-1, 2),
        "t": t.reshape(-1),
    }


def _trace_scalar(mi, scene, sensor, integrator, frame, film, aperture, t, motion, seed):
    """:func:`_trace_chunk` for scalar variants: one ray at a time."""
    n = len(t)
    out = {k: np.zeros((n, 3)) for k in ("radiance", "point", "normal", "albedo", "origin")}
    out["direction"] = np.zeros((n, 3))
    out["valid"] = np.zeros(n, dtype=bool)
    sampler = mi.load_dict({"type": "independent", "sample_count": 1})
    sampler.seed(seed)
    open_, close = frame.shutter
    for i in range(n):
        ray, _ = sensor.sample_ray(
            open_ + t[i] * (close - open_), 0.5, mi.Point2f(*film[i]), mi.Point2f(*aperture[i])
        )
        origin = np.array(ray.o, dtype=np.float64) + t[i] * motion
        ray.o = mi.Point3f(*origin)
        radiance, _, _ = integrator.sample(scene, sampler, ray)
        si = scene.ray_intersect(ray)
        out["radiance"][i] = np.array(radiance, dtype=np.float64).reshape(-1)[:3]
        out["origin"][i] = origin
        out["direction"][i] = np.array(ray.d, dtype=np.float64)
        out["valid"][i] = bool(si.is_valid())
        if out["valid"][i]:
            out["point"][i] = np.array(si.p, dtype=np.float64)
            out["normal"][i] = np.array(si.sh_frame.n, dtype=np.float64)
            reflectance = si.bsdf().eval_diffuse_reflectance(si)
            out["albedo"][i] = np.array(reflectance, dtype=np.float64).reshape(-1)[:3]
        sampler.advance()
    return out


def _trace_chunk(mi, scene, sensor, integrator, frame, film, aperture, t, motion, seed):
    """Radiance, hit points, validity, albedo, normal and lens points of one chunk."""
    import drjit as dr

    if mi.variant().startswith("scalar"):
        return _trace_scalar(mi, scene, sensor, integrator, frame, film, aperture, t, motion, seed)
    n = len(t)
    shutter_time = mi.Float(frame.shutter[0] + t * (frame.shutter[1] - frame.shutter[0]))
    ray, _ = sensor.sample_ray(
        shutter_time,
        mi.Float(np.full(n, 0.5)),
        mi.Point2f(film[:, 0], film[:, 1]),
        mi.Point2f(aperture[:, 0], aperture[:, 1]),
    )
    origin = np.array(ray.o, dtype=np.float64).reshape(3, -1).T
    direction = np.array(ray.d, dtype=np.float64).reshape(3, -1).T
    shift = t[:, None] * motion[None, :]
    origin = origin + shift
    ray.o = mi.Point3f(origin[:, 0], origin[:, 1], origin[:, 2])
    sampler = mi.load_dict({"type": "independent", "sample_count": 1})
    sampler.seed(seed, n)
    radiance, _, _ = integrator.sample(scene, sampler, ray)
    si = scene.ray_intersect(ray)
    albedo = si.bsdf().eval_diffuse_reflectance(si)
    dr.eval(radiance, si.p, si.sh_frame.n, albedo)
    as_rows = lambda v: np.array(v, dtype=np.float64).reshape(3, -1).T  # noqa: E731
    return {
        "radiance": as_rows(radiance),
        "point": as_rows(si.p),
        "valid": np.array(si.is_valid(), dtype=bool).reshape(-1),
        "normal": as_rows(si.sh_frame.n),
        "albedo": as_rows(albedo),
        "origin": origin,
        "direction": direction,
    }


def _depth_gradient(frame: CameraFrame, cam_points, cam_normals, w):
    """Screen-space gradients of w for the plane through each hit point."""
    n_dot_p = np.einsum("ij,ij->i", cam_normals, cam_points)
    safe = np.abs(n_dot_p) > 1e-9
    scale = np.where(safe, -(w**2) / (frame.pixels_per_unit * np.where(safe, n_dot_p, 1.0)), 0.0)
    return scale * cam_normals[:, 0], scale * cam_normals[:, 1]


def sample_scene(
    scene,
    spp: int,
    seed: int = 0,
    camera_motion: Optional[Sequence[float]] = None,
    extra_channels: bool = True,
):
    """Traces ``spp`` samples per pixel of a Mitsuba scene into a :class:`tlfr.SampleBuffer`.

    ``scene`` is a loaded ``mi.Scene`` or a scene dict; its first sensor must be ``thinlens``
    or ``perspective``. Radiance comes from the scene's integrator. ``camera_motion`` is a
    world-space translation of the camera over the shutter (t = 0 to 1). With
    ``extra_channels`` the buffer carries ``albedo`` and ``normal`` channels (first hit).
    """
    import mitsuba as mi

    scene = load(scene)
    if spp < 1:
        raise ValueError(f"spp {spp}: at least one sample per pixel")
    sensor = scene.sensors()[0]
    frame = camera_frame(sensor)
    motion = np.zeros(3) if camera_motion is None else np.asarray(camera_motion, dtype=np.float64)
    if motion.shape != (3,) or not np.all(np.isfinite(motion)):
        raise ValueError(f"camera_motion {camera_motion!r}: expected three finite numbers")
    points = sample_points(frame.width, frame.height, spp, seed)
    total = len(points["t"])
    integrator = scene.integrator()
    parts = []
    for start in range(0, total, CHUNK):
        sl = slice(start, min(start + CHUNK, total))
        parts.append(
            _trace_chunk(
                mi,
                scene,
                sensor,
                integrator,
                frame,
                points["film"][sl],
                points["aperture"][sl],
                points["t"][sl],
                motion,
                seed * 7919 + start // CHUNK,
            )
        )
    traced = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return _assemble(frame, points, traced, motion, extra_channels)


def _assemble(frame: CameraFrame, points, traced, motion, extra_channels):
    t = points["t"]
    lens_centre = frame.origin[None, :] + t[:, None] * motion[None, :]
    # The lens point where each ray leaves the aperture plane (ray origins sit at the near
    # clip plane, slightly in front of it).
    o, d = traced["origin"], traced["direction"]
    back = ((o - lens_centre) @ frame.forward) / (d @ frame.forward)
    lens = o - back[:, None] * d - lens_centre
    if frame.aperture_radius > 0.0:
        u = (lens @ frame.right) / frame.aperture_radius
        v = (lens @ frame.down) / frame.aperture_radius
    else:
        u, v = _concentric_disk(points["aperture"])
    radius = np.hypot(u, v)
    scale = np.where(radius > 1.0, 1.0 / np.maximum(radius, 1e-12), 1.0)
    u, v = u * scale, v * scale

    valid = traced["valid"]
    far = o + d * (BACKGROUND_DEPTH / np.maximum(d @ frame.forward, 1e-6))[:, None]
    hit = np.where(valid[:, None], traced["point"], far)
    cam = frame.to_camera(hit, lens_centre)
    w = cam[:, 2]
    normals = np.array([frame.right, frame.down, frame.forward]) @ traced["normal"].T
    dwdx, dwdy = _depth_gradient(frame, cam, normals.T, w)
    dwdx, dwdy = np.where(valid, dwdx, 0.0), np.where(valid, dwdy, 0.0)
    # A static point seen by a camera translating by `motion`: camera space moves by -motion.
    dcam = -np.array([motion @ frame.right, motion @ frame.down, motion @ frame.forward])
    mv = np.array(
        [
            frame.pixels_per_unit * dcam[0] + frame.width / 2 * dcam[2],
            frame.pixels_per_unit * dcam[1] + frame.height / 2 * dcam[2],
            dcam[2],
        ]
    )
    width, height = frame.width, frame.height
    x = np.minimum(points["film"][:, 0] * width, np.nextafter(np.float32(width), 0))
    y = np.minimum(points["film"][:, 1] * height, np.nextafter(np.float32(height), 0))
    channels = {}
    if extra_channels:
        channels = {
            "albedo": np.where(valid[:, None], traced["albedo"], 0.0),
            "normal": np.where(valid[:, None], traced["normal"], 0.0),
        }
    thin_lens = None
    if frame.aperture_radius > 0.0:
        thin_lens = {
            "fov_y": frame.fov_y,
            "focus_distance": frame.focus_distance,
            "lens_radius": frame.aperture_radius,
        }
    return _tlfr.SampleBuffer.from_arrays(
        width,
        height,
        x=x,
        y=y,
        u=np.clip(u, -1.0, 1.0),
        v=np.clip(v, -1.0, 1.0),
        t=t,
        w=w,
        radiance=np.nan_to_num(traced["radiance"], nan=0.0, posinf=0.0, neginf=0.0),
        motion=np.broadcast_to(mv, (len(t), 3)),
        dwdx=dwdx,
        dwdy=dwdy,
        coc=frame.coc(),
        thin_lens=thin_lens,
        shutter=tuple(float(s) for s in frame.shutter),
        channels=channels,
    )


def _concentric_disk(square: np.ndarray):
    """Shirley's concentric map of [0, 1)^2 points onto the unit disk."""
    a = 2.0 * square[:, 0] - 1.0
    b = 2.0 * square[:, 1] - 1.0
    horizontal = np.abs(a) > np.abs(b)
    safe_a = np.where(a == 0, 1.0, a)
    safe_b = np.where(b == 0, 1.0, b)
    r = np.where(horizontal, a, b)
    phi = np.where(
        horizontal, (np.pi / 4) * (b / safe_a), (np.pi / 2) - (np.pi / 4) * (a / safe_b)
    )
    r = np.where((a == 0) & (b == 0), 0.0, r)
    return r * np.cos(phi), r * np.sin(phi)


def render_reference(scene, spp: int, seed: int = 0) -> np.ndarray:
    """Mitsuba's own render of ``scene`` at ``spp`` samples per pixel as (H, W, 3) float32."""
    import mitsuba as mi

    scene = load(scene)
    image = mi.render(scene, spp=spp, seed=seed)
    return np.array(image, dtype=np.float32)[..., :3]
