"""Denoising with Intel Open Image Denoise (OIDN), and reconstruction followed by it.

tlfr removes the noise of the distribution effects (defocus, motion blur), not the noise of
each sample's own shading; OIDN removes shading noise, and does best with albedo and normal
images that show what the colour shows. ``reconstruct(buffer, denoise="oidn")`` runs OIDN on
tlfr's colour with tlfr's own reconstructed albedo and normal
(:func:`tlfr.reconstruct_features`), which carry the same defocus and motion blur:

- where box integration's noise is shading noise (the noise OIDN is made for, white from
  pixel to pixel), OIDN of box's image with the same features is an estimate whose errors
  are nearly independent of those of OIDN of tlfr's image, whose noise is spread over a few
  pixels; up to :data:`BOX_SHARE` of it is averaged in, in proportion to the share of
  shading noise in box's noise, and less where the two denoised images disagree by more than
  tlfr's noise allows (:func:`agreement`); not for soft shadows from a shadow light field,
  whose samples have no shadowed colour of their own, nor with a new aperture;
- OIDN cannot tell fine texture, or the aliasing left by reconstruction, from noise, and on
  a clean image it only blurs; so that denoised image moves no pixel further from tlfr's
  than :data:`NOISE_LIMIT` times the shading noise tlfr's colour keeps there: that of its
  samples' own shading, and that of its locations' integration of shading (colour over
  albedo, so that texture does not count), which ``reconstruct_features(...,
  shading_noise=True)`` measures (for a shadow light field, on the camera samples'
  unshadowed colour: the reconstructed shadows' own noise is not in it);
- that limit also keeps out what OIDN gets right where tlfr's image is wrong without being
  noisy in shading: edges of fine in-focus texture placed from few samples, the integration
  of strong defocus over the lens. So the samples are split in two halves; tlfr's image of
  each, denoised as above (without box's image) and by OIDN alone (colour), is compared
  with box integration of the other half, whose noise is independent of theirs; and each
  pixel moves from the limited result towards OIDN of tlfr's image by the least-squares
  share of that step that the comparison finds over the
  :data:`VALIDATION_RADIUS` window (:func:`cross_validated`), rescaled from half of the
  samples to all of them; less where OIDN of box's image was averaged in, and not where
  box does not see the samples' own rays.

OIDN comes from the optional ``pyoidn`` package: ``pip install tlfr[oidn]``.
"""

from __future__ import annotations

import inspect
import math
from typing import Any, Optional

import numpy as np

from . import _tlfr

#: What ``pip`` installs to make OIDN available.
INSTALL_HINT = "pip install tlfr[oidn]"

#: How many standard deviations of the shading noise left in tlfr's colour OIDN with the
#: features may move a pixel by. Where shading is noise-free and smooth, OIDN can only blur
#: what tlfr reconstructed (fine texture, aliasing it cannot tell from noise), so it is kept
#: out; only the cross-validated step (:func:`cross_validated`) goes further.
NOISE_LIMIT = 2.0

#: The largest share of the denoised box image in the result, where all of box's noise is
#: shading noise: the two denoised images are then about equally good.
BOX_SHARE = 0.5

#: How many times the variance of tlfr's image the two denoised images may differ by (mean
#: square over a window) before the denoised box image's share falls: where box is much
#: noisier than its shading noise (strong defocus at 1 spp), OIDN makes up detail from it.
AGREEMENT = 2.0

#: Half-width in pixels of the windows over which :func:`cross_validated` weighs a denoised
#: image against box integration of the other half of the samples.
VALIDATION_RADIUS = 8

#: Half-width in pixels of the windows over which box's difference from tlfr's image
#: measures box's noise, and the two denoised images' difference is measured.
WINDOW_RADIUS = 2


def _pyoidn():
    """The ``pyoidn`` module, or an ImportError that says how to install it."""
    try:
        import pyoidn
    except ImportError as error:
        raise ImportError(
            f"denoising with OIDN needs the pyoidn package: {INSTALL_HINT}") from error
    return pyoidn


