"""Evaluation report: tlfr against box integration (brute force) and Intel Open Image Denoise.

``python -m tlfr.evaluate --out DIR [--scenes ...] [--spp 1,4,16]`` renders every scene at
each input sample rate, reconstructs it with box integration, tlfr, OIDN (on the box image,
colour only and with the albedo / normal averaged from the samples) and OIDN on tlfr's image
with tlfr's reconstructed albedo / normal (``tlfr_oidn``), measures PSNR,
relMSE, NVIDIA FLIP and time against a high-spp reference, and writes ``DIR/index.html``
(side-by-side images with zoomed crops, FLIP maps, PSNR-vs-spp and PSNR-vs-rps plots, a
table), ``DIR/results.json`` and ``DIR/table.md``, and prints the PSNR table.

Scenes: the built-in presets (rendered by tlfr's ray tracer), scene files (a ``.json`` path,
or a folder of them) and ``cornell`` (Mitsuba 3's Cornell box with a thin lens, sampled by
:mod:`tlfr.mitsuba`; its reference is Mitsuba's own render with a box filter).

``--methods`` adds baselines to the five columns of the report: a tent filter over the
samples (``tent``) and tlfr without the combination with box and/or at 512 locations per
pixel. ``--table-only`` measures PSNR alone and writes no page; ``--cache DIR`` keeps the
references between runs; ``--maps DIR`` writes error maps.
"""

from __future__ import annotations

import argparse
import fnmatch
import html
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

import tlfr
from tlfr import metrics
from tlfr.denoise import oidn

#: Presets of the kinds of scene to tune on: strong defocus over thin layers (``defocus_*``),
#: one sample per pixel over static, in-focus texture (``texture_*``), defocus with motion
#: (``dof_motion_*``). More scenes of each kind, kept out of all tuning, are the scene files
#: of ``crates/tlfr-render/scenes/held_out/``.
TUNING_SCENES = ("defocus_spheres", "defocus_pebbles", "texture_checker", "texture_waves",
                 "dof_motion_toys")
#: Scenes the report covers by default.
DEFAULT_SCENES = ("butterflies", "chairs", "foliage", "shadows", "excavator", *TUNING_SCENES,
                  "cornell")
#: Name of the Mitsuba scene.
MITSUBA_SCENE = "cornell"
#: Scenes (fnmatch patterns) whose tlfr methods reconstruct soft shadows in 7D, from camera
#: samples that trace no shadow rays and a shadow light field of as many light-space rays
#: per pixel as the camera samples (``tlfr.render(..., shadow_spp=spp)``): the ray budget of
#: the brute-force samples of these presets, which trace one shadow ray each.
SHADOW_FIELD_SCENES = ("shadows", "excavator")
#: The report's columns.
METHODS = ("box", "oidn", "oidn_aux", "tlfr", "tlfr_oidn")
#: tlfr's variants: locations per pixel (None: the configured rate), the blend with box and
#: the lens integral.
TLFR_VARIANTS = {
    "tlfr": (None, True, True),
    "tlfr_no_blend": (None, False, True),
    "tlfr_512": (512, True, True),
    "tlfr_512_no_blend": (512, False, True),
    "tlfr_no_lens": (None, True, False),
}
#: Every method ``--methods`` can name.
ALL_METHODS = ("box", "tent", "oidn", "oidn_aux", *TLFR_VARIANTS, "tlfr_oidn")
LABELS = {
    "box": "box (brute force)",
    "tent": "tent (radius 2 px)",
    "oidn": "OIDN (colour)",
    "oidn_aux": "OIDN (+albedo, normal)",
    "tlfr": "tlfr",
    "tlfr_no_blend": "tlfr, no box blend",
    "tlfr_512": "tlfr, 512 rps",
    "tlfr_512_no_blend": "tlfr, 512 rps, no box blend",
    "tlfr_no_lens": "tlfr without the lens integral",
    "tlfr_oidn": "tlfr + OIDN (tlfr's albedo, normal)",
}
#: Seed of every reference render.
REFERENCE_SEED = 12345


@dataclass
class Config:
    """What the report renders and measures."""

    out: Path
    scenes: Sequence[str] = DEFAULT_SCENES
    spp: Sequence[int] = (1, 4, 16)
    #: Input rates for the scenes whose name matches a pattern (fnmatch), instead of ``spp``;
    #: the first matching pattern counts.
    spp_for: Sequence[Tuple[str, Sequence[int]]] = ()
    width: int = 160
    height: int = 90
    mitsuba_size: int = 128
    reference_spp: int = 1024
    #: Reference rates for the scenes whose name matches a pattern, instead of
    #: ``reference_spp``; the first matching pattern counts.
    reference_spp_for: Sequence[Tuple[str, int]] = ()
    rps: int = 128
    rps_sweep: Sequence[int] = (8, 16, 32, 64, 128)
    sweep_spp: int = 4
    threads: Optional[int] = None
    seed: int = 1
    methods: Sequence[str] = METHODS
    #: Folder of cached references (``None``: render them every run).
    cache: Optional[Path] = None
    #: PSNR only: no FLIP, rps sweep, images or page.
    table_only: bool = False
    #: Folder for error maps (``None``: none).
    maps: Optional[Path] = None
    #: Error-map scale: an error of 1 / map_gain is white.
    map_gain: float = 10.0
    #: Scenes (fnmatch patterns) reconstructed in 7D from a shadow light field.
    shadow_field: Sequence[str] = SHADOW_FIELD_SCENES


