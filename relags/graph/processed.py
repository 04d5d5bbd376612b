"""Training graphs from processed scenes: the network's inputs exactly as inference builds them.

A network trained on boxes fitted to annotated mesh points and on class-name embeddings plus
noise (:mod:`relags.graph.data`) meets something else at inference: boxes fitted to the centres of
the Gaussians of a top-level cluster (visible surfaces only, pruned, sometimes a fragment or a
merge of objects) and features lifted from the views. On our synthetic rooms that gap costs most
of the relation quality (a cup's ``standing on`` edge to its table ranked 20th of 27). Here the
training graphs are built from the pipeline's own outputs instead (ours; docs/relations.md):

- nodes: every top-level cluster of a processed scene, its box from
  :func:`relags.graph.build.cluster_boxes` (the graph stage's call) and its lifted feature;
- a cluster stands for the ground-truth instance that holds most of its kept Gaussians when that
  instance holds at least ``min_purity`` of them; its label is that instance's class;
- relations: every annotated relation between two instances, on every pair of clusters that stand
  for them (fragments of one object all inherit its relations); pairs of clusters of one instance
  get none;
- boxes are read in the model's frame (:mod:`relags.graph.frame`).

Only scenes with per-Gaussian instance ground truth can be used (the embedded synthetic set:
``gt/instances.npy`` and ``gt/3dssg/relationships.json``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from relags.errors import DatasetError
from relags.graph.data import ScanGraph
from relags.graph.frame import frame_yaw, rotate_obbs
from relags.graph.vocab import PREDICATES_3DSSG
from relags.io.json_file import load_json


def cluster_instances(top_labels: np.ndarray, inst: np.ndarray, n_clusters: int, min_purity: float) -> np.ndarray:
    """(M,) int64 instance each top-level cluster stands for (−1: none reaches ``min_purity``).

    Args:
        top_labels: (N,) top-level cluster per Gaussian (−1 = pruned).
        inst: (N,) ground-truth instance id per Gaussian (< 0 = no instance).
        n_clusters: M.
        min_purity: the share of a cluster's kept Gaussians its majority instance must hold.

    >>> cluster_instances(np.array([0, 0, 0, 1, 1, -1]), np.array([5, 5, 7, 7, -1, 9]), 2, 0.6)
    array([ 5, -1])
    """
    out = np.full(n_clusters, -1, np.int64)
    keep = top_labels >= 0
    lab, ins = top_labels[keep].astype(np.int64), inst[keep].astype(np.int64)
    for c in range(n_clusters):
        ids, n = np.unique(ins[lab == c], return_counts=True)
        if n.size == 0:
            continue
        k = int(np.argmax(n))
        if ids[k] >= 0 and n[k] >= min_purity * n.sum():
            out[c] = ids[k]
    return out


def _relations(rel_file: Path) -> tuple[dict[int, str], list[tuple[int, int, int]]]:
    scans = load_json(rel_file, DatasetError).get("scans") or []
    if len(scans) != 1:
        raise DatasetError(rel_file, f"expected one scan, found {len(scans)}")
    objects = {int(k): str(v) for k, v in scans[0].get("objects", {}).items()}
    index = {p: i for i, p in enumerate(PREDICATES_3DSSG)}
    rels = []
    for r in scans[0].get("relationships", []):
        name = str(r[3]).strip().lower()
        if name not in index:
            raise DatasetError(rel_file, f"unknown predicate {r[3]!r}")
        rels.append((int(r[0]), int(r[1]), index[name]))
    return objects, rels


def processed_scan(name: str, gt_dir: Path, ctx, frame: str, min_purity: float = 0.6, sor=(20, 2.0), box_opacity: float | None = None) -> ScanGraph:
    """One training graph from a processed scene.

    Args:
        name: the scan name to record.
        gt_dir: the scene's ``gt/`` folder (``instances.npy``, ``3dssg/relationships.json``).
        ctx: the scene's :class:`relags.pipeline.StageContext` with its stages up to ``lift`` run
            (``scene()``, ``cameras()``, ``hierarchy()``, ``lift()``).
        frame: the model's geometry frame (:data:`relags.graph.frame.FRAMES`).
        min_purity: see :func:`cluster_instances`.
        sor: statistical outlier removal of the box fit (the graph stage's defaults).
        box_opacity: ``graph.box_opacity`` of the box fit (None: the graph stage's default).
    """
    from relags.config import GraphConfig
    from relags.graph.build import cluster_boxes

    hier, lift = ctx.hierarchy(), ctx.lift()
    top = np.asarray(hier.labels)[-1]
    m = len(hier.sizes[-1])
    inst = np.load(gt_dir / "instances.npy")
    if inst.shape != top.shape:
        raise DatasetError(gt_dir / "instances.npy", f"expected {top.shape[0]} instance ids (one per Gaussian), got {inst.shape}")
    objects, rels = _relations(gt_dir / "3dssg" / "relationships.json")
    owner = cluster_instances(top, inst, m, min_purity)
    scene = ctx.scene()
    obbs = cluster_boxes(np.asarray(scene.means, np.float64), top, m, *sor, scene.opacities,
                        GraphConfig().box_opacity if box_opacity is None else box_opacity)
    obbs = rotate_obbs(obbs, frame_yaw(frame, ctx.cameras()))
    by_inst: dict[int, list[int]] = {}
    for c, i in enumerate(owner):
        if i >= 0:
            by_inst.setdefault(int(i), []).append(c)
    pairs = {(a, b, p) for s, o, p in rels for a in by_inst.get(s, ()) for b in by_inst.get(o, ()) if a != b}
    feats = np.asarray(lift.features[-1], np.float32)
    feats = feats / np.maximum(np.linalg.norm(feats, axis=1, keepdims=True), 1e-12)
    return ScanGraph(
        name=name,
        object_ids=owner,
        labels=tuple(objects.get(int(i), "unknown") for i in owner),
        obbs=tuple(obbs),
        relations=np.array(sorted(pairs), np.int64).reshape(-1, 3),
        features=feats,
    )