def oidn(color: np.ndarray, albedo: Optional[np.ndarray] = None,
         normal: Optional[np.ndarray] = None, clean_aux: bool = False) -> np.ndarray:
    """OIDN's RT filter (HDR, high quality, CPU) on a ``(height, width, 3)`` linear image,
    with optional albedo (clipped to [0, 1]) and normal (clipped to [-1, 1]) images of the
    same shape; both or neither. ``clean_aux`` tells OIDN they are free of noise, so that it
    does not filter them first. Negative colour is clipped to 0. Returns float32."""
    pyoidn = _pyoidn()
    if (albedo is None) != (normal is None):
        raise ValueError("OIDN takes the albedo and the normal together, or neither")
    color = np.ascontiguousarray(np.maximum(color, 0.0), dtype=np.float32)
    if albedo is None:
        return np.asarray(pyoidn.denoise(color, hdr=True), dtype=np.float32)
    albedo = np.ascontiguousarray(np.clip(albedo, 0.0, 1.0), dtype=np.float32)
    normal = np.ascontiguousarray(np.clip(normal, -1.0, 1.0), dtype=np.float32)
    return np.asarray(pyoidn.denoise(color, albedo, normal, hdr=True, clean_aux=clean_aux),
                      dtype=np.float32)


def _arguments(buffer, args, kwargs) -> dict:
    """The arguments of ``_tlfr.reconstruct`` for this call, defaults filled in."""
    bound = inspect.signature(_tlfr.reconstruct).bind(buffer, *args, **kwargs)
    bound.apply_defaults()
    return dict(bound.arguments)


def reconstruct(buffer, *args: Any, denoise: Optional[str] = None, **kwargs: Any):
    """Reconstructs an image from a sample buffer (the arguments of the extension's
    ``reconstruct``: ``rps``, ``method``, ``threads``, ``focus_distance``, ``aperture``,
    ``seed``, ``stats``, ``box_blend``, ``tent_radius``, ``device``, ``shadows``,
    ``lens_integral``).

    ``denoise="oidn"`` then runs Intel Open Image Denoise on the image with the albedo and
    normal reconstructed at the same locations (method ``tlfr`` only; the samples need
    ``albedo`` and ``normal`` channels; ``pip install tlfr[oidn]``), averages in OIDN of box
    integration's image where box's noise is shading noise, keeps every pixel within
    :data:`NOISE_LIMIT` times the shading noise of tlfr's image, moves it from there towards
    OIDN of tlfr's image alone as far as a cross-validation on the two halves of the samples
    finds it helps (see the module's documentation; it reconstructs each half once more),
    and returns the denoised image (with the reconstruction's ``stats`` when asked).
    ``denoise=None``, the default, returns tlfr's image as it is.
    """
    if denoise is None:
        return _tlfr.reconstruct(buffer, *args, **kwargs)
    if denoise != "oidn":
        raise ValueError(f"unknown denoise {denoise!r}: expected None or \"oidn\"")
    arguments = _arguments(buffer, args, kwargs)
    if arguments["method"] != "tlfr":
        raise ValueError(
            f"denoise=\"oidn\" needs method=\"tlfr\", got {arguments['method']!r}: the albedo "
            "and normal are reconstructed with tlfr's visibility")
    missing = [name for name in ("albedo", "normal") if name not in buffer.channel_names]
    if missing:
        raise ValueError(
            f"denoise=\"oidn\" needs the samples' albedo and normal channels; the buffer has no "
            f"{' or '.join(missing)} channel (tlfr.render(..., extra_channels=True) stores them)")
    _pyoidn()
    result = _tlfr.reconstruct(buffer, *args, **kwargs)
    image, stats = result if arguments["stats"] else (result, None)
    denoised = _denoised(buffer, image, arguments)
    return (denoised, stats) if arguments["stats"] else denoised