@dataclass
class Outcome:
    """One method's image and figures for one scene and input rate."""

    image: np.ndarray
    seconds: float
    psnr: float = 0.0
    relmse: float = 0.0
    flip: float = 0.0
    flip_map: Optional[np.ndarray] = None


@dataclass
class SceneResult:
    """Everything measured for one scene."""

    name: str
    width: int
    height: int
    reference_seconds: float
    reference: np.ndarray
    reference_spp: int
    runs: Dict[int, Dict[str, Outcome]] = field(default_factory=dict)
    render_seconds: Dict[int, float] = field(default_factory=dict)
    sweep: Dict[int, float] = field(default_factory=dict)
    #: Whether tlfr reconstructed soft shadows from a shadow light field (7D).
    shadow_field: bool = False


def timed(work: Callable[[], np.ndarray]):
    """``(result, seconds)`` of ``work()``."""
    start = time.perf_counter()
    result = work()
    return result, time.perf_counter() - start


def pixel_mean(buffer, values: np.ndarray) -> np.ndarray:
    """Per-pixel means (H, W, C) of per-sample values (N, C)."""
    w, h = buffer.width, buffer.height
    index = buffer.y.astype(np.int64) * w + buffer.x.astype(np.int64)
    sums = np.zeros((w * h, values.shape[1]))
    np.add.at(sums, index, values)
    counts = np.bincount(index, minlength=w * h)[:, None]
    return (sums / np.maximum(counts, 1)).reshape(h, w, -1).astype(np.float32)


def scene_name(scene: str) -> str:
    """The name a scene is reported under: a scene file's stem, else the preset's name."""
    return Path(scene).stem if scene.endswith(".json") else scene


class SceneSource:
    """Renders samples and references of one scene (a preset, a scene file or ``cornell``)."""

    def __init__(self, scene: str, config: Config):
        self.scene = scene
        self.name = scene_name(scene)
        self.config = config
        self.reference_spp = scene_reference_spp(self.name, config)
        if scene == MITSUBA_SCENE:
            from tlfr import mitsuba as tm

            size = config.mitsuba_size
            self.width, self.height = size, size
            self.mitsuba_scene = tm.load(tm.cornell_box(size, size))
        else:
            self.width, self.height = config.width, config.height
        self.shadow_field = scene != MITSUBA_SCENE and any(
            fnmatch.fnmatchcase(self.name, pattern) for pattern in config.shadow_field)

    def reference(self) -> np.ndarray:
        """The reference, from the cache when it holds it (and into the cache otherwise)."""
        path = self.cached_reference_path()
        if path is not None and path.is_file():
            return read_pfm(path)
        image = self.render_reference()
        if path is not None:
            write_pfm(path, image)
        return image

    def cached_reference_path(self) -> Optional[Path]:
        """Where the cache keeps this scene's reference (the name ``quality_5d`` uses too)."""
        c = self.config
        if c.cache is None:
            return None
        name = f"{self.name}_{self.width}x{self.height}_{self.reference_spp}spp_seed{REFERENCE_SEED}"
        return c.cache / f"{name}.pfm"

    def render_reference(self) -> np.ndarray:
        c = self.config
        if self.scene == MITSUBA_SCENE:
            from tlfr import mitsuba as tm

            return tm.render_reference(self.mitsuba_scene, self.reference_spp, seed=REFERENCE_SEED)
        return tlfr.render_reference(self.scene, self.reference_spp, self.width, self.height,
                                     seed=REFERENCE_SEED, threads=c.threads)

    def samples(self, spp: int):
        c = self.config
        if self.scene == MITSUBA_SCENE:
            from tlfr import mitsuba as tm

            return tm.sample_scene(self.mitsuba_scene, spp, seed=c.seed)
        return tlfr.render(
            self.scene,
            spp,
            self.width,
            self.height,
            seed=c.seed,
            extra_channels=True,
            threads=c.threads,
        )

    def tlfr_samples(self, spp: int, brute_force):
        """The samples tlfr reconstructs at ``spp``: for a scene of ``shadow_field``, camera
        samples and a shadow light field of ``spp`` rays per pixel; else ``brute_force``."""
        if not self.shadow_field:
            return brute_force
        c = self.config
        return tlfr.render(self.scene, spp, self.width, self.height, seed=c.seed,
                           threads=c.threads, shadow_spp=spp)


def run_methods(buffer, config: Config, tlfr_buffer=None) -> Dict[str, Outcome]:
    """Box and the other methods of ``config.methods`` on one buffer, timed; tlfr's methods
    on ``tlfr_buffer`` when given (a buffer with a shadow light field)."""
    threads, wanted = config.threads, set(config.methods)
    samples = buffer if tlfr_buffer is None else tlfr_buffer
    box, box_s = timed(lambda: tlfr.reconstruct(buffer, method="box", threads=threads))
    out = {"box": Outcome(box, box_s)}
    if "tent" in wanted:
        image, s = timed(lambda: tlfr.reconstruct(buffer, method="tent", threads=threads))
        out["tent"] = Outcome(image, s)
    if "oidn" in wanted:
        denoised, s = timed(lambda: oidn(box))
        out["oidn"] = Outcome(denoised, box_s + s)
    names = set(buffer.channel_names)
    if "oidn_aux" in wanted and {"albedo", "normal"} <= names:
        albedo = pixel_mean(buffer, buffer.channel("albedo"))
        normal = pixel_mean(buffer, buffer.channel("normal"))
        denoised, s = timed(lambda: oidn(box, albedo, normal))
        out["oidn_aux"] = Outcome(denoised, box_s + s)
    for method, (rps, blend, lens) in TLFR_VARIANTS.items():
        if method in wanted:
            image, s = timed(lambda: tlfr.reconstruct(
                samples, rps=rps or config.rps, seed=config.seed, threads=threads,
                box_blend=blend, lens_integral=lens))
            out[method] = Outcome(image, s)
    if "tlfr_oidn" in wanted and {"albedo", "normal"} <= set(samples.channel_names):
        image, s = timed(lambda: tlfr.reconstruct(
            samples, rps=config.rps, seed=config.seed, threads=threads, denoise="oidn"))
        out["tlfr_oidn"] = Outcome(image, s)
    return out


