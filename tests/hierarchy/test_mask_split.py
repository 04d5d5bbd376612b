"""Superpoints split where the views' masks separate them (relags.hierarchy.mask_split) against the
loop reference in tests/reference/mask_split.py, and planted cases."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.mask_split import split_by_masks_loop  # noqa: E402

from relags.hierarchy.knn import knn_points  # noqa: E402
from relags.hierarchy.mask_split import split_by_masks  # noqa: E402
from relags.hierarchy.views import ViewLabels  # noqa: E402


def _partition(labels) -> set:
    out: dict[int, list] = {}
    for i, s in enumerate(np.asarray(labels).tolist()):
        out.setdefault(s, []).append(i)
    return {tuple(sorted(m)) for m in out.values()}


def _cache(views):
    return ViewLabels.from_dense([views], [np.ones(views[0].size, bool)] * len(views))


def _pillow_on_bed(n_bed=300, n_pillow=60, seed=0):
    """A bed slab with a pillow on it, one superpoint; the contact layer is hidden from every view.

    Where the hidden Gaussians at the contact go is the spreading's call: the bed's under the
    pillow are nearer the pillow's hidden bottom than any bed Gaussian a view labels, and a few
    of the pillow's bottom nearer the bed's."""
    rng = np.random.default_rng(seed)
    bed = np.c_[rng.uniform(0, 2, n_bed), rng.uniform(0, 1, n_bed), rng.uniform(0, 0.1, n_bed)]
    pil = np.c_[rng.uniform(0.2, 0.7, n_pillow), rng.uniform(0.2, 0.7, n_pillow), rng.uniform(0.1, 0.2, n_pillow)]
    pts = np.r_[bed, pil]
    obj = np.r_[np.zeros(n_bed, int), np.ones(n_pillow, int)]
    under = (obj == 0) & (pts[:, 0] > 0.2) & (pts[:, 0] < 0.7) & (pts[:, 1] > 0.2) & (pts[:, 1] < 0.7)
    bottom = (obj == 1) & (pts[:, 2] < 0.13)
    views = []
    for v in range(6):
        lab = np.where(obj == 1, 1 + v % 2, 0)  # mask ids differ per view, as SAM's do
        lab[under | bottom] = -1
        lab[rng.random(obj.size) < 0.2] = -1
        views.append(lab.astype(np.int64))
    return pts, obj, views


def test_a_pillow_on_a_bed_of_its_colour_leaves_the_bed_superpoint():
    pts, obj, views = _pillow_on_bed()
    knn = knn_points(pts, 10)
    out = split_by_masks(np.zeros(obj.size, np.int64), _cache(views), knn, 5)
    seen = np.any([v >= 0 for v in views], axis=0)
    pillow = np.unique(out[seen & (obj == 1)])
    assert pillow.size == 1  # the pillow a view labels is one piece
    assert np.mean(out[obj == 1] == pillow[0]) >= 0.9  # with most of its hidden bottom
    assert not np.any(out[seen & (obj == 0)] == pillow[0])  # and no bed Gaussian a view labels
    assert np.unique(out[seen & (obj == 0)]).size == 1


def test_masks_one_view_shares_do_not_split():
    pts, obj, views = _pillow_on_bed()
    views[3] = np.where(views[3] >= 0, 7, -1)  # one view sees pillow and bed as one mask
    knn = knn_points(pts, 10)
    out = split_by_masks(np.zeros(obj.size, np.int64), _cache(views), knn, 5)
    assert np.all(out == 0)


def test_parts_no_view_sees_together_are_not_split():
    """Views that each label a different half, never both: no view says they differ."""
    pts, obj, views = _pillow_on_bed()
    half = pts[:, 0] < 1.0
    views = [np.where(half if v % 2 else ~half, 0, -1).astype(np.int64) for v in range(4)]
    out = split_by_masks(np.zeros(obj.size, np.int64), _cache(views), knn_points(pts, 10), 5)
    assert np.all(out == 0)


def test_off_and_small_masks_keep_the_superpoints():
    pts, obj, views = _pillow_on_bed(n_pillow=8)
    knn = knn_points(pts, 10)
    sp = np.zeros(obj.size, np.int64)
    assert np.all(split_by_masks(sp, _cache(views), knn, 0) == 0)
    assert np.all(split_by_masks(sp, _cache(views), knn, 9) == 0)  # the pillow's masks hold under 9


@pytest.mark.parametrize("seed", range(12))
def test_random_superpoints_match_the_loop_reference(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(80, 260))
    pts = rng.uniform(0, 1, (n, 3))
    sp = (np.floor(pts[:, 0] * rng.integers(1, 4)) * 4 + np.floor(pts[:, 1] * rng.integers(1, 3))).astype(np.int64)
    _, sp = np.unique(sp, return_inverse=True)
    views = []
    for _ in range(int(rng.integers(2, 7))):
        cut = rng.uniform(0.2, 0.8)
        lab = np.where(pts[:, int(rng.integers(0, 3))] < cut, 0, int(rng.integers(1, 3))) + 3 * (pts[:, 2] > rng.uniform(0.3, 1.2))
        lab[rng.random(n) < rng.uniform(0.1, 0.5)] = -1
        views.append(lab.astype(np.int64))
    knn = knn_points(pts, int(rng.integers(4, 10)))
    m = int(rng.integers(2, 8))
    fast = split_by_masks(sp, _cache(views), knn, m)
    assert _partition(fast) == {tuple(p) for p in split_by_masks_loop(sp, views, knn.index, m)}
    assert fast.dtype == np.int32 and set(np.unique(fast)) == set(range(int(fast.max()) + 1))
    for piece in _partition(fast):  # pieces nest in the superpoints
        assert np.unique(sp[list(piece)]).size == 1
