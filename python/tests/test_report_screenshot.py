"""The evaluation report as a reader sees it: a screenshot in headless Chromium shows a
header above every image column, the zoomed window framed on the full images, a colour
scale beside the FLIP maps, and a rate plot at a legible size; the plots' text is large and
does not overlap."""

import json
import re

import numpy as np
import pytest

pytest.importorskip("pyoidn")
pytest.importorskip("matplotlib")

from chromium import run_headless  # noqa: E402
from tlfr import evaluate  # noqa: E402

WINDOW = (1400, 2400)

#: Logs where the report's parts are laid out, once the page has loaded.
PROBE = """<script>
window.addEventListener("load", () => {
  const box = e => {
    if (!e) return null;
    const r = e.getBoundingClientRect();
    return [r.left, r.top, r.right, r.bottom];
  };
  const tables = Array.from(document.querySelectorAll("table.images")).map(t => ({
    headers: Array.from(t.querySelectorAll("thead th")).map(th => [th.textContent.trim(), box(th)]),
    full: Array.from(t.querySelectorAll(".framed")).map(f =>
      [box(f.querySelector("img")), box(f.querySelector(".zoom-box"))]),
    flips: Array.from(t.querySelectorAll("img.flip")).map(box),
    scale: box(t.querySelector("img.flip-scale")),
  }));
  const plots = Array.from(document.querySelectorAll("img.rate-plot")).map(i =>
    [box(i), i.naturalWidth, i.naturalHeight]);
  const page = [document.documentElement.scrollWidth, document.documentElement.scrollHeight];
  console.log("PROBE " + JSON.stringify({tables, plots, page}));
});
</script>"""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    argv = ["--out", str(out), "--scenes", "chairs", "--spp", "1,2", "--size", "64x36",
            "--reference-spp", "16", "--rps", "16", "--rps-sweep", "4,8,16", "--sweep-spp", "1"]
    assert evaluate.main(argv) == 0
    return out


def screenshot(report, tmp_path, extra_style=""):
    """The report's screenshot (H, W, 3 floats in [0, 1]) and the layout the probe logged."""
    import matplotlib.image

    page = (report / "index.html").read_text()
    page = page.replace("</style>", extra_style + "</style>").replace("</body>", PROBE + "</body>")
    probed = report / f"probed_{tmp_path.name}.html"
    probed.write_text(page)
    shot = tmp_path / "shot.png"
    messages, _ = run_headless(probed, tmp_path / "profile", [
        "--hide-scrollbars", "--force-device-scale-factor=1",
        f"--window-size={WINDOW[0]},{WINDOW[1]}", f"--screenshot={shot}"])
    found = [re.search(r'"PROBE (.*)", source:', m) for m in messages]
    layouts = [json.loads(f.group(1)) for f in found if f]
    assert len(layouts) == 1, messages
    layout = layouts[0]
    assert layout["page"][1] <= WINDOW[1], f"the page ({layout['page']}) is taller than the window"
    pixels = matplotlib.image.imread(shot)[..., :3]
    return pixels, layout


def region(pixels, rect, inset=0):
    left, top, right, bottom = (int(round(v)) for v in rect)
    return pixels[top + inset:bottom - inset, left + inset:right - inset]


def luminance(rgb):
    return rgb @ np.array([0.2126, 0.7152, 0.0722])


def frame_drawn(pixels, frame):
    """Whether the frame's four edges show the frame colour in the screenshot."""
    colour = np.array([int(evaluate.ZOOM_FRAME_COLOUR[i:i + 2], 16) / 255 for i in (1, 3, 5)])
    left, top, right, bottom = frame
    cx, cy = int((left + right) / 2), int((top + bottom) / 2)
    # The pixel wholly inside each 2-px edge of the border.
    edges = [pixels[int(top + 1), cx], pixels[int(bottom - 1), cx],
             pixels[cy, int(left + 1)], pixels[cy, int(right - 1)]]
    return all(np.abs(e - colour).max() < 0.15 for e in edges)


