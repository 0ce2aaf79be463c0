"""The numpy example of docs/INTEGRATION.md, run: its buffer passes ``tlfr.check``, a broken
copy of it does not, and it reconstructs close to a brute-force render of the same scene."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import tlfr
from tlfr import metrics

DOCS = Path(__file__).resolve().parents[2] / "docs"
FIELDS = ("x", "y", "u", "v", "t", "w", "dwdx", "dwdy", "radiance", "motion")


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("numpy_buffer", DOCS / "examples/numpy_buffer.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def buffer(example):
    return example.sample_scene(128, 72, spp=4, seed=1)


def statuses(report):
    return {f["field"]: f["status"] for f in report["fields"]}


def test_example_buffer_is_consistent(buffer):
    report = tlfr.check(buffer)
    assert report["consistent"] is True
    assert statuses(report) == dict.fromkeys(("lens", "time", "coc", "motion", "y"), "consistent")
    assert report["samples_tested"] > 1000


def test_check_names_negated_motion(buffer):
    arrays = buffer.arrays()
    columns = {name: arrays[name] for name in FIELDS}
    columns["motion"] = -columns["motion"]
    broken = tlfr.SampleBuffer.from_arrays(buffer.width, buffer.height, coc=buffer.coc, **columns)
    report = tlfr.check(broken)
    assert report["consistent"] is False
    motion = next(f for f in report["fields"] if f["field"] == "motion")
    assert motion["status"] == "suspect" and motion["alternative"] == "negated"
    assert "motion vectors look negated" in motion["message"]
    assert statuses(report)["coc"] == "consistent"


def test_example_reconstructs_close_to_brute_force(example, buffer):
    reference = tlfr.reconstruct(example.sample_scene(128, 72, spp=256, seed=2), method="box")
    tlfr_db = metrics.psnr(tlfr.reconstruct(buffer), reference)
    box_db = metrics.psnr(tlfr.reconstruct(buffer, method="box"), reference)
    assert tlfr_db >= 30.0 and tlfr_db >= box_db + 8.0, (tlfr_db, box_db)


def test_excerpts_of_the_guide_are_from_the_example():
    """Each code block the guide marks as taken from the example is a verbatim part of it."""
    guide = (DOCS / "INTEGRATION.md").read_text()
    source = (DOCS / "examples/numpy_buffer.py").read_text()
    marked = guide.split("<!-- from examples/numpy_buffer.py -->\n")[1:]
    assert len(marked) >= 2
    for block in marked:
        assert block.startswith("```python\n"), block[:40]
        code = block[len("```python\n") :].split("```")[0]
        assert code in source, code


def test_mitsuba_example_of_the_guide_runs():
    """The guide's Mitsuba block, run as written: the adapter's buffer has no suspect field."""
    guide = (DOCS / "INTEGRATION.md").read_text()
    block = guide.split("<!-- the Mitsuba example -->\n```python\n")[1].split("```")[0]
    namespace = {}
    exec(compile(block, "INTEGRATION.md (Mitsuba example)", "exec"), namespace)
    report, image = namespace["report"], namespace["image"]
    suspects = [f["message"] for f in report["fields"] if f["status"] == "suspect"]
    assert report["consistent"] is True, suspects
    assert image.shape == (96, 96, 3) and np.isfinite(image).all()
