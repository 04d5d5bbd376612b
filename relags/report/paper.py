"""The paper's published numbers (ALGORITHMS.md §7), keyed like ``metrics.parquet`` rows.

Values are fractions in [0, 1] (the paper prints ScanNet and LERF in percent). Keys are
``(task, metric, k)`` with ``k`` NaN-free: ``None`` for metrics without K.
"""

from __future__ import annotations

from dataclasses import dataclass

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


@dataclass(frozen=True)
class AblationFact:
    """How one of the paper's ablations moves one metric (the report says whether ours moves alike).

    Attributes:
        ablation: what is switched: ``mwp``, ``rofa``, ``tau_lang``, ``hierarchy``, ``relation_guidance``.
        variant: our benchmark variant that switches it (``flows/variants.yaml``), or None when our
            measurement is not a variant (``measured_by`` says where).
        reference: the variant it is compared with (the full method).
        task, metric, k: the metric, keyed like :data:`PAPER`.
        direction: the sign of (variant − reference) in the paper: −1 the ablated variant scores
            lower, +1 higher, 0 unchanged.
        paper: (variant, reference) as the paper prints them (fractions), or None.
        source: the paper's table.
        measured_by: where we measure it when ``variant`` is None.
    """

    ablation: str
    variant: str | None
    reference: str
    task: str
    metric: str
    k: float | None
    direction: int
    paper: tuple[float, float] | None
    source: str
    measured_by: str = ""


_TAB5 = "tab:ablation_LeRF_full (LERF-OVS; MWP compared without ROFA: Base vs Base+M.)"
_SUPP_SG = "tab:appendix_ablation_scene_graph (3DSSG ablation of M. and R.)"

ABLATION_FACTS: tuple[AblationFact, ...] = (
    # MWP: Base -> Base+M. (the paper has no 'full without MWP' row)
    AblationFact("mwp", "mwp_off", "default", "lerf", "miou", None, -1, (0.5588, 0.6204), _TAB5),
    *(
        AblationFact("mwp", "mwp_off", "default", "3dssg", m, k, -1, v, _SUPP_SG)
        for m, k, v in (("object_recall", 5.0, (0.57, 0.65)), ("object_recall", 10.0, (0.69, 0.75)),
                        ("predicate_recall", 3.0, (0.75, 0.77)), ("predicate_recall", 5.0, (0.85, 0.87)))
    ),  # fmt: skip
    # ROFA: Base+M. -> Full
    AblationFact(
        "rofa", "rofa_off", "default", "lerf", "miou", None, -1, (0.6204, 0.6436), "tab:ablation_LeRF_full (LERF-OVS: Base+M. vs Full)"
    ),
    *(
        AblationFact("rofa", "rofa_off", "default", "3dssg", m, k, d, v, _SUPP_SG)
        for m, k, d, v in (("object_recall", 5.0, -1, (0.65, 0.68)), ("object_recall", 10.0, -1, (0.75, 0.79)),
                           ("predicate_recall", 3.0, -1, (0.77, 0.79)), ("predicate_recall", 5.0, 0, (0.87, 0.87)))
    ),  # fmt: skip
    # tau_lang: the mean LERF mIoU peaks at 3 (1: 60.78, 2: 62.22, 3: 64.36, 4: 63.07)
    *(
        AblationFact(
            "tau_lang", f"tau_lang_{t}", "tau_lang_3", "lerf", "miou", None, -1, (v, 0.6436), "tab:ablation_LeRF_BA (tau_lang on LERF-OVS)"
        )
        for t, v in ((1, 0.6078), (2, 0.6222), (4, 0.6307))
    ),
    # multi-hierarchy: w/o MH 0.54 vs 0.56 (relation-guided segmentation); part queries in ours
    AblationFact("hierarchy", None, "default", "scannetpp", "miou", None, -1, (0.54, 0.56), "Tab. 4, tab:relation_seg (Ours w/o MH)",
                 "benchmarks/queries.py: part queries, tree search vs top level only"),  # fmt: skip
    # relation guidance: a query concatenated from the triplet text (THGS 0.29) vs the triplet search (0.56)
    AblationFact("relation_guidance", None, "default", "scannetpp", "miou", None, -1, (0.29, 0.56),
                 "Tab. 4, tab:relation_seg (THGS, given the concatenated triplet text)",
                 "benchmarks/queries.py: disambiguating relation queries, triplet vs concatenated / plain text"),  # fmt: skip
)
"""The paper's ablation directions, one row per (ablation, metric): the one place the report reads them."""


def moves_like_paper(fact: AblationFact, variant_value: float, reference_value: float, tol: float = 1e-9) -> bool | None:
    """Whether ours moves the way the paper's does (None when a value is NaN).

    >>> f = ABLATION_FACTS[0]
    >>> moves_like_paper(f, 0.5, 0.6), moves_like_paper(f, 0.6, 0.6), moves_like_paper(f, float("nan"), 0.6)
    (True, False, None)
    """
    if variant_value != variant_value or reference_value != reference_value:
        return None
    d = variant_value - reference_value
    sign = 0 if abs(d) <= tol else (1 if d > 0 else -1)
    return sign == fact.direction
