"""The numba rasteriser against the per-pixel reference (tests/reference/raster.py), and planted cases."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _render_scenes import camera, random_scene  # noqa: E402
from reference.raster import rasterize_reference  # noqa: E402

import relags.render.raster as rz  # noqa: E402
from relags.render import max_contribution, rasterize  # noqa: E402
from relags.scene import GaussianScene  # noqa: E402

BG = (0.1, 0.2, 0.3)


def _labels_codes(h=24, w=32, s=2, c=5, dc=4, seed=0):
    rng = np.random.default_rng(seed)
    codes = rng.normal(size=(c, dc))
    codes /= np.linalg.norm(codes, axis=1, keepdims=True)  # unit codes, as in mask voting (§3b)
    return rng.integers(-1, c, (s, h, w)).astype(np.int32), codes.astype(np.float32)


def _compare(scene, cam, labels=None, codes=None):
    trace = None if labels is None else (labels, codes)
    r = rasterize(scene, cam, color=True, dominant=True, max_weight=True, trace=trace, background=BG)
    ref = rasterize_reference(scene, cam, labels, codes, background=BG)
    np.testing.assert_allclose(r.color, ref["color"], rtol=0, atol=1e-4)
    np.testing.assert_allclose(r.alpha, ref["alpha"], rtol=0, atol=1e-4)
    np.testing.assert_allclose(r.max_weight, ref["max_weight"], rtol=0, atol=1e-5)
    np.testing.assert_allclose(r.dominant_weight, ref["dominant_weight"], rtol=0, atol=1e-5)
    np.testing.assert_allclose(r.depth, ref["depth"], rtol=1e-6, atol=1e-6)
    assert np.array_equal(r.dominant_id, ref["dominant_id"])  # random scenes: no exact ties
    if labels is not None:
        # sums over hundreds of pixels stored as float32: allow 1e-6 relative on top of 1e-5
        np.testing.assert_allclose(r.trace, ref["trace"], rtol=1e-6, atol=1e-5)
        assert np.array_equal(r.trace_count, ref["trace_count"])
    return r, ref


@pytest.mark.parametrize("kind", ["3dgs", "2dgs"])
@pytest.mark.parametrize("degree", [0, 3])
def test_fast_path_matches_reference_on_a_sparse_random_scene(kind, degree):
    labels, codes = _labels_codes()
    r, ref = _compare(random_scene(40, kind, degree, seed=1), camera(), labels, codes)
    assert (ref["max_weight"] > 0).sum() >= 20 and (ref["dominant_id"] >= 0).sum() > 100


@pytest.mark.parametrize("kind", ["3dgs", "2dgs"])
@pytest.mark.parametrize("degree", [0, 3])
def test_fast_path_matches_reference_where_pixels_saturate_and_stop_early(kind, degree):
    scene = random_scene(40, kind, degree, seed=2, spread=0.8, scale=(0.2, 0.7))
    scene = GaussianScene(scene.means, scene.scales, scene.quats, np.full(40, 0.95, np.float32), scene.sh, kind=kind)
    labels, codes = _labels_codes(seed=3)
    r, ref = _compare(scene, camera(), labels, codes)
    # planted: stacked opaque splats drive T below 1e-4, so the early stop is exercised
    assert (ref["alpha"] > 1 - 1e-3).sum() > 50


@pytest.mark.parametrize("kind", ["3dgs", "2dgs"])
def test_gaussians_behind_the_camera_or_outside_the_image_contribute_nothing(kind):
    base = random_scene(30, kind, 3, seed=4)
    means = base.means.copy()
    means[:8, 2] = -4.0 + np.linspace(-1.0, 0.2, 8)  # camera at z=-4 looking +z: depth -1 .. 0.2
    means[8:14, 0] = np.linspace(6.0, 30.0, 6)  # far right of the image
    means[14:16, 2] = -4.0 + np.array([0.25, 0.4])  # just in front of the near plane
    scene = GaussianScene(means, base.scales, base.quats, base.opacities, base.sh, kind=kind)
    labels, codes = _labels_codes(seed=5)
    r, ref = _compare(scene, camera(), labels, codes)
    assert np.all(r.max_weight[:8] == 0) and np.all(r.trace_count[:8] == 0)
    assert np.all(r.depth[:8] <= 0.2 + 1e-6)
    assert np.all(r.max_weight[10:14] == 0)


def test_a_view_that_sees_nothing_is_empty():
    cam = camera(eye=(0.0, 0.0, -4.0), target=(0.0, 0.0, -8.0))  # looking away from the scene
    scene = random_scene(40, "3dgs", 0, seed=6)
    labels, codes = _labels_codes()
    r = rasterize(scene, cam, dominant=True, max_weight=True, trace=(labels, codes), background=BG)
    assert np.all(r.alpha == 0) and np.all(r.dominant_id == -1) and np.all(r.max_weight == 0)
    assert np.allclose(r.color, np.broadcast_to(BG, r.color.shape)) and not r.trace.any()
    empty = scene.subset(np.zeros(0, np.int64))
    r0 = rasterize(empty, camera(), dominant=True, max_weight=True, trace=(labels, codes))
    assert r0.max_weight.shape == (0,) and r0.trace.shape == (2, 0, 4) and np.all(r0.dominant_id == -1)


def _two_splats(kind, depths, opac, colors):
    n = len(depths)
    means = np.array([[0.0, 0.0, d] for d in depths], np.float32)
    ns = 3 if kind == "3dgs" else 2
    scales = np.full((n, ns), 0.5, np.float32)
    quats = np.tile(np.array([1.0, 0, 0, 0], np.float32), (n, 1))
    sh = ((np.asarray(colors, np.float32) - 0.5) / 0.28209479177387814)[:, None, :]
    return GaussianScene(means, scales, quats, np.asarray(opac, np.float32), sh, kind=kind)


@pytest.mark.parametrize("kind", ["3dgs", "2dgs"])
def test_an_opaque_splat_in_front_hides_the_one_behind(kind):
    # index 0 is BEHIND (depth 6) and red; index 1 in front (depth 5) and green, nearly opaque
    scene = _two_splats(kind, [2.0, 1.0], [0.9, 0.99], [[1, 0, 0], [0, 1, 0]])
    cam = camera(eye=(0.0, 0.0, -4.0), pp=(0.5, 0.5))  # centres project onto pixel (16, 12)'s centre
    r = rasterize(scene, cam, dominant=True, max_weight=True)
    c = (12, 16)
    assert r.dominant_id[c] == 1
    np.testing.assert_allclose(r.dominant_weight[c], 0.99, atol=1e-5)
    # at the centre the one behind gets T = 0.01, w = 0.9 · 0.01
    np.testing.assert_allclose(r.color[c], [0.9 * 0.01, 0.99, 0.0], atol=1e-4)
    np.testing.assert_allclose(r.max_weight[1], 0.99, atol=1e-6)
    assert np.all(np.isin(r.dominant_id, [-1, 1]))


def test_equal_depths_blend_in_index_order():
    # planted tie: identical centres and opacities; index order decides, w0 = 0.6 > w1 = 0.24
    scene = _two_splats("3dgs", [1.0, 1.0], [0.6, 0.6], [[1, 0, 0], [0, 0, 1]])
    r = rasterize(scene, camera(pp=(0.5, 0.5)), dominant=True, max_weight=True)
    assert r.dominant_id[12, 16] == 0
    np.testing.assert_allclose(r.color[12, 16], [0.6, 0.0, 0.24], atol=1e-4)
    assert r.max_weight[1] <= 0.25 + 1e-6  # max over α of α·(1 − α)


def test_only_the_requested_outputs_are_computed():
    r = rasterize(random_scene(10, "3dgs", 0), camera(), color=False, max_weight=True)
    assert r.color is None and r.dominant_id is None and r.trace is None and r.max_weight.shape == (10,)
    assert r.alpha.shape == (24, 32) and r.depth.shape == (10,)


def test_labels_below_zero_add_nothing_to_the_trace_but_pixels_are_still_counted():
    scene = random_scene(20, "3dgs", 0, seed=7)
    labels = np.full((1, 24, 32), -1, np.int32)
    codes = np.ones((3, 2), np.float32)
    r = rasterize(scene, camera(), color=False, max_weight=True, trace=(labels, codes))
    assert not r.trace.any() and r.trace_count.sum() > 0
    assert np.array_equal(r.trace_count > 0, r.max_weight > 0)


@pytest.mark.parametrize("kind", ["3dgs", "2dgs"])
def test_results_do_not_depend_on_tiling_or_trace_chunks(kind, monkeypatch):
    # an image of 4×3 tiles with ragged edges; the reference has no tiles at all
    cam = camera(width=53, height=37, f=40.0)
    scene = random_scene(40, kind, 3, seed=8, scale=(0.1, 0.6))
    labels, codes = _labels_codes(37, 53, s=3, c=7, dc=5, seed=9)
    r, _ = _compare(scene, cam, labels, codes)
    monkeypatch.setattr(rz, "TRACE_CHUNK_FLOATS", 64)  # forces one chunk per few tiles
    assert len(rz.tile_chunks(np.array([0, 10, 20, 30, 40]), 15)) == 4
    r2 = rasterize(scene, cam, color=False, max_weight=True, trace=(labels, codes))
    np.testing.assert_allclose(r2.trace, r.trace, rtol=0, atol=1e-6)
    assert np.array_equal(r2.trace_count, r.trace_count)


def test_max_contribution_is_the_max_over_views():
    scene = random_scene(40, "2dgs", 0, seed=10)
    cams = [camera(eye=(4 * np.sin(a), 0.3, -4 * np.cos(a))) for a in (0.0, 1.0, 2.5)]
    per_view = np.stack([rasterize(scene, c, color=False, max_weight=True).max_weight for c in cams])
    np.testing.assert_array_equal(max_contribution(scene, cams), per_view.max(0))
    ref = np.max([rasterize_reference(scene, c)["max_weight"] for c in cams], axis=0)
    np.testing.assert_allclose(max_contribution(scene, cams), ref, rtol=0, atol=1e-5)


def test_bad_trace_inputs_are_rejected_with_their_shape():
    with pytest.raises(ValueError, match=r"expected trace labels \(S, 24, 32\)"):
        rasterize(random_scene(5), camera(), trace=(np.zeros((1, 5, 5), np.int32), np.zeros((2, 3), np.float32)))
    with pytest.raises(ValueError, match="out of range"):
        rasterize(random_scene(5), camera(), trace=(np.full((1, 24, 32), 2, np.int32), np.zeros((2, 3), np.float32)))


def test_binning_in_parallel_blocks_equals_one_serial_pass():
    from relags.render import cpu_kernels, project

    scene = random_scene(300, "3dgs", 0, seed=14, scale=(0.05, 0.5))
    pr = project(scene, camera(70, 50, 45.0))

    keys = np.empty(scene.n, np.uint64)
    G = cpu_kernels.make_keys(pr.rect, pr.depth.view(np.uint32), keys)
    keys.sort()
    assert G == pr.order.size and np.array_equal(keys[:G] & np.uint64(0xFFFFFFFF), pr.order)

    def binned(blocks):
        tiles = np.empty(G, np.int64)
        tile_off, cursor = cpu_kernels.count_tiles(keys, G, pr.rect, 5, 4, blocks, tiles)
        tile_key = np.empty(int(tile_off[-1]), np.uint64)
        cpu_kernels.fill_tiles(keys, G, tiles, 5, cursor, tile_key)
        return tile_off, (tile_key & np.uint64(0xFFFFFFFF)).astype(np.int64)

    tile_off, ids = binned(1)
    for blocks in (2, 7, 16):
        b_off, b_ids = binned(blocks)
        assert np.array_equal(tile_off, b_off) and np.array_equal(ids, b_ids)
    assert tile_off[-1] > 300  # many splats span several tiles
    rank = np.empty(scene.n, np.int64)
    rank[pr.order] = np.arange(pr.order.size)
    r = pr.rect // 16
    for t in range(20):  # each tile lists exactly the Gaussians whose tile range covers it, by depth rank
        tx, ty = t % 5, t // 5
        ro = r[pr.order]
        cover = pr.order[(ro[:, 0] <= tx) & (tx <= ro[:, 1]) & (ro[:, 2] <= ty) & (ty <= ro[:, 3])]
        assert ids[tile_off[t]:tile_off[t + 1]].tolist() == cover.tolist()
        assert np.all(np.diff(rank[ids[tile_off[t]:tile_off[t + 1]]]) > 0)


def test_depth_keys_order_like_float32_depth_then_index():
    from relags.render import cpu_kernels

    depth = np.array([3.0, 1.0, -2.0, 1.0, -0.0, 0.0, -1e-30, np.inf, 2.0, -np.inf], np.float32)
    bits = depth.view(np.uint32)
    keys = np.array([cpu_kernels.depth_key(bits[i], i) for i in range(depth.size)], np.uint64)
    expected = sorted(range(depth.size), key=lambda i: (float(depth[i]), i))  # −0.0 == 0.0: index decides
    assert np.argsort(keys).tolist() == expected
    assert [int(k) & 0xFFFFFFFF for k in keys] == list(range(depth.size))


def test_depth_order_is_by_float32_depth_then_index():
    from relags.render.raster import depth_order

    depth = np.array([3.0, 1.0, 2.0, 1.0, 0.5, 2.0], np.float32)
    rect = np.array([[0, 1, 0, 1]] * 6, np.int32)
    rect[4] = [0, -1, 0, -1]  # culled
    assert depth_order(depth, rect).tolist() == [1, 3, 2, 5, 0]
    depth[0] = -1.0  # negative keys do not order as bits: the stable-sort fallback
    assert depth_order(depth, rect).tolist() == [0, 1, 3, 2, 5]


def test_reused_buffers_do_not_leak_between_calls_scenes_or_results():
    # same N and kind: the cached scratch buffers are shared; results must not alias them
    a = random_scene(40, "3dgs", 3, seed=21)
    b = random_scene(40, "3dgs", 3, seed=22, scale=(0.2, 0.6))
    cam = camera()
    ra = rasterize(a, cam, color=True, dominant=True, max_weight=True)
    depth_a, mw_a, col_a = ra.depth.copy(), ra.max_weight.copy(), ra.color.copy()
    rb = rasterize(b, cam, color=True, dominant=True, max_weight=True)
    assert np.array_equal(ra.depth, depth_a) and np.array_equal(ra.max_weight, mw_a) and np.array_equal(ra.color, col_a)
    ref_b = rasterize_reference(b, cam)
    np.testing.assert_allclose(rb.max_weight, ref_b["max_weight"], rtol=0, atol=1e-5)
    np.testing.assert_allclose(rb.color, ref_b["color"], rtol=0, atol=1e-4)
    ra2 = rasterize(a, cam, color=True, dominant=True, max_weight=True)
    assert np.array_equal(ra2.color, col_a) and np.array_equal(ra2.dominant_id, ra.dominant_id)
    # max_contribution reuses one workspace over views and maxes in place
    cams = [camera(eye=(4 * np.sin(t), 0.2, -4 * np.cos(t))) for t in (0.0, 0.7)]
    per_view = np.stack([rasterize(b, c, color=False, max_weight=True).max_weight for c in cams])
    np.testing.assert_array_equal(max_contribution(b, cams), per_view.max(0))


@pytest.mark.parametrize("kind", ["3dgs", "2dgs"])
def test_footprints_of_centres_around_the_image_border_equal_the_reference(kind):
    """The set-up culls off-image centres early with a conservative bound (3DGS); every footprint,
    including those of centres just outside the image whose splat reaches in, must equal the
    plain-loop reference's, and culled ones must be culled there too."""
    from reference.raster import project_one

    scene = random_scene(3000, kind, 0, seed=11, spread=3.0, scale=(0.005, 1.2))
    cam = camera()
    rect = rz.project(scene, cam).rect
    vm, K = np.asarray(cam.viewmat, float), np.asarray(cam.K, float)
    reaching_in = 0
    for i in range(scene.n):
        ref = project_one(scene, i, vm, K, cam.width, cam.height, 0.2)
        if ref is None or ref["rect"][0] > ref["rect"][1] or ref["rect"][2] > ref["rect"][3]:
            assert rect[i, 0] > rect[i, 1] or rect[i, 2] > rect[i, 3], i
            continue
        assert tuple(int(v) for v in rect[i]) == tuple(int(v) for v in ref["rect"]), i
        x, y, z = vm[:3, :3] @ scene.means[i].astype(float) + vm[:3, 3]
        mx, my = K[0, 0] * x / z + K[0, 2], K[1, 1] * y / z + K[1, 2]
        reaching_in += not (0 <= mx < cam.width and 0 <= my < cam.height)
    assert reaching_in > 50  # planted: many off-image centres whose footprint reaches in


