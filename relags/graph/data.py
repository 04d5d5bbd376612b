"""3DSSG-format scene-graph training data: reading scans and turning them into graph tensors.

The format is the one 3RScan/3DSSG ship (and the synthetic generator writes under
``<scene>/gt/3dssg/``)::

    ROOT/objects.json          {"scans": [{"scan": ID, "objects": [{"id": "1", "label": "chair", ...}]}]}
    ROOT/relationships*.json   {"scans": [{"scan": ID, "objects": {"1": "chair", ...},
                                           "relationships": [[subject_id, object_id, predicate_index, "name"], ...]}]}
    ROOT/ID/labels.instances.annotated.v2.ply   vertices x y z ... objectId
                                                (or ROOT/labels... when ROOT holds a single scan)

Objects come from ``relationships*.json`` ("objects") or, where absent, ``objects.json``; their
boxes are fitted to the points with that ``objectId`` (statistical outlier removal, PCA,
:func:`relags.graph.geometry.fit_obb`). Objects without points are dropped with a warning, and so
are relationships that mention them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from relags.errors import DatasetError
from relags.graph.frame import MIRROR_SWAPS, mirror_obbs, rotate_obbs
from relags.graph.geometry import OBB, candidate_edges, edge_descriptor, fit_obb, node_descriptor
from relags.graph.vocab import PREDICATES_3DSSG
from relags.io.json_file import load_json

logger = logging.getLogger(__name__)

POINTS_PLY = "labels.instances.annotated.v2.ply"


@dataclass(frozen=True, eq=False)
class ScanGraph:
    """One annotated scan.

    Attributes:
        name: scan id (prefixed by the scene folder for the synthetic layout).
        object_ids: (M,) int64 3DSSG object ids.
        labels: M class names.
        obbs: M boxes (half extents).
        relations: (R, 3) int64 rows (subject index, object index, predicate index) into the nodes
            and :data:`PREDICATES_3DSSG`.
        features: optional (M, D) float32 unit node language features (clusters lifted by the
            pipeline, :mod:`relags.graph.processed`); None = class-name embeddings plus noise.
    """

    name: str
    object_ids: np.ndarray
    labels: tuple[str, ...]
    obbs: tuple[OBB, ...]
    relations: np.ndarray
    features: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class GraphTensors:
    """Network inputs and targets of one (possibly batched) graph.

    Attributes:
        node_feat: (M, D) float32; node_geom: (M, 19) float32; edges: (2, E) int64;
        edge_geom: (E, 19) float32; positives: (E, P) bool ground-truth predicates per edge
        (``none`` where the pair has no annotated relation); scan: (E,) int64 scan index of each edge.
    """

    node_feat: np.ndarray
    node_geom: np.ndarray
    edges: np.ndarray
    edge_geom: np.ndarray
    positives: np.ndarray
    scan: np.ndarray


def find_roots(root: str | Path) -> list[Path]:
    """Folders at or below ``root`` (depth <= 3) that hold a 3DSSG ``relationships*.json``."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(root, "dataset root is not a folder")
    found = []
    for depth in range(4):
        pattern = "/".join(["*"] * depth + ["relationships*.json"]) if depth else "relationships*.json"
        found.extend(p.parent for p in root.glob(pattern))
    found = sorted(set(found))
    if not found:
        raise DatasetError(root, "no relationships.json (3DSSG format) found at or below this folder")
    return found


def _scan_entries(path: Path) -> list[dict]:
    data = load_json(path, DatasetError)
    scans = data.get("scans") if isinstance(data, dict) else None
    if not isinstance(scans, list):
        raise DatasetError(path, "expected a top-level {'scans': [...]} object")
    return scans


def _object_boxes(ply: Path, pc, objs: dict, sor_neighbors: int, sor_std: float) -> tuple[list[int], list[str], list]:
    """``(ids, labels, boxes)`` of the annotated objects that have points (in id order); the others are dropped."""
    oid = np.asarray(pc.props["objectId"]).astype(np.int64)
    ids = sorted(int(k) for k in objs)
    order = np.argsort(oid, kind="stable")
    sorted_ids = oid[order]
    keep_ids, labels, boxes = [], [], []
    for i in ids:
        lo, hi = np.searchsorted(sorted_ids, [i, i + 1])
        if hi - lo < 1:
            logger.warning("%s: object %d has no points; dropped", ply, i)
            continue
        keep_ids.append(i)
        labels.append(objs[str(i)])
        boxes.append(fit_obb(pc.xyz[order[lo:hi]], sor_neighbors, sor_std))
    return keep_ids, labels, boxes


