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

A ``.tlfr`` buffer is also reconstructed in pieces, anywhere its file can be read:
:func:`plan_tiles` once, :func:`reconstruct_tile` per tile, :func:`assemble_tiles` on the
parts (plans and parts pickle), with the image of :func:`reconstruct` bit for bit.

Submodules: :mod:`tlfr.metrics` (PSNR, relMSE, SSIM, NVIDIA FLIP), :mod:`tlfr.mitsuba`
(sample buffers from Mitsuba 3 scenes), :mod:`tlfr.evaluate` (the comparison report
against OIDN and brute force, ``python -m tlfr.evaluate``) and :mod:`tlfr.distributed`
(frames and tiles on a Dask cluster, ``pip install tlfr[distributed]``).
"""

from . import metrics
from ._tlfr import (
    SampleBuffer,
    TilePart,
    TilePlan,
    assemble_tiles,
    check,
    check_tile_options,
    load,
    plan_tiles,
    preset_names,
    read_image,
    reconstruct_features,
    reconstruct_tile,
    render,
    render_reference,
    write_image,
)
from .denoise import reconstruct

__all__ = [
    "SampleBuffer",
    "TilePart",
    "TilePlan",
    "assemble_tiles",
    "check",
    "check_tile_options",
    "load",
    "metrics",
    "plan_tiles",
    "preset_names",
    "read_image",
    "reconstruct",
    "reconstruct_features",
    "reconstruct_tile",
    "render",
    "render_reference",
    "write_image",
]
__version__ = "0.1.0"
