"""The 6-D KNN graph against brute force, and the point features (colour, normals) of §3a/§3c."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.hierarchy_graph import knn_bruteforce  # noqa: E402

from relags.hierarchy.features import quat_to_rotmat, sh_basis, splat_normals, view_colors  # noqa: E402
from relags.hierarchy.knn import edge_list, knn_graph_6d, knn_points  # noqa: E402
from relags.scene import SH_C0, GaussianScene  # noqa: E402


def _scene(n, kind="3dgs", degree=0, seed=0):
    rng = np.random.default_rng(seed)
    k = (degree + 1) ** 2
    q = rng.normal(size=(n, 4)).astype(np.float32)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return GaussianScene(
        means=rng.uniform(-1, 1, (n, 3)).astype(np.float32),
        scales=rng.uniform(0.01, 0.2, (n, 3 if kind == "3dgs" else 2)).astype(np.float32),
        quats=q,
        opacities=np.full(n, 0.9, np.float32),
        sh=rng.normal(0, 0.5, (n, k, 3)).astype(np.float32),
        kind=kind,
    )


@pytest.mark.parametrize("radius", [np.inf, 0.35])
def test_knn_matches_brute_force_with_squared_distances_and_padding(radius):
    pts = np.random.default_rng(3).uniform(0, 1, (80, 6))
    g = knn_points(pts, 10, radius)
    idx, sq = knn_bruteforce(pts, 10, radius)
    assert g.index.dtype == np.int32 and g.index.shape == (80, 10)
    np.testing.assert_array_equal(g.index >= 0, idx >= 0)
    np.testing.assert_allclose(g.sqdist, sq, rtol=1e-5, atol=1e-6)
    # Indices agree wherever the distances are not tied.
    np.testing.assert_array_equal(g.index, idx)
    if np.isfinite(radius):
        assert (g.index < 0).any(), "the radius must drop some neighbours in this planted cloud"


def test_knn_excludes_the_point_itself_and_handles_tiny_inputs():
    g = knn_points(np.zeros((3, 3)), 10)
    assert g.index.shape == (3, 10)
    for i in range(3):
        row = g.index[i][g.index[i] >= 0]
        assert sorted(row.tolist()) == sorted({0, 1, 2} - {i})
    np.testing.assert_array_equal(g.sqdist, 0)
    assert edge_list(g).shape == (2, 6)


def test_knn_graph_6d_weights_colour_by_the_colour_weight():
    means = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.2, 0]], np.float32)
    rgb = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0]], np.float32)
    g = knn_graph_6d(means, rgb, k=2, color_weight=0.3, radius=2.0)
    # Point 1 is at squared distance 0.01 + 0.09 = 0.1 from point 0, point 2 at 0.04.
    assert g.index[0].tolist() == [2, 1]
    np.testing.assert_allclose(g.sqdist[0], [0.04, 0.1], rtol=1e-5)


def test_view_colours_are_degree_zero_colour_without_higher_bands():
    s = _scene(20, degree=0)
    np.testing.assert_allclose(view_colors(s, (0, -1, 3.5)), np.clip(0.5 + SH_C0 * s.sh[:, 0], 0, 1), atol=1e-6)


def test_view_colours_use_the_direction_from_the_fixed_viewpoint():
    s = _scene(5, degree=1, seed=2)
    vp = np.array([0.0, -1.0, 3.5])
    out = view_colors(s, tuple(vp))
    for i in range(5):
        d = s.means[i].astype(np.float64) - vp
        x, y, z = d / np.linalg.norm(d)
        c = SH_C0 * s.sh[i, 0] - 0.4886025119029199 * y * s.sh[i, 1] + 0.4886025119029199 * z * s.sh[i, 2]
        c = c - 0.4886025119029199 * x * s.sh[i, 3]
        np.testing.assert_allclose(out[i], np.clip(c + 0.5, 0, 1), atol=1e-5)
    assert sh_basis(np.array([[0.0, 0.0, 1.0]]), 3).shape == (1, 16)


def test_normals_are_the_third_rotation_column_for_surfels_and_flipped_up():
    s = _scene(30, kind="2dgs", seed=4)
    R = quat_to_rotmat(s.quats)
    n = splat_normals(s)
    expect = R[:, :, 2] * np.sign(R[:, 2, 2])[:, None]
    np.testing.assert_allclose(n, expect, atol=1e-6)
    assert (n[:, 2] >= 0).all()
    # The third ROW differs for a generic rotation: the reference's defect is not reproduced.
    assert not np.allclose(np.abs(n), np.abs(R[:, 2, :]), atol=1e-3)


def test_normals_are_the_smallest_scale_axis_for_3dgs():
    s = _scene(30, kind="3dgs", seed=5)
    R = quat_to_rotmat(s.quats)
    n = splat_normals(s)
    for i in range(30):
        a = R[i, :, int(np.argmin(s.scales[i]))]
        np.testing.assert_allclose(n[i], a if a[2] >= 0 else -a, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1, atol=1e-5)
