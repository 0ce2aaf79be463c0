"""A renderer's side of tlfr in numpy: samples an analytic scene and hands the arrays to
``tlfr.SampleBuffer.from_arrays``.

The scene, in camera space (X right, Y down, Z = w along the view axis): a checkered wall
at depth 8 and, in front of it, a striped disc of radius 0.6 that moves right, down and
towards the camera over the shutter. The thin lens is focused at depth 5.
"""

import math

import numpy as np

import tlfr

FOV_Y = math.radians(40.0)  # across the shorter image side
LENS_RADIUS = 0.3  # A, camera-space units
FOCUS_DISTANCE = 5.0  # F
WALL_DEPTH = 8.0
DISC_RADIUS = 0.6
DISC_START = np.array([-0.5, -0.2, 3.5])  # centre at t = 0
DISC_END = np.array([0.4, 0.1, 2.8])  # centre at t = 1


def concentric_disk(a, b):
    """Shirley-Chiu map of unit-square points onto the unit disk (tlfr's lens coordinates)."""
    sx, sy = 2.0 * a - 1.0, 2.0 * b - 1.0
    horizontal = np.abs(sx) > np.abs(sy)
    r = np.where(horizontal, sx, sy)
    safe_x = np.where(sx == 0.0, 1.0, sx)
    safe_y = np.where(sy == 0.0, 1.0, sy)
    phi = np.where(horizontal, np.pi / 4 * sy / safe_x, np.pi / 2 - np.pi / 4 * sx / safe_y)
    return r * np.cos(phi), r * np.sin(phi)


def sample_scene(width, height, spp, seed=0):
    """``spp`` samples per pixel of the scene as a ``tlfr.SampleBuffer``."""
    rng = np.random.default_rng(seed)
    n = width * height * spp
    pixel = np.repeat(np.arange(width * height), spp)  # pixel order: row, column, sample
    x = (pixel % width + rng.random(n)).astype(np.float32)
    y = (pixel // width + rng.random(n)).astype(np.float32)
    x = np.minimum(x, np.nextafter(np.float32(pixel % width + 1), np.float32(0)))
    y = np.minimum(y, np.nextafter(np.float32(pixel // width + 1), np.float32(0)))
    u, v = concentric_disk(rng.random(n), rng.random(n))
    t = rng.random(n)

    # K: the focal length in pixels; coc(w) = A K (1/F - 1/w) = C0 / w + C1.
    k = min(width, height) / (2.0 * math.tan(FOV_Y / 2.0))
    coc = (-LENS_RADIUS * k, LENS_RADIUS * k / FOCUS_DISTANCE)
    cx, cy = width / 2.0, height / 2.0

    # The ray from the lens point (A u, A v, 0) through pixel (x, y) on the plane in focus.
    lens = np.stack([LENS_RADIUS * u, LENS_RADIUS * v, np.zeros(n)], axis=1)
    focus = np.stack([FOCUS_DISTANCE * (x - cx) / k, FOCUS_DISTANCE * (y - cy) / k,
                      np.full(n, FOCUS_DISTANCE)], axis=1)
    direction = focus - lens  # its z is F: the point at depth z is lens + direction z / F

    centre = DISC_START + t[:, None] * (DISC_END - DISC_START)
    on_disc = lens + direction * (centre[:, 2] / FOCUS_DISTANCE)[:, None]
    local = on_disc - centre
    hits_disc = np.hypot(local[:, 0], local[:, 1]) <= DISC_RADIUS
    on_wall = lens + direction * (WALL_DEPTH / FOCUS_DISTANCE)
    point = np.where(hits_disc[:, None], on_disc, on_wall)

    stripes = np.floor(local[:, 0] / 0.15) % 2  # in the disc's own frame: they move with it
    checks = (np.floor(on_wall[:, 0] / 0.4) + np.floor(on_wall[:, 1] / 0.4)) % 2
    radiance = np.where(
        hits_disc[:, None],
        np.stack([0.9 - 0.6 * stripes, 0.3 + 0.5 * stripes, 0.2 + 0.0 * stripes], axis=1),
        np.stack([0.2 + 0.6 * checks, 0.25 + 0.5 * checks, 0.3 + 0.3 * checks], axis=1),
    )

    # Motion over the shutter of (x w, y w, w) at the lens centre, where x w = K X + cx Z:
    # a point of the disc moves with its centre, the wall stands still.
    d = DISC_END - DISC_START
    disc_motion = np.array([k * d[0] + cx * d[2], k * d[1] + cy * d[2], d[2]])
    motion = np.where(hits_disc[:, None], disc_motion, 0.0)

    return tlfr.SampleBuffer.from_arrays(
        width,
        height,
        x=x,
        y=y,
        u=u,
        v=v,
        t=t,
        w=point[:, 2],  # camera-space depth at the sample's time
        radiance=radiance,
        motion=motion,
        dwdx=np.zeros(n),  # both surfaces face the camera: depth constant across the screen
        dwdy=np.zeros(n),
        coc=coc,
        thin_lens={"fov_y": FOV_Y, "focus_distance": FOCUS_DISTANCE, "lens_radius": LENS_RADIUS},
    )


if __name__ == "__main__":
    buffer = sample_scene(128, 72, spp=4)
    report = tlfr.check(buffer)
    for field in report["fields"]:
        print(f"{field['field']:<8}{field['message']}")
    image = tlfr.reconstruct(buffer)  # (72, 128, 3) float32, linear radiance
