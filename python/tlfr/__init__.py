"""tlfr: temporal light field reconstruction of motion blur and depth of field.

Turns a few stochastic render samples that carry their slopes (depth, circle of confusion,
motion) into noise-free distribution effects (Lehtinen et al. 2011). The heavy work runs in
Rust with the interpreter released, so Python threads can reconstruct in parallel.

>>> import tlfr
>>> buf = tlfr.render("chairs", spp=4, width=160, height=90)
>>> image = tlfr.reconstruct(buf, rps=64)      # (90, 160, 3) float32
>>> image.shape
(90, 160, 3)

``tlfr.reconstruct(buf, denoise="oidn")`` also removes the samples' shading noise with Intel
Open Image Denoise, guided by the albedo and normal that :func:`reconstruct_features`
reconstructs with the colour's visibility (``pip install tlfr[oidn]``).

Submodules: :mod:`tlfr.metrics` (PSNR, relMSE, SSIM, NVIDIA FLIP), :mod:`tlfr.mitsuba`
(sample buffers from Mitsuba 3 scenes) and :mod:`tlfr.evaluate` (the comparison report
against OIDN and brute force, ``python -m tlfr.evaluate``).
"""

from . import metrics
from ._tlfr import (
    SampleBuffer,
    check,
    load,
    preset_names,
    reconstruct_features,
    render,
    render_reference,
)
from .denoise import reconstruct

__all__ = [
    "SampleBuffer",
    "check",
    "load",
    "metrics",
    "preset_names",
    "reconstruct",
    "reconstruct_features",
    "render",
    "render_reference",
]
__version__ = "0.1.0"
