"""OUT/report.html: self-contained, escaped, every picture present; checked in headless Chromium
where one is installed (skipped with a message otherwise)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from conftest import box_mesh
from physcomp.fem.material import Material
from physcomp.fem.scene import Scene
from physcomp.metrics import EvaluateSettings
from pipelines.browser import check_page, find_chromium, screenshot
from physcomp.metrics.evaluation import Conditions
from pipelines.evaluate import ShapeInputs, evaluate_shape
from pipelines.report_page import write_report_page
from pipelines.tables import from_evaluations, write_outputs

SMALL = EvaluateSettings(image_size=64)
METHOD = "A&B <i>"


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """The page of a small report: one ok shape (baseline and ours, coloured) of a method whose
    name needs escaping, and one failed shape."""
    out = tmp_path_factory.mktemp("report")
    mesh = box_mesh(2, 2, 4, size=(0.02, 0.02, 0.04))
    colours = np.where(mesh.vertices[:, :1] < 0.01, (0.8, 0.2, 0.1), (0.1, 0.3, 0.8))
    ok = evaluate_shape(ShapeInputs("col", METHOD, mesh, ours=mesh, n_components=1,
                                    colours=colours),
                        Conditions(material=Material(E=1e7), scene=Scene(contact=False),
                                   evaluate=SMALL))
    bad = evaluate_shape(ShapeInputs("bad", "B", mesh, n_components=1),
                         Conditions(scene=Scene(kind="glued", fix_below=None, contact=False),
                                    evaluate=SMALL))
    data = from_evaluations([ok, bad])
    write_outputs(out, data)
    (out / "entries" / "col" / "optimize").mkdir(parents=True)
    (out / "entries" / "col" / "optimize" / "rest.vtu").write_text("stand-in")
    return write_report_page(out, data, {"folders": [str(out)]})


def _attributes(text: str, name: str) -> list[str]:
    return re.findall(rf'{name}="([^"]*)"', text)


def test_page_is_self_contained_and_every_picture_exists(page):
    text = page.read_text()
    sources = _attributes(text, "src")
    assert "images/col/target.png" in sources and "images/col/baseline.png" in sources
    assert "images/col/ours.png" in sources and "fracture_curves.png" in sources
    for src in sources:
        assert (page.parent / src).is_file(), src
    links = _attributes(text, "href")
    assert "metrics.csv" in links and "entries/col/optimize/rest.vtu" in links
    assert not [u for u in sources + links if re.match(r"[a-z]+:|//", u)]  # nothing remote
    assert "<link" not in text and "@import" not in text and "url(" not in text
    assert "<script src" not in text


def test_page_escapes_text_and_shows_failures_and_table1(page):
    text = page.read_text()
    assert "A&amp;B &lt;i&gt;" in text and "<i>" not in text
    assert "Table 1" in text and "Img. loss ↓ photo / render" in text
    import html

    import pandas as pd

    rows = pd.read_csv(page.parent / "metrics.csv", keep_default_na=False)
    (error,) = rows.loc[rows["shape_id"] == "bad", "error"]
    assert "Failed rows" in text and error and html.escape(error) in text
    assert text.count('class="card"') == 2
    assert 'name="viewport"' in text and "@media" in text


@pytest.fixture(scope="module")
def chromium():
    found = find_chromium()
    if found is None:
        pytest.skip("no Chromium installed (apt-get install chromium): browser check skipped")
    return found


def test_page_renders_in_chromium_with_every_image(page, chromium, tmp_path):
    seen = check_page(page, chromium)
    assert seen["images"] == len(_attributes(page.read_text(), "src")) and seen["images"] >= 5
    assert seen["broken"] == [] and seen["remote"] == []
    shot = screenshot(page, tmp_path / "page.png", chromium, width=1000, height=seen["height"])
    from PIL import Image

    pixels = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
    assert pixels.shape[:2] == (seen["height"], 1000)
    assert (pixels.min(axis=2) < 200).mean() > 0.01       # not a blank page
    narrow = screenshot(page, tmp_path / "phone.png", chromium, width=390, height=844)
    assert np.asarray(Image.open(narrow)).shape[1] == 390


def test_chromium_check_fails_on_a_missing_picture(page, chromium, tmp_path):
    broken = tmp_path / "report.html"
    broken.write_text(page.read_text().replace('src="fracture_curves.png"',
                                               'src="no_such_plot.png"'))
    for src in set(_attributes(page.read_text(), "src")) - {"fracture_curves.png"}:
        (tmp_path / src).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / src).write_bytes((page.parent / src).read_bytes())
    assert check_page(broken, chromium)["broken"] == ["no_such_plot.png"]


def test_run_and_report_write_the_page_with_links_to_each_entry(tmp_path):
    """`physcomp run` (the run machinery, stand-in stages) writes OUT/report.html; `physcomp
    report` into another folder writes one whose entry links lead back to the run folder."""
    from pipeline_standins import STAGES, StandinSettings, write_dataset
    from pipelines.manifest import load_manifest
    from pipelines.report import write_report
    from pipelines.runner import run_manifest

    manifest = write_dataset(tmp_path / "data", n=3, bad={2: "failrows"})
    run_manifest(load_manifest(manifest), tmp_path / "out", StandinSettings(), stages=STAGES)
    text = (tmp_path / "out" / "report.html").read_text()
    assert text.count('class="card"') == 3 and "static solve did not converge" in text
    assert 'href="entries/s1/"' in text
    report = write_report([tmp_path / "out"], tmp_path / "merged")
    assert report.written["report.html"] == tmp_path / "merged" / "report.html"
    merged = report.written["report.html"].read_text()
    assert 'href="../out/entries/s1/"' in merged
