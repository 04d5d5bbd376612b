"""The torch path's memory bounds (tile batches, SH blocks) change no value, bit for bit on the CPU."""

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _render_scenes import camera, random_scene  # noqa: E402

from relags.render import torch_raster  # noqa: E402

FIELDS = ("alpha", "depth", "color", "dominant_id", "dominant_weight", "max_weight", "trace", "trace_count")


def _labels_codes(h, w, s=2, c=6, dc=5, seed=0):
    rng = np.random.default_rng(seed)
    return rng.integers(-1, c, (s, h, w)).astype(np.int32), rng.normal(size=(c, dc)).astype(np.float32)


def _assert_identical(a, b):
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        if x is None or y is None:
            assert x is None and y is None, f
            continue
        assert x.dtype == y.dtype and x.shape == y.shape, f
        assert np.array_equal(x, y), f"{f} differs"  # bit for bit, not close


@pytest.mark.parametrize("kind", ["3dgs", "2dgs"])
def test_one_tile_per_batch_gives_the_same_bits_as_one_batch_of_all_tiles(kind):
    scene = random_scene(300, kind, 3, seed=5, spread=0.8, scale=(0.05, 0.5))
    cam = camera(101, 77, 80.0)  # 7 × 5 tiles, ragged right and bottom edges
    kw = dict(color=True, dominant=True, max_weight=True, trace=_labels_codes(77, 101), background=(0.1, 0.2, 0.3),
              device="torch-cpu", chunk=8)  # fmt: skip
    one = torch_raster.rasterize_torch(scene, cam, batch_elements=1 << 40, **kw)
    assert (one.alpha > 0.999).sum() > 500 and (one.alpha == 0).any()  # early stops, and pixels no splat reaches
    for budget in (1, 8 * 256 * 3):  # 1 tile a batch (the floor), 3 tiles a batch (a ragged last batch)
        _assert_identical(one, torch_raster.rasterize_torch(scene, cam, batch_elements=budget, **kw))


def test_a_trace_of_wide_codes_over_two_tile_batches_gives_the_same_bits():
    scene = random_scene(120, "3dgs", 0, seed=6, spread=1.0)
    cam = camera(48, 40, 40.0)
    kw = dict(color=False, max_weight=True, trace=_labels_codes(40, 48, dc=40, seed=1), device="torch-cpu", chunk=4)
    one = torch_raster.rasterize_torch(scene, cam, batch_elements=1 << 40, **kw)
    _assert_identical(one, torch_raster.rasterize_torch(scene, cam, batch_elements=40 * 256 * 2, **kw))


def test_sh_colours_in_blocks_equal_the_whole_scene_at_once(monkeypatch):
    scene = random_scene(1000, "3dgs", 3, seed=7)
    cam, dev = camera(), torch.device("cpu")
    whole = torch_raster.sh_colors_torch(scene, cam, dev)
    monkeypatch.setattr(torch_raster, "SH_BLOCK", 37)  # 28 blocks, the last one short
    blocks = torch_raster.sh_colors_torch(scene, cam, dev)
    assert whole.dtype == torch.float64 and whole.shape == (1000, 3)
    assert torch.equal(whole, blocks)
