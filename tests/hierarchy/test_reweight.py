"""Code labels and SAM-guided edge reweighting (§3b) against loop references, and planted votes."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.hierarchy_graph import labels_loop, votes_loop  # noqa: E402

from relags.hierarchy.mask_labels import assign_labels, label_map, random_codes  # noqa: E402
from relags.hierarchy.knn import knn_points  # noqa: E402
from relags.hierarchy.reweight import EdgeVotes, reweight_distances  # noqa: E402


def _mixed_traces(n, codes, rng):
    """Traces that mix a dominant code with noise from others (some pure, some ambiguous)."""
    k1 = codes.shape[0]
    w = rng.random((n, k1)) ** 6
    w[np.arange(n), rng.integers(0, k1, n)] += rng.uniform(0, 3, n)
    return (w @ codes).astype(np.float32)


def test_labels_match_the_loop_reference_including_background_and_threshold():
    rng = np.random.default_rng(0)
    codes = random_codes(12, 20, seed=0, view=3, level=1)
    trace = _mixed_traces(500, codes, rng)
    reached = rng.random(500) > 0.2
    trace[~reached] = 0
    for tau in (0.5, 0.85):
        fast = assign_labels(trace, codes, reached, tau)
        ref = labels_loop(trace, codes, reached, tau)
        np.testing.assert_array_equal(fast, ref)
    fast = assign_labels(trace, codes, reached, 0.85)
    assert (fast == -1).sum() > 50 and (fast >= 0).sum() > 50, "the planted mix must exercise both outcomes"
    assert not np.any(fast == 12), "the background code never becomes a label"


def test_codes_are_unit_seeded_and_differ_per_view_and_level():
    a = random_codes(5, 20, 0, 1, 0)
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1, rtol=1e-6)
    np.testing.assert_array_equal(a, random_codes(5, 20, 0, 1, 0))
    assert not np.allclose(a, random_codes(5, 20, 0, 2, 0))
    assert not np.allclose(a, random_codes(5, 20, 0, 1, 1))
    m = label_map(np.array([[0, -1], [4, 2]]), 5, 10)
    assert m.tolist() == [[10, 15], [14, 12]]


def test_edge_votes_match_the_loop_reference_over_several_views():
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 1, (150, 3))
    g = knn_points(pts, 6, radius=0.3)
    views = []
    for _ in range(4):
        labels = rng.integers(-1, 3, 150)
        reached = rng.random(150) > 0.3
        labels[~reached] = -1
        depth = rng.uniform(1, 12, 150).astype(np.float32)
        views.append((labels, reached, depth))
    votes = EdgeVotes(g)
    for lab, rea, dep in views:
        votes.add_view(lab, rea, dep)
    neg, pos = votes_loop(g.index, views)
    np.testing.assert_allclose(votes.neg, neg, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(votes.pos, pos, rtol=1e-5, atol=1e-6)
    assert neg.sum() > 0 and pos.sum() > 0


def test_planted_votes_push_apart_differently_masked_neighbours():
    # Two points, neighbours of each other, in different masks at depth 3 (f = 1) over 40 views.
    g = knn_points(np.array([[0.0, 0, 0], [0.1, 0, 0], [5.0, 0, 0]]), 1, radius=1.0)
    votes = EdgeVotes(g)
    for _ in range(40):
        votes.add_view(np.array([0, 1, 0]), np.array([True, True, True]), np.array([3.0, 7.0, 3.0], np.float32))
    # i = 0 votes with f = 1, i = 1 (depth 7) with f = 1 / (1 + 2).
    np.testing.assert_allclose(votes.neg[:2, 0], [40.0, 40.0 / 3.0], rtol=1e-5)
    d2 = reweight_distances(g.sqdist, votes.neg, votes.pos)
    # neg clamps to 25: d' = 0.01 + 0.1 * 25 for i = 0.
    np.testing.assert_allclose(d2[0, 0], 0.01 + 2.5, rtol=1e-5)
    np.testing.assert_allclose(d2[1, 0], 0.01 + 0.1 * 40 / 3, rtol=1e-5)


def test_same_mask_votes_shrink_distances_but_never_below_zero():
    d2 = reweight_distances(np.array([[0.3, 1.0]]), np.zeros((1, 2)), np.array([[100.0, 10.0]]))
    np.testing.assert_allclose(d2, [[0.0, 0.8]], atol=1e-7)


def test_labels_decided_near_ties_and_the_threshold_match_the_loop_reference():
    """Cases the float32 scores cannot decide: duplicate codes (exact ties: the first wins) and
    cosines within the float32 margin of τ go through the exact float64 rescoring. (Within ~1e-7
    of τ the kernel, which takes the codes as unit, and the reference, which divides by their
    float32 norms, may legitimately differ: the offsets stay above that.)"""
    from relags.hierarchy.mask_labels import CHUNK, assign_idx

    rng = np.random.default_rng(3)
    codes = random_codes(30, 20, seed=1, view=0, level=0)
    codes[17] = codes[4]  # exact duplicate: ties between 4 and 17 go to 4
    codes[29] = codes[30]  # a mask code equal to the background: the mask (first) wins
    tau = 0.85
    rows = []
    for c in (4, 17, 29, 30, 2):
        rows.append(codes[c] * rng.uniform(0.5, 3.0))
    # Cosine tau + off to code 9: t = cos·c9 + sin·u with u ⟂ c9 (float32 rounding moves it ~1e-7).
    c9 = codes[9].astype(np.float64)
    for off in (-6e-7, 6e-7, -2e-6, 2e-6, 1e-6):
        u = rng.normal(size=20)
        u -= (u @ c9) * c9
        u /= np.linalg.norm(u)
        cs = tau + off
        rows.append((cs * c9 + np.sqrt(1 - cs * cs) * u) * 2.0)
    trace = np.array(rows, np.float32)
    trace = np.concatenate([trace, _mixed_traces(300, codes, rng)])
    reached = np.ones(trace.shape[0], bool)
    ref = labels_loop(trace, codes, reached, tau)
    np.testing.assert_array_equal(assign_labels(trace, codes, reached, tau), ref)
    assert ref[:10].tolist() == [4, 4, 29, 29, 2, -1, 9, -1, 9, 9]
    # The hard rows really took the exact path.
    idx = np.arange(10, dtype=np.int64)
    out = np.full(10, -1, np.int32)
    n_exact = np.zeros((10 + CHUNK - 1) // CHUNK, np.int64)
    assign_idx(trace, np.ascontiguousarray(codes, np.float32), idx, tau, 4e-6, out, n_exact)
    assert n_exact.sum() >= 7


def test_sparse_labels_and_votes_equal_the_dense_ones():
    from relags.hierarchy.views import labelled_gaussians

    rng = np.random.default_rng(4)
    codes = random_codes(9, 20, seed=0, view=1, level=0)
    trace = _mixed_traces(400, codes, rng)
    reached = rng.random(400) > 0.3
    trace[~reached] = 0
    dense = assign_labels(trace, codes, reached, 0.85)
    sel, lab = labelled_gaussians(trace, codes, np.flatnonzero(reached).astype(np.int32), 0.85)
    np.testing.assert_array_equal(sel, np.flatnonzero(dense >= 0))
    np.testing.assert_array_equal(lab, dense[sel])
    g = knn_points(rng.uniform(0, 1, (400, 3)), 6, radius=0.3)
    depth = rng.uniform(1, 12, 400).astype(np.float32)
    a, b = EdgeVotes(g), EdgeVotes(g)
    a.add_view(dense, reached, depth)
    b.add_labelled(sel, lab, depth)
    neg, pos = votes_loop(g.index, [(dense, reached, depth)])
    np.testing.assert_array_equal(a.neg, b.neg)
    np.testing.assert_array_equal(a.pos, b.pos)
    np.testing.assert_allclose(b.neg, neg, rtol=1e-6)
    np.testing.assert_allclose(b.pos, pos, rtol=1e-6)
