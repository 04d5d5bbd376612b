"""A model card (Markdown) written from a graph model's ``model.json``: data, config, metrics."""

from __future__ import annotations

import json
from pathlib import Path


# The lifting rules before they became settings (the paper's); a model.json that records none used these.
_PAPER_LIFT = {"view_weight": "visible", "rofa_center": "mean", "rofa_scope": "view"}


def pooled(rec: dict, names, k: int) -> float:
    """Count-weighted R@k over the given predicates (nan when none occurs)."""
    num = den = 0.0
    for p in names:
        if p in rec.get("per_predicate", {}):
            n = rec["counts"][p]
            num += n * rec["per_predicate"][p][f"R@{k}"]
            den += n
    return num / den if den else float("nan")


def _summary(rec: dict, frame: str = "world") -> list[str]:
    from relags.graph.vocab import GEOMETRIC_PREDICATES, VIEW_DEPENDENT_PREDICATES

    seen = ("which the network reads its boxes in" if frame == "reference_view" else "which the network never sees")

    return [
        "",
        f"- Geometric predicates ({', '.join(GEOMETRIC_PREDICATES)}), pooled over their GT pairs: "
        f"R@3 {pooled(rec, GEOMETRIC_PREDICATES, 3):.3f}, R@5 {pooled(rec, GEOMETRIC_PREDICATES, 5):.3f}.",
        f"- Viewpoint-dependent predicates ({', '.join(VIEW_DEPENDENT_PREDICATES)}; relative to each scene's "
        f"reference view, {seen}): R@3 {pooled(rec, VIEW_DEPENDENT_PREDICATES, 3):.3f}, "
        f"R@5 {pooled(rec, VIEW_DEPENDENT_PREDICATES, 5):.3f}.",
    ]


def _table(rec: dict) -> list[str]:
    lines = ["| predicate | GT pairs | R@3 | R@5 |", "|---|---:|---:|---:|"]
    for p, d in sorted(rec.get("per_predicate", {}).items(), key=lambda kv: -rec["counts"].get(kv[0], 0)):
        lines.append(f"| {p} | {rec['counts'].get(p, 0)} | {d.get('R@3', float('nan')):.3f} | {d.get('R@5', float('nan')):.3f} |")
    ov = rec.get("overall", {})
    lines.append(f"| **all (per-scan mean)** | {sum(rec.get('counts', {}).values())} | {ov.get('R@3', float('nan')):.3f} | {ov.get('R@5', float('nan')):.3f} |")
    return lines


def _int8_line(meta: dict) -> list[str]:
    q = meta.get("int8")
    if not q:
        return []
    return [
        f"Inference runs its int8 copy `{q['onnx']}` (sha256 `{q['sha256'][:16]}…`; onnxruntime dynamic quantisation, "
        "per-channel 7-bit weights, `relags.graph.quantize`) unless `graph.precision=fp32`."
    ]


def _features_lines(meta: dict, data: dict, cfg: dict) -> list[str]:
    """Where the training graphs' node features and boxes came from, and the frame they are read in."""
    return [
        *(["- Training graphs from processed scenes (docs/relations.md): nodes are the pipeline's top-level clusters, "
           "their boxes fitted to the clusters' Gaussians and their features lifted from the views, labelled through the "
           "ground-truth instance holding most of each cluster."] if data.get("processed") else
          ["- Node language features in training: the class name's text embedding plus isotropic Gaussian noise "
           f"(noise {cfg['feature_noise']}), renormalised — NOT features lifted from images."]),
        *([f"- Hierarchy of those scenes: " + ", ".join(f"`hierarchy.{k}={v}`" for k, v in data["hierarchy"].items())
           + " (docs/hierarchy.md); a model trained on other clusters meets a domain gap."] if data.get("hierarchy") else []),
        *(["- Node features of those scenes lifted with "
           + ", ".join(f"`lift.{k}={v}`" for k, v in {**_PAPER_LIFT, **data.get("lift", {})}.items())
           + ("" if "lift" in data else " (models from before that setting record none; it was the only rule then)")
           + " (docs/hierarchy.md)."] if data.get("processed") else []),
        *(["- Node boxes of those scenes fitted with " + ", ".join(f"`graph.{k}={v}`" for k, v in data["boxes"].items())
           + " (docs/relations.md)."] if data.get("processed") and "boxes" in data else []),
        f"- Geometry frame: `{meta.get('geometry_frame', 'world')}`"
        + (" (boxes turned to the first camera's horizontal axes, docs/relations.md)." if meta.get("geometry_frame") == "reference_view" else "."),
    ]