def _relations(rf: Path, scan: str, entry: dict, index: dict[int, int], pred_index: dict[str, int]) -> list[tuple[int, int, int]]:
    """``(subject, object, predicate)`` rows (node indices) of one scan's relationships between kept objects."""
    rels = []
    for r in entry.get("relationships", []):
        if not isinstance(r, (list, tuple)) or len(r) < 3:
            raise DatasetError(rf, f"scan {scan}: relationship {r!r} is not [subject, object, predicate_index, name]")
        s, o = int(r[0]), int(r[1])
        name = str(r[3]).strip().lower() if len(r) > 3 else None
        p = pred_index.get(name) if name is not None else int(r[2])
        if p is None or not 0 <= p < len(PREDICATES_3DSSG):
            raise DatasetError(rf, f"scan {scan}: unknown predicate {r[3] if len(r) > 3 else r[2]!r}")
        if s in index and o in index and s != o:
            rels.append((index[s], index[o], p))
    return rels


def read_scans(root: str | Path, sor_neighbors: int = 20, sor_std: float = 2.0, prefix: str = "") -> list[ScanGraph]:
    """All annotated scans of one 3DSSG-format folder.

    Args:
        root: folder with ``relationships*.json`` (and optionally ``objects.json``) and one
            sub-folder per scan holding :data:`POINTS_PLY`.
        sor_neighbors, sor_std: statistical outlier removal before box fitting.
        prefix: prepended to scan names (keeps names unique across several roots).
    """
    from relags.io import read_points_ply

    root = Path(root)
    rel_files = sorted(root.glob("relationships*.json"))
    if not rel_files:
        raise DatasetError(root, "no relationships*.json in this folder")
    objects_by_scan: dict[str, dict[str, str]] = {}
    obj_file = root / "objects.json"
    if obj_file.is_file():
        for s in _scan_entries(obj_file):
            objs = s.get("objects", [])
            if isinstance(objs, list):
                objects_by_scan[str(s.get("scan"))] = {str(o["id"]): str(o["label"]) for o in objs if "id" in o and "label" in o}
    pred_index = {p: i for i, p in enumerate(PREDICATES_3DSSG)}
    out = []
    entries = [(rf, e) for rf in rel_files for e in _scan_entries(rf)]
    n_scans = len({str(e.get("scan", "")) for _, e in entries})
    for rf, entry in entries:
        scan = str(entry.get("scan", ""))
        objs = entry.get("objects") or objects_by_scan.get(scan, {})
        if not scan or not isinstance(objs, dict) or not objs:
            raise DatasetError(rf, f"scan {scan!r} has no objects")
        ply = root / scan / POINTS_PLY
        if not ply.is_file() and (root / POINTS_PLY).is_file() and n_scans == 1:
            ply = root / POINTS_PLY  # one scan per folder (the synthetic gt/3dssg layout)
        if not ply.is_file():
            raise DatasetError(ply, "points file of an annotated scan is missing")
        pc = read_points_ply(ply)
        if "objectId" not in pc.props:
            raise DatasetError(ply, "vertices have no objectId property")
        keep_ids, labels, boxes = _object_boxes(ply, pc, objs, sor_neighbors, sor_std)
        rels = _relations(rf, scan, entry, {i: k for k, i in enumerate(keep_ids)}, pred_index)
        out.append(
            ScanGraph(
                name=prefix + scan,
                object_ids=np.array(keep_ids, np.int64),
                labels=tuple(labels),
                obbs=tuple(boxes),
                relations=np.array(rels, np.int64).reshape(-1, 3),
            )
        )
    return out


def read_dataset(root: str | Path, sor_neighbors: int = 20, sor_std: float = 2.0) -> list[ScanGraph]:
    """Every scan of every 3DSSG-format folder at or below ``root`` (see :func:`find_roots`)."""
    root = Path(root)
    scans = []
    for r in find_roots(root):
        rel = r.relative_to(root)
        prefix = "" if rel == Path(".") else str(rel).replace("/", "_") + ":"
        scans.extend(read_scans(r, sor_neighbors, sor_std, prefix=prefix))
    return scans


