"""The paper's published numbers (ALGORITHMS.md §7), keyed like ``metrics.parquet`` rows.

Values are fractions in [0, 1] (the paper prints ScanNet and LERF in percent). Keys are
``(task, metric, k)`` with ``k`` NaN-free: ``None`` for metrics without K.
"""

from __future__ import annotations

PAPER_DATASETS = {"3dssg", "scannet", "lerf", "scannetpp"}
"""Datasets whose tables show the paper's numbers beside ours."""

PAPER: dict[tuple[str, str, float | None], float] = {
    # Tab. 1: 3DSSG (RIO10 subset)
    ("3dssg", "object_recall", 5.0): 0.68,
    ("3dssg", "object_recall", 10.0): 0.79,
    ("3dssg", "predicate_recall", 3.0): 0.79,
    ("3dssg", "predicate_recall", 5.0): 0.87,
    ("3dssg", "triplet_recall", 1.0): 0.86,
    ("3dssg", "triplet_recall", 5.0): 0.94,
    # Tab. 2: ScanNet 3D semantic segmentation
    ("scannet_19", "miou", None): 0.3235,
    ("scannet_19", "macc", None): 0.4452,
    ("scannet_15", "miou", None): 0.4004,
    ("scannet_15", "macc", None): 0.6059,
    ("scannet_10", "miou", None): 0.4717,
    ("scannet_10", "macc", None): 0.6608,
    # Tab. 3: LERF-OVS 2D mIoU (mean over the four scenes; object- and part-level queries)
    ("lerf", "miou", None): 0.644,
    ("lerf_object", "miou", None): 0.653,
    ("lerf_part", "miou", None): 0.603,
    # Tab. 4: ScanNet++ relation-guided segmentation
    ("scannetpp", "miou", None): 0.56,
}

PAPER_LERF_SCENES = {"figurines": 0.647, "ramen": 0.512, "teatime": 0.810, "waldo_kitchen": 0.606}
"""Tab. 3 per scene (mIoU over all queries)."""

TABLES = (
    ("Tab. 1: 3D scene graph (3DSSG protocol)", ("3dssg",)),
    ("Tab. 2: 3D semantic segmentation (ScanNet protocol)", ("scannet_19", "scannet_15", "scannet_10")),
    ("Tab. 3: open-vocabulary 2D segmentation (LERF-OVS protocol)", ("lerf", "lerf_object", "lerf_part")),
    ("Tab. 4: relation-guided segmentation (ScanNet++ protocol)", ("scannetpp",)),
)
"""(title, tasks) of the paper-like tables, in the paper's order."""


def paper_value(task: str, metric: str, k: float | None) -> float | None:
    """The paper's number for one metric, or None."""
    kk = None if k is None or k != k else float(k)
    return PAPER.get((task, metric, kk))