def score(outcome: Outcome, reference: np.ndarray, flip: bool = True) -> None:
    """Fills in the error figures of ``outcome`` (FLIP only if ``flip``)."""
    outcome.psnr = metrics.psnr(outcome.image, reference)
    outcome.relmse = metrics.relmse(outcome.image, reference)
    if flip:
        outcome.flip, outcome.flip_map = metrics.flip_map(outcome.image, reference)


def scene_spp(name: str, config: Config) -> Sequence[int]:
    """The input rates of scene ``name``: those of its first matching ``spp_for`` pattern,
    else ``config.spp``."""
    return first_match(name, config.spp_for, config.spp)


def scene_reference_spp(name: str, config: Config) -> int:
    """The reference rate of scene ``name``: that of its first matching ``reference_spp_for``
    pattern, else ``config.reference_spp``."""
    return first_match(name, config.reference_spp_for, config.reference_spp)


def first_match(name: str, patterns, default):
    """The value of the first ``(pattern, value)`` whose pattern matches ``name``."""
    for pattern, value in patterns:
        if fnmatch.fnmatchcase(name, pattern):
            return value
    return default


def evaluate_scene(scene: str, config: Config, log: Callable[[str], None]) -> SceneResult:
    """Renders, reconstructs and scores one scene at every input rate."""
    source = SceneSource(scene, config)
    name = source.name
    cached = source.cached_reference_path()
    cached = cached is not None and cached.is_file()
    reference, ref_s = timed(source.reference)
    log(f"{name}: reference {source.reference_spp} spp "
        + ("from the cache" if cached else f"in {ref_s:.1f} s"))
    result = SceneResult(name, source.width, source.height, ref_s, reference,
                         source.reference_spp, shadow_field=source.shadow_field)
    for spp in scene_spp(name, config):
        buffer, render_s = timed(lambda: source.samples(spp))
        result.render_seconds[spp] = render_s
        tlfr_buffer = source.tlfr_samples(spp, buffer)
        runs = run_methods(buffer, config, tlfr_buffer)
        for outcome in runs.values():
            score(outcome, reference, flip=not config.table_only)
        result.runs[spp] = runs
        log(
            f"{name} {spp:>3} spp (render {render_s:.1f} s): "
            + ", ".join(f"{m} {o.psnr:.2f} dB {o.seconds:.2f} s" for m, o in runs.items())
        )
        if config.maps is not None:
            write_error_maps(config.maps, result, spp, config.map_gain)
        if spp == config.sweep_spp and not config.table_only:
            for rps in config.rps_sweep:
                image = tlfr.reconstruct(tlfr_buffer, rps=rps, seed=config.seed,
                                         threads=config.threads)
                result.sweep[rps] = metrics.psnr(image, reference)
    return result


# ---- report writing ----


def save_png(path: Path, image: np.ndarray) -> None:
    """Writes a linear image as an 8-bit sRGB PNG."""
    import matplotlib.pyplot as plt

    plt.imsave(path, metrics.linear_to_srgb(image))


def save_flip_png(path: Path, error: np.ndarray) -> None:
    """Writes a FLIP error map with the magma colour map (0 black, 1 white-yellow)."""
    import matplotlib.pyplot as plt

    plt.imsave(path, error, cmap="magma", vmin=0.0, vmax=1.0)


def save_flip_scale(path: Path) -> None:
    """Writes the colour scale of the FLIP maps: a vertical magma bar from 0 (bottom) to 1."""
    import matplotlib.pyplot as plt
    from matplotlib.colorbar import ColorbarBase
    from matplotlib.colors import Normalize

    fig = plt.figure(figsize=(0.9, 1.6), dpi=100)
    ax = fig.add_axes([0.12, 0.05, 0.3, 0.9])
    ColorbarBase(ax, cmap=plt.get_cmap("magma"), norm=Normalize(0.0, 1.0), ticks=[0, 0.5, 1])
    ax.tick_params(labelsize=10)
    fig.savefig(path)
    plt.close(fig)


