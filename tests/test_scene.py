"""The data model: validated shapes, derived properties, subsets, language levels."""

from __future__ import annotations

import re

import numpy as np
import pytest

from relags.scene import SH_C0, Camera, GaussianScene, ViewLanguage


def _scene(n=4, k=4, kind="3dgs", **kw):
    ns = 3 if kind == "3dgs" else 2
    args = dict(means=np.zeros((n, 3), np.float32), scales=np.ones((n, ns), np.float32),
                quats=np.tile(np.float32([1, 0, 0, 0]), (n, 1)), opacities=np.full(n, 0.5, np.float32),
                sh=np.zeros((n, k, 3), np.float32), kind=kind)  # fmt: skip
    args.update(kw)
    return GaussianScene(**args)


@pytest.mark.parametrize(
    "kw,words",
    [
        ({"means": np.zeros((4, 4), np.float32)}, "expected means (N, 3), got (4, 4)"),
        ({"scales": np.ones((4, 2), np.float32)}, "expected scales (4, 3) for 3dgs, got (4, 2)"),
        ({"quats": np.ones((4, 3), np.float32)}, "expected quats (4, 4), got (4, 3)"),
        ({"opacities": np.ones(5, np.float32)}, "expected opacities (4,), got (5,)"),
        ({"sh": np.zeros((4, 5, 3), np.float32)}, "SH coefficient count must be 1, 4, 9 or 16, got 5"),
        ({"normals": np.zeros((4, 2), np.float32)}, "expected normals (4, 3), got (4, 2)"),
        ({"extra": {"label": np.zeros(3)}}, "expected extra property 'label' (4,), got (3,)"),
        ({"kind": "4dgs"}, "kind must be '3dgs' or '2dgs'"),
    ],
)
def test_gaussian_scene_rejects_bad_shapes_with_the_shape_in_the_message(kw, words):
    with pytest.raises(ValueError) as ei:
        _scene(**kw)
    assert words in str(ei.value)


def test_2dgs_scene_has_two_scales_and_degree_from_coefficients():
    s = _scene(kind="2dgs", k=9)
    assert s.scales.shape == (4, 2) and s.sh_degree == 2 and len(s) == s.n == 4
    assert _scene(k=1).sh_degree == 0 and _scene(k=16).sh_degree == 3


def test_base_colour_is_half_plus_c0_times_dc_clamped():
    sh = np.zeros((3, 1, 3), np.float32)
    sh[0, 0] = [0.0, 1.0, -1.0]
    sh[1, 0] = [10.0, -10.0, 0.5]
    s = _scene(n=3, k=1, sh=sh)
    want = np.array([[0.5, 0.5 + SH_C0, 0.5 - SH_C0], [1.0, 0.0, 0.5 + 0.5 * SH_C0], [0.5, 0.5, 0.5]])
    np.testing.assert_allclose(s.base_colors, want, rtol=0, atol=1e-7)


def test_subset_keeps_every_attribute_in_index_order():
    n = 6
    s = _scene(n=n, means=np.arange(3 * n, dtype=np.float32).reshape(n, 3),
               normals=np.arange(3 * n, dtype=np.float32).reshape(n, 3) + 100,
               extra={"id": np.arange(n, dtype=np.int32) * 10})  # fmt: skip
    sub = s.subset(np.array([4, 1]))
    assert sub.n == 2 and sub.extra["id"].tolist() == [40, 10]
    np.testing.assert_array_equal(sub.means, s.means[[4, 1]])
    np.testing.assert_array_equal(sub.normals, s.normals[[4, 1]])
    mask = np.zeros(n, bool)
    mask[[0, 5]] = True
    assert s.subset(mask).extra["id"].tolist() == [0, 50]


def test_camera_centre_and_intrinsics_follow_the_opencv_convention():
    R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    c = np.array([1.0, 2.0, 3.0])
    vm = np.eye(4)
    vm[:3, :3] = R
    vm[:3, 3] = -R @ c
    K = np.array([[100.0, 0, 32], [0, 90, 24], [0, 0, 1]])
    cam = Camera(vm, K, 64, 48, "a")
    np.testing.assert_allclose(cam.center, c, atol=1e-15)
    np.testing.assert_array_equal(cam.R, R)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (100.0, 90.0, 32.0, 24.0)
    # a point on the optical axis in front of the camera projects to the principal point
    p_cam = vm @ np.append(c + R.T @ [0, 0, 2.0], 1.0)
    uv = K @ p_cam[:3]
    np.testing.assert_allclose(uv[:2] / uv[2], [32, 24], atol=1e-12)


@pytest.mark.parametrize(
    "kw,words",
    [
        ({"viewmat": np.eye(3)}, "expected viewmat (4, 4)"),
        ({"K": np.eye(4)}, "expected K (3, 3)"),
        ({"width": 0}, "image size must be positive"),
        ({"viewmat": np.full((4, 4), np.nan)}, "non-finite"),
    ],
)
def test_camera_rejects_bad_values(kw, words):
    args = dict(viewmat=np.eye(4), K=np.eye(3), width=4, height=3)
    args.update(kw)
    with pytest.raises(ValueError, match=re.escape(words)):
        Camera(**args)


def test_view_language_levels_subtract_the_global_offsets():
    seg = np.full((4, 2, 3), -1, np.int32)
    seg[0] = 0
    seg[1] = [[1, 2, 2], [1, -1, 3]]
    seg[2] = [[4, 4, 4], [5, 5, 5]]
    # level l has no masks at all
    f = np.arange(6 * 2, dtype=np.float32).reshape(6, 2)
    v = ViewLanguage(seg=seg, features=f, name="v")
    local, rows = v.level("s")
    np.testing.assert_array_equal(local, [[0, 1, 1], [0, -1, 2]])
    np.testing.assert_array_equal(rows, f[1:4])
    local_m, rows_m = v.level(2)
    np.testing.assert_array_equal(rows_m, f[4:6])
    local_l, rows_l = v.level("l")
    assert (local_l == -1).all() and rows_l.shape == (0, 2)
    assert (v.height, v.width) == (2, 3)


def test_view_language_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"expected seg \(4, H, W\)"):
        ViewLanguage(seg=np.zeros((3, 2, 2), np.int32), features=np.zeros((1, 2), np.float32))
    with pytest.raises(ValueError, match=r"expected features \(M, D\)"):
        ViewLanguage(seg=np.zeros((4, 2, 2), np.int32), features=np.zeros(3, np.float32))
