"""One scene's benchmark numbers from its pipeline outputs: :func:`evaluate_scene`.

Every benchmark whose ground-truth keys are in ``inputs.gt`` runs (docs/contracts.md lists the
keys): 3DSSG recalls, ScanNet mIoU/mAcc per class subset, LERF-OVS mIoU (all, object-level,
part-level), ScanNet++ relation-guided IoU. The protocols are in the metric modules
(:mod:`relags.eval.recall`, :mod:`~relags.eval.semantic`, :mod:`~relags.eval.masks`,
:mod:`~relags.eval.relation_seg`). Values are fractions in [0, 1] (NaN when undefined).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from relags.config import RunConfig
from relags.datasets.base import SceneInputs
from relags.errors import InputError

log = logging.getLogger(__name__)

COLUMNS = ["task", "metric", "k", "value", "note"]

UNDEFINED = "undefined for this scene"
"""The note of a NaN value whose metric gave no more specific reason."""


def _note(value: float, why: str | None) -> str | None:
    return None if not math.isnan(value) else (why or UNDEFINED)


def _rows(task: str, metric: str, values: dict, why: str | None = None) -> list[dict]:
    return [
        {"task": task, "metric": metric, "k": float(k), "value": float(v), "note": _note(float(v), why)}
        for k, v in values.items()
    ]


def _row(task: str, metric: str, value: float, why: str | None = None) -> dict:
    return {"task": task, "metric": metric, "k": math.nan, "value": float(value), "note": _note(float(value), why)}


def _features(outputs) -> list[np.ndarray]:
    return [np.asarray(f, np.float32) for f in outputs.lift.features]


def _edges(outputs) -> pd.DataFrame:
    g = outputs.graph
    if g is None or getattr(g, "edges", None) is None:
        return pd.DataFrame({"level": [], "src": [], "dst": [], "embedding": []})
    return g.edges


def _negatives(cfg: RunConfig):
    from relags.query import CANONICAL_NEGATIVES, uses_lerf

    if not uses_lerf(cfg.query.relevancy, cfg.encoder.text):
        return None
    from relags.eval.scene_data import encode

    return encode(cfg.encoder.text, CANONICAL_NEGATIVES)


def _check_dim(emb: np.ndarray, table: np.ndarray, what: str) -> None:
    if emb.shape[1] != table.shape[1]:
        raise InputError(None, f"{what}: stored dimension {emb.shape[1]}, the encoder gives {table.shape[1]}")


def eval_3dssg(inputs: SceneInputs, outputs, cfg: RunConfig) -> list[dict]:
    """3DSSG object R@5/10, predicate R@3/5, triplet R@1%/5% of one scan."""
    from relags.datasets.layout import dataset_yaml
    from relags.datasets.threedssg import load_3dssg_gt
    from relags.datasets.vocab import classes160, predicates
    from relags.eval.ssg import ssg_scores
    from relags.eval.recall import dense_triplet_recall, object_recall, predicate_recall, triplet_recall

    y = dataset_yaml("3dssg")
    gt = load_3dssg_gt(inputs)
    feats = _features(outputs)
    cls_emb = _encode(cfg.encoder.text, classes160())
    pred_emb = _encode(cfg.encoder.predicate, predicates())
    s = ssg_scores(gt, outputs, feats, _edges(outputs), cls_emb, pred_emb, float(y["none_distance"]))
    no_obj = "no GT object of a known class with instance points"
    rows = _rows("3dssg", "object_recall", object_recall(s.object_scores, s.object_gt, y["object_ks"]), no_obj)
    rows += _rows(
        "3dssg", "predicate_recall",
        predicate_recall(s.pair_scores, s.pair_gt, s.pair_distance, y["predicate_ks"], 0, float(y["none_distance"])),
        "fewer than two GT objects: no object pairs" if len(s.pair_gt) == 0 else "no GT (pair, predicate) to rank",
    )  # fmt: skip
    no_rel = "no GT relationship between the scene's GT objects"
    dense = dense_triplet_recall(s.dense_scores, s.dense_gt, y["triplet_percents"], none_index=0)
    rows += _rows("3dssg", "triplet_recall", dense, no_rel)  # the paper's protocol
    trip = triplet_recall(s.triplet_scores, s.triplet_gt, y["triplet_percents"], none_index=0)
    rows += _rows("3dssg", "triplet_recall_all_edges", trip, no_rel)  # raw cosine, every edge of every level
    rows.append(_row("3dssg", "matched_fraction", s.matched_fraction, no_obj))
    return rows


def _encode(name, texts):
    from relags.eval.scene_data import encode

    return encode(name, texts)


def eval_scannet(inputs: SceneInputs, outputs, cfg: RunConfig) -> list[dict]:
    """ScanNet mIoU / mAcc on the 19/15/10-class subsets of one scene."""
    from relags.datasets.layout import dataset_yaml
    from relags.datasets.scannet import load_scannet_gt, subset_classes
    from relags.eval.semantic import nearest_labels, predict_classes, semantic_miou

    y = dataset_yaml("scannet")
    gt = load_scannet_gt(inputs)
    scene = outputs.scene
    n = scene.n
    if gt.points is None or gt.points.shape[0] == n:
        if gt.labels.shape[0] != n:
            where = inputs.gt.get("gaussian_labels")
            raise InputError(where, f"expected {n} labels (one per Gaussian), got {gt.labels.shape[0]}")
        labels = gt.labels  # 1:1 (Gaussians initialised from the labelled vertices)
    else:
        labels = nearest_labels(scene.means, gt.points, gt.labels)
    level = int(y.get("level", len(outputs.lift.features)))
    lab = np.asarray(outputs.hierarchy.labels)[level - 1]
    keep = lab >= 0
    feats = _features(outputs)[level - 1]  # [M, D]: one feature per cluster, never one per Gaussian
    opaque = np.asarray(scene.opacities)[keep] >= float(y["min_opacity"])
    member = lab[keep][opaque]  # cluster of every scored Gaussian
    rows = []
    for subset in y["subsets"]:
        ids, names = subset_classes(subset)
        emb = _encode(cfg.encoder.text, names)
        _check_dim(feats, emb, "cluster features")
        # = scannet_scene_scores(feats[lab[keep]], ...): a Gaussian's class is its cluster's (the
        # argmax of identical rows), so classify the M clusters and index, without an (N, D) copy
        pred = predict_classes(feats, emb, ids)[member]
        miou, macc = semantic_miou(pred, np.asarray(labels)[keep][opaque], ids)
        task = "scannet_" + subset.removeprefix("in")
        why = f"no Gaussian with opacity >= {y['min_opacity']} is labelled with a class of the {subset} subset"
        rows += [_row(task, "miou", miou, why), _row(task, "macc", macc, why)]
    return rows


def eval_lerf(inputs: SceneInputs, outputs, cfg: RunConfig) -> list[dict]:
    """LERF-OVS mIoU of one scene: all queries, object-level and part-level (THGS averaging).

    ``miou``: the multi-hierarchy tree search (Alg. 1); ``miou_top``: the same queries searched at
    the top level alone (no descent into parts: the paper's "w/o MH"); per query level the counts
    ``n_queries`` and ``n_below_top`` (queries the tree search answered with a cluster below the top level).
    """
    from relags.datasets.lerf import load_lerf_frames, part_queries
    from relags.eval.masks import lerf_average

    frames = load_lerf_frames(inputs)
    feats, neg = _features(outputs), _negatives(cfg)
    cats = sorted({c for f in frames for c in f.categories})
    emb = _encode(cfg.encoder.text, cats)
    h = outputs.hierarchy
    top = _TopLevel(np.asarray(h.labels)[-1:], [], list(h.sizes)[-1:])
    scene = inputs.ref.name
    parts = _query_levels(inputs) if "lerf_query_levels" in inputs.gt else part_queries(scene)
    rows, prev = [], None
    for metric, fs, hh in (("miou", feats, h), ("miou_top", feats[-1:], top)):
        from relags.query import tree_search

        results = {c: tree_search(e, fs, hh, cfg.query, neg) for c, e in zip(cats, emb)}
        ious = _lerf_frame_ious(inputs, outputs, cfg, frames, results, prev)
        prev = (results, ious)
        per_frame = {scene: ious}
        allq = lerf_average(per_frame)["mean"]
        part = lerf_average(per_frame, queries=set(cats) & set(parts))["mean"]
        obj = lerf_average(per_frame, queries=set(cats) - set(parts))["mean"]
        rows += [
            _row("lerf", metric, allq, _lerf_why(cats)),
            _row("lerf_object", metric, obj, _lerf_why(set(cats) - set(parts))),
            _row("lerf_part", metric, part, _lerf_why(set(cats) & set(parts))),
        ]
        if metric == "miou":  # counts: queries, and those the tree search answered below the top level
            top_level = len(fs)
            for task, qs in (("lerf_object", set(cats) - set(parts)), ("lerf_part", set(cats) & set(parts))):
                below = sum(any(m.level < top_level for m in results[c].matches) for c in qs)
                rows += [_row(task, "n_queries", len(qs)), _row(task, "n_below_top", below)]
    return rows


@dataclass(frozen=True)
class _TopLevel:
    """The top level of a hierarchy as a one-level hierarchy (labels, parents, sizes)."""

    labels: np.ndarray
    parents: list
    sizes: list


def _lerf_why(qs) -> str:
    return "no query of this level" if not qs else "every query's GT and predicted masks are empty"


def _lerf_frame_ious(inputs: SceneInputs, outputs, cfg: RunConfig, frames, results, prev=None) -> dict:
    """{frame: {category: IoU}} of the rendered selections in ``results`` (category -> QueryResult).

    ``prev``: (results, ious) of another search; a category whose selection is the same takes its
    IoUs from there instead of being rendered again.
    """
    from relags.eval.scene_data import indicator_scene, kept_mask, render_indicator, resize_nearest
    from relags.eval.masks import category_mask, mask_iou

    cams = {c.name: c for c in outputs.cameras}
    keep = kept_mask(outputs)
    per_frame = {}
    for f in frames:
        cam = cams.get(f.name)
        if cam is None:
            raise InputError(inputs.gt["lerf_labels"], f"label frame {f.name!r} has no camera of that name")
        ious = {}
        todo = list(f.categories)
        if prev is not None:
            same = [c for c in todo if np.array_equal(prev[0][c].gaussians, results[c].gaussians)]
            ious.update({c: prev[1][f.name][c] for c in same})
            todo = [c for c in todo if c not in set(same)]
        for i in range(0, len(todo), 3):  # three queries per render, one per colour channel
            group = todo[i : i + 3]
            sub = indicator_scene(outputs.scene, keep, *(results[c].gaussians for c in group))
            ind = render_indicator(sub, cam, cfg.render.device, cfg.render.near)
            for j, c in enumerate(group):
                pred = resize_nearest(ind[..., j] > 0.5, f.height, f.width)
                ious[c] = mask_iou(pred, category_mask(f.objects, c, f.height, f.width))
        per_frame[f.name] = ious
    return per_frame


def _query_levels(inputs: SceneInputs) -> set[str]:
    """Part-level query names from ``gt["lerf_query_levels"]`` (JSON: category -> "object" | "part")."""
    import json
    from pathlib import Path

    from relags.errors import DatasetError

    p = Path(inputs.gt["lerf_query_levels"])
    try:
        levels = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise DatasetError(p, f"cannot read query levels: {e}") from None
    if not isinstance(levels, dict):
        raise DatasetError(p, "expected a mapping category -> 'object' | 'part'")
    return {c for c, lv in levels.items() if lv == "part"}


def eval_scannetpp(inputs: SceneInputs, outputs, cfg: RunConfig) -> list[dict]:
    """ScanNet++ relation-guided subject IoU, mean over the scene's queries.

    ``miou``: the triplet search on the scene graph (the paper's method); ``miou_text``: the tree
    search given one query concatenated from the triplet text ("subject predicate object"), the
    paper's protocol for the methods without relation guidance (THGS in Tab. 4); ``n_fallback``:
    queries where no candidate pair passed the triplet thresholds (the best-ranked pair was
    returned). Task ``scannetpp_dup``: the same over the queries whose subject class occurs more
    than once in the scene (the CSV's ``disambiguates`` column; absent when it has none).
    """
    from relags.datasets.scannetpp import load_mesh_vertices, load_queries
    from relags.eval.scene_data import kept_mask
    from relags.eval.relation_seg import gaussians_to_vertices, subject_iou
    from relags.graph.vocab import PREDICATES_3DSSG
    from relags.query import tree_search, triplet_search

    verts = load_mesh_vertices(inputs)
    scene = outputs.scene
    qs = load_queries(inputs, scene.n if verts is None else len(verts))
    feats, neg, edges = _features(outputs), _negatives(cfg), _edges(outputs)
    keep = kept_mask(outputs)

    def to_vertices(gaussians: np.ndarray) -> np.ndarray:
        if verts is None:
            pred = np.zeros(scene.n, bool)
            pred[gaussians] = True
            return pred
        idx = np.flatnonzero(keep)
        sel = np.searchsorted(idx, gaussians)  # selected Gaussians are kept ones
        return gaussians_to_vertices(verts, np.asarray(scene.means)[idx], sel)

    per = []
    vocab = _encode(cfg.encoder.predicate, PREDICATES_3DSSG)  # the relation probabilities' vocabulary
    for q in qs:
        s_emb, o_emb, c_emb = _encode(cfg.encoder.text, [q.subject, q.object, f"{q.subject} {q.predicate} {q.object}"])
        p_emb = _encode(cfg.encoder.predicate, [q.predicate])[0]
        r = triplet_search(s_emb, p_emb, o_emb, feats, outputs.hierarchy, edges, cfg.query, neg, vocabulary=vocab)
        rc = tree_search(c_emb, feats, outputs.hierarchy, cfg.query, neg)
        per.append((subject_iou(to_vertices(r.gaussians), q.labels), subject_iou(to_vertices(rc.gaussians), q.labels),
                    r.mode != "triplet", q.disambiguates))  # fmt: skip
    rows = _relation_rows("scannetpp", per)
    if any(p[3] is not None for p in per):
        rows += _relation_rows("scannetpp_dup", [p for p in per if p[3]])
    return rows


def _relation_rows(task: str, per: list[tuple]) -> list[dict]:
    from relags.eval.relation_seg import mean_over_queries

    why = "no queries" if not per else "every query's GT and predicted subject sets are empty"
    return [
        _row(task, "miou", mean_over_queries(p[0] for p in per), why),
        _row(task, "miou_text", mean_over_queries(p[1] for p in per), why),
        _row(task, "n_queries", len(per)),
        _row(task, "n_fallback", sum(bool(p[2]) for p in per)),
    ]


ALIASES = {
    "3dssg_objects": "objects", "3dssg_relationships": "relationships", "3dssg_instances": "instances",
    "scannet_labels": "labels_ply", "scannetpp_queries": "queries", "scannetpp_labels": "query_labels",
}  # fmt: skip
"""The synthetic adapter's gt key names -> the names used here (docs/contracts.md)."""


def normalise_gt(inputs: SceneInputs) -> SceneInputs:
    """``inputs`` with the gt keys renamed by :data:`ALIASES`.

    An alias replaces a key of the canonical name: the synthetic set also has an ``instances``
    key (its per-Gaussian ``instances.npy``), which is not the 3RScan instance mesh.
    """
    from dataclasses import replace

    gt = dict(inputs.gt)
    for alias, key in ALIASES.items():
        if alias in gt:
            gt[key] = gt.pop(alias)
    return replace(inputs, gt=gt)


def evaluate_scene(dataset: str, inputs: SceneInputs, outputs, cfg: RunConfig | None = None) -> pd.DataFrame:
    """Every benchmark the scene has ground truth for.

    Args:
        dataset: dataset name (recorded by the caller; the benchmarks are chosen by gt keys).
        inputs: the scene's inputs (``inputs.gt`` keys, docs/contracts.md).
        outputs: ``SceneOutputs`` (scene, cameras, prune, hierarchy, lift, graph).
        cfg: the run config (query settings, encoders, render device).

    Returns:
        DataFrame with columns ``task, metric, k, value, note`` (empty without ground truth);
        ``note`` is None for a defined value and the reason where ``value`` is NaN.
    """
    cfg = cfg or RunConfig()
    inputs = normalise_gt(inputs)
    gt = inputs.gt
    rows: list[dict] = []
    if {"relationships", "instances"} <= set(gt):  # objects: from the relationship file or objects.json
        rows += eval_3dssg(inputs, outputs, cfg)
    if "labels_ply" in gt or "gaussian_labels" in gt:
        rows += eval_scannet(inputs, outputs, cfg)
    if "lerf_labels" in gt:
        rows += eval_lerf(inputs, outputs, cfg)
    if {"queries", "query_labels"} <= set(gt):
        rows += eval_scannetpp(inputs, outputs, cfg)
    if not rows:
        log.info("%s/%s: no ground truth to evaluate", dataset, inputs.ref.name)
    else:  # what MWP and ROFA did in this run (the report's ablation reasons)
        from relags.eval.diagnostics import diagnostic_rows

        rows += diagnostic_rows(outputs, cfg, gt)
    out = pd.DataFrame(rows, columns=COLUMNS)
    # None, not NaN, for "no note": pandas may infer a string dtype whose missing value is NaN
    out["note"] = pd.Series([n if isinstance(n, str) else None for n in out["note"]], index=out.index, dtype=object)
    return out