def _mirrored(obbs, relations: np.ndarray, rng: np.random.Generator):
    index = {p: i for i, p in enumerate(PREDICATES_3DSSG)}
    rel = np.array(relations, np.int64).reshape(-1, 3)
    for axis, (a, b) in MIRROR_SWAPS.items():
        if rng.random() < 0.5:
            obbs = mirror_obbs(obbs, axis)
            p = rel[:, 2].copy()
            rel[p == index[a], 2], rel[p == index[b], 2] = index[b], index[a]
    return obbs, rel


def class_features(labels: Sequence[str], class_emb: dict[str, np.ndarray], noise: float, rng: np.random.Generator) -> np.ndarray:
    """Node language features for training: unit(e_class + noise·n/√D), n ~ N(0, I).

    The lifted cluster features at inference live in the same text-embedding space (both are the
    language encoder's embeddings), so a class-name embedding perturbed by isotropic noise stands in
    for a lifted feature; noise 0.6 gives a cosine of about 0.86 with the clean embedding.
    """
    e = np.stack([class_emb[lab] for lab in labels]).astype(np.float32)
    if noise > 0:
        e = e + noise * rng.standard_normal(e.shape).astype(np.float32) / np.sqrt(e.shape[1])
    return (e / np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-12)).astype(np.float32)


def scan_tensors(
    scan: ScanGraph,
    class_emb: dict[str, np.ndarray],
    rng: np.random.Generator,
    *,
    max_gap: float,
    max_rotation: float = 0.0,
    noise: float = 0.6,
    n_predicates: int = len(PREDICATES_3DSSG),
    mirror: bool = False,
    none_ratio: float = 0.0,
) -> GraphTensors:
    """Graph tensors of one scan.

    Edges: every annotated (subject, object) pair, plus candidate pairs (OBB gap < ``max_gap``)
    labelled ``none``. A random yaw in [−max_rotation, max_rotation] rotates the whole scan. With
    ``mirror`` (reference-view frames, ours), the scan is also mirrored in x and in y with
    probability 1/2 each, swapping left/right and front/behind (:data:`relags.graph.frame.MIRROR_SWAPS`).
    With ``none_ratio`` > 0, at most that many ``none`` candidate pairs per annotated pair are kept,
    drawn at random (training only: the far pairs of a room outnumber its relations many times over).
    """
    obbs = list(scan.obbs)
    relations = scan.relations
    if mirror:
        obbs, relations = _mirrored(obbs, relations, rng)
    if max_rotation > 0:
        obbs = rotate_obbs(obbs, float(rng.uniform(-max_rotation, max_rotation)))
    cand = candidate_edges(obbs, max_gap) if len(obbs) >= 2 else np.zeros((2, 0), np.int64)
    annotated = {(int(a), int(b)) for a, b, _ in relations}
    unlabelled = sorted({(int(a), int(b)) for a, b in cand.T} - annotated)
    if none_ratio > 0 and len(unlabelled) > none_ratio * max(len(annotated), 1):
        keep = rng.choice(len(unlabelled), int(none_ratio * max(len(annotated), 1)), replace=False)
        unlabelled = [unlabelled[i] for i in sorted(keep)]
    pairs = sorted(annotated | set(unlabelled))
    edges = np.array(pairs, np.int64).reshape(-1, 2).T
    pos = np.zeros((edges.shape[1], n_predicates), bool)
    where = {p: k for k, p in enumerate(pairs)}
    for a, b, p in relations:
        pos[where[(int(a), int(b))], int(p)] = True
    pos[~pos.any(axis=1), 0] = True
    return GraphTensors(
        node_feat=class_features(scan.labels, class_emb, noise, rng) if scan.features is None else scan.features,
        node_geom=node_descriptor(obbs),
        edges=edges,
        edge_geom=edge_descriptor(obbs, edges[0], edges[1]),
        positives=pos,
        scan=np.zeros(edges.shape[1], np.int64),
    )


def batch_graphs(graphs: Sequence[GraphTensors]) -> GraphTensors:
    """The disjoint union of several graphs (node indices offset; ``scan`` = position in the batch)."""
    offs = np.cumsum([0] + [g.node_feat.shape[0] for g in graphs])
    return GraphTensors(
        node_feat=np.concatenate([g.node_feat for g in graphs]),
        node_geom=np.concatenate([g.node_geom for g in graphs]),
        edges=np.concatenate([g.edges + offs[i] for i, g in enumerate(graphs)], axis=1),
        edge_geom=np.concatenate([g.edge_geom for g in graphs]),
        positives=np.concatenate([g.positives for g in graphs]),
        scan=np.concatenate([np.full(g.edges.shape[1], i, np.int64) for i, g in enumerate(graphs)]),
    )
