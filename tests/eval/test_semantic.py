import math

import numpy as np
import pytest
from reference.metrics import nearest_labels_ref, semantic_miou_ref

from relags.eval import nearest_labels, predict_classes, scannet_scene_scores, semantic_miou


def test_semantic_miou_is_hand_computed_over_present_classes_only():
    # classes {1, 2, 3}; 3 is absent from GT and must not count (even though it is predicted)
    pred = np.array([1, 1, 2, 3, 2])
    gt = np.array([1, 2, 2, 2, 2])
    # class 1: TP 1, FP 1, FN 0 -> IoU 1/2, acc 1; class 2: TP 2, FP 0, FN 2 -> IoU 1/2, acc 1/2
    miou, macc = semantic_miou(pred, gt, [1, 2, 3])
    assert miou == pytest.approx(0.5) and macc == pytest.approx(0.75)


def test_semantic_miou_ignores_points_whose_gt_is_outside_the_subset():
    pred = np.array([1, 1, 1])
    gt = np.array([1, 0, 40])  # 0 unannotated, 40 not in the subset
    assert semantic_miou(pred, gt, [1, 2]) == (1.0, 1.0)


def test_semantic_miou_counts_predictions_outside_the_subset_as_wrong():
    assert semantic_miou(np.array([40, 1]), np.array([1, 1]), [1, 2]) == (0.5, 0.5)


def test_semantic_miou_is_nan_without_evaluated_points():
    m, a = semantic_miou(np.array([1]), np.array([0]), [1, 2])
    assert math.isnan(m) and math.isnan(a)


@pytest.mark.parametrize("seed", range(5))
def test_semantic_miou_matches_the_loop_reference(seed):
    rng = np.random.default_rng(seed)
    pred = rng.integers(0, 8, size=200)
    gt = rng.integers(0, 8, size=200)
    classes = [1, 2, 3, 5, 7]
    got, ref = semantic_miou(pred, gt, classes), semantic_miou_ref(pred, gt, classes)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


def test_nearest_labels_matches_brute_force():
    rng = np.random.default_rng(1)
    gp = rng.uniform(size=(50, 3))
    gl = rng.integers(0, 40, size=50)
    q = rng.uniform(size=(30, 3))
    np.testing.assert_array_equal(nearest_labels(q, gp, gl), nearest_labels_ref(q, gp, gl))


def test_scannet_scene_scores_ignore_low_opacity_gaussians_and_take_argmax_cosine():
    emb = np.eye(3, dtype=np.float32)  # class ids 1, 2, 3 along the axes
    feats = np.array([[1, 0.1, 0], [0, 1, 0], [0, 0.2, 1], [1, 0, 0]], np.float32)
    assert predict_classes(feats, emb, [1, 2, 3]).tolist() == [1, 2, 3, 1]
    gt = np.array([1, 2, 3, 3])
    op = np.array([0.9, 0.9, 0.9, 0.05])  # the wrong one is transparent
    assert scannet_scene_scores(feats, op, gt, emb, [1, 2, 3]) == (1.0, 1.0)
    m, a = scannet_scene_scores(feats, np.ones(4), gt, emb, [1, 2, 3])
    # class 3: TP 1, FN 1 -> IoU 1/2, acc 1/2; class 1: TP 1, FP 1 -> IoU 1/2
    assert m == pytest.approx((0.5 + 1 + 0.5) / 3) and a == pytest.approx((1 + 1 + 0.5) / 3)


def test_classifying_clusters_then_indexing_equals_classifying_every_gaussian():
    """What eval_scannet does (one prediction per cluster) equals scannet_scene_scores per Gaussian."""
    from relags.eval.semantic import predict_classes, scannet_scene_scores, semantic_miou

    rng = np.random.default_rng(4)
    feats = rng.normal(size=(30, 8)).astype(np.float32)
    feats[3] = feats[7]  # identical clusters, and one never seen
    feats[5] = 0
    emb = rng.normal(size=(6, 8)).astype(np.float32)
    ids = [3, 5, 7, 9, 11, 13]
    lab = rng.integers(0, 30, 2000)
    gt = rng.choice([0, 3, 5, 7, 9, 11, 13, 40], 2000)
    opac = rng.uniform(0, 1, 2000).astype(np.float32)
    want = scannet_scene_scores(feats[lab], opac, gt, emb, ids, 0.1)
    ok = opac >= 0.1
    got = semantic_miou(predict_classes(feats, emb, ids)[lab[ok]], gt[ok], ids)
    assert got == want
