"""Denoising with Intel Open Image Denoise (OIDN), and reconstruction followed by it.

tlfr removes the noise of the distribution effects (defocus, motion blur), not the noise of
each sample's own shading; OIDN removes shading noise, and does best with albedo and normal
images that show what the colour shows. ``reconstruct(buffer, denoise="oidn")`` runs OIDN on
tlfr's colour with tlfr's own reconstructed albedo and normal
(:func:`tlfr.reconstruct_features`), which carry the same defocus and motion blur.

OIDN comes from the optional ``pyoidn`` package: ``pip install tlfr[oidn]``.
"""

from __future__ import annotations

import inspect
from typing import Any, Optional

import numpy as np

from . import _tlfr

#: What ``pip`` installs to make OIDN available.
INSTALL_HINT = "pip install tlfr[oidn]"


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
    ``albedo`` and ``normal`` channels; ``pip install tlfr[oidn]``), and returns the denoised
    image (with the reconstruction's ``stats`` when asked). ``denoise=None``, the default,
    returns tlfr's image as it is.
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
    features = _tlfr.reconstruct_features(
        buffer, rps=arguments["rps"], threads=arguments["threads"],
        focus_distance=arguments["focus_distance"], aperture=arguments["aperture"],
        seed=arguments["seed"])
    # Reconstructed over many locations per pixel, the features carry no sampling noise
    # (measured: OIDN told so keeps 0.1 to 0.7 dB more of tlfr's detail on butterflies,
    # excavator and dof_motion_toys at 4 and 16 spp).
    denoised = oidn(image, features["albedo"], features["normal"], clean_aux=True)
    return (denoised, stats) if arguments["stats"] else denoised
