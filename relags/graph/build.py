"""Building a scene's open-vocabulary graph (paper §3.3, ALGORITHMS.md §5).

Graphs (levels are 1-based as in ``clusters.parquet``: 1 = finest, L = objects):
- inter-object: the clusters of the top level L, candidate edges where the OBB gap < 5.0;
- intra-object: the clusters of level ``cfg.intra_level`` (2 by default) that lie in the SAME
  top-level object, with the same candidate rule (the paper's definition; the reference code
  instead joins all level-2 clusters).

Boxes are fitted to the cluster members' centres (statistical outlier removal, PCA; HALF extents).
Edge embeddings come from the GNN (``source = 'gnn'``) or from Set-of-Mark LLM lifting
(``source = 'llm'``, :mod:`relags.graph.llm`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pandas as pd

from relags.errors import InputError
from relags.graph.frame import frame_yaw, model_frame, rotate_obbs
from relags.graph.geometry import OBB, candidate_edges, edge_descriptor, fit_obb, node_descriptor, pairwise_gap
from relags.graph.levels import ancestors
from relags.graph.vocab import PREDICATES_3DSSG, predicate_embeddings

logger = logging.getLogger(__name__)

EDGE_COLUMNS = ("level", "src", "dst", "geometry", "embedding", "predicates", "scores", "source")


@dataclass(frozen=True, eq=False)
class SceneGraph:
    """A scene's inter- and intra-object graphs.

    Attributes:
        edges: DataFrame with the ``edges.parquet`` columns: ``level`` int32 (1-based), ``src``,
            ``dst`` int32 cluster ids at that level, ``geometry`` (19,) float32, ``embedding``
            (Dr,) float32 unit, ``predicates`` top-k names (best first), ``scores`` their cosines
            (GNN) or frequencies (LLM), ``source`` 'gnn' | 'llm'.
        boxes: DataFrame ``level``, ``cluster_id``, ``obb_center`` (3,), ``obb_axes`` (9,) row-major
            R (columns = axes), ``obb_half_extents`` (3,) HALF side lengths.
        obbs: {level: list of OBB per cluster id} for the levels that were boxed.
    """

    edges: pd.DataFrame
    boxes: pd.DataFrame
    obbs: dict = field(default_factory=dict)

    def level_edges(self, level: int) -> pd.DataFrame:
        """The edges of one (1-based) level."""
        return self.edges[self.edges["level"] == level]

    @classmethod
    def from_frames(cls, edges: pd.DataFrame, clusters: pd.DataFrame) -> "SceneGraph":
        """Rebuild from stored ``edges`` and ``clusters`` frames (boxes from the ``obb_*`` columns)."""
        cols = ["level", "cluster_id", "obb_center", "obb_axes", "obb_half_extents"]
        obbs: dict = {}
        if all(c in clusters.columns for c in cols):
            boxes = clusters[cols].dropna().reset_index(drop=True)
            for lev, rows in boxes.sort_values(["level", "cluster_id"]).groupby("level"):
                obbs[int(lev)] = [
                    OBB(np.asarray(c, np.float64), np.asarray(r, np.float64).reshape(3, 3), np.asarray(h, np.float64))
                    for c, r, h in zip(rows["obb_center"], rows["obb_axes"], rows["obb_half_extents"])
                ]
        else:
            boxes = pd.DataFrame(columns=cols)
        return cls(edges=edges, boxes=boxes, obbs=obbs)


def empty_edges() -> pd.DataFrame:
    """An edges frame with no rows and the right columns."""
    return pd.DataFrame({c: pd.Series(dtype="int32" if c in ("level", "src", "dst") else object) for c in EDGE_COLUMNS})


MIN_BOX_MEMBERS = 4
"""Fewest members at least ``graph.box_opacity`` opaque for a box to be fitted to them alone."""


def cluster_boxes(means: np.ndarray, labels: np.ndarray, n_clusters: int, sor_neighbors: int = 20, sor_std: float = 2.0,
                  opacities: np.ndarray | None = None, min_opacity: float = 0.0) -> list[OBB]:
    """One box per cluster id 0..n_clusters−1 from the member centres (``labels`` (N,), −1 ignored).

    With ``opacities`` (N,) and ``min_opacity`` > 0 (ours, ``graph.box_opacity``), a box is fitted
    to the members at least that opaque when there are :data:`MIN_BOX_MEMBERS` of them, else to all:
    near-transparent floaters that joined a cup would otherwise stretch its box over the room.
    """
    lab = np.asarray(labels)
    valid = np.flatnonzero(lab >= 0)
    order = valid[np.argsort(lab[valid], kind="stable")]
    bounds = np.searchsorted(lab[order], np.arange(n_clusters + 1))
    opaque = None if opacities is None or min_opacity <= 0 else np.asarray(opacities) >= min_opacity
    out = []
    for c in range(n_clusters):
        members = order[bounds[c] : bounds[c + 1]]
        if len(members) == 0:
            raise ValueError(f"cluster {c} has no members")
        if opaque is not None and int(opaque[members].sum()) >= MIN_BOX_MEMBERS:
            members = members[opaque[members]]
        out.append(fit_obb(means[members], sor_neighbors, sor_std))
    return out


def intra_candidates(obbs: Sequence[OBB], owner: np.ndarray, max_gap: float) -> np.ndarray:
    """(2, E) directed pairs of boxes with the same ``owner`` (top-level object) and gap < max_gap."""
    src, dst = [], []
    owner = np.asarray(owner)
    for o in np.unique(owner):
        idx = np.flatnonzero(owner == o)
        if len(idx) < 2:
            continue
        e = candidate_edges([obbs[i] for i in idx], max_gap)
        src.append(idx[e[0]])
        dst.append(idx[e[1]])
    if not src:
        return np.zeros((2, 0), np.int64)
    e = np.stack([np.concatenate(src), np.concatenate(dst)])
    return e[:, np.lexsort((e[1], e[0]))]


def topk_predicates(emb: np.ndarray, pred_emb: np.ndarray, names: Sequence[str], k: int):
    """Top-k predicate names and cosines per row of (E, Dr) ``emb``."""
    if len(emb) == 0:
        return [], []
    # float64: a float32 BLAS product's last bits depend on its thread count (a Dask worker's 1
    # against the client's 2 gave scores 3e-7 apart); rounded to float32 they agree
    sims = np.asarray(emb, np.float64) @ np.asarray(pred_emb, np.float64).T
    k = min(k, sims.shape[1])
    idx = np.argsort(-sims, axis=1, kind="stable")[:, :k]
    return [[names[j] for j in row] for row in idx], [sims[i, row].astype(np.float32).tolist() for i, row in enumerate(idx)]


def _edge_frame(level: int, edges: np.ndarray, geom: np.ndarray, emb: np.ndarray, preds, scores, source: str) -> pd.DataFrame:
    n = edges.shape[1]
    return pd.DataFrame(
        {
            "level": np.full(n, level, np.int32),
            "src": edges[0].astype(np.int32),
            "dst": edges[1].astype(np.int32),
            "geometry": list(np.asarray(geom, np.float32)),
            "embedding": list(np.asarray(emb, np.float32)),
            "predicates": list(preds),
            "scores": list(scores),
            "source": [source] * n,
        }
    )


def _boxes_frame(obbs_by_level: dict) -> pd.DataFrame:
    rows = []
    for lev, obbs in sorted(obbs_by_level.items()):
        for cid, o in enumerate(obbs):
            rows.append((np.int32(lev), np.int32(cid), o.center.astype(np.float32), o.R.reshape(9).astype(np.float32), o.half_extents.astype(np.float32)))
    return pd.DataFrame(rows, columns=["level", "cluster_id", "obb_center", "obb_axes", "obb_half_extents"]).astype({"level": "int32", "cluster_id": "int32"})


def _net_descriptors(boxes, e: np.ndarray, geom: np.ndarray, centre) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(node descriptors, edges, edge descriptors) the model takes: ours (``centre`` None), or the
    reference's for an imported authors' model (centres relative to the mean of the labelled
    Gaussians, Open3D's full extents as half extents; :func:`relags.graph.importer.reference_boxes`)."""
    if centre is None:
        return node_descriptor(boxes), e, geom
    from relags.graph.importer import reference_boxes

    rb = reference_boxes(boxes, centre)
    return node_descriptor(rb), e, edge_descriptor(rb, e[0], e[1])