def _denoised(buffer, image: np.ndarray, arguments: dict) -> np.ndarray:
    """tlfr's ``image`` of ``buffer`` (reconstructed with ``arguments``) denoised:
    :func:`_within_shading_noise`; then, where box sees the samples' own rays, moved towards
    OIDN of ``image`` alone by the share that :func:`cross_validated` finds for that step on
    the halves of the samples, less where OIDN of box's image was averaged in."""
    limited, box_share = _within_shading_noise(buffer, image, arguments)
    if not _box_sees_the_samples_rays(buffer, arguments):
        return limited
    folds = [_fold(fit, held_out, arguments) for fit, held_out in _halves(buffer)]
    share = cross_validated([f["limited"] for f in folds], [f["oidn_alone"] for f in folds],
                            folds)
    # Found on half of the samples, whose images carry twice the noise: with OIDN's own error
    # the same, the share s that suits them suits the whole at s / (2 - s).
    share = share / (2.0 - share)
    # Step 2 is not cross-validated: the halves of a stratified set have negatively
    # correlated errors, so box of one half cannot judge OIDN of box of the other. Where
    # step 2 averaged OIDN of box's image in, this step gives way in proportion.
    if BOX_SHARE > 0:
        share *= 1.0 - box_share / BOX_SHARE
    return (limited + share[..., None] * (oidn(image) - limited)).astype(np.float32)


def _within_shading_noise(buffer, image: np.ndarray, arguments: dict, with_box: bool = True):
    """OIDN of tlfr's ``image`` of ``buffer`` with the reconstructed features, OIDN of box's
    image averaged in where box sees the samples' own rays (and ``with_box``), the result
    kept within :func:`within_noise` of ``image``; and, per pixel, the share of OIDN of box's
    image."""
    features = _tlfr.reconstruct_features(
        buffer, rps=arguments["rps"], threads=arguments["threads"],
        focus_distance=arguments["focus_distance"], aperture=arguments["aperture"],
        seed=arguments["seed"], shading_noise=True)
    # Reconstructed over many locations per pixel, the features carry no sampling noise
    # (measured: OIDN told so keeps 0.1 to 0.7 dB more of tlfr's detail on butterflies,
    # excavator and dof_motion_toys at 4 and 16 spp).
    noise = features["shading_noise"] + features["location_noise"]
    denoised = oidn(image, features["albedo"], features["normal"], clean_aux=True)
    share = np.zeros(image.shape[:2])
    if with_box and _box_sees_the_samples_rays(buffer, arguments):
        denoised, share = _with_denoised_box(buffer, image, denoised, features, noise, arguments)
    return within_noise(image, denoised, noise), share


def cross_validated(bases: list, candidates: list, folds: list) -> np.ndarray:
    """Per pixel, in [0, 1], how far to move an image towards a candidate: the least-squares
    share over the :data:`VALIDATION_RADIUS` window, where each fold's ``bases`` and
    ``candidates`` (made from one half of the samples) are compared with box integration of
    the other half (each fold's ``"box"``, over the pixels it ``"covered"``), whose noise is
    independent of theirs (the same comparison on all of the samples favours the image,
    whose errors box shares)."""
    numerator, denominator = 0.0, 0.0
    for base, candidate, fold in zip(bases, candidates, folds):
        held = fold["covered"][..., None]
        step = (candidate - base) * held
        numerator += window_sum(np.sum((fold["box"] - base) * step, axis=2), VALIDATION_RADIUS)
        denominator += window_sum(np.sum(step * step, axis=2), VALIDATION_RADIUS)
    share = np.divide(numerator, denominator, out=np.zeros_like(numerator),
                      where=denominator > 0)
    return np.clip(share, 0.0, 1.0)


