"""The benchmark report's HTML embeds each scene's gallery (relags.report + relags.viz.gallery)."""

import base64
import io
import json
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _viz_scene import FakeEncoder, write_scene_output  # noqa: E402

from relags import artifacts as A  # noqa: E402
from relags.viz.gallery import gallery, run_gallery_html  # noqa: E402


class _Figures(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.h3, self._in_h3 = [], [], False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img" and a.get("src", "").startswith("data:image/png;base64,"):
            self.imgs.append((a.get("alt", ""), base64.b64decode(a["src"].split(",", 1)[1])))
        self._in_h3 = tag == "h3"

    def handle_data(self, data):
        if self._in_h3:
            self.h3.append(data)
            self._in_h3 = False


@pytest.fixture()
def run_dir(tmp_path, monkeypatch):
    import relags.encoders

    monkeypatch.setattr(relags.encoders, "get_encoder", lambda name="minilm": FakeEncoder())
    out = tmp_path / "out"
    for scene in ("kitchen", "office"):
        write_scene_output(tmp_path / scene, out / "synthetic" / scene)
    run = out / "runs" / "r1"
    run.mkdir(parents=True)
    rows = [("synthetic", s, "lerf_object", "accuracy", np.nan, 0.5, "default", "h") for s in ("kitchen", "office")]
    metrics = pd.DataFrame(rows, columns=[c.name for c in A.SCHEMAS["metrics"] if c.required])
    A.write_artifact(run, "metrics", metrics)
    (run / "run.json").write_text(json.dumps({"run_id": "r1", "dataset": "synthetic", "out": str(out),
                                              "scenes": ["absent", "kitchen", "office"]}))  # fmt: skip
    return run


def test_report_html_contains_every_gallery_image(run_dir):
    pytest.importorskip("relags.report")
    from relags.report import write_report

    page = write_report(run_dir).read_text()
    p = _Figures()
    p.feed(page)
    assert p.h3 == ["kitchen", "office"]  # the scene without outputs is left out
    want = {}
    for scene in ("kitchen", "office"):
        from relags.datasets.vocab import classes160

        want[scene] = gallery(run_dir.parents[1] / "synthetic" / scene, vocabulary=classes160())
    gallery_imgs = [(alt, data) for alt, data in p.imgs if alt.startswith(("level", "query", "object query", "part query", "triplet query", "scene graph"))]
    assert [alt for alt, _ in gallery_imgs] == [t for s in ("kitchen", "office") for t, _ in want[s]]
    for (_, got), (_, exp) in zip(gallery_imgs, [i for s in ("kitchen", "office") for i in want[s]]):
        assert got == exp  # the very PNG bytes gallery() makes
        Image.open(io.BytesIO(got)).verify()


def test_a_scene_run_only_as_a_variant_shows_that_variants_outputs(tmp_path, monkeypatch):
    import relags.encoders

    monkeypatch.setattr(relags.encoders, "get_encoder", lambda name="minilm": FakeEncoder())
    out = tmp_path / "out"
    write_scene_output(tmp_path / "s", out / "variants" / "mwp_off" / "synthetic" / "s")
    info = {"out": str(out), "dataset": "synthetic", "scenes": ["s"], "variants": {"mwp_off": []}}
    p = _Figures()
    p.feed(run_gallery_html(info, vocabulary=["box"]))
    assert p.h3 == ["s"]
    # every cluster is named "box": one example query (the part query needs a second name)
    assert [alt for alt, _ in p.imgs] == [
        "level 1: 12 clusters in view v0 (3 top-level clusters, the most of 2 views tried)",
        "level 2: 6 clusters in view v0", "level 3: 3 clusters in view v0",
        "object query 'box' (tree) in view v0", "scene graph: objects, top 2 edges per node",
        "scene graph around object #0 box (query 'box')", "scene graph: parts of object #0",
    ]  # fmt: skip


def test_run_gallery_is_empty_without_scene_outputs(tmp_path):
    assert run_gallery_html({"out": str(tmp_path), "dataset": "synthetic", "scenes": ["x"]}) == ""
    assert run_gallery_html({}) == ""


def test_a_scene_whose_inputs_moved_is_skipped_with_a_warning(run_dir, caplog):
    (run_dir.parents[2] / "kitchen" / "inputs" / "point_cloud.ply").unlink()
    html = run_gallery_html(json.loads((run_dir / "run.json").read_text()), vocabulary=["box"])
    assert "<h3>office</h3>" in html and "<h3>kitchen</h3>" not in html
    assert any("gallery of" in r.getMessage() and "kitchen" in r.getMessage() for r in caplog.records)
