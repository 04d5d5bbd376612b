"""Gaussians no view labels follow their labelled KNN neighbours (``hierarchy.unlabelled_share``):
a clock's rim that cut pursuit put into the wall's cluster, random graphs against the loop
reference, nesting kept."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.hierarchy_unlabelled import follow_labelled_loop  # noqa: E402

from relags.hierarchy.unlabelled import follow_labelled  # noqa: E402


def rim_in_the_wall():
    """Gaussians 0-3 a wall (top 0, level-1 0), 4-7 a clock face (top 1; level-1 1 for 4-5, 2 for
    6-7), all labelled; 8-9 the clock's rim, unlabelled, in the wall's clusters (cut pursuit's
    superpoint), whose labelled neighbours are the face (8: 4, 6, 7; 9: 6, 7 and itself's twin);
    10 an unlabelled wall Gaussian among wall ones; 11 unlabelled, one neighbour in each."""
    l1 = np.array([0, 0, 0, 0, 1, 1, 2, 2, 0, 0, 0, 0])
    top = np.array([0, 0, 0, 0, 1, 1, 1, 1, 0, 0, 0, 0])
    index = np.array([[1, 2, 3], [0, 2, 3], [1, 3, 0], [2, 1, 0], [5, 6, 7], [4, 6, 7], [7, 5, 4], [6, 5, 4],
                      [4, 6, 7], [6, 7, 8], [0, 1, 2], [0, 4, -1]], np.int32)
    labelled = np.arange(12) < 8
    return [l1, top], index, labelled


def test_the_rim_follows_the_face_and_the_rest_stays():
    levels, index, labelled = rim_in_the_wall()
    out, n = follow_labelled(levels, index, labelled, ~labelled, 1.0)
    assert n == 2
    np.testing.assert_array_equal(out[1], [0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 0, 0])
    # level 1: 8's face voters are 4 (part 1) and 6, 7 (part 2), so part 2; 9's are 6 and 7
    np.testing.assert_array_equal(out[0], [0, 0, 0, 0, 1, 1, 2, 2, 2, 2, 0, 0])
    ref, rn = follow_labelled_loop(levels, index, labelled, ~labelled, 1.0)
    assert rn == n and all(np.array_equal(a, b) for a, b in zip(out, ref))


def test_share_and_votes_decide_and_zero_is_off():
    levels, index, labelled = rim_in_the_wall()
    # the face (4) is half the wall's cluster (8): a size cap under 0.5 keeps the rim where it is
    assert follow_labelled(levels, index, labelled, ~labelled, 1.0, 0.25)[1] == 0
    assert follow_labelled(levels, index, labelled, ~labelled, 1.0, 0.5)[1] == 2
    out, n = follow_labelled(levels, index, labelled, ~labelled, 0.0)
    assert n == 0 and out[1] is levels[1]
    index = index.copy()
    index[8] = [4, 6, 0]  # two face voters of three: moves at 0.6, not at 1.0
    assert follow_labelled(levels, index, labelled, ~labelled, 0.6)[1] == 2
    assert follow_labelled(levels, index, labelled, ~labelled, 1.0)[1] == 1
    index[9] = [6, 0, 8]  # one face vote: under MIN_VOTES at any share
    assert follow_labelled(levels, index, labelled, ~labelled, 0.3)[1] == 1
    # a labelled Gaussian, or one not movable (a floater), never moves
    assert follow_labelled(levels, index, labelled, np.zeros(12, bool), 0.3)[1] == 0


@pytest.mark.parametrize("seed", range(20))
def test_follow_labelled_matches_the_loop_reference(seed):
    rng = np.random.default_rng(900 + seed)
    n, k = int(rng.integers(3, 90)), int(rng.integers(1, 7))
    l1 = rng.integers(0, max(2, n // 4), n)
    l1 = np.unique(l1, return_inverse=True)[1]
    l2 = (rng.integers(0, 4, l1.max() + 1))[l1]  # nested
    l2 = np.unique(l2, return_inverse=True)[1]
    l3 = (rng.integers(0, 3, l2.max() + 1))[l2]
    l3 = np.unique(l3, return_inverse=True)[1]
    levels = [l1, l2, l3]
    index = np.where(rng.random((n, k)) < 0.8, rng.integers(0, n, (n, k)), -1).astype(np.int32)
    labelled = rng.random(n) < 0.6
    movable = ~labelled & (rng.random(n) < 0.8)
    share = float(rng.choice([0.0, 0.5, 0.6, 1.0]))
    ratio = float(rng.choice([0.0, 0.25, 1.0]))
    got, gn = follow_labelled(levels, index, labelled, movable, share, ratio)
    ref, rn = follow_labelled_loop(levels, index, labelled, movable, share, ratio)
    assert gn == rn
    for a, b in zip(got, ref):
        np.testing.assert_array_equal(a, b)
    for lo, hi in zip(got[:-1], got[1:]):  # the levels still nest
        assert all(np.unique(hi[lo == c]).size == 1 for c in np.unique(lo))
    pairs = np.unique(np.stack([l3[labelled], got[-1][labelled]]), axis=1)  # labelled ones keep their grouping
    assert pairs.shape[1] == np.unique(l3[labelled]).size == np.unique(got[-1][labelled]).size
