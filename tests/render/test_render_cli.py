"""`relags render` and `relags prune` on a tiny scene written to disk."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _render_scenes import camera, random_scene  # noqa: E402

from flows.cli import main  # noqa: E402
from relags.io import read_gaussians, write_cameras_json, write_gaussians  # noqa: E402
from relags.render import rasterize  # noqa: E402


@pytest.fixture()
def files(tmp_path):
    scene = random_scene(40, "3dgs", 0, seed=11)
    cams = [camera(pp=(0.0, 0.0), name="a"), camera(eye=(4.0, 0.0, 0.0), pp=(0.0, 0.0), name="b")]
    write_gaussians(scene, tmp_path / "scene.ply")
    write_cameras_json(cams, tmp_path / "cameras.json")
    return tmp_path


@pytest.mark.parametrize("mode", ["color", "ids", "weight"])
def test_render_writes_a_png_of_the_view(files, mode):
    from PIL import Image

    out = files / f"{mode}.png"
    rc = main(["render", str(files / "scene.ply"), "--cameras", str(files / "cameras.json"), "--view", "1",
               "--out", str(out), "--mode", mode])  # fmt: skip
    assert rc == 0
    img = np.asarray(Image.open(out))
    assert img.shape[:2] == (24, 32) and img.max() > 0


def test_render_rejects_a_view_index_out_of_range(files):
    rc = main(["render", str(files / "scene.ply"), "--cameras", str(files / "cameras.json"), "--view", "7",
               "--out", str(files / "x.png")])  # fmt: skip
    assert rc == 2 and not (files / "x.png").exists()


def test_prune_writes_the_kept_gaussians_and_prints_the_count(files, capsys):
    out = files / "pruned.ply"
    rc = main(["prune", str(files / "scene.ply"), "--cameras", str(files / "cameras.json"), "--out", str(out),
               "--tau", "0.3", "--no-progress"])  # fmt: skip
    assert rc == 0
    scene = read_gaussians(files / "scene.ply")
    from relags.io import read_cameras

    cams = read_cameras(files / "cameras.json")
    omega = np.max([rasterize(scene, c, color=False, max_weight=True).max_weight for c in cams], axis=0)
    kept = int((omega > 0.3).sum())
    assert 0 < kept < scene.n
    assert read_gaussians(out).n == kept
    assert f"kept {kept}/{scene.n}" in capsys.readouterr().out
