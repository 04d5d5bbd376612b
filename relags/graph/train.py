"""Training the relation graph transformer on 3DSSG-format scans (ALGORITHMS.md §5).

Recipe: Adam (lr 1e-4, weight decay 1e-5), batches of 4 scans, cosine loss for the first 20 epochs
then multi-positive InfoNCE (τ = 0.07; for each ground-truth predicate the negatives are all
predicates of the vocabulary that are not ground truth for that edge), augmentation by a random
rotation about the vertical axis within ±π/4, a seeded train/validation split, and per-epoch
logging of the training loss and the validation predicate R@3.

Node language features are the class-name text embeddings (the language encoder's space, the same
space the lifted cluster features live in) plus isotropic noise, renormalised: see
:func:`relags.graph.data.class_features`.

Determinism: one seed drives the split, the augmentation, the noise, the initialisation and the
dropout (``torch.manual_seed``, ``torch.use_deterministic_algorithms``); the same seed and thread
count give the same weights.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import platform
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from relags.graph.data import GraphTensors, ScanGraph, batch_graphs, scan_tensors
from relags.graph.vocab import PREDICATES_3DSSG, predicate_embeddings

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainConfig:
    """Training recipe (defaults = ALGORITHMS.md §5).

    Attributes:
        epochs: training epochs.
        lr: Adam learning rate.
        weight_decay: Adam weight decay.
        batch_scans: scans per batch.
        cosine_epochs: epochs trained with the cosine loss before switching to InfoNCE.
        tau: InfoNCE temperature.
        max_rotation: augmentation yaw range (radians), ±.
        train_gap: unannotated pairs with OBB gap < this become ``none`` training edges (default: the
            graph stage's candidate gap, so training sees the pairs inference predicts; the reference: 0.2).
        feature_noise: node-feature noise (see ``class_features``).
        val_fraction: fraction of scans held out for validation (at least one).
        seed: the seed.
        mirror: mirror augmentation (:func:`relags.graph.data.scan_tensors`; for reference-view frames).
        none_ratio: per training graph, at most this many ``none`` pairs per annotated pair, redrawn
            every epoch (0: all of them, the reference's recipe with its 0.2 gap).
        geometry_frame: the frame the scans' boxes are in, recorded in ``model.json`` so that
            inference reads boxes the same way (:mod:`relags.graph.frame`).
    """

    epochs: int = 80
    lr: float = 1e-4
    weight_decay: float = 1e-5
    batch_scans: int = 4
    cosine_epochs: int = 20
    tau: float = 0.07
    max_rotation: float = math.pi / 4
    train_gap: float = 5.0
    feature_noise: float = 0.6
    val_fraction: float = 0.2
    seed: int = 0
    geometry_frame: str = "world"
    mirror: bool = False
    none_ratio: float = 2.0


@dataclass(frozen=True)
class RecallResult:
    """Predicate recall.

    Attributes:
        overall: {K: per-scan fraction of (edge, GT predicate) hits, nan-mean over scans}.
        per_predicate: {predicate: {K: pooled hit fraction}} for predicates that occur.
        counts: {predicate: number of (edge, predicate) ground-truth pairs}.
    """

    overall: dict
    per_predicate: dict
    counts: dict


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` returns.

    Attributes:
        model: the trained torch module (eval mode).
        history: per-epoch dicts {epoch, loss, loss_kind, val_r3, seconds}.
        val: recall on the validation split after the last epoch.
        train_scans, val_scans: scan names of each split.
        config: the recipe used.
        seconds: total training time.
    """

    model: object
    history: list
    val: RecallResult
    train_scans: tuple
    val_scans: tuple
    config: TrainConfig
    seconds: float


def predicate_recall(emb: np.ndarray, pred_emb: np.ndarray, positives: np.ndarray, scan: np.ndarray, names: Sequence[str], ks=(3, 5)) -> RecallResult:
    """Predicate R@K: each (edge, GT predicate) pair is a hit if the predicate ranks <= K by cosine.

    Args:
        emb: (E, Dr) unit edge embeddings.
        pred_emb: (P, Dr) unit predicate embeddings.
        positives: (E, P) bool ground truth.
        scan: (E,) scan index of each edge (overall = nan-mean over scans of per-scan fractions).
        names: the P predicate names.
        ks: the K values.
    """
    sims = emb @ pred_emb.T
    e_idx, p_idx = np.nonzero(positives)
    s = sims[e_idx, p_idx]
    rank = (sims[e_idx] > s[:, None]).sum(axis=1) + 1  # 1 = best
    overall, per = {}, {}
    for k in ks:
        hit = rank <= k
        fr = [hit[scan[e_idx] == sc].mean() for sc in np.unique(scan[e_idx])]
        overall[k] = float(np.mean(fr)) if fr else float("nan")
    counts = {}
    for p in np.unique(p_idx):
        m = p_idx == p
        counts[names[p]] = int(m.sum())
        per[names[p]] = {k: float((rank[m] <= k).mean()) for k in ks}
    return RecallResult(overall, per, counts)


def _set_determinism(seed: int) -> None:
    import torch

    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True)


def _to_torch(g: GraphTensors):
    import torch

    return (
        torch.from_numpy(g.node_feat),
        torch.from_numpy(g.node_geom),
        torch.from_numpy(g.edges),
        torch.from_numpy(g.edge_geom),
    )


def loss_fn(out, positives, pred_emb, kind: str, tau: float):
    """Cosine loss (mean over GT predicates of 1 − cos) or multi-positive InfoNCE.

    InfoNCE: for each GT predicate p of an edge, −log(exp(s_p/τ) / (exp(s_p/τ) + Σ_{n ∉ GT}
    exp(s_n/τ))), averaged over the edge's GT predicates and then over edges.
    """
    import torch

    sims = out @ pred_emb.T  # (E, P)
    pos = positives.float()
    npos = pos.sum(dim=1).clamp(min=1)
    if kind == "cosine":
        return (((1.0 - sims) * pos).sum(dim=1) / npos).mean()
    logits = sims / tau
    neg = logits.masked_fill(positives, float("-inf"))
    neg_lse = torch.logsumexp(neg, dim=1, keepdim=True)  # (E, 1); -inf if every predicate is positive
    per = -(logits - torch.logaddexp(logits, neg_lse))
    return ((per * pos).sum(dim=1) / npos).mean()


def descriptor_stats(graphs: Sequence[GraphTensors]):
    """Mean and std of node and edge descriptors over the given graphs."""
    ng = np.concatenate([g.node_geom for g in graphs]).astype(np.float64)
    eg = np.concatenate([g.edge_geom for g in graphs]).astype(np.float64)
    return ng.mean(0), ng.std(0), eg.mean(0), eg.std(0)


def split_scans(scans: Sequence[ScanGraph], val_fraction: float, seed: int):
    """Seeded train/validation split (at least one scan each when there are two or more)."""
    order = np.random.default_rng(seed).permutation(len(scans))
    n_val = max(1, int(round(val_fraction * len(scans)))) if len(scans) >= 2 and val_fraction > 0 else 0
    val = [scans[i] for i in sorted(order[:n_val])]
    tr = [scans[i] for i in sorted(order[n_val:])]
    return tr, val


def class_embeddings(scans: Sequence[ScanGraph], encoder) -> dict[str, np.ndarray]:
    """{class name: text embedding} for every class in ``scans``."""
    names = sorted({lab for s in scans for lab in s.labels})
    return dict(zip(names, encoder.encode(names)))


def evaluation_graphs(scans, class_emb, max_gap: float, noise: float, seed: int) -> list[GraphTensors]:
    """Fixed (seeded, unrotated) graphs for validation / held-out evaluation."""
    rng = np.random.default_rng(seed + 7919)
    return [scan_tensors(s, class_emb, rng, max_gap=max_gap, max_rotation=0.0, noise=noise) for s in scans]


def evaluate(predict: Callable, graphs: Sequence[GraphTensors], pred_emb: np.ndarray, names=PREDICATES_3DSSG) -> RecallResult:
    """Predicate recall of ``predict(node_feat, node_geom, edges, edge_geom) -> (E, Dr)`` on graphs."""
    embs, pos, sc = [], [], []
    for i, g in enumerate(graphs):
        if g.edges.shape[1] == 0:
            continue
        embs.append(np.asarray(predict(g.node_feat, g.node_geom, g.edges, g.edge_geom), np.float32))
        pos.append(g.positives)
        sc.append(np.full(g.edges.shape[1], i))
    if not embs:
        return RecallResult({3: float("nan"), 5: float("nan")}, {}, {})
    return predicate_recall(np.concatenate(embs), pred_emb, np.concatenate(pos), np.concatenate(sc), names)


def torch_predictor(model):
    """A numpy → numpy predict function around a torch module in eval mode."""
    import torch

    def run(nf, ng, e, eg):
        model.eval()
        with torch.no_grad():
            return model(*_to_torch(GraphTensors(nf, ng, e, eg, np.zeros((0, 0), bool), np.zeros(0)))).numpy()

    return run


def train(scans: Sequence[ScanGraph], encoder, cfg: TrainConfig = TrainConfig(), progress: Callable | None = None) -> TrainResult:
    """Train a :class:`relags.graph.model.RelationGNN` on annotated scans.

    Args:
        scans: the annotated scans (split into train/validation here).
        encoder: the text encoder (class names for node features; predicates for targets).
        cfg: the recipe.
        progress: called with each epoch's history dict.
    """
    import torch

    from relags.graph.model import GNNConfig, RelationGNN

    t0 = time.perf_counter()
    _set_determinism(cfg.seed)
    tr, val = split_scans(list(scans), cfg.val_fraction, cfg.seed)
    if not tr:
        raise ValueError("no training scans")
    class_emb = class_embeddings(scans, encoder)
    pred_np = predicate_embeddings(encoder)
    pred = torch.from_numpy(pred_np)
    dim = next(iter(class_emb.values())).shape[0]
    model = RelationGNN(GNNConfig(node_dim=int(dim), rel_dim=int(pred_np.shape[1])))
    rng = np.random.default_rng(cfg.seed)
    # descriptor statistics over unrotated training graphs
    base = evaluation_graphs(tr, class_emb, cfg.train_gap, cfg.feature_noise, cfg.seed)
    model.set_normalisation(*descriptor_stats(base))
    val_graphs = evaluation_graphs(val, class_emb, cfg.train_gap, cfg.feature_noise, cfg.seed)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    history = []
    predict = torch_predictor(model)
    for epoch in range(cfg.epochs):
        te = time.perf_counter()
        kind = "cosine" if epoch < cfg.cosine_epochs else "infonce"
        model.train()
        order = rng.permutation(len(tr))
        losses = []
        for b in range(0, len(order), cfg.batch_scans):
            gs = [
                scan_tensors(tr[i], class_emb, rng, max_gap=cfg.train_gap, max_rotation=cfg.max_rotation, noise=cfg.feature_noise, mirror=cfg.mirror, none_ratio=cfg.none_ratio)
                for i in order[b : b + cfg.batch_scans]
            ]
            g = batch_graphs(gs)
            if g.edges.shape[1] == 0:
                continue
            out = model(*_to_torch(g))
            loss = loss_fn(out, torch.from_numpy(g.positives), pred, kind, cfg.tau)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
        r3 = evaluate(predict, val_graphs, pred_np).overall[3] if val_graphs else float("nan")
        h = {"epoch": epoch, "loss": float(np.mean(losses)) if losses else float("nan"), "loss_kind": kind, "val_r3": r3, "seconds": time.perf_counter() - te}
        history.append(h)
        logger.info("epoch %d %s loss %.4f val R@3 %.3f (%.1f s)", epoch, kind, h["loss"], r3, h["seconds"])
        if progress is not None:
            progress(h)
    model.eval()
    val_res = evaluate(predict, val_graphs, pred_np) if val_graphs else RecallResult({}, {}, {})
    return TrainResult(model, history, val_res, tuple(s.name for s in tr), tuple(s.name for s in val), cfg, time.perf_counter() - t0)


def recall_json(r: RecallResult) -> dict:
    return {
        "overall": {f"R@{k}": v for k, v in r.overall.items()},
        "per_predicate": {p: {f"R@{k}": v for k, v in d.items()} for p, d in r.per_predicate.items()},
        "counts": r.counts,
    }


def int8_meta(fp32: Path, int8: Path, fp32_sha256: str) -> dict:
    """The ``int8`` entry of ``model.json``: the copy's file name, its hash and its source's hash."""
    return {"onnx": int8.name, "sha256": hashlib.sha256(int8.read_bytes()).hexdigest(), "source_sha256": fp32_sha256}


def absolute_spec(spec: str) -> str:
    """An encoder spec with its local path made absolute (``model.json`` is read from other folders).

    >>> absolute_spec("minilm")
    'minilm'
    """
    if spec.startswith("open_clip:"):
        from relags.encoders.openclip import parse_spec

        arch, path = parse_spec(spec)
        return f"open_clip:{arch}:{path.resolve()}"
    return str(Path(spec).resolve()) if spec not in ("minilm", "auto") and Path(spec).exists() else spec


def save_model(result: TrainResult, encoder, out: str | Path, dataset: dict, holdout: RecallResult | None = None,
               spec: str | None = None) -> Path:  # fmt: skip
    """Export the ONNX model and write its ``model.json`` metadata beside it (same stem).

    ``spec``, the encoder's spec as given to ``relags train-gnn`` (``open_clip:ARCH:/path``...), is
    recorded as ``node_feature_encoder_spec`` / ``predicate_encoder_spec``: ``encoder.predicate =
    auto`` then loads the same encoder (:func:`relags.encoder_fit.resolve_auto`)."""
    import torch

    from relags.graph.model import export_onnx
    from relags.graph.quantize import int8_path, quantize_model

    out = Path(out)
    export_onnx(result.model, out)
    digest = hashlib.sha256(out.read_bytes()).hexdigest()
    q = quantize_model(out, int8_path(out))
    meta = {
        "format": "relags-gnn/1",
        "onnx": out.name,
        "sha256": digest,
        "opset": 18,
        "inputs": {"node_feat": "(M, D) float32", "node_geom": "(M, 19) float32", "edge_index": "(2, E) int64", "edge_geom": "(E, 19) float32"},
        "output": "edge_embedding (E, Dr) float32, L2-normalised",
        "node_feature_dim": result.model.cfg.node_dim,
        "node_feature_encoder": encoder.name,
        "predicate_encoder": encoder.name,
        "rel_dim": result.model.cfg.rel_dim,
        "predicates": list(PREDICATES_3DSSG),
        "geometry_frame": result.config.geometry_frame,
        "network": result.model.cfg.to_dict(),
        "training": {
            "config": asdict(result.config),
            "data": dataset,
            "train_scans": list(result.train_scans),
            "val_scans": list(result.val_scans),
            "seconds": result.seconds,
            "history": result.history,
            "torch": torch.__version__,
            "threads": torch.get_num_threads(),
            "machine": platform.machine(),
        },
        "metrics": {"validation": recall_json(result.val)},
        "int8": int8_meta(out, q, digest),
    }
    if spec and spec not in ("auto", encoder.name):  # a plain registry name needs no spec
        meta["node_feature_encoder_spec"] = meta["predicate_encoder_spec"] = absolute_spec(spec)
    if holdout is not None:
        meta["metrics"]["holdout"] = recall_json(holdout)
    path = out.with_suffix(".json")
    from relags.atomic import atomic_write

    text = json.dumps(meta, indent=1, default=float)
    with atomic_write(path, "w") as fh:
        fh.write(text)
    return path
