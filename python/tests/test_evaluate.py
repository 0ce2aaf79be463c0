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
def test_pfm_round_trip(tmp_path):
    import numpy as np

    image = np.random.default_rng(1).random((5, 7, 3), dtype=np.float32)
    path = tmp_path / "a.pfm"
    evaluate.write_pfm(path, image)
    np.testing.assert_array_equal(evaluate.read_pfm(path), image)
    (tmp_path / "grey.pfm").write_bytes(b"Pf\n1 1\n-1.0\n\0\0\0\0")
    with pytest.raises(ValueError, match="not a colour PFM"):
        evaluate.read_pfm(tmp_path / "grey.pfm")


def test_folders_of_scene_files_expand_and_unknown_scenes_are_named(tmp_path):
    for name in ("b.json", "a.json", "notes.txt"):
        (tmp_path / name).write_text("{}")
    missing = str(tmp_path / "missing.json")
    scenes, unknown = evaluate.expand_scenes(["chairs", str(tmp_path), "nope", missing])
    assert scenes == ["chairs", str(tmp_path / "a.json"), str(tmp_path / "b.json")]
    assert unknown == ["nope", missing]
    assert evaluate.scene_name(scenes[1]) == "a"


def test_table_with_baselines_cached_references_and_error_maps(tmp_path):
    import numpy as np
    import tlfr

    out, cache, maps = tmp_path / "out", tmp_path / "cache", tmp_path / "maps"
    argv = ["--out", str(out), "--scenes", "texture_checker", "--spp", "1,4", "--size", "48x27",
            "--reference-spp", "16", "--rps", "8", "--methods", "tent,tlfr,tlfr_no_blend",
            "--table-only", "--cache", str(cache), "--maps", str(maps)]
    logs = []
    assert evaluate.run(evaluate.parse_args(argv), log=logs.append) == out / "table.md"
    assert not (out / "index.html").exists()
    results = json.loads((out / "results.json").read_text())
    first = {(r["scene"], r["spp"]): r for r in results["rows"]}
    assert set(first) == {("texture_checker", 1), ("texture_checker", 4)}
    for row in first.values():
        assert {"box", "tent", "tlfr", "tlfr_no_blend"} <= set(row) and "oidn" not in row
    falls = {(f["method"], f["from_spp"], f["to_spp"]) for f in results["mse_falls"]}
    assert ("tlfr", 1, 4) in falls and ("box", 1, 4) in falls
    table = "\n".join(logs)
    assert "tlfr-tent" in table and "MSE fall per 4x samples" in table
    # The cached reference is the render the report would make.
    reference = evaluate.read_pfm(cache / "texture_checker_48x27_16spp_seed12345.pfm")
    np.testing.assert_array_equal(
        reference, tlfr.render_reference("texture_checker", 16, 48, 27, seed=12345))
    for name in ("texture_checker_reference.png", "texture_checker_1spp_tent_error.png",
                 "texture_checker_4spp_tlfr_no_blend.png"):
        assert (maps / name).is_file(), name
    logs.clear()
    evaluate.run(evaluate.parse_args(argv), log=logs.append)
    assert any("reference 16 spp from the cache" in line for line in logs), logs
    assert all(r["reference_spp"] == 16 for r in results["rows"])
    again = json.loads((out / "results.json").read_text())["rows"]
    assert [r["tlfr"]["psnr"] for r in again] == [r["tlfr"]["psnr"] for r in results["rows"]]


def test_command_line_rejects_unknown_methods(tmp_path):
    with pytest.raises(SystemExit):
        evaluate.parse_args(["--out", str(tmp_path), "--methods", "tlfr,magic"])


def test_rates_per_scene_follow_the_first_matching_pattern(tmp_path):
    config = evaluate.parse_args(["--out", str(tmp_path), "--spp", "1,4",
                                  "--spp-for", "defocus_*=4,16,64", "--spp-for", "*s*=2"])
    assert evaluate.scene_spp("defocus_spheres", config) == [4, 16, 64]
    assert evaluate.scene_spp("shadows", config) == [2]
    assert evaluate.scene_spp("chairs", config) == [2]
    assert evaluate.scene_spp("foliage", config) == [1, 4]
    with pytest.raises(SystemExit):
        evaluate.parse_args(["--out", str(tmp_path), "--spp-for", "defocus_*"])
    config = evaluate.parse_args(["--out", str(tmp_path), "--reference-spp", "64",
                                  "--reference-spp-for", "defocus_*=256"])
    assert evaluate.scene_reference_spp("defocus_pebbles", config) == 256
    assert evaluate.scene_reference_spp("chairs", config) == 64
    with pytest.raises(SystemExit):
        evaluate.parse_args(["--out", str(tmp_path), "--reference-spp-for", "defocus_*=1,2"])


def test_shadow_scenes_are_reconstructed_from_a_shadow_light_field(tmp_path):
    def run(*extra):
        out = tmp_path / f"out{len(extra)}"
        argv = ["--out", str(out), "--scenes", "shadows,chairs", "--spp", "4", "--size",
                "128x72", "--reference-spp", "64", "--rps", "32", "--methods", "tlfr",
                "--table-only", *extra]
        evaluate.run(evaluate.parse_args(argv), log=lambda _: None)
        results = json.loads((out / "results.json").read_text())
        return results["shadow_field"], {r["scene"]: r for r in results["rows"]}

    shadowed, rows = run()
    assert shadowed == ["shadows"]
    brute_force, rows_5d = run("--shadow-field", "")
    assert brute_force == []
    # Box integration always uses the brute-force samples; tlfr on shadows uses the light
    # field, whose soft shadows come out closer to the reference than the 5D ones.
    assert rows["shadows"]["box"]["psnr"] == rows_5d["shadows"]["box"]["psnr"]
    assert rows["chairs"]["tlfr"]["psnr"] == rows_5d["chairs"]["tlfr"]["psnr"]
    assert rows["shadows"]["tlfr"]["psnr"] > rows_5d["shadows"]["tlfr"]["psnr"] + 1.0
