"""LangSplat's mask suppression, vectorised, against the plain-loop reference (tests/reference/mask_nms.py)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _nms_masks import random_masks  # noqa: E402
from reference.mask_nms import mask_nms_loop  # noqa: E402

from relags.preprocess.nms import mask_nms, pairwise_intersections  # noqa: E402


@pytest.mark.parametrize("seed", range(12))
def test_suppression_keeps_exactly_the_reference_set_on_random_masks(seed):
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(20, 70)), int(rng.integers(20, 150))  # widths off a multiple of 64 too
    masks, scores = random_masks(rng, int(rng.integers(1, 36)), h, w)
    thr = dict(iou_thr=0.8, score_thr=0.7, inner_thr=0.5) if seed % 2 else dict(iou_thr=0.6, score_thr=0.8, inner_thr=0.3)
    got = mask_nms(masks, scores, **thr)
    np.testing.assert_array_equal(got, mask_nms_loop(masks, scores, **thr))


def test_the_random_sets_exercise_every_rule():
    """Each rule alone would drop some mask of these sets (else agreement would prove little)."""
    fired = {"iou": 0, "score": 0, "inner": 0}
    for seed in range(12):
        rng = np.random.default_rng(seed)
        masks, scores = random_masks(rng, 30, 50, 90)
        n = len(scores)
        fired["iou"] += n - len(mask_nms(masks, scores, score_thr=-1, inner_thr=0.0))
        fired["score"] += n - len(mask_nms(masks, scores, iou_thr=1.0, inner_thr=0.0))
        fired["inner"] += n - len(mask_nms(masks, scores, iou_thr=1.0, score_thr=-1))
    assert min(fired.values()) > 10, fired


def test_intersections_equal_pixel_counts():
    rng = np.random.default_rng(5)
    masks, _ = random_masks(rng, 25, 37, 131)
    area, inter = pairwise_intersections(masks)
    flat = masks.reshape(len(masks), -1).astype(np.int64)
    np.testing.assert_array_equal(inter, flat @ flat.T)
    np.testing.assert_array_equal(area, flat.sum(1))


def test_duplicates_lower_score_and_inner_parts_are_dropped():
    m = np.zeros((4, 40, 40), bool)
    m[0, 5:35, 5:35] = True  # big object, best score
    m[1, 5:35, 6:35] = True  # near duplicate (IoU 0.97): dropped
    m[2, 10:14, 10:14] = True  # small part fully inside 0 (ratio product 0.018 < 0.5): dropped
    m[3, 36:40, 0:40] = True  # separate strip
    scores = np.array([0.95, 0.9, 0.92, 0.75])
    assert mask_nms(m, scores).tolist() == [0, 3]
    assert mask_nms(m, np.array([0.95, 0.9, 0.92, 0.65])).tolist() == [0]  # score 0.65 <= 0.7


def test_no_mask_above_the_score_threshold_keeps_the_three_best():
    """LangSplat's fallback intent (its code raises IndexError here)."""
    m = np.zeros((5, 10, 50), bool)
    for i in range(5):
        m[i, :, 10 * i : 10 * i + 10] = True
    scores = np.array([0.3, 0.6, 0.5, 0.1, 0.4])
    assert mask_nms(m, scores).tolist() == [1, 2, 4]
    np.testing.assert_array_equal(mask_nms_loop(m, scores), [1, 2, 4])


def test_empty_and_single_mask_sets():
    assert mask_nms(np.zeros((0, 8, 8), bool), np.zeros(0)).tolist() == []
    one = np.ones((1, 8, 8), bool)
    assert mask_nms(one, np.array([0.9])).tolist() == [0]
    with pytest.raises(ValueError, match=r"expected masks \(K, H, W\)"):
        mask_nms(one, np.array([0.9, 0.8]))


def test_an_empty_mask_follows_the_reference():
    rng = np.random.default_rng(3)
    masks, scores = random_masks(rng, 10, 30, 40)
    masks[[2, 6]] = False
    np.testing.assert_array_equal(mask_nms(masks, scores), mask_nms_loop(masks, scores))