def crop_box(reference: np.ndarray, test: np.ndarray, fraction: float = 0.3):
    """``(y0, x0, size)``: the square window where ``test`` differs most from the reference."""
    h, w = reference.shape[:2]
    size = max(8, int(min(h, w) * fraction))
    err = ((test - reference) ** 2).sum(axis=2)
    integral = np.pad(err.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
    sums = (
        integral[size:, size:]
        - integral[:-size, size:]
        - integral[size:, :-size]
        + integral[:-size, :-size]
    )
    y0, x0 = np.unravel_index(np.argmax(sums), sums.shape)
    return int(y0), int(x0), size


def zoom(image: np.ndarray, box, factor: int = 4) -> np.ndarray:
    """The crop ``box`` of ``image`` enlarged ``factor`` times (nearest neighbour)."""
    y0, x0, size = box
    crop = image[y0 : y0 + size, x0 : x0 + size]
    return crop.repeat(factor, axis=0).repeat(factor, axis=1)


#: Font sizes of the plots, in points: large enough to read at the plots' natural size.
PLOT_FONT = {"label": 11, "tick": 10, "legend": 9, "title": 11}
#: Size of the plots in inches at 100 dpi (their natural size on the page, in CSS pixels).
PLOT_SIZE = (5.6, 3.8)


def _style_axes(ax, xlabel: str, ylabel: str, title: str, ticks: List[int]) -> None:
    ax.set_xscale("log", base=2)
    ax.set_xticks(ticks, [str(t) for t in ticks])
    ax.minorticks_off()
    ax.set_xlabel(xlabel, fontsize=PLOT_FONT["label"])
    ax.set_ylabel(ylabel, fontsize=PLOT_FONT["label"])
    ax.set_title(title, fontsize=PLOT_FONT["title"])
    ax.tick_params(labelsize=PLOT_FONT["tick"])
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=PLOT_FONT["legend"], loc="best")


def spp_figure(result: SceneResult):
    """PSNR against input samples per pixel for every method."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=PLOT_SIZE, dpi=100)
    spps = sorted(result.runs)
    for method in result_methods([result]):
        values = [result.runs[s][method].psnr for s in spps if method in result.runs[s]]
        if len(values) == len(spps):
            ax.plot(spps, values, marker="o", label=LABELS[method])
    _style_axes(ax, "input samples per pixel", "PSNR (dB)", result.name, spps)
    fig.tight_layout()
    return fig


def rps_figure(result: SceneResult, spp: int):
    """PSNR of tlfr against reconstruction locations per pixel, with box and OIDN at the
    same input rate as horizontal lines named in the legend."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=PLOT_SIZE, dpi=100)
    rates = sorted(result.sweep)
    ax.plot(rates, [result.sweep[r] for r in rates], marker="o", color="C3",
            label=f"tlfr from {spp} spp")
    for method, style, colour in (("oidn", "-.", "C1"), ("oidn_aux", "--", "C2"),
                                  ("box", ":", "C0")):
        if method in result.runs.get(spp, {}):
            ax.axhline(result.runs[spp][method].psnr, ls=style, color=colour, lw=1.5,
                       label=f"{LABELS[method]}, {spp} spp")
    _style_axes(ax, "reconstruction rate (locations per pixel)", "PSNR (dB)",
                f"{result.name}: tlfr against its locations per pixel", rates)
    fig.tight_layout()
    return fig


def save_figure(path: Path, fig) -> None:
    """Writes ``fig`` as a PNG at its own size and closes it."""
    import matplotlib.pyplot as plt

    fig.savefig(path)
    plt.close(fig)


def write_scene_images(out: Path, result: SceneResult, config: Config) -> str:
    """Writes one scene's images and plots; returns its HTML section."""
    name = result.name
    save_png(out / f"{name}_reference.png", result.reference)
    parts = [f'<section id="{name}"><h2>{html.escape(name)} ({result.width}x{result.height})</h2>']
    for spp, runs in sorted(result.runs.items()):
        box = crop_box(result.reference, runs["box"].image)
        ref_zoom = f"{name}_reference_zoom{spp}.png"
        save_png(out / ref_zoom, zoom(result.reference, box))
        columns = [Column(f"reference {result.reference_spp} spp", f"{name}_reference.png",
                          ref_zoom, None, "")]
        for method, o in runs.items():
            stem = f"{name}_{spp}spp_{method}"
            save_png(out / f"{stem}.png", o.image)
            save_png(out / f"{stem}_zoom.png", zoom(o.image, box))
            save_flip_png(out / f"{stem}_flip.png", o.flip_map)
            figures = f"{o.psnr:.2f} dB, FLIP {o.flip:.3f}, {o.seconds:.2f} s"
            columns.append(Column(LABELS[method], f"{stem}.png", f"{stem}_zoom.png",
                                  f"{stem}_flip.png", figures))
        parts.append(f"<h3>{spp} spp input</h3>"
                     + image_table(columns, box, (result.width, result.height)))
    save_figure(out / f"{name}_psnr_spp.png", spp_figure(result))
    plots = [f'<img src="{name}_psnr_spp.png" alt="PSNR against input spp, {name}">']
    if result.sweep:
        save_figure(out / f"{name}_psnr_rps.png", rps_figure(result, config.sweep_spp))
        plots.append(f'<img src="{name}_psnr_rps.png" alt="PSNR against rps, {name}" '
                     'class=rate-plot>')
    parts.append(f"<div class=plots>{''.join(plots)}</div></section>")
    return "\n".join(parts)


@dataclass
class Column:
    """One column of a scene's image table: a method and its images."""

    header: str
    image: str
    zoomed: str
    flip: Optional[str]
    figures: str