@pytest.mark.parametrize("near", [-0.1, float("nan"), float("inf")])
def test_a_negative_or_non_finite_near_plane_is_refused(near):
    # the kernels divide by view depths > near without zero checks (numpy error model)
    scene, cam = random_scene(5), camera()
    with pytest.raises(ValueError, match="near plane"):
        rasterize(scene, cam, near=near)
    with pytest.raises(ValueError, match="near plane"):
        max_contribution(scene, [cam], near=near)


def test_a_zero_near_plane_culls_centres_at_depth_zero():
    # a centre exactly on the camera plane (z = 0) is culled (z > near is false), never divided by
    scene = random_scene(6)
    cam = camera()
    means = np.array(scene.means)
    means[0] = np.asarray(cam.center, np.float32)  # at the camera centre: depth exactly 0
    scene = GaussianScene(means, scene.scales, scene.quats, scene.opacities, scene.sh)
    r = rasterize(scene, cam, color=True, max_weight=True, near=0.0)
    ref = rasterize_reference(scene, cam, near=0.0)
    assert abs(float(r.depth[0])) < 1e-6
    assert np.isfinite(r.color).all() and np.isfinite(r.max_weight).all()
    np.testing.assert_allclose(r.max_weight, ref["max_weight"], atol=1e-5)
    np.testing.assert_allclose(r.color, ref["color"], atol=1e-4)