def _fold(fit, held_out, arguments: dict) -> dict:
    """One fold of :func:`cross_validated`: tlfr's image of the ``fit`` half denoised within
    its shading noise (``"limited"``, without box: see :func:`_denoised`) and by OIDN alone
    (``"oidn_alone"``), and box integration of the ``held_out`` half (``"box"``) with the
    pixels where it has samples (``"covered"``), all over the image's window."""
    # Options left at their defaults are Ellipsis in the extension's signature.
    options = {key: value for key, value in arguments.items()
               if key not in ("buffer", "stats") and value is not Ellipsis}
    window = held_out["window"]
    # The halves hold the whole rendered area; the image is its window.
    fitted = _tlfr.reconstruct(fit, **options)
    limited, _ = _within_shading_noise(fit, fitted, arguments, with_box=False)
    box = _tlfr.reconstruct(held_out["buffer"], method="box", threads=arguments["threads"],
                            focus_distance=arguments["focus_distance"],
                            aperture=arguments["aperture"], shadows=arguments["shadows"])
    return {"limited": limited[window], "oidn_alone": oidn(fitted[window]),
            "box": box[window], "covered": held_out["covered"]}


def _halves(buffer) -> list:
    """The two folds of ``buffer``'s samples, each ``(fit, held_out)``: a buffer of half of
    them, and the other half with the image's window and the pixels it covers. Each pixel's
    samples, in their stored order (a stratified prefix and the rest, for a renderer that
    stores them in sampling order), are cut in two: the first half goes to one fold on pixels
    of even ``x + y`` and to the other on odd ones, so that an odd count's larger half
    alternates between the folds (at one sample per pixel, a checkerboard)."""
    arrays = buffer.arrays()
    width, height = buffer.width, buffer.height
    column = np.clip(np.floor(arrays["x"]), 0, width - 1).astype(np.int64)
    row = np.clip(np.floor(arrays["y"]), 0, height - 1).astype(np.int64)
    pixel = row * width + column
    order = np.argsort(pixel, kind="stable")
    count = np.bincount(pixel, minlength=width * height)
    start = np.cumsum(count) - count
    rank = np.empty(len(pixel), np.int64)
    rank[order] = np.arange(len(pixel)) - start[pixel[order]]
    first = 2 * rank < count[pixel]
    side = first ^ ((column + row) % 2 == 1)
    x, y, w, h = buffer.display_window or (0, 0, width, height)
    window = (slice(y, y + h), slice(x, x + w))
    camera = dict(coc=buffer.coc, thin_lens=buffer.thin_lens, shutter=buffer.shutter)
    parts = []
    for keep in (side, ~side):
        fields = {name: values[keep] for name, values in arrays.items()}
        channels = {name: fields.pop(name) for name in buffer.channel_names}
        covered = np.bincount(pixel[keep], minlength=width * height).reshape(height, width) > 0
        parts.append((_tlfr.SampleBuffer.from_arrays(width, height, **fields, **camera,
                                                     channels=channels),
                      covered[window]))
    return [(parts[k][0], {"buffer": parts[1 - k][0], "covered": parts[1 - k][1],
                           "window": window}) for k in (0, 1)]


def _box_sees_the_samples_rays(buffer, arguments: dict) -> bool:
    """Whether box integration of ``buffer`` (with ``arguments``) averages the samples' own
    shaded rays: not the camera samples of a shadow light field (they have no shadowed
    colour), nor samples moved to another aperture (box of them is biased at silhouettes)."""
    if buffer.has_shadow_field and arguments["shadows"]:
        return False
    aperture, lens = arguments["aperture"], buffer.thin_lens
    return aperture is None or (lens is not None and math.isclose(aperture, lens["lens_radius"]))