def image_table(columns: List[Column], box, size) -> str:
    """The images of one input rate: a header above each column, then rows of full images
    (the zoomed window framed), zoomed crops, FLIP maps (their colour scale beside them) and
    the figures."""
    y0, x0, side = box
    width, height = size
    frame = (f"left:{100 * x0 / width:.3f}%;top:{100 * y0 / height:.3f}%;"
             f"width:{100 * side / width:.3f}%;height:{100 * side / height:.3f}%")
    head = "".join(f"<th scope=col>{html.escape(c.header)}</th>" for c in columns)
    full = "".join(
        f'<td><div class=framed><img src="{c.image}" alt="{html.escape(c.header)}">'
        f'<div class=zoom-box style="{frame}"></div></div></td>' for c in columns)
    zoomed = "".join(f'<td><img src="{c.zoomed}" alt="zoomed crop, {html.escape(c.header)}" '
                     'class=zoom></td>' for c in columns)
    flips = "".join(f'<td><img src="{c.flip}" alt="FLIP error map, {html.escape(c.header)}" '
                    'class=flip></td>' if c.flip else "<td></td>" for c in columns)
    figures = "".join(f"<td>{html.escape(c.figures)}</td>" for c in columns)
    return (
        "<table class=images>"
        f"<thead><tr><th></th>{head}</tr></thead><tbody>"
        f"<tr><th scope=row>full image<br><small>frame: zoomed window</small></th>{full}</tr>"
        f"<tr><th scope=row>zoomed 4x</th>{zoomed}</tr>"
        '<tr><th scope=row>FLIP error<br><img src="flip_scale.png" alt="FLIP colour scale, '
        f'0 to 1" class=flip-scale></th>{flips}</tr>'
        f"<tr><th scope=row>PSNR, FLIP, time</th>{figures}</tr>"
        "</tbody></table>"
    )


def table_rows(results: List[SceneResult]) -> List[dict]:
    """One row per scene and input rate with every method's figures."""
    rows = []
    for r in results:
        for spp, runs in sorted(r.runs.items()):
            row = {"scene": r.name, "size": f"{r.width}x{r.height}", "spp": spp,
                   "reference_spp": r.reference_spp, "render_seconds": r.render_seconds[spp]}
            for method, o in runs.items():
                row[method] = {"psnr": o.psnr, "relmse": o.relmse, "flip": o.flip,
                               "seconds": o.seconds}
            rows.append(row)
    return rows


def result_methods(results: List[SceneResult]) -> List[str]:
    """The methods measured on any of ``results``, in the order of :data:`ALL_METHODS`."""
    measured = {m for r in results for runs in r.runs.values() for m in runs}
    return [m for m in ALL_METHODS if m in measured]


def row_methods(rows: List[dict]) -> List[str]:
    """The methods of any of the table's ``rows``, in the order of :data:`ALL_METHODS`."""
    return [m for m in ALL_METHODS if any(m in row for row in rows)]