@pytest.mark.parametrize("kind", ["3dgs", "2dgs"])
def test_the_specialised_blending_kernels_equal_the_generic_one_bit_for_bit(kind, monkeypatch):
    # the hot flag combinations run kernels compiled for them alone; emptying SPECIALISED sends
    # every call through the generic kernel, which tests the flags at run time
    from relags.render import cpu_kernels

    cam = camera(width=53, height=37, f=40.0)
    scene = random_scene(60, kind, 3, seed=11, scale=(0.1, 0.6))
    labels, codes = _labels_codes(37, 53, s=2, c=6, dc=4, seed=12)
    assert cpu_kernels.SPECIALISED
    for do_color, do_dom, do_max, do_trace in sorted(cpu_kernels.SPECIALISED):
        kw = dict(color=do_color, dominant=do_dom, max_weight=do_max, trace=(labels, codes) if do_trace else None)
        fast = rasterize(scene, cam, **kw)
        with monkeypatch.context() as m:
            m.setattr(cpu_kernels, "SPECIALISED", frozenset())
            slow = rasterize(scene, cam, **kw)
        for name in ("alpha", "color", "dominant_id", "dominant_weight", "max_weight", "trace", "trace_count"):
            a, b = getattr(fast, name), getattr(slow, name)
            assert (a is None) == (b is None), name
            if a is not None:
                assert a.dtype == b.dtype and np.array_equal(a, b), (name, do_color, do_dom, do_max, do_trace)
