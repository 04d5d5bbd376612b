import numpy as np

from relags.eval import match_gt_to_clusters
from relags.eval.matching import cluster_point_sets


def aabb_iou(a, b):
    lo = np.maximum(a[0], b[0])
    hi = np.minimum(a[1], b[1])
    inter = np.prod(np.clip(hi - lo, 0, None))
    va, vb = np.prod(a[1] - a[0]), np.prod(b[1] - b[0])
    return inter / (va + vb - inter)


def box(lo, hi):
    return (np.asarray(lo, float), np.asarray(hi, float))


def test_each_gt_object_takes_the_cluster_of_best_iou_over_all_levels():
    gt = [box([0, 0, 0], [1, 1, 1]), box([5, 5, 5], [6, 6, 6]), box([9, 9, 9], [10, 10, 10])]
    clusters = [
        box([0, 0, 0], [2, 1, 1]),  # level 2, id 0: IoU 0.5 with gt 0
        box([0, 0, 0], [1, 1, 0.9]),  # level 1, id 3: IoU 0.9 with gt 0
        box([5, 5, 5], [6, 6, 6.5]),  # level 2, id 1: IoU 2/3 with gt 1
    ]
    m = match_gt_to_clusters(gt, clusters, [2, 1, 2], [0, 3, 1], iou_fn=aabb_iou)
    assert m.level.tolist() == [1, 2, -1] and m.cluster.tolist() == [3, 1, -1]
    np.testing.assert_allclose(m.iou, [0.9, 2 / 3, 0.0], rtol=0, atol=1e-12)
    assert m.matched.tolist() == [True, True, False]


def test_matching_with_the_oriented_box_iou_finds_the_planted_cluster():
    from relags.graph.geometry import fit_obb

    rng = np.random.default_rng(0)
    a = rng.uniform([0, 0, 0], [1, 2, 1], size=(400, 3))
    b = rng.uniform([3, 0, 0], [4, 1, 1], size=(400, 3))
    gt = [fit_obb(a, sor_neighbors=0), fit_obb(b, sor_neighbors=0)]
    clusters = [fit_obb(p, sor_neighbors=0) for p in (b[:350], np.vstack([a, b]), a)]
    m = match_gt_to_clusters(gt, clusters, [1, 2, 1], [7, 0, 2])
    assert m.cluster.tolist() == [2, 7] and m.level.tolist() == [1, 1]
    assert m.iou[0] > 0.99


def test_matching_without_clusters_leaves_every_object_unmatched():
    m = match_gt_to_clusters([box([0, 0, 0], [1, 1, 1])], [], [], [], iou_fn=aabb_iou)
    assert m.cluster.tolist() == [-1]


def test_cluster_point_sets_groups_points_per_level_and_skips_pruned():
    labels = np.array([[0, 1, 1, -1], [0, 0, 0, -1]])
    pts = np.arange(12, dtype=float).reshape(4, 3)
    sets = cluster_point_sets(labels, pts)
    assert [(lv, c, len(p)) for lv, c, p in sets] == [(1, 0, 1), (1, 1, 2), (2, 0, 3)]
    np.testing.assert_array_equal(sets[1][2], pts[1:3])
