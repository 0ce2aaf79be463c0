"""Image error metrics on (H, W, 3) linear RGB arrays.

``psnr``, ``relmse`` and ``ssim`` are tlfr's own (the same code as ``tlfr compare``);
``flip`` is NVIDIA's FLIP through the ``flip-evaluator`` package (LDR FLIP on the sRGB
encoded images, after clipping to [0, 1]).
"""

from __future__ import annotations

from typing import Tuple

import numpy as np

from . import _tlfr


def _image(name: str, value) -> np.ndarray:
    array = np.ascontiguousarray(value, dtype=np.float32)
    if array.ndim != 3 or array.shape[2] != 3:
        raise ValueError(f"`{name}`: expected an (H, W, 3) image, got shape {array.shape}")
    return array


def _pair(test, reference) -> Tuple[np.ndarray, np.ndarray]:
    test, reference = _image("test", test), _image("reference", reference)
    if test.shape != reference.shape:
        raise ValueError(f"image sizes differ: test {test.shape}, reference {reference.shape}")
    return test, reference


def psnr(test, reference) -> float:
    """Peak signal-to-noise ratio in dB, values clipped to [0, 1], peak 1 (inf if equal)."""
    return _tlfr.psnr(*_pair(test, reference))


def relmse(test, reference) -> float:
    """Relative MSE: mean of (a - b)^2 / (b^2 + 0.01) over pixels and channels, unclipped."""
    return _tlfr.relmse(*_pair(test, reference))


def ssim(test, reference) -> float:
    """Structural similarity (11x11 Gaussian window, sigma 1.5) on values clipped to [0, 1]."""
    return _tlfr.ssim(*_pair(test, reference))


def linear_to_srgb(image: np.ndarray) -> np.ndarray:
    """The sRGB transfer curve applied to linear values clipped to [0, 1]."""
    x = np.clip(np.asarray(image, dtype=np.float32), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055).astype(
        np.float32
    )


def flip_map(test, reference) -> Tuple[float, np.ndarray]:
    """NVIDIA FLIP (LDR): ``(mean error, (H, W) error map)`` with errors in [0, 1]."""
    import flip_evaluator

    test, reference = _pair(test, reference)
    error_map, mean, _ = flip_evaluator.evaluate(
        linear_to_srgb(reference), linear_to_srgb(test), "LDR", applyMagma=False
    )
    error_map = np.asarray(error_map, dtype=np.float32)
    if error_map.ndim == 3:
        error_map = error_map[..., 0]
    return float(mean), error_map


def flip(test, reference) -> float:
    """Mean NVIDIA FLIP error (LDR, 0 = identical) of ``test`` against ``reference``."""
    return flip_map(test, reference)[0]