def _gnn_frames(model, lift, cfg, encoder, obbs: dict, members: np.ndarray, cameras, level_edges) -> list[pd.DataFrame]:
    """Edge frames predicted by the GNN for each ``(level index, candidate edges)`` of ``level_edges``.

    ``members`` are the centres of the Gaussians clustered at level 1; their mean is the scene
    centre that an imported authors' GNN reads geometry relative to.
    """
    frames = []
    if model is None:
        from relags.graph.predict import GraphModel

        model = GraphModel.load(cfg.model or None, precision=cfg.precision)
    names = model.predicates or PREDICATES_3DSSG
    pred_emb = predicate_embeddings(encoder, names)
    reference = (getattr(model, "meta", None) or {}).get("descriptors") == "reference"  # an imported authors' GNN
    centre = members.mean(axis=0) if reference else None
    yaw = frame_yaw(model_frame(getattr(model, "meta", None)), cameras)  # relags.graph.frame
    for li, e in level_edges:
        feats = np.asarray(lift.features[li], np.float32)
        model.check(feats.shape[1], encoder.name)
        geom = edge_descriptor(obbs[li + 1], e[0], e[1])
        seen = rotate_obbs(obbs[li + 1], yaw) if yaw else obbs[li + 1]
        net_geom = edge_descriptor(seen, e[0], e[1]) if yaw else geom
        emb = model.predict(feats, *_net_descriptors(seen, e, net_geom, centre))
        preds, scores = topk_predicates(emb, pred_emb, names, cfg.top_k)
        frames.append(_edge_frame(li + 1, e, geom, emb, preds, scores, "gnn"))
    return frames