def render_model_card(meta: dict) -> str:
    """Markdown text of the card."""
    tr = meta["training"]
    data = tr["data"]
    cfg = tr["config"]
    hist = tr["history"]
    out = [
        "# Relation graph transformer: model card",
        "",
        f"`{meta['onnx']}` (sha256 `{meta['sha256'][:16]}…`), ONNX opset {meta['opset']}, written by `relags train-gnn`.",
        *_int8_line(meta),
        "",
        "## What it is",
        f"- Edge-aware graph transformer of ALGORITHMS.md §5; node features {meta['node_feature_dim']}-d from "
        f"`{meta['node_feature_encoder']}`, output {meta['rel_dim']}-d in the `{meta['predicate_encoder']}` predicate space.",
        f"- Network: {json.dumps(meta['network'])}.",
        *([f"- Encoder spec (loaded by `encoder.predicate=auto`): `{meta['predicate_encoder_spec']}`."] if meta.get("predicate_encoder_spec") else []),
        f"- Predicate vocabulary: the {len(meta['predicates'])} 3DSSG predicates.",
        "- Using it on node features of another dimension or encoder raises an error: train one with `relags train-gnn`.",
        "",
        "## Training data",
        f"- Dataset `{data['dataset']}` at `{data['root']}`: {data['n_scans']} scans, {data['n_objects']} objects, "
        f"{data['n_relations']} annotated relationships; {len(tr['train_scans'])} train / {len(tr['val_scans'])} validation scans (seeded split).",
        *([f"- Generated with `{data['generated_with']}`."] if "generated_with" in data else []),
        *([f"- Command: `{data['command']}`."] if "command" in data else []),
        *_features_lines(meta, data, cfg),
        "- Synthetic scenes only: it has never seen a real scan; expect a domain gap on real data.",
        "",
        "## Config",
        f"- {json.dumps(cfg)}",
        f"- {len(hist)} epochs in {tr['seconds']:.0f} s ({tr['threads']} torch threads, torch {tr['torch']}); "
        + (f"{tr['conditions']}; " if "conditions" in tr else "")
        + f"final training loss {hist[-1]['loss']:.4f} ({hist[-1]['loss_kind']}), final validation R@3 {hist[-1]['val_r3']:.3f}.",
        "",
        "## Metrics",
        "Predicate R@K: a ground-truth (edge, predicate) pair is a hit when the predicate ranks ≤ K among the "
        "vocabulary by cosine with the edge embedding; `none` = annotated pairs without a relation plus "
        f"candidate pairs (OBB gap < {cfg['train_gap']}) without one.",
        "",
        "### Validation split",
        *_table(meta["metrics"]["validation"]),
        *_summary(meta["metrics"]["validation"], meta.get("geometry_frame", "world")),
    ]
    if "holdout" in meta["metrics"]:
        h = data.get("holdout", {})
        gen = f", `{h['generated_with']}`" if "generated_with" in h else ""
        out += ["", f"### Held-out scenes (`{h.get('root', '?')}`, {h.get('n_scans', '?')} scans, generated with another seed{gen})", *_table(meta["metrics"]["holdout"]), *_summary(meta["metrics"]["holdout"], meta.get("geometry_frame", "world"))]
    out += [
        "",
        "## Checks",
        "- `tests/graph/test_shipped.py`: on the graphs of 3 processed held-out scenes (seed 1, stored in "
        "`tests/graph/data/processed_holdout`, its `make.py` regenerates them) the shipped model must reach pooled R@3 ≥ 0.8 on "
        "the geometric predicates, and a freshly initialised network of the same shape must stay at least 0.3 below it; on "
        "the annotated-box graphs of 3 of them (`tests/graph/data/synthetic_holdout`) the int8 copy must keep the fp32 recall.",
        "- Individual geometric predicates can be below 0.9 (see the tables: `inside` has only a handful of pairs).",
    ]
    return "\n".join(out) + "\n"


def write_model_card(meta_path: str | Path, card_path: str | Path) -> None:
    """Render ``model.json`` at ``meta_path`` into Markdown at ``card_path``."""
    meta = json.loads(Path(meta_path).read_text())
    Path(card_path).write_text(render_model_card(meta))
