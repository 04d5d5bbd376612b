"""Scene-graph benchmark: GNN inference time (onnxruntime, CPU) for a 200-object scene, and training
time per epoch on 3DSSG-format scans.

    .venv/bin/python benchmarks/graph.py                          # shipped model, 200 objects
    .venv/bin/python benchmarks/graph.py --train-root /tmp/syn    # plus training s/epoch there
    .venv/bin/python benchmarks/graph.py --objects 200 --threads 2 --model my.onnx

Two 200-object layouts: "spread" places the objects over a 30 m × 30 m floor (candidate edges =
pairs with OBB gap < 5.0, both directions) and "dense" is one room where every ordered pair is a
candidate (M·(M−1) edges, the worst case of the 5.0 rule). Box fitting and descriptors are timed
separately from the network. Timings are wall-clock medians of ``--repeats`` runs after a warm-up.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def layout(m: int, extent: float, seed: int = 0):
    """m random boxes (OBB) with centres uniform over an extent × extent floor."""
    from relags.graph.geometry import OBB

    rng = np.random.default_rng(seed)
    out = []
    for _ in range(m):
        h = rng.uniform(0.1, 0.8, 3)
        c = np.r_[rng.uniform(0, extent, 2), h[2]]
        a = rng.uniform(0, np.pi)
        R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
        out.append(OBB(c, R, h))
    return out


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def bench_inference(model_path, m: int, threads: int, repeats: int) -> list[dict]:
    from relags.graph.geometry import candidate_edges, edge_descriptor, node_descriptor
    from relags.graph.predict import GraphModel

    gm = GraphModel.load(model_path, threads=threads)
    rows = []
    for name, extent in (("spread", 30.0), ("dense", 6.0)):
        boxes = layout(m, extent)
        t0 = time.perf_counter()
        e = candidate_edges(boxes, 5.0)
        t_cand = time.perf_counter() - t0
        t0 = time.perf_counter()
        ng, eg = node_descriptor(boxes), edge_descriptor(boxes, e[0], e[1])
        t_desc = time.perf_counter() - t0
        feats = np.random.default_rng(1).normal(size=(m, gm.node_dim)).astype(np.float32)
        feats /= np.linalg.norm(feats, axis=1, keepdims=True)
        t_gnn = median_time(lambda: gm.predict(feats, ng, e, eg), repeats)
        rows.append({"layout": name, "objects": m, "edges": int(e.shape[1]), "threads": threads, "candidates_s": t_cand, "descriptors_s": t_desc, "gnn_s": t_gnn})
    return rows


def bench_training(root, epochs: int, threads: int) -> dict:
    import torch

    from relags.encoders import get_encoder
    from relags.graph.data import read_dataset
    from relags.graph.train import TrainConfig, train

    torch.set_num_threads(threads)
    scans = read_dataset(root)
    res = train(scans, get_encoder("minilm"), TrainConfig(epochs=epochs))
    per = [h["seconds"] for h in res.history]
    return {"root": str(root), "scans": len(scans), "train_scans": len(res.train_scans), "epochs": epochs, "threads": threads, "epoch_s_median": float(np.median(per)), "epoch_s_all": per}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=None, help="ONNX model (default: the shipped one)")
    ap.add_argument("--objects", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--train-root", default=None, help="3DSSG-format scans for the training timing")
    ap.add_argument("--train-epochs", type=int, default=3)
    ap.add_argument("--json", default=None, help="also write the results here")
    a = ap.parse_args()
    out = {"inference": bench_inference(a.model, a.objects, a.threads, a.repeats)}
    for r in out["inference"]:
        print(f"{r['layout']:6s} {r['objects']} objects, {r['edges']:6d} edges, {r['threads']} threads: "
              f"GNN {r['gnn_s']:.3f} s, candidates {r['candidates_s']:.3f} s, descriptors {r['descriptors_s']:.3f} s")
    if a.train_root:
        out["training"] = bench_training(a.train_root, a.train_epochs, a.threads)
        t = out["training"]
        print(f"training: {t['train_scans']} train scans, {t['threads']} threads: {t['epoch_s_median']:.2f} s/epoch (median of {t['epochs']})")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