def build_scene_graph(scene, hierarchy, lift, cfg, encoder, *, model=None, cameras=None, images=None, llm_cfg=None, llm_client=None) -> SceneGraph:
    """The inter-object and intra-object graphs of one scene.

    Args:
        scene: the :class:`relags.scene.GaussianScene` (member centres give the boxes).
        hierarchy: a ``Hierarchy`` (labels (L, N), parents, sizes).
        lift: a ``LiftResult`` (features: L arrays (M_l, D)).
        cfg: :class:`relags.config.GraphConfig`.
        encoder: the predicate text encoder (``.name``, ``.dim``, ``.encode``).
        model: a :class:`relags.graph.predict.GraphModel` (default: ``cfg.model`` or the shipped one).
        cameras: the scene's cameras: the views for ``cfg.source == 'llm'``, the reference view
            for a model that reads geometry in its frame (:mod:`relags.graph.frame`).
        images: for ``cfg.source == 'llm'`` (images: (H, W, 3) uint8 per camera, or
            None to use rendered colours).
        llm_cfg: :class:`relags.config.LLMConfig` for LLM lifting.
        llm_client: an optional :class:`relags.graph.llm_client.ChatClient` (default: from ``llm_cfg``).

    Returns:
        The :class:`SceneGraph`.
    """
    labels = np.asarray(hierarchy.labels)
    n_levels = labels.shape[0]
    top = n_levels - 1
    intra = int(cfg.intra_level) - 1
    if not 0 <= intra < top:
        raise InputError(None, f"graph.intra_level must be in 1..{n_levels - 1} (levels below the top), got {cfg.intra_level}")
    means = np.asarray(scene.means, np.float64)
    sizes = [len(s) for s in hierarchy.sizes]
    obbs = {li + 1: cluster_boxes(means, labels[li], sizes[li], cfg.sor_neighbors, cfg.sor_std, scene.opacities, cfg.box_opacity)
            for li in (intra, top)}
    inter_e = candidate_edges(obbs[top + 1], cfg.candidate_gap)
    owner = ancestors(hierarchy.parents, intra)
    intra_e = intra_candidates(obbs[intra + 1], owner, cfg.candidate_gap)
    frames = []
    if cfg.source == "gnn":
        frames = _gnn_frames(model, lift, cfg, encoder, obbs, means[labels[0] >= 0], cameras, ((top, inter_e), (intra, intra_e)))
    elif cfg.source == "llm":
        from relags.graph.llm import lift_scene_relations

        if cameras is None:
            raise InputError(None, "graph.source 'llm' needs the scene's cameras")
        lifted = lift_scene_relations(
            scene, cameras, hierarchy, obbs, cfg, llm_cfg, encoder, images=images, client=llm_client, owner=owner
        )
        for lev in sorted(lifted, reverse=True):
            r = lifted[lev]
            geom = edge_descriptor(obbs[lev], r.edges[0], r.edges[1])
            frames.append(_edge_frame(lev, r.edges, geom, r.embeddings, r.predicates, r.scores, "llm"))
    else:
        raise InputError(None, f"graph.source must be 'gnn' or 'llm', got {cfg.source!r}")
    frames = [f for f in frames if len(f)]
    edges = pd.concat(frames, ignore_index=True) if frames else empty_edges()
    logger.info("scene graph: %d inter-object and %d intra-object edges", int((edges["level"] == top + 1).sum()), int((edges["level"] == intra + 1).sum()))
    return SceneGraph(edges=edges, boxes=_boxes_frame(obbs), obbs=obbs)


__all__ = ["SceneGraph", "build_scene_graph", "cluster_boxes", "intra_candidates", "pairwise_gap", "EDGE_COLUMNS"]
