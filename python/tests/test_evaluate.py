"""The evaluation report on a tiny configuration, and its page in headless Chromium."""

import json
import re
import shutil
import subprocess
import sys

import pytest

pytest.importorskip("mitsuba")
pytest.importorskip("pyoidn")
pytest.importorskip("matplotlib")

from tlfr import evaluate  # noqa: E402

CHECKER = """<script>
window.addEventListener("load", () => {
  const images = Array.from(document.images);
  for (const img of images) {
    if (!img.complete || img.naturalWidth === 0) console.error("broken image " + img.src);
  }
  console.log("checked " + images.length + " images");
});
</script>"""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    argv = ["--out", str(out), "--scenes", "chairs,cornell", "--spp", "1,2", "--size", "48x27",
            "--mitsuba-size", "32", "--reference-spp", "16", "--rps", "16",
            "--rps-sweep", "4,8", "--sweep-spp", "1"]
    assert evaluate.main(argv) == 0
    return out


def test_report_files(report):
    page = (report / "index.html").read_text()
    assert "<table>" in page and "cornell" in page and "chairs" in page
    for src in re.findall(r'src="([^"]+)"', page):
        assert (report / src).is_file(), src
    results = json.loads((report / "results.json").read_text())
    rows = results["rows"]
    assert [(r["scene"], r["spp"]) for r in rows] == [
        ("chairs", 1), ("chairs", 2), ("cornell", 1), ("cornell", 2)]
    for row in rows:
        assert set(evaluate.METHODS) <= set(row)
        # Denoising or reconstructing the same samples beats their plain average.
        assert row["tlfr"]["psnr"] > row["box"]["psnr"]
        assert row["oidn"]["psnr"] > row["box"]["psnr"]
    assert set(results["sweeps"]["chairs"]) == {"4", "8"}
    assert "| chairs (48x27) | 1 |" in (report / "table.md").read_text()


def test_command_line_rejects_unknown_scenes(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "tlfr.evaluate", "--out", str(tmp_path), "--scenes", "nope"],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "unknown scenes" in proc.stderr


def browser():
    return shutil.which("chromium") or shutil.which("chromium-browser")


def console_messages(page, profile):
    """Console messages Chromium logs while loading ``page`` headless."""
    proc = subprocess.run(
        [browser(), "--headless", "--no-sandbox", "--disable-gpu",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--no-first-run", f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0",
         "--virtual-time-budget=5000", "--dump-dom", page.as_uri()],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return re.findall(r":CONSOLE[^\]]*\] (.*)", proc.stderr), proc.stdout


def with_checker(page, target):
    target.write_text(page.read_text().replace("</body>", CHECKER + "</body>"))
    return target


@pytest.mark.skipif(browser() is None, reason="needs Debian's chromium")
def test_checker_sees_console_errors_and_broken_images(tmp_path):
    bad = tmp_path / "bad.html"
    bad.write_text('<!DOCTYPE html><html><head><link rel="icon" href="data:,"></head><body>'
                   '<img src="missing.png"><script>console.error("boom")</script></body></html>')
    messages, _ = console_messages(with_checker(bad, tmp_path / "bad_checked.html"),
                                   tmp_path / "profile")
    text = "\n".join(messages)
    assert "boom" in text and "broken image" in text


@pytest.mark.skipif(browser() is None, reason="needs Debian's chromium")
def test_report_renders_in_headless_chromium_without_console_errors(report, tmp_path):
    page = with_checker(report / "index.html", report / "index_checked.html")
    messages, dom = console_messages(page, tmp_path / "profile")
    count = (report / "index.html").read_text().count("<img ")
    assert messages and all(f"checked {count} images" in m for m in messages), messages
    assert "<table>" in dom and "tlfr against OIDN and brute force" in dom


def test_command_line_refuses_an_unwritable_report_folder(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    for out in (blocker, blocker / "report"):
        proc = subprocess.run(
            [sys.executable, "-m", "tlfr.evaluate", "--out", str(out), "--scenes", "chairs"],
            capture_output=True, text=True, timeout=120)
        assert proc.returncode == 1, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
        assert "a-file" in lines[0] and "Traceback" not in proc.stderr
