"""`relags hierarchy SCENE_DIR --out OUT` end to end on the planted two-box scene written in the
trained-model layout: Parquet artifacts with the documented schemas and one coloured PLY per level."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _scenes import boxes_scene, planted_views, ring_cameras, unit  # noqa: E402

from flows.cli import main  # noqa: E402
from relags import artifacts as A  # noqa: E402
from relags.io import read_gaussians, write_cameras_json, write_gaussians, write_language_features  # noqa: E402
from relags.viz.export import label_rgb  # noqa: E402


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("boxes")
    scene, box, face = boxes_scene(
        [(-1.2, 0, 0), (1.2, 0, 0)], [(1, 1, 1), (1, 0.8, 1.2)], [(0.9, 0.1, 0.1), (0.1, 0.8, 0.2)]
    )
    cams = ring_cameras(6)
    rng = np.random.default_rng(0)
    views = planted_views(scene, cams, box, face, unit(rng.normal(size=(2, 8))), unit(rng.normal(size=(12, 8))))
    write_gaussians(scene, d / "model" / "point_cloud" / "iteration_30000" / "point_cloud.ply")
    write_cameras_json(cams, d / "model" / "cameras.json")
    for v in views:
        write_language_features(d / "source" / "language_features", v)
    return d, box


def test_cli_writes_gaussians_clusters_and_level_plys(scene_dir, tmp_path):
    d, box = scene_dir
    out = tmp_path / "out"
    assert main(["hierarchy", str(d), "--out", str(out)]) == 0
    g = A.read_artifact(out, "gaussians")
    c = A.read_artifact(out, "clusters")
    assert len(g) == box.size and g["gaussian_id"].tolist() == list(range(box.size))
    top = g["level_3"].to_numpy()
    kept = g["kept"].to_numpy()
    assert (top[kept] >= 0).all() and (top[~kept] == -1).all()
    for k in np.unique(top[kept]):
        assert np.unique(box[top == k]).size == 1
    assert sorted(c["level"].unique().tolist()) == [1, 2, 3]
    lv3 = c[c["level"] == 3]
    assert len(lv3) == 2 and (lv3["parent_id"] == -1).all()
    assert lv3["n_gaussians"].sum() == kept.sum()
    np.testing.assert_allclose(np.linalg.norm(np.stack(lv3["feature"].to_list()), axis=1), 1, atol=1e-5)
    assert (out / "config.yaml").exists()
    for li in (1, 2, 3):
        ply = read_gaussians(out / f"level_{li}.ply")
        assert ply.n == kept.sum()
        lab = g[f"level_{li}"].to_numpy()[kept]
        np.testing.assert_allclose(ply.base_colors, label_rgb(lab), atol=1e-5)  # the one cluster palette


def test_cli_reports_a_missing_scene_file_in_one_line(tmp_path, capsys):
    assert main(["hierarchy", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "point_cloud.ply" in err[0]


def test_cli_runs_through_the_stage_runner_so_a_second_call_is_cached(scene_dir, tmp_path, capsys):
    """`relags hierarchy` runs the stages of `relags process`: manifest, stage keys, cache."""
    from relags.manifest import read_manifest

    d, _ = scene_dir
    out = tmp_path / "out"
    assert main(["hierarchy", str(d), "--out", str(out), "--no-ply"]) == 0
    first = capsys.readouterr().out
    assert "prune cached" not in first and "lift " in first
    man = read_manifest(out)
    assert man is not None and man["status"] == "complete"
    assert [s for s in ("load", "prune", "hierarchy", "lift") if man["stages"][s]["status"] == "done"] == [
        "load", "prune", "hierarchy", "lift"
    ]
    assert "graph" not in man["stages"]
    before = {n: A.artifact_path(out, n).read_bytes() for n in ("gaussians", "clusters")}
    assert main(["hierarchy", str(d), "--out", str(out)]) == 0
    second = capsys.readouterr().out
    assert "prune cached, hierarchy cached, lift cached" in second
    man2 = read_manifest(out)
    assert all(man2["stages"][s]["action"] == "cached" for s in ("prune", "hierarchy", "lift"))
    assert all(man2["stages"][s]["key"] == man["stages"][s]["key"] for s in ("prune", "hierarchy", "lift"))
    assert {n: A.artifact_path(out, n).read_bytes() for n in before} == before
    assert (out / "level_1.ply").exists()  # the PLYs come from the cached artifacts
