"""Benchmark metrics, each pure (numpy in, plain floats out) and documented with its protocol.

- :mod:`relags.eval.recall`: 3DSSG object / predicate / triplet recall (the paper's dense-graph
  protocol and our all-edges variant) (+ :func:`scan_mean`).
- :mod:`relags.eval.matching`: GT object ↔ cluster matching by best box IoU over all levels.
- :mod:`relags.eval.semantic`: ScanNet 3D mIoU / mAcc, nearest-GT label transfer.
- :mod:`relags.eval.masks`: LERF-OVS 2D mask IoU, labelme polygons, THGS averaging.
- :mod:`relags.eval.relation_seg`: ScanNet++ relation-guided 3D IoU.

Ranking ties are pessimistic by default (rank = number of scores >= the item's own score); see
:mod:`relags.eval._rank`.
"""

from relags.eval.benchmarks import evaluate_scene
from relags.eval.masks import category_mask, lerf_average, mask_iou, polygon_mask
from relags.eval.matching import Matching, match_gt_to_clusters
from relags.eval.recall import dense_triplet_recall, object_recall, predicate_recall, scan_mean, triplet_recall
from relags.eval.relation_seg import gaussians_to_vertices, mean_over_queries, subject_iou
from relags.eval.semantic import nearest_labels, predict_classes, scannet_scene_scores, semantic_miou

__all__ = [
    "Matching",
    "category_mask",
    "dense_triplet_recall",
    "evaluate_scene",
    "gaussians_to_vertices",
    "lerf_average",
    "mask_iou",
    "match_gt_to_clusters",
    "mean_over_queries",
    "nearest_labels",
    "object_recall",
    "polygon_mask",
    "predicate_recall",
    "predict_classes",
    "scan_mean",
    "scannet_scene_scores",
    "semantic_miou",
    "subject_iou",
    "triplet_recall",
]