def markdown_table(rows: List[dict], flip: bool = True) -> str:
    """The table as Markdown: PSNR (dB) / FLIP (if measured) / time (s) per method."""
    methods = row_methods(rows)
    head = "| scene | spp | " + " | ".join(LABELS[m] for m in methods) + " |"
    lines = [head, "|" + "---|" * (len(methods) + 2)]
    for row in rows:
        cells = []
        for m in methods:
            o = row.get(m)
            flip_cell = f", FLIP {o['flip']:.3f}" if flip and o is not None else ""
            cells.append("n/a" if o is None else
                         f"{o['psnr']:.2f} dB{flip_cell}, {o['seconds']:.2f} s")
        lines.append(f"| {row['scene']} ({row['size']}) | {row['spp']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def html_table(rows: List[dict]) -> str:
    """The table as HTML: PSNR, relMSE, FLIP and time per method, best PSNR in bold."""
    methods = row_methods(rows)
    head = "".join(f"<th colspan=4>{html.escape(LABELS[m])}</th>" for m in methods)
    sub = "<th>PSNR dB</th><th>relMSE</th><th>FLIP</th><th>s</th>" * len(methods)
    body = []
    for row in rows:
        best = max((row[m]["psnr"] for m in methods if m in row), default=0.0)
        cells = []
        for m in methods:
            o = row.get(m)
            if o is None:
                cells.append("<td colspan=4>n/a</td>")
                continue
            p = f"{o['psnr']:.2f}"
            p = f"<b>{p}</b>" if o["psnr"] == best else p
            cells.append(f"<td>{p}</td><td>{o['relmse']:.4f}</td><td>{o['flip']:.3f}</td>"
                         f"<td>{o['seconds']:.2f}</td>")
        body.append(f"<tr><td>{row['scene']}</td><td>{row['size']}</td><td>{row['spp']}</td>"
                    + "".join(cells) + "</tr>")
    return (f"<table><tr><th rowspan=2>scene</th><th rowspan=2>size</th><th rowspan=2>spp</th>"
            f"{head}</tr><tr>{sub}</tr>{''.join(body)}</table>")


#: Colour of the frame that marks the zoomed window on the full images.
ZOOM_FRAME_COLOUR = "#00e5ff"

STYLE = f"""
body {{ font-family: sans-serif; margin: 1em; background: #fafafa; color: #222; }}
table {{ border-collapse: collapse; font-size: 12px; }}
td, th {{ border: 1px solid #bbb; padding: 2px 5px; text-align: right; }}
table.images td, table.images th {{ text-align: center; vertical-align: middle; }}
table.images thead th {{ font-size: 13px; padding: 4px; }}
table.images tbody th {{ font-weight: normal; width: 90px; }}
table.images td img {{ width: 200px; image-rendering: pixelated; display: block; }}
.framed {{ position: relative; width: 200px; }}
.zoom-box {{ position: absolute; box-sizing: border-box; border: 2px solid {ZOOM_FRAME_COLOUR}; }}
img.flip-scale {{ width: 80px; display: block; margin: 4px auto 0; }}
.plots {{ display: flex; flex-wrap: wrap; gap: 8px; margin-top: 8px; }}
.plots img {{ display: block; }}
"""


def psnr_table(rows: List[dict]) -> str:
    """The PSNR of every method as a plain-text table, one line per scene and input rate, with
    tlfr's margins over OIDN (colour) and the tent filter where both were measured."""
    methods = row_methods(rows)
    margins = [m for m in ("oidn", "tent") if m in methods and "tlfr" in methods]
    width = max([len("scene")] + [len(row["scene"]) for row in rows])
    columns = methods + [f"tlfr-{m}" for m in margins]
    lines = [f"{'scene':<{width}}   ref  spp  " + "  ".join(f"{c:>9}" for c in columns)]
    for row in rows:
        cells = [f"{row[m]['psnr']:9.2f}" if m in row else f"{'n/a':>9}" for m in methods]
        cells += [f"{row['tlfr']['psnr'] - row[m]['psnr']:+9.2f}" if m in row else f"{'n/a':>9}"
                  for m in margins]
        lines.append(f"{row['scene']:<{width}}  {row['reference_spp']:>4}  {row['spp']:>3}  "
                     + "  ".join(cells))
    return "\n".join(lines)


def mse_falls(results: List[SceneResult]) -> List[dict]:
    """For each scene, method and pair of input rates 4x apart: how many times the MSE falls
    (from the PSNR, so with values clipped to [0, 1] as it is)."""
    falls = []
    for r in results:
        spps = sorted(r.runs)
        for low in spps:
            high = 4 * low
            if high not in r.runs:
                continue
            for method in result_methods([r]):
                a, b = r.runs[low].get(method), r.runs[high].get(method)
                if a is not None and b is not None:
                    falls.append({"scene": r.name, "method": method, "from_spp": low,
                                  "to_spp": high, "fall": 10 ** ((b.psnr - a.psnr) / 10)})
    return falls


def falls_table(falls: List[dict]) -> str:
    """The MSE falls as a plain-text table: one line per scene and method."""
    steps = sorted({(f["from_spp"], f["to_spp"]) for f in falls})
    if not steps:
        return ""
    width = max(len(f"{f['scene']} {f['method']}") for f in falls)
    lines = [f"{'MSE fall per 4x samples':<{width}}  "
             + "  ".join(f"{f'{a}->{b}':>8}" for a, b in steps)]
    keys = list(dict.fromkeys((f["scene"], f["method"]) for f in falls))
    by_key = {(f["scene"], f["method"], f["from_spp"], f["to_spp"]): f["fall"] for f in falls}
    for scene, method in keys:
        cells = [by_key.get((scene, method, a, b)) for a, b in steps]
        lines.append(f"{f'{scene} {method}':<{width}}  "
                     + "  ".join(f"{c:7.2f}x" if c is not None else f"{'':>8}" for c in cells))
    return "\n".join(lines)


def results_json(results: List[SceneResult], config: Config, total_seconds: float) -> str:
    """What ``results.json`` holds: the configuration, the rows, the sweeps and the falls."""
    return json.dumps(
        {"config": {"spp": list(config.spp),
                    "spp_for": {pattern: list(spps) for pattern, spps in config.spp_for},
                    "rps": config.rps,
                    "reference_spp": config.reference_spp,
                    "reference_spp_for": dict(config.reference_spp_for),
                    "rps_sweep": list(config.rps_sweep),
                    "sweep_spp": config.sweep_spp},
         "rows": table_rows(results),
         "sweeps": {r.name: r.sweep for r in results},
         "shadow_field": [r.name for r in results if r.shadow_field],
         "mse_falls": mse_falls(results),
         "reference_seconds": {r.name: r.reference_seconds for r in results},
         "total_seconds": total_seconds}, indent=1)


def write_report(results: List[SceneResult], config: Config, total_seconds: float) -> Path:
    """Writes results.json and table.md into ``config.out``, and index.html unless the
    configuration asks for the table only; returns the path of the page or of table.md."""
    out = config.out
    rows = table_rows(results)
    (out / "results.json").write_text(results_json(results, config, total_seconds))
    (out / "table.md").write_text(markdown_table(rows, flip=not config.table_only) + "\n")
    if config.table_only:
        return out / "table.md"
    save_flip_scale(out / "flip_scale.png")
    sections = [write_scene_images(out, r, config) for r in results]
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>tlfr evaluation</title>
<link rel="icon" href="data:,">
<style>{STYLE}</style></head><body>
<h1>tlfr against OIDN and brute force</h1>
<p>Each scene is rendered at {', '.join(map(str, config.spp))} samples per pixel and
reconstructed by box integration (the brute-force average of the samples), Intel Open Image
Denoise on the box image (colour only, and with albedo and normal averaged from the samples),
and tlfr at {config.rps} locations per pixel. Figures are measured against a
{config.reference_spp}-spp reference. One column per method; rows: the full image (the frame
marks the zoomed window, where box integration errs most), that window enlarged, the NVIDIA
FLIP error map (scale beside it: 0 no visible difference, 1 the largest), and PSNR, mean FLIP
and time. Times are wall-clock seconds of the reconstruction (OIDN's include the box
integration it denoises). {shadow_note(results)}Whole report: {total_seconds:.0f} s.</p>
{html_table(rows)}
{''.join(sections)}
</body></html>
"""
    path = out / "index.html"
    path.write_text(page)
    return path


def shadow_note(results: List[SceneResult]) -> str:
    """The report's sentence on the scenes whose soft shadows tlfr reconstructed in 7D."""
    names = [r.name for r in results if r.shadow_field]
    if not names:
        return ""
    return (f"On {', '.join(names)}, tlfr's columns reconstruct soft shadows in 7D: from camera "
            "samples that trace no shadow rays and a shadow light field of as many light-space "
            "rays per pixel, the ray budget of the brute-force samples the other columns use. ")


def prepare_out(out: Path) -> None:
    """Creates the report directory if needed and checks that files can be written into it,
    before any work; raises :class:`OSError` otherwise."""
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"{out}: is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    if not os.access(out, os.W_OK):
        raise PermissionError(f"{out}: is not writable")


def run(config: Config, log: Callable[[str], None] = print) -> Path:
    """Runs the whole evaluation, writes the report and logs the PSNR table and the falls of
    the MSE; returns the path of index.html (table.md with ``table_only``)."""
    import matplotlib

    matplotlib.use("Agg")
    prepare_out(config.out)
    for folder in (config.cache, config.maps):
        if folder is not None:
            folder.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    results = [evaluate_scene(name, config, log) for name in config.scenes]
    path = write_report(results, config, time.perf_counter() - start)
    log("PSNR (dB) against each scene's reference (its spp in column ref):")
    log(psnr_table(table_rows(results)))
    falls = falls_table(mse_falls(results))
    if falls:
        log(falls)
    log(f"wrote {path} in {time.perf_counter() - start:.0f} s")
    return path


# ---- references and error maps ----


def write_pfm(path: Path, image: np.ndarray) -> None:
    """Writes an (H, W, 3) float image as a little-endian colour PFM (what ``tlfr`` reads),
    through a temporary file so that a reader never sees half of it."""
    image = np.ascontiguousarray(image, dtype="<f4")
    h, w = image.shape[:2]
    partial = path.with_name(path.name + ".partial")
    with open(partial, "wb") as f:
        f.write(f"PF\n{w} {h}\n-1.0\n".encode())
        f.write(image[::-1].tobytes())
    partial.replace(path)


def read_pfm(path: Path) -> np.ndarray:
    """Reads a colour PFM (either byte order), as ``tlfr render --image X.pfm`` writes it."""
    data = path.read_bytes()
    tokens, offset = [], 0
    while len(tokens) < 4:
        while data[offset:offset + 1].isspace():
            offset += 1
        end = offset
        while end < len(data) and not data[end:end + 1].isspace():
            end += 1
        tokens.append(data[offset:end].decode("ascii", "replace"))
        offset = end
    offset += 1
    magic, w, h, scale = tokens
    if magic != "PF":
        raise ValueError(f"{path}: not a colour PFM (magic {magic!r})")
    w, h = int(w), int(h)
    dtype = "<f4" if float(scale) < 0 else ">f4"
    pixels = np.frombuffer(data, dtype=dtype, offset=offset)
    if pixels.size != w * h * 3:
        raise ValueError(f"{path}: {pixels.size} values for a {w}x{h} colour image")
    return pixels.reshape(h, w, 3)[::-1].astype(np.float32)


def error_map(image: np.ndarray, reference: np.ndarray, gain: float) -> np.ndarray:
    """|image - reference| averaged over the channels, both clipped to [0, 1] as PSNR sees
    them, times ``gain`` and clipped to [0, 1]."""
    error = np.abs(np.clip(image, 0.0, 1.0) - np.clip(reference, 0.0, 1.0)).mean(axis=2)
    return np.clip(error * gain, 0.0, 1.0)


def write_error_maps(folder: Path, result: SceneResult, spp: int, gain: float) -> None:
    """Writes, for one scene and input rate, every method's image and error map (magma: black
    no error, white an error of 1 / gain) as ``SCENE_SPPspp_METHOD[_error].png``, and the
    reference as ``SCENE_reference.png``."""
    import matplotlib.pyplot as plt

    name = result.name
    save_png(folder / f"{name}_reference.png", result.reference)
    for method, outcome in result.runs[spp].items():
        stem = folder / f"{name}_{spp}spp_{method}"
        save_png(stem.with_name(stem.name + ".png"), outcome.image)
        plt.imsave(stem.with_name(stem.name + "_error.png"),
                   error_map(outcome.image, result.reference, gain),
                   cmap="magma", vmin=0.0, vmax=1.0)


def _int_list(text: str) -> List[int]:
    values = [int(v) for v in text.split(",") if v.strip()]
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected positive integers, comma-separated")
    return values


def _pattern_rates(text: str):
    pattern, sep, rates = text.partition("=")
    if not sep or not pattern:
        raise argparse.ArgumentTypeError(f"{text!r}: expected PATTERN=RATES, e.g. 'defocus_*=1,4'")
    return pattern, _int_list(rates)


def _pattern_rate(text: str):
    pattern, rates = _pattern_rates(text)
    if len(rates) != 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected PATTERN=SPP, e.g. 'defocus_*=4096'")
    return pattern, rates[0]


def _size(text: str):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected WIDTHxHEIGHT") from None
    if w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"{text!r}: at least 16x16 (SSIM and FLIP windows)")
    return w, h


