import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _viz_scene import VOCAB, FakeEncoder, tiny_labels, write_scene_output  # noqa: E402

from flows.cli import main  # noqa: E402
from relags.io import read_gaussians  # noqa: E402
from relags.viz.colors import cluster_colors  # noqa: E402


@pytest.fixture()
def scene_out(tmp_path, monkeypatch):
    import relags.encoders

    monkeypatch.setattr(relags.encoders, "get_encoder", lambda name="minilm": FakeEncoder())
    vocab = tmp_path / "vocab.txt"
    vocab.write_text("\n".join(VOCAB) + "\n")
    return write_scene_output(tmp_path), vocab


def test_render_colours_a_scene_output_by_level(scene_out, tmp_path):
    out, _ = scene_out
    assert main(["render", str(out), "--view", "1", "--color-by", "level3", "--out", str(tmp_path / "l3.png")]) == 0
    img = np.asarray(Image.open(tmp_path / "l3.png"))
    assert img.shape == (64, 2 * 96 + 4, 3)
    level = img[:, 100:]
    palette = {tuple(c) for c in cluster_colors(np.arange(3))}
    assert {tuple(c) for c in level.reshape(-1, 3)} == palette | {(0, 0, 0)}


def test_render_draws_a_query_overlay(scene_out, tmp_path):
    out, vocab = scene_out
    png = tmp_path / "q.png"
    assert main(["render", str(out), "--color-by", "query:box", "--vocab", str(vocab), "--out", str(png)]) == 0
    assert Image.open(png).width >= 640


def test_render_rejects_an_unknown_colouring(scene_out, tmp_path, capsys):
    out, _ = scene_out
    assert main(["render", str(out), "--color-by", "level7", "--out", str(tmp_path / "x.png")]) == 2
    assert "levels 1..3" in capsys.readouterr().err


def test_graph_command_writes_a_png_of_the_requested_width(scene_out, tmp_path):
    out, vocab = scene_out
    for extra, name in (([], "g.png"), (["--object", "0"], "o.png"), (["--level", "2", "--view", "0"], "l2.png")):
        png = tmp_path / name
        assert main(["graph", str(out), "--out", str(png), "--vocab", str(vocab), "--width", "400", *extra]) == 0
        assert Image.open(png).width == 400
    assert main(["graph", str(out), "--out", str(tmp_path / "bad.png"), "--vocab", str(vocab), "--object", "9"]) == 2


def test_viewer_export_writes_level_and_query_plys(scene_out, tmp_path):
    out, _ = scene_out
    dest = tmp_path / "export"
    assert main(["viewer-export", str(out), "--out", str(dest), "--query", "ball", "--point-cloud"]) == 0
    names = sorted(p.name for p in dest.iterdir())
    assert names == ["level_1.ply", "level_1_points.ply", "level_2.ply", "level_2_points.ply", "level_3.ply",
                     "level_3_points.ply", "query.ply"]  # fmt: skip
    back = read_gaussians(dest / "level_2.ply")
    np.testing.assert_allclose(back.base_colors, cluster_colors(tiny_labels()[1]) / 255.0, atol=1e-6)
    q = read_gaussians(dest / "query.ply").base_colors
    ball = tiny_labels()[2] == 1
    np.testing.assert_allclose(q[ball], np.tile([1.0, 0.25, 0.125], (12, 1)), atol=1e-6)
    np.testing.assert_allclose(q[~ball], 0.5, atol=1e-6)
