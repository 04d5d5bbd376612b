"""Top-level clusters that the object masks hold together join across a gap (``hierarchy.bridge_gap``):
random clusters against the loop reference, and a plant whose leaves float above its pot."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.hierarchy_bridge import bridge_top_loop  # noqa: E402

from relags.config import HierarchyConfig  # noqa: E402
from relags.hierarchy import build_hierarchy  # noqa: E402
from relags.hierarchy.bridge import bridge_top  # noqa: E402
from relags.hierarchy.knn import knn_points  # noqa: E402
from relags.hierarchy.views import ViewLabels  # noqa: E402
from relags.references.scenes import boxes_scene, langsplat_view, look_at, masks_from_ids, unit  # noqa: E402
from relags.render import rasterize  # noqa: E402
from relags.scene import Camera  # noqa: E402


def _random_case(seed):
    """12 blobs of 8–20 Gaussians on a loose grid (some within a gap of each other, few 8-NN links
    between them); 5 views label random subsets, by the blob's object (pairs of blobs share one) or
    at random."""
    rng = np.random.default_rng(seed)
    m = 12
    sizes = rng.integers(8, 21, m)
    top = np.repeat(np.arange(m), sizes)
    centres = np.column_stack([np.arange(m) % 4 * 0.5, np.arange(m) // 4 * 0.5, np.zeros(m)]) + rng.normal(0, 0.08, (m, 3))
    means = centres[top] + rng.normal(0, 0.05, (top.size, 3))
    nbr = knn_points(means.astype(np.float32), 8).index
    obj = np.arange(m) // 2
    idx, lab = [], []
    for _ in range(5):
        pick = np.sort(rng.choice(top.size, rng.integers(top.size // 3, top.size), replace=False)).astype(np.int32)
        mask = np.where(rng.random(pick.size) < 0.85, obj[top[pick]], rng.integers(0, 3, pick.size)).astype(np.int16)
        idx.append(pick)
        lab.append(mask)
    cache = ViewLabels(top.size, tuple(f"v{i}" for i in range(5)), [idx], [lab], [[int(x.max()) + 1 for x in lab]], [], 1e-4, 0.85)
    solid = rng.random(top.size) > 0.1
    return top, means, nbr, solid, cache


@pytest.mark.parametrize("seed", range(6))
def test_bridge_top_matches_the_loop_reference(seed):
    top, means, nbr, solid, cache = _random_case(seed)
    for gap, views in ((0.5, 3), (1.0, 2), (2.0, 5)):
        got, n = bridge_top(top, means, nbr, solid, cache, 0.7, gap, views)
        want = bridge_top_loop(top, means, nbr, solid, cache.idx[-1], cache.lab[-1], 0.7, gap, views)
        np.testing.assert_array_equal(got, want)
        assert set(np.unique(got)) == set(range(int(got.max()) + 1))  # contiguous
        for c in np.unique(top):  # a cluster is joined whole or not at all
            assert np.unique(got[top == c]).size == 1
        assert (n > 0) == (got.max() < top.max())


def test_the_random_cases_join_some_pairs_and_leave_others():
    joined = [bridge_top(*_random_case(s)[:4], _random_case(s)[4], 0.7, 1.0, 2)[1] for s in range(6)]
    assert sum(joined) > 0
    top = _random_case(0)[0]
    assert all(j < top.max() for j in joined)


@pytest.fixture(scope="module")
def plant_with_a_gap():
    """A 3 × 2 m wall, a 30 × 30 × 20 cm pot 50 cm in front of it and 40 × 40 × 30 cm of leaves 15 cm
    above the pot (splats 6 cm apart: no 8-NN edge crosses the gap), four frontal views. Masks from
    the rendered ids: at levels s and m one per part, at level l the pot and the leaves are one
    plant."""
    scene, box, _ = boxes_scene(
        [(0, 0, 0), (0, -0.5, -0.5), (0, -0.5, -0.5 + 0.1 + 0.15 + 0.15)],
        [(3.0, 0.1, 2.0), (0.3, 0.3, 0.2), (0.4, 0.4, 0.3)],
        [(0.8, 0.8, 0.8), (0.5, 0.3, 0.1), (0.1, 0.7, 0.2)],
        spacing=0.06, scale=0.03,
    )
    K = np.array([[60, 0, 40], [0, 60, 30], [0, 0, 1.0]])
    cams = [Camera(look_at((dx, -4.0, 0.5), (0, 0, -0.3)), K, 80, 60, name=f"v{i}") for i, dx in enumerate((-0.6, -0.2, 0.2, 0.6))]
    views = []
    for cam in cams:
        dom = rasterize(scene, cam, color=False, dominant=True).dominant_id
        parts, present = masks_from_ids(dom, box)
        plant, pl_present = masks_from_ids(dom, np.array([0, 1, 1])[box])
        fp, fl = unit(np.eye(4)[present]), unit(np.eye(4)[pl_present])
        views.append(langsplat_view([plant, parts, parts, plant], [fl, fp, fp, fl], cam.name))
    return scene, box, cams, views


def test_a_plant_whose_leaves_float_above_its_pot_is_one_top_level_cluster(plant_with_a_gap):
    scene, box, cams, views = plant_with_a_gap
    off = build_hierarchy(scene, cams, views, HierarchyConfig(bridge_gap=0.0))
    on = build_hierarchy(scene, cams, views, HierarchyConfig())
    wall, pot, leaves = (box == b for b in range(3))
    top_off, top_on = off.labels[-1], on.labels[-1]
    assert not set(top_off[pot]) & set(top_off[leaves]), "off: the gap keeps pot and leaves apart"
    assert np.unique(top_on[pot | leaves]).size == 1  # on: one plant
    assert not set(top_on[wall]) & set(top_on[pot | leaves])  # the wall is not part of it
    for lo_off, lo_on in zip(off.labels[:-1], on.labels[:-1]):  # the finer levels do not change
        np.testing.assert_array_equal(lo_off, lo_on)


def test_candidate_pairs_are_the_same_in_small_row_blocks(monkeypatch):
    from relags.hierarchy import bridge
    from relags.hierarchy.bridge import candidate_pairs, cluster_boxes

    top, means, nbr, solid, _ = _random_case(2)
    lo, hi = cluster_boxes(top, means, solid, int(top.max()) + 1)
    whole = candidate_pairs(top, nbr, lo, hi, 2.0)
    monkeypatch.setattr(bridge, "_PAIR_CHUNK", 7)  # blocks of one row
    blocks = candidate_pairs(top, nbr, lo, hi, 2.0)
    assert whole[0].size > 3
    for w, b in zip(whole, blocks):
        np.testing.assert_array_equal(w, b)