def scale_rises(pixels, scale):
    """Whether the colour scale runs from dark at the bottom to bright at the top."""
    left, top, right, bottom = scale
    x = int(left + 0.27 * (right - left))  # inside the bar (see evaluate.save_flip_scale)
    ys = np.linspace(top + 0.1 * (bottom - top), top + 0.9 * (bottom - top), 9).astype(int)
    values = luminance(pixels[ys, x])
    return values[-1] < 0.1 and values[0] > 0.8 and bool(np.all(np.diff(values) < 0.02))


def test_screenshot_shows_the_four_fixes(report, tmp_path):
    pixels, layout = screenshot(report, tmp_path)
    tables = layout["tables"]
    assert len(tables) == 2  # one per input rate
    expected = ["", "reference 16 spp"] + [evaluate.LABELS[m] for m in evaluate.METHODS]
    for table in tables:
        # A header above every image column: named, with text drawn, over its images.
        assert [name for name, _ in table["headers"]] == expected
        for (name, header), (image, frame) in zip(table["headers"][1:], table["full"]):
            assert header[3] <= image[1] + 1 and header[0] <= image[0] < image[2] <= header[2]
            assert luminance(region(pixels, header, 2)).min() < 0.35, f"no text in {name}"
        # The zoomed window framed on every full image, inside it.
        assert len(table["full"]) == len(expected) - 1
        for image, frame in table["full"]:
            assert frame is not None
            assert image[0] - 1 <= frame[0] < frame[2] <= image[2] + 1
            assert image[1] - 1 <= frame[1] < frame[3] <= image[3] + 1
            assert frame_drawn(pixels, frame)
        # The colour scale beside the FLIP maps, running dark to bright.
        scale, first_map = table["scale"], table["flips"][0]
        assert scale is not None and scale[2] <= first_map[0]
        assert scale[1] < first_map[3] and first_map[1] < scale[3]
        assert scale_rises(pixels, scale)
    # The rate plot shown at its natural size, large enough to read.
    (rect, natural_width, natural_height), = layout["plots"]
    assert natural_width >= 500 and rect[2] - rect[0] >= natural_width - 1
    assert luminance(region(pixels, rect)).min() < 0.3


def test_screenshot_checks_fail_without_the_fixes(report, tmp_path):
    """The pixel checks see a frame drawn in the background colour and a hidden scale."""
    hidden = ".zoom-box { border-color: #fafafa; } img.flip-scale { visibility: hidden; }"
    pixels, layout = screenshot(report, tmp_path, hidden)
    table = layout["tables"][0]
    assert not any(frame_drawn(pixels, frame) for _, frame in table["full"])
    assert not scale_rises(pixels, table["scale"])


def test_plot_text_is_large_and_does_not_overlap():
    import matplotlib.text

    result = evaluate.SceneResult("chairs", 64, 36, 0.0, np.zeros((36, 64, 3)), 1024)
    for spp, psnr in ((1, (15.3, 21.2, 19.7, 21.6)), (2, (18.8, 23.2, 20.2, 23.8))):
        result.runs[spp] = {m: evaluate.Outcome(np.zeros(1), 0.0, psnr=p)
                            for m, p in zip(evaluate.METHODS, psnr)}
    result.sweep = {4: 21.4, 8: 21.5, 16: 21.6}
    for fig in (evaluate.rps_figure(result, 1), evaluate.spp_figure(result)):
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        texts = [t for t in fig.findobj(matplotlib.text.Text)
                 if t.get_visible() and t.get_text().strip()]
        assert len(texts) >= 8
        assert min(t.get_fontsize() for t in texts) >= 9
        boxes = [t.get_window_extent(renderer) for t in texts]
        for i, a in enumerate(boxes):
            for b in boxes[i + 1:]:
                assert not a.overlaps(b), (texts[boxes.index(a)].get_text(),
                                           texts[boxes.index(b)].get_text())
    legend = [t.get_text() for t in evaluate.rps_figure(result, 1).axes[0].get_legend().get_texts()]
    assert legend == ["tlfr from 1 spp", "OIDN (colour), 1 spp", "OIDN (+albedo, normal), 1 spp",
                      "box (brute force), 1 spp"]
