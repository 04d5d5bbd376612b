"""The report and a scene page in a real headless Chromium (DevTools protocol): every image decodes,
the console stays clean, the WebGL canvas draws points and a click on one shows its cluster.

Needs Debian's ``chromium`` (``make test`` installs it through the Makefile's ``browser`` target);
skipped without it. Screenshots are kept in the test's tmp folder.
"""

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _cdp import Browser, chromium_path  # noqa: E402
from _viz_scene import FakeEncoder, write_scene_output  # noqa: E402

from relags import artifacts as A  # noqa: E402

pytestmark = pytest.mark.skipif(chromium_path() is None, reason="needs chromium (make browser / apt-get install chromium)")

BACKGROUND = (0x15, 0x17, 0x1A)  # the scene page's clear colour

DRAWN = """(() => {
  const c = document.querySelector('canvas'), g = document.createElement('canvas');
  g.width = c.width; g.height = c.height;
  const x = g.getContext('2d'); x.drawImage(c, 0, 0);
  const d = x.getImageData(0, 0, g.width, g.height).data;
  let n = 0, at = null;
  for (let i = 0; i < d.length; i += 4)
    if (Math.abs(d[i] - %d) + Math.abs(d[i + 1] - %d) + Math.abs(d[i + 2] - %d) > 40) {
      n++;
      const p = i / 4, px = p %% g.width, py = Math.floor(p / g.width);
      if (!at && py > 0.45 * g.height) at = [px * c.clientWidth / g.width, py * c.clientHeight / g.height];
    }
  return {n, total: d.length / 4, at};
})()""" % BACKGROUND


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    import relags.encoders

    mp = pytest.MonkeyPatch()
    mp.setattr(relags.encoders, "get_encoder", lambda name="minilm": FakeEncoder())
    tmp = tmp_path_factory.mktemp("browser")
    out = tmp / "out"
    write_scene_output(tmp / "kitchen", out / "synthetic" / "kitchen")
    run = out / "runs" / "r1"
    run.mkdir(parents=True)
    rows = [("synthetic", "kitchen", "lerf", "miou", np.nan, v, variant, "h")
            for variant, v in (("default", 0.5), ("mwp_off", 0.4))]  # fmt: skip
    A.write_artifact(run, "metrics", pd.DataFrame(rows, columns=[c.name for c in A.SCHEMAS["metrics"] if c.required]))
    (run / "run.json").write_text(json.dumps({"run_id": "r1", "dataset": "synthetic", "out": str(out), "scenes": ["kitchen"],
                                              "variants": {"default": [], "mwp_off": []}}))  # fmt: skip
    from relags.report import write_report

    html = write_report(run)
    mp.undo()
    return html


def test_report_and_scene_page_render_in_chromium(report, tmp_path):
    scene = report.parent / "scenes" / "kitchen.html"
    assert scene.is_file() and "scenes/kitchen.html" in report.read_text()
    with Browser(tmp_path / "profile") as b:
        page = b.page()
        page.open(report.as_uri())
        imgs = page.eval("Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth])")
        assert len(imgs) >= 5 and all(done and w > 0 for _, done, w in imgs), imgs
        assert page.errors() == []
        page.screenshot(tmp_path / "benchmark.png", full_page=True)

        page.open(scene.as_uri())
        page.wait_for("window.relagsScene && window.relagsScene.frames > 3", timeout=90)
        assert page.errors() == []
        drawn = page.eval(DRAWN)
        assert drawn["n"] > 0.01 * drawn["total"], drawn  # the points, not only the clear colour
        assert page.eval("document.getElementById('count').textContent").startswith("— 36 points shown of 36 kept")
        page.click(*drawn["at"])
        page.wait_for("document.getElementById('info').textContent.includes('best class names')", timeout=30)
        info = page.eval("document.getElementById('info').textContent")
        assert "level 3 cluster" in info and "Gaussians" in info
        page.screenshot(tmp_path / "scene.png")
        page.close()
    assert (tmp_path / "benchmark.png").stat().st_size > 10_000 and (tmp_path / "scene.png").stat().st_size > 5_000
