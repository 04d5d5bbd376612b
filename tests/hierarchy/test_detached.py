"""Pieces a top-level cluster holds apart from itself in the KNN graph join the cluster they lie
against (``hierarchy.detached_share``): a cup's side merged into the shelf's cluster, a thin seam
that stays, the size cap, floaters, random graphs against the loop reference, nesting kept."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.hierarchy_detached import join_detached_loop  # noqa: E402

from relags.hierarchy.detached import cluster_pieces, join_detached  # noqa: E402


def cup_side_in_the_shelf():
    """Gaussians 0-5 a shelf (top 0, level-1 0), 6-9 a cup (top 1, level-1 1), 10-11 the cup's
    side, merged into the shelf's clusters, whose KNN neighbours are the cup and each other."""
    l1 = np.array([0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 0, 0])
    top = np.array([0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 0, 0])
    index = np.array([[1, 2], [0, 2], [1, 3], [2, 4], [3, 5], [4, 0], [7, 8], [6, 9], [9, 6], [8, 7],
                      [11, 6], [10, 7]], np.int32)
    return [l1, top], index


def test_the_cup_side_joins_the_cup():
    levels, index = cup_side_in_the_shelf()
    movable = np.ones(12, bool)
    piece, n = cluster_pieces(levels[1], index, movable)
    assert n == 3
    np.testing.assert_array_equal(piece, [0] * 6 + [1] * 4 + [2, 2])
    out, moved = join_detached(levels, index, movable, 0.6)
    assert moved == 1
    np.testing.assert_array_equal(out[1], [0] * 6 + [1] * 6)
    np.testing.assert_array_equal(out[0], [0] * 6 + [2] * 4 + [1, 1])  # its own part (after the shelf's, its former one), inside the cup
    ref, rn = join_detached_loop(levels, index, movable, 0.6)
    assert rn == moved and all(np.array_equal(a, b) for a, b in zip(out, ref))


def test_thin_pieces_the_cap_floaters_and_zero_stay():
    levels, index = cup_side_in_the_shelf()
    movable = np.ones(12, bool)
    assert join_detached(levels, index, movable, 0.0)[1] == 0
    out, n = join_detached(levels, index, movable, 0.0)
    assert out[1] is levels[1]
    # the cup (4) is 0.5 of the shelf's cluster (8): a cap of 0.25 keeps the side where it is
    assert join_detached(levels, index, movable, 0.6, 0.25)[1] == 0
    assert join_detached(levels, index, movable, 0.6, 0.5)[1] == 1
    thin = index.copy()
    thin[11] = [10, -1]  # two Gaussians, one edge out: thin, stays
    assert join_detached(levels, thin, movable, 0.6)[1] == 0
    split = index.copy()
    split[11] = [10, 0]  # one vote each way and the piece joined to the shelf: nothing detached
    assert join_detached(levels, split, movable, 0.6)[1] == 0
    floats = movable.copy()
    floats[10:] = False  # floaters neither move nor vote
    assert join_detached(levels, index, floats, 0.6)[1] == 0


def test_the_largest_piece_stays_and_ties_keep_the_first():
    top = np.array([0, 0, 1, 1])
    index = np.array([[2, 3], [3, 2], [3, 0], [2, 1]], np.int32)  # 0 and 1 are two single pieces of cluster 0
    out, n = join_detached([top], index, np.ones(4, bool), 0.6)
    assert n == 1  # 0 stays (the tie goes to the lowest Gaussian), 1 joins cluster 1
    np.testing.assert_array_equal(out[0], [0, 1, 1, 1])


@pytest.mark.parametrize("seed", range(24))
def test_join_detached_matches_the_loop_reference(seed):
    rng = np.random.default_rng(1700 + seed)
    n, k = int(rng.integers(3, 80)), int(rng.integers(1, 6))
    l1 = np.unique(rng.integers(0, max(2, n // 4), n), return_inverse=True)[1]
    l2 = np.unique(rng.integers(0, 4, l1.max() + 1)[l1], return_inverse=True)[1]
    l3 = np.unique(rng.integers(0, 3, l2.max() + 1)[l2], return_inverse=True)[1]
    levels = [l1, l2, l3]
    # mostly edges inside a cluster, some across: pieces and votes both happen
    same = np.array([rng.choice(np.flatnonzero(l3 == l3[i])) for i in range(n) for _ in range(k)]).reshape(n, k)
    index = np.where(rng.random((n, k)) < 0.6, same, rng.integers(0, n, (n, k)))
    index = np.where(rng.random((n, k)) < 0.9, index, -1).astype(np.int32)
    movable = rng.random(n) < 0.9
    share = float(rng.choice([0.0, 0.5, 0.6, 1.0]))
    ratio = float(rng.choice([0.0, 0.25, 1.0, 4.0]))
    got, gn = join_detached(levels, index, movable, share, ratio)
    ref, rn = join_detached_loop(levels, index, movable, share, ratio)
    assert gn == rn
    for a, b in zip(got, ref):
        np.testing.assert_array_equal(a, b)
    for lo, hi in zip(got[:-1], got[1:]):  # the levels still nest
        assert all(np.unique(hi[lo == c]).size == 1 for c in np.unique(lo))
