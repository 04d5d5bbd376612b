"""Level merging (§3d): primitive neighbourhoods, adjacency, region growing and small-region merging
against the loop references in tests/reference/hierarchy_merge.py, and planted merges."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.hierarchy_merge import adjacency_capped_loop, adjacency_loop, merge_small_loop, neighbourhoods, region_grow_loop  # noqa: E402

from relags.hierarchy import merge_kernels  # noqa: E402
from relags.hierarchy.knn import knn_points  # noqa: E402
from relags.hierarchy.merge import merge_levels, primitive_adjacency, primitive_graph  # noqa: E402
from relags.hierarchy.views import ViewLabels  # noqa: E402


def _random_setup(seed=0, n=240, n_prim=30, n_views=5):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 1, (n, 3))
    # Primitives = spatial cells so that the adjacency is local, with a few random reassignments.
    prim = (np.floor(pts[:, 0] * 5) * 6 + np.floor(pts[:, 1] * 6)).astype(np.int64)
    prim[rng.random(n) < 0.03] = rng.integers(0, n_prim, 1)
    _, prim = np.unique(prim, return_inverse=True)
    nbr = knn_points(pts, 8).index
    views = []
    for _ in range(n_views):
        lab = (np.floor(pts[:, 0] * rng.integers(1, 4)) + 3 * np.floor(pts[:, 1] * 2)).astype(np.int64)
        lab[rng.random(n) < 0.25] = -1
        views.append(lab)
    vis = [np.ones(n, bool)] * n_views
    return pts, prim, int(prim.max()) + 1, nbr, views, ViewLabels.from_dense([views], vis)


def _csr_to_sets(g, hop):
    out = [set() for _ in range(g.n)]
    for s in range(g.n):
        for e in range(g.indptr[s], g.indptr[s + 1]):
            if g.hop[e] == hop:
                out[s].add(int(g.nbr[e]))
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_primitive_graph_has_the_one_and_two_hop_sets_of_the_reference(seed):
    _, prim, p, nbr, _, _ = _random_setup(seed)
    g = primitive_graph(nbr, prim, p)
    hop1, hop2 = neighbourhoods(nbr, prim, p)
    assert _csr_to_sets(g, 1) == hop1
    assert _csr_to_sets(g, 2) == hop2
    assert (g.ps < g.pt).all()
    for s in range(p):
        row = g.nbr[g.indptr[s] : g.indptr[s + 1]]
        assert (np.diff(row) > 0).all(), "rows sorted, no duplicates"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_adjacency_matches_the_per_view_per_pair_loop(seed):
    _, prim, p, nbr, views, cache = _random_setup(seed)
    g = primitive_graph(nbr, prim, p)
    sizes = np.bincount(prim, minlength=p)
    fast = primitive_adjacency(g, prim, sizes, cache, 0)
    pairs = list(zip(g.ps.tolist(), g.pt.tolist()))
    ref = adjacency_loop(prim, p, views, pairs)
    for s in range(p):
        for e in range(g.indptr[s], g.indptr[s + 1]):
            np.testing.assert_allclose(fast[e], ref[(s, int(g.nbr[e]))], rtol=1e-9, atol=1e-12)
    assert 0 < fast.min() or (fast == 0).any()
    assert fast.max() <= 1 + 1e-12 and fast.max() > 0.5


def _grow_inputs(seed):
    _, prim, p, nbr, views, cache = _random_setup(seed)
    g = primitive_graph(nbr, prim, p)
    sizes = np.bincount(prim, minlength=p)
    adj = primitive_adjacency(g, prim, sizes, cache, 0)
    hop1, hop2 = neighbourhoods(nbr, prim, p)
    adj_d = {(s, int(g.nbr[e])): float(adj[e]) for s in range(p) for e in range(g.indptr[s], g.indptr[s + 1])}
    return g, sizes, adj, hop1, hop2, adj_d


@pytest.mark.parametrize("seed,thres", [(0, 0.9), (1, 0.7), (2, 0.5), (3, 0.8)])
def test_region_growing_matches_the_reference(seed, thres):
    g, sizes, adj, hop1, hop2, adj_d = _grow_inputs(seed)
    region, m = merge_kernels.region_grow(g.indptr, g.nbr, g.hop, adj, sizes.astype(np.float64), thres)
    ref, mr = region_grow_loop(hop1, hop2, adj_d, sizes.tolist(), thres)
    assert m == mr
    np.testing.assert_array_equal(region, ref)


@pytest.mark.parametrize("seed,thres,min_gauss", [(0, 0.9, 20), (1, 0.95, 30), (2, 0.99, 40)])
def test_small_region_merging_matches_the_reference(seed, thres, min_gauss):
    g, sizes, adj, hop1, hop2, adj_d = _grow_inputs(seed)
    region, m = merge_kernels.region_grow(g.indptr, g.nbr, g.hop, adj, sizes.astype(np.float64), thres)
    fast, mf = merge_kernels.merge_small(region.copy(), m, g.indptr, g.nbr, g.hop, adj, sizes, 2, min_gauss)
    ref, mr = merge_small_loop(region.tolist(), hop1, adj_d, sizes.tolist(), 2, min_gauss)
    assert mf == mr and mf < m, "the planted thresholds leave small regions to merge"
    np.testing.assert_array_equal(fast, ref)


@pytest.mark.parametrize("seed", [0, 1])
def test_small_region_merging_matches_the_reference_when_fragments_were_never_labelled(seed):
    # Zero adjacency for every pair of a third of the primitives (never co-observed): all their
    # neighbours tie and the region size decides.
    g, sizes, adj, hop1, hop2, adj_d = _grow_inputs(seed)
    blind = np.random.default_rng(seed).random(g.n) < 0.33
    e_src = np.repeat(np.arange(g.n), np.diff(g.indptr))
    adj = np.where(blind[e_src] | blind[g.nbr], 0.0, adj)
    adj_d = {(int(e_src[e]), int(g.nbr[e])): float(adj[e]) for e in range(adj.size)}
    region, m = merge_kernels.region_grow(g.indptr, g.nbr, g.hop, adj, sizes.astype(np.float64), 0.9)
    fast, mf = merge_kernels.merge_small(region.copy(), m, g.indptr, g.nbr, g.hop, adj, sizes, 2, 30)
    ref, mr = merge_small_loop(region.tolist(), hop1, adj_d, sizes.tolist(), 2, 30)
    assert mf == mr and mf < m
    np.testing.assert_array_equal(fast, ref)


def test_a_never_labelled_fragment_joins_the_smaller_of_the_regions_it_touches():
    # Primitive 2 (5 Gaussians, adjacency 0 to both) touches the wall 0 (900) and the clock 1 (60).
    indptr = np.array([0, 1, 2, 4])
    nbr = np.array([2, 2, 0, 1])
    hop = np.ones(4, np.int8)
    adj = np.zeros(4)
    sizes = np.array([900, 60, 5])
    out, m = merge_kernels.merge_small(np.array([0, 1, 2]), 3, indptr, nbr, hop, adj, sizes, 2, 20)
    assert m == 2 and out.tolist() == [0, 1, 1]
    # with any adjacency the score decides, as before
    out, _ = merge_kernels.merge_small(np.array([0, 1, 2]), 3, indptr, nbr, hop, np.array([0.1, 0.0, 0.1, 0.0]), sizes, 2, 20)
    assert out.tolist() == [0, 1, 0]


def test_small_regions_without_a_non_pending_neighbour_stay_their_own_clusters():
    # Three primitives: 0 and 1 adjacent and both tiny; 2 isolated and tiny. Nothing can merge.
    indptr = np.array([0, 1, 2, 2])
    nbr = np.array([1, 0])
    hop = np.array([1, 1], np.int8)
    adj = np.array([0.0, 0.0])
    sizes = np.array([3, 4, 5])
    region = np.array([0, 1, 2])
    out, m = merge_kernels.merge_small(region, 3, indptr, nbr, hop, adj, sizes, 2, 20)
    assert m == 3 and out.tolist() == [0, 1, 2]


def test_planted_two_objects_with_consistent_masks_merge_into_two_regions():
    # Two rows of Gaussians far apart, each split into 4 superpoints; every view labels each object
    # with one mask, so level 1 merges each object's superpoints and keeps the objects apart.
    rng = np.random.default_rng(0)
    a = np.c_[np.linspace(0, 1, 80), np.zeros(80), np.zeros(80)]
    b = a + [0, 0.3, 0]
    pts = np.concatenate([a, b]) + rng.normal(0, 1e-3, (160, 3))
    sp = np.repeat(np.arange(8), 20)
    nbr = knn_points(pts, 8).index
    obj = np.repeat([0, 1], 80)
    dense = [np.where(rng.random(160) < 0.8, obj + 2 * (v % 2), -1) for v in range(6)]
    cache = ViewLabels.from_dense([dense] * 3, [np.ones(160, bool)] * 6)
    labels, parents = merge_levels(sp, nbr, cache, (0.9, 0.7, 0.7))
    assert labels[0].max() == 1
    np.testing.assert_array_equal(labels[0], obj)
    np.testing.assert_array_equal(labels[2], obj)
    assert [p.tolist() for p in parents] == [[0, 1], [0, 1]]


def test_merge_levels_nest_and_are_deterministic():
    _, prim, p, nbr, views, _ = _random_setup(4)
    cache = ViewLabels.from_dense([views, views[::-1], views[1:] + views[:1]], [np.ones(prim.size, bool)] * 5)
    l1, p1 = merge_levels(prim, nbr, cache, (0.9, 0.7, 0.7))
    l2, p2 = merge_levels(prim, nbr, cache, (0.9, 0.7, 0.7))
    for a, b in zip(l1, l2):
        np.testing.assert_array_equal(a, b)
    for li in range(2):
        np.testing.assert_array_equal(p1[li][l1[li]], l1[li + 1])
        assert l1[li + 1].max() <= l1[li].max()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_adjacency_capped_by_the_coarser_levels_matches_the_loop(seed):
    _, prim, p, nbr, views, _ = _random_setup(seed)
    rng = np.random.default_rng(seed)
    coarse = [np.where(rng.random(v.size) < 0.3, -1, v // 2 + (rng.random(v.size) < 0.1)) for v in views]
    levels = [views, [v[::-1].copy() for v in views], coarse]
    cache = ViewLabels.from_dense(levels, [np.ones(prim.size, bool)] * len(views))
    g = primitive_graph(nbr, prim, p)
    sizes = np.bincount(prim, minlength=p)
    pairs = list(zip(g.ps.tolist(), g.pt.tolist()))
    for level, coarser in ((0, ((1, 0.7), (2, 0.7))), (0, ((2, 2.0),)), (1, ((2, 0.5),)), (2, ())):
        fast = primitive_adjacency(g, prim, sizes, cache, level, coarser)
        ref = adjacency_capped_loop(prim, p, levels, level, coarser, pairs)
        for s in range(p):
            for e in range(g.indptr[s], g.indptr[s + 1]):
                np.testing.assert_allclose(fast[e], ref[(s, int(g.nbr[e]))], rtol=1e-9, atol=1e-12)
    plain = primitive_adjacency(g, prim, sizes, cache, 0)
    capped = primitive_adjacency(g, prim, sizes, cache, 0, ((1, 2.0), (2, 2.0)))
    assert (capped <= plain + 1e-12).all() and (capped < plain - 1e-6).any()


def test_a_cup_the_object_masks_tell_from_the_desk_does_not_merge_back_at_the_part_levels():
    # Desk top (two superpoints) and a cup split off it in two superpoints. Levels s and m missed
    # the cup: one jittered cup Gaussian carries the desk's mask, so adj(cup, desk) = 1 there.
    # The object masks tell the cup from the desk; the cup's two pieces share a mask.
    rng = np.random.default_rng(0)
    desk = np.c_[rng.uniform(0, 1.2, 300), rng.uniform(0, 0.6, 300), np.zeros(300)]
    cup = np.c_[rng.uniform(0.5, 0.58, 30), rng.uniform(0.2, 0.28, 30), rng.uniform(0.0, 0.1, 30)]
    pts = np.r_[desk, cup]
    sp = np.r_[(desk[:, 0] > 0.6).astype(int), 2 + (cup[:, 2] > 0.05)]
    obj = np.r_[np.zeros(300, int), np.ones(30, int)]
    jittered = [300 + int(np.argmax(sp[300:] == k)) for k in (2, 3)]  # one per cup superpoint
    fine = [np.where(obj == 0, 0, -1) for _ in range(4)]
    for v in fine:
        v[jittered] = 0
    coarse = [np.where(obj == 0, 0, 1 + v) for v in range(4)]
    cache = ViewLabels.from_dense([fine, fine, coarse], [np.ones(obj.size, bool)] * 4)
    nbr = knn_points(pts, 8).index
    plain, _ = merge_levels(sp, nbr, cache, (0.9, 0.7, 0.7))
    assert np.unique(plain[0][obj == 1]).size == 1 and plain[0][300] == plain[0][0], "merged back at level 1"
    vetoed, parents = merge_levels(sp, nbr, cache, (0.9, 0.7, 0.7), coarse_veto=True)
    for li in range(3):
        assert not np.isin(vetoed[li][obj == 1], vetoed[li][obj == 0]).any(), f"level {li + 1}"
    assert np.unique(vetoed[2][obj == 1]).size == 1 and np.unique(vetoed[2][obj == 0]).size == 1
    for li in range(2):
        np.testing.assert_array_equal(parents[li][vetoed[li]], vetoed[li + 1])