def parse_args(argv: Optional[Sequence[str]] = None) -> Config:
    """The command line as a :class:`Config`."""
    parser = argparse.ArgumentParser(prog="python -m tlfr.evaluate", description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="report directory")
    parser.add_argument("--scenes", default=",".join(DEFAULT_SCENES),
                        help=f"comma-separated presets, {MITSUBA_SCENE!r}, scene files (.json) "
                             "and folders of scene files")
    parser.add_argument("--spp", type=_int_list, default=[1, 4, 16], help="input rates, e.g. 1,4,16")
    parser.add_argument("--spp-for", type=_pattern_rates, action="append", default=[],
                        metavar="PATTERN=RATES",
                        help="input rates for the scenes whose name matches PATTERN, e.g. "
                             "'defocus_*=1,4,16,64' (may repeat; the first match counts)")
    parser.add_argument("--size", type=_size, default=(160, 90), help="preset resolution WxH")
    parser.add_argument("--mitsuba-size", type=int, default=128, help="Cornell box side in pixels")
    parser.add_argument("--reference-spp", type=int, default=1024)
    parser.add_argument("--reference-spp-for", type=_pattern_rate, action="append", default=[],
                        metavar="PATTERN=SPP",
                        help="reference rate for the scenes whose name matches PATTERN, e.g. "
                             "'defocus_*=4096' (may repeat; the first match counts)")
    parser.add_argument("--rps", type=int, default=128, help="tlfr locations per pixel")
    parser.add_argument("--rps-sweep", type=_int_list, default=[8, 16, 32, 64, 128])
    parser.add_argument("--sweep-spp", type=int, default=4, help="input rate of the rps sweep")
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--methods", default=",".join(METHODS),
                        help=f"comma-separated, from {', '.join(ALL_METHODS)} (box is always "
                             "measured)")
    parser.add_argument("--table-only", action="store_true",
                        help="PSNR only: no FLIP, rps sweep, images or page")
    parser.add_argument("--cache", type=Path, default=None,
                        help="folder that keeps the references between runs, as "
                             "SCENE_WxH_SPPspp_seed12345.pfm (delete one when its scene changes)")
    parser.add_argument("--maps", type=Path, default=None,
                        help="folder for every method's image and error map per scene and spp")
    parser.add_argument("--map-gain", type=float, default=10.0,
                        help="error-map scale: an error of 1/GAIN is white")
    parser.add_argument("--shadow-field", default=",".join(SHADOW_FIELD_SCENES),
                        metavar="PATTERNS",
                        help="comma-separated scene-name patterns whose tlfr methods "
                             "reconstruct soft shadows in 7D from a shadow light field of as "
                             "many rays per pixel as camera samples ('' for none)")
    args = parser.parse_args(argv)
    scenes, unknown = expand_scenes([s for s in args.scenes.split(",") if s])
    if unknown:
        known = sorted(set(tlfr.preset_names()) | {MITSUBA_SCENE})
        parser.error(f"unknown scenes {unknown}: choose from {known}, or name scene files")
    methods = [m for m in args.methods.split(",") if m]
    bad = [m for m in methods if m not in ALL_METHODS]
    if bad or not methods:
        parser.error(f"unknown methods {bad}: choose from {list(ALL_METHODS)}")
    if not args.map_gain > 0:
        parser.error(f"--map-gain {args.map_gain}: expected a positive number")
    return Config(out=args.out, scenes=scenes, spp=args.spp, width=args.size[0],
                  height=args.size[1], mitsuba_size=args.mitsuba_size,
                  reference_spp=args.reference_spp, rps=args.rps, rps_sweep=args.rps_sweep,
                  sweep_spp=args.sweep_spp, threads=args.threads, seed=args.seed,
                  spp_for=args.spp_for, reference_spp_for=args.reference_spp_for,
                  methods=methods, cache=args.cache, table_only=args.table_only,
                  maps=args.maps, map_gain=args.map_gain,
                  shadow_field=[p for p in args.shadow_field.split(",") if p])


def expand_scenes(tokens: Sequence[str]):
    """``(scenes, unknown)``: presets, ``cornell`` and scene files as given, folders replaced
    by their scene files (sorted); ``unknown`` lists the tokens that are none of these."""
    known = set(tlfr.preset_names()) | {MITSUBA_SCENE}
    scenes, unknown = [], []
    for token in tokens:
        path = Path(token)
        if token in known:
            scenes.append(token)
        elif path.is_dir() and any(path.glob("*.json")):
            scenes.extend(str(p) for p in sorted(path.glob("*.json")))
        elif path.suffix == ".json" and path.is_file():
            scenes.append(token)
        else:
            unknown.append(token)
    return scenes, unknown


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``python -m tlfr.evaluate``: 0 on success, 1 with a one-line error on
    standard error when the report directory cannot be written."""
    config = parse_args(argv)
    try:
        prepare_out(config.out)
    except OSError as error:
        reason = error.strerror if error.filename else str(error)
        where = f"{error.filename}: " if error.filename else ""
        print(f"error: {where}{reason}", file=sys.stderr)
        return 1
    run(config)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
