import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _viz_scene import tiny_labels, tiny_scene  # noqa: E402

from relags.io import read_gaussians  # noqa: E402
from relags.scene import GaussianScene  # noqa: E402
from relags.viz.colors import cluster_colors  # noqa: E402
from relags.viz.export import (  # noqa: E402
    HIGHLIGHT,
    OTHER,
    SECOND,
    export_levels_ply,
    export_mask_ply,
    export_point_cloud,
    label_rgb,
    recolor,
)


def _degree3(scene: GaussianScene) -> GaussianScene:
    rng = np.random.default_rng(2)
    sh = np.concatenate([scene.sh, rng.normal(0, 0.3, (scene.n, 15, 3)).astype(np.float32)], axis=1)
    normals = np.tile([0, 0, 1.0], (scene.n, 1)).astype(np.float32)
    return GaussianScene(scene.means, scene.scales, scene.quats, scene.opacities, sh, normals=normals)


def test_level_plys_round_trip_with_the_palette_colours(tmp_path):
    scene, labels = _degree3(tiny_scene()), tiny_labels().copy()
    labels[:, :3] = -1  # three pruned Gaussians
    paths = export_levels_ply(scene, labels, tmp_path)
    assert [p.name for p in paths] == ["level_1.ply", "level_2.ply", "level_3.ply"]
    for p, lab in zip(paths, labels):
        back = read_gaussians(p)
        want = cluster_colors(lab, background=(128, 128, 128)) / 255.0
        np.testing.assert_allclose(back.base_colors, want, rtol=0, atol=1e-6)
        assert back.sh.shape == scene.sh.shape and not back.sh[:, 1:].any()  # f_rest zeroed, degree kept
        np.testing.assert_array_equal(back.means, scene.means)
        np.testing.assert_allclose(back.opacities, scene.opacities, rtol=1e-6)
        np.testing.assert_array_equal(back.normals, scene.normals)


def test_query_ply_marks_subjects_and_objects_in_their_colours(tmp_path):
    scene = tiny_scene()
    subj, obj = np.array([0, 1, 2, 6]), np.array([2, 3, 30])
    back = read_gaussians(export_mask_ply(scene, subj, tmp_path / "q.ply", second=obj))
    want = np.tile(OTHER, (scene.n, 1))
    want[[3, 30]] = SECOND
    want[subj] = HIGHLIGHT  # the subject wins where both hold
    np.testing.assert_allclose(back.base_colors, want, rtol=0, atol=1e-6)


def test_recolor_encodes_f_dc_as_rgb_minus_half_over_sh_c0():
    scene = tiny_scene()
    rgb = np.random.default_rng(0).uniform(0, 1, (scene.n, 3))
    out = recolor(scene, rgb)
    np.testing.assert_allclose(out.sh[:, 0], (rgb - 0.5) / 0.28209479177387814, rtol=1e-6)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        recolor(scene, rgb + 1.0)
    with pytest.raises(ValueError, match="expected rgb"):
        recolor(scene, rgb[:3])


def test_point_cloud_export_reads_back_through_open3d(tmp_path):
    o3d = pytest.importorskip("open3d")
    scene = _degree3(tiny_scene())
    rgb = label_rgb(tiny_labels()[2])  # multiples of 1/255: exact in an 8-bit PLY
    path = export_point_cloud(scene, rgb, tmp_path / "pc.ply")
    pcd = o3d.io.read_point_cloud(str(path))
    np.testing.assert_allclose(np.asarray(pcd.points), scene.means, rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(pcd.colors), rgb, rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(pcd.normals), scene.normals, rtol=0, atol=1e-6)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pc.ply"]  # no temporary left behind
