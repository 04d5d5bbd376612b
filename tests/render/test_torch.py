"""The torch path (``device="torch-cpu"`` here, ``"cuda"`` where a GPU exists) agrees with numba."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _render_scenes import camera, random_scene  # noqa: E402
from reference.raster import rasterize_reference  # noqa: E402

from relags.render import max_contribution, rasterize  # noqa: E402
from relags.scene import GaussianScene  # noqa: E402

BG = (0.1, 0.2, 0.3)


def _labels_codes(h, w, s=2, c=6, dc=5, seed=0):
    rng = np.random.default_rng(seed)
    codes = rng.normal(size=(c, dc))
    codes /= np.linalg.norm(codes, axis=1, keepdims=True)
    return rng.integers(-1, c, (s, h, w)).astype(np.int32), codes.astype(np.float32)


def _agree(a, b, trace=True):
    np.testing.assert_allclose(a.color, b.color, rtol=0, atol=1e-4)
    np.testing.assert_allclose(a.alpha, b.alpha, rtol=0, atol=1e-4)
    np.testing.assert_allclose(a.max_weight, b.max_weight, rtol=0, atol=1e-5)
    np.testing.assert_allclose(a.dominant_weight, b.dominant_weight, rtol=0, atol=1e-5)
    np.testing.assert_allclose(a.depth, b.depth, rtol=1e-6, atol=1e-6)
    assert np.array_equal(a.dominant_id, b.dominant_id)
    if trace:
        np.testing.assert_allclose(a.trace, b.trace, rtol=1e-6, atol=1e-5)
        assert np.array_equal(a.trace_count, b.trace_count)


@pytest.mark.parametrize("kind", ["3dgs", "2dgs"])
@pytest.mark.parametrize("degree", [0, 3])
def test_torch_path_on_the_cpu_matches_numba_and_the_reference(kind, degree):
    scene = random_scene(40, kind, degree, seed=2, spread=0.8, scale=(0.2, 0.7))
    scene = GaussianScene(scene.means, scene.scales, scene.quats, np.full(40, 0.9, np.float32), scene.sh, kind=kind)
    cam = camera(53, 37, 40.0)
    labels, codes = _labels_codes(37, 53)
    kw = dict(color=True, dominant=True, max_weight=True, trace=(labels, codes), background=BG)
    fast = rasterize(scene, cam, **kw)
    tor = rasterize(scene, cam, device="torch-cpu", **kw)
    _agree(fast, tor)
    ref = rasterize_reference(scene, cam, labels, codes, background=BG)
    np.testing.assert_allclose(tor.color, ref["color"], rtol=0, atol=1e-4)
    assert np.array_equal(tor.dominant_id, ref["dominant_id"])
    assert (ref["alpha"] > 1 - 1e-3).sum() > 50  # the early stop is exercised


def test_torch_path_handles_empty_views_and_culled_gaussians():
    scene = random_scene(20, "3dgs", 0, seed=4)
    away = camera(eye=(0.0, 0.0, -4.0), target=(0.0, 0.0, -8.0))
    r = rasterize(scene, away, dominant=True, max_weight=True, device="torch-cpu", background=BG)
    assert np.all(r.alpha == 0) and np.all(r.dominant_id == -1) and not r.max_weight.any()
    np.testing.assert_allclose(r.color, np.broadcast_to(BG, r.color.shape), atol=1e-7)
    cams = [camera(), camera(eye=(4.0, 0.5, 0.0))]
    np.testing.assert_allclose(max_contribution(scene, cams, device="torch-cpu"), max_contribution(scene, cams),
                               rtol=0, atol=1e-6)  # fmt: skip


def test_an_unknown_device_is_refused():
    with pytest.raises(ValueError, match="unknown render device"):
        rasterize(random_scene(5), camera(), device="tpu")


@pytest.mark.gpu
@pytest.mark.parametrize("kind", ["3dgs", "2dgs"])
@pytest.mark.parametrize("batch_elements", [None, 2**16])  # the CUDA default, and many small tile batches
def test_cuda_path_matches_numba(kind, batch_elements):
    from relags.render.torch_raster import rasterize_torch

    scene = random_scene(3000, kind, 3, seed=12, spread=2.0, scale=(0.02, 0.3))
    cam = camera(331, 247, 260.0, eye=(0.3, -0.2, -5.0))
    labels, codes = _labels_codes(247, 331, s=3, c=40, dc=20, seed=13)
    kw = dict(color=True, dominant=True, max_weight=True, trace=(labels, codes), background=BG)
    _agree(rasterize(scene, cam, **kw), rasterize_torch(scene, cam, device="cuda", batch_elements=batch_elements, **kw))
