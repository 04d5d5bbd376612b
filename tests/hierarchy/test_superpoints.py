"""Cut-pursuit superpoints (§3c): edge weights against a dense reference, isolated vertices,
planted separation and determinism."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.hierarchy_graph import undirected_weights_dense  # noqa: E402

from relags.hierarchy.knn import knn_points  # noqa: E402
from relags.hierarchy.superpoints import cut_pursuit_features, edge_weights, join_isolated, superpoints  # noqa: E402


def test_undirected_weights_average_both_directions_like_the_dense_reference():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 1, (60, 3))
    g = knn_points(pts, 5, radius=0.4)
    d2 = g.sqdist * rng.uniform(0.5, 2.0, g.sqdist.shape).astype(np.float32)
    edges, w, _ = edge_weights(g, d2, 0.1)
    ref = undirected_weights_dense(g.index, d2, 0.1)
    assert (edges[:, 0] < edges[:, 1]).all()
    got = {(int(a), int(b)): float(x) for (a, b), x in zip(edges, w)}
    assert got.keys() == ref.keys()
    for key, val in ref.items():
        np.testing.assert_allclose(got[key], val, rtol=1e-6)


def test_isolated_vertices_join_their_nearest_point_with_a_fitted_weight():
    pts = np.array([[0, 0, 0], [0.1, 0, 0], [0.25, 0, 0], [0.4, 0, 0], [3.0, 0, 0]], np.float64)
    g = knn_points(pts, 2, radius=0.5)
    edges, w, de = edge_weights(g, g.sqdist, 0.1)
    assert 4 not in edges
    e2, w2 = join_isolated(edges, w, pts, 5, de)
    assert e2.shape[0] == edges.shape[0] + 1
    assert e2[-1].tolist() == [3, 4]
    # Far away: the fitted line is clipped to the smallest existing weight.
    np.testing.assert_allclose(w2[-1], w.min(), rtol=1e-6)


def _two_blobs(n=300, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.normal(0, 0.1, (n, 3)) + [-1, 0, 0]
    b = rng.normal(0, 0.1, (n, 3)) + [1, 0, 0]
    pts = np.concatenate([a, b]).astype(np.float32)
    rgb = np.concatenate([np.tile([0.9, 0.1, 0.1], (n, 1)), np.tile([0.1, 0.1, 0.9], (n, 1))]).astype(np.float32)
    nrm = np.tile([0, 0, 1.0], (2 * n, 1)).astype(np.float32)
    return pts, rgb, nrm


def _run(pts, rgb, nrm, threads=2):
    six = np.concatenate([pts, 0.3 * rgb], axis=1)
    g = knn_points(six, 10, radius=2.0)
    edges, w, de = edge_weights(g, g.sqdist)
    edges, w = join_isolated(edges, w, six, len(pts), de)
    return superpoints(cut_pursuit_features(pts, rgb, nrm), edges, w, threads=threads)


def test_superpoints_never_straddle_two_separated_coloured_blobs():
    pts, rgb, nrm = _two_blobs()
    sp = _run(pts, rgb, nrm)
    assert sp.dtype == np.int32 and sp.min() == 0
    assert set(sp[:300]).isdisjoint(set(sp[300:]))
    np.testing.assert_array_equal(np.unique(sp), np.arange(sp.max() + 1))
    assert np.bincount(sp).min() >= 10, "min component size is 10"
    # Numbered by first appearance.
    _, first = np.unique(sp, return_index=True)
    assert (np.diff(first) > 0).all()


def test_superpoints_are_deterministic():
    pts, rgb, nrm = _two_blobs(seed=1)
    np.testing.assert_array_equal(_run(pts, rgb, nrm), _run(pts, rgb, nrm))


def test_undirected_edges_are_sorted_and_average_distances_like_the_dense_reference():
    rng = np.random.default_rng(2)
    pts = rng.uniform(0, 1, (200, 3))
    g = knn_points(pts, 4, radius=0.25)  # radius padding and many one-directional entries
    d2 = g.sqdist * rng.uniform(0.5, 2.0, g.sqdist.shape).astype(np.float32)
    edges, w, de = edge_weights(g, d2, 0.1)
    key = edges[:, 0] * 200 + edges[:, 1]
    assert (np.diff(key) > 0).all(), "sorted by (i, j), each edge once"
    dense = np.zeros((200, 200))
    for i in range(200):
        for c in range(4):
            if g.index[i, c] >= 0:
                dense[i, g.index[i, c]] = float(d2[i, c])
    sym = (dense + dense.T) / 2
    np.testing.assert_allclose(de, sym[edges[:, 0], edges[:, 1]], rtol=1e-12)
    ref = undirected_weights_dense(g.index, d2, 0.1)
    assert set(ref) == {(int(a), int(b)) for a, b in edges}


def test_more_than_65535_superpoints_keep_distinct_ids():
    """pycut_pursuit documents uint16 component ids; the build used here must return wider ones,
    or a 1M-Gaussian scene (up to N / min_comp superpoints) would wrap ids silently."""
    n = 100_000
    rng = np.random.default_rng(0)
    Y = np.zeros((n, 9), np.float32)
    Y[:, 3:6] = rng.normal(size=(n, 3)) * 10  # unrelated colours on a chain: no merge pays
    edges = np.stack([np.arange(n - 1), np.arange(1, n)], 1)
    sp = superpoints(Y, edges, np.full(n - 1, 1e-6, np.float32), min_comp=1, iterations=3, threads=2)
    assert sp.max() + 1 > 70_000
    # ids are contiguous pieces of the chain: a wrapped id would join two far-apart pieces
    change = np.flatnonzero(np.diff(sp) != 0)
    assert change.size + 1 == sp.max() + 1