def _with_denoised_box(buffer, image, denoised, features, noise, arguments):
    """``denoised`` (OIDN of tlfr's ``image``) with OIDN of box's image averaged in, by
    :data:`BOX_SHARE` times :func:`shading_share` times :func:`agreement`; and that share."""
    box = _tlfr.reconstruct(
        buffer, method="box", threads=arguments["threads"],
        focus_distance=arguments["focus_distance"], aperture=arguments["aperture"],
        shadows=arguments["shadows"])
    box_denoised = oidn(box, features["albedo"], features["normal"], clean_aux=True)
    spp = len(buffer) / (buffer.width * buffer.height)
    share = BOX_SHARE * shading_share(image, box, features["sample_noise"], spp)
    share *= agreement(denoised, box_denoised, noise)
    return denoised + share[..., None] * (box_denoised - denoised), share


def agreement(denoised: np.ndarray, box_denoised: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Per pixel, in [0, 1]: 1 where the two denoised images differ by no more than
    :data:`AGREEMENT` times the variance ``noise`` of tlfr's image over the
    :data:`WINDOW_RADIUS` window, less where they differ by more (then OIDN of box's image
    has made up what box's noise hid)."""
    difference = window_mean(np.mean((box_denoised - denoised) ** 2, axis=2), WINDOW_RADIUS)
    expected = AGREEMENT * window_mean(np.mean(noise, axis=2), WINDOW_RADIUS)
    ratio = np.divide(expected, difference, out=np.ones_like(expected), where=difference > 0)
    return np.minimum(ratio, 1.0)


def shading_share(image: np.ndarray, box: np.ndarray, sample_noise: np.ndarray,
                  spp: float) -> np.ndarray:
    """Per pixel, the share of box integration's noise that is shading noise: the variance
    of ``spp`` samples' mean of ``sample_noise`` over box's noise, as box's mean square
    difference from tlfr's ``image`` over the :data:`WINDOW_RADIUS` window gives it; in
    [0, 1]. tlfr's image averages some of box's samples, so that difference understates
    box's shading noise and the share errs high; :func:`agreement` bounds what that costs."""
    box_noise = window_mean(np.mean((box - image) ** 2, axis=2), WINDOW_RADIUS)
    shading = np.mean(sample_noise, axis=2) / max(spp, 1.0)
    share = np.divide(shading, box_noise, out=np.ones_like(shading), where=box_noise > 0)
    return np.clip(share, 0.0, 1.0)


def window_mean(values: np.ndarray, radius: int) -> np.ndarray:
    """The mean of a 2-D array of non-negative values over the ``(2 radius + 1)^2`` window
    around each element, clipped to the array."""
    total, count = _window_totals(values, radius)
    return np.maximum(total / count, 0.0)


def window_sum(values: np.ndarray, radius: int) -> np.ndarray:
    """The sum of a 2-D array over the ``(2 radius + 1)^2`` window around each element,
    clipped to the array."""
    return _window_totals(values, radius)[0]


def _window_totals(values: np.ndarray, radius: int):
    """Each element's window sum of ``values`` and how many elements the window holds."""
    height, width = values.shape
    sums = np.zeros((height + 1, width + 1))
    sums[1:, 1:] = np.cumsum(np.cumsum(values, axis=0, dtype=np.float64), axis=1)
    y0 = np.clip(np.arange(height) - radius, 0, height)
    y1 = np.clip(np.arange(height) + radius + 1, 0, height)
    x0 = np.clip(np.arange(width) - radius, 0, width)
    x1 = np.clip(np.arange(width) + radius + 1, 0, width)
    total = (sums[y1][:, x1] - sums[y0][:, x1] - sums[y1][:, x0] + sums[y0][:, x0])
    return total, np.outer(y1 - y0, x1 - x0)


def within_noise(image: np.ndarray, denoised: np.ndarray, variance: np.ndarray) -> np.ndarray:
    """``denoised`` where it lies within :data:`NOISE_LIMIT` standard deviations (the square
    root of ``variance``, per pixel and channel) of ``image``; else ``image`` moved that far
    towards it."""
    limit = NOISE_LIMIT * np.sqrt(np.maximum(variance, 0.0))
    return (image + np.clip(denoised - image, -limit, limit)).astype(np.float32)
