"""Scene-graph benchmark: GNN inference time (onnxruntime, CPU) for a 200-object scene, and training
time per epoch on 3DSSG-format scans.

    .venv/bin/python benchmarks/graph.py                          # shipped model, 200 objects
    .venv/bin/python benchmarks/graph.py --train-root /tmp/syn    # plus training s/epoch there
    .venv/bin/python benchmarks/graph.py --objects 200 --threads 2 --model my.onnx

On more than one thread the "fp32" and "int8" runs are the graph cut at its scatter reductions,
which run in torch (``relags.graph.split_session``: onnxruntime's scatter kernels race on more
threads); the reference is one whole onnxruntime session, as before.

Two 200-object layouts: "spread" places the objects over a 30 m × 30 m floor (candidate edges =
pairs with OBB gap < 5.0, both directions) and "dense" is one room where every ordered pair is a
candidate (M·(M−1) edges, the worst case of the 5.0 rule). Box fitting and descriptors are timed
separately from the network. Timings are wall-clock medians of ``--repeats`` runs after a warm-up.

Three runs of the same weights, measured in the same process: the reference (the old path: fp32,
exported with ``scatter_add``/advanced indexing, i.e. element-wise ScatterElements and GatherND),
``fp32`` (the current export: index_add/index_select) and ``int8`` (the default, its quantised
copy, :mod:`relags.graph.quantize`); ratios are reference / current. ``cos_min`` is the smallest
cosine between an int8 and the reference embedding of the same edge.
"""

from __future__ import annotations

import argparse
import json
import resource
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


def legacy_export(model_path, out) -> None:
    """Export the model's weights with the ops of the old path (the reference of this benchmark)."""
    import torch

    import relags.graph.model as G

    def gather(x, index):
        return x[index]

    def scatter_sum(values, index, num_nodes):
        idx = index.unsqueeze(1).expand(-1, values.shape[1])
        return torch.zeros((num_nodes, values.shape[1]), dtype=values.dtype).scatter_add(0, idx, values)

    saved = G.rows, G.sum_into
    G.rows, G.sum_into = gather, scatter_sum
    try:
        G.export_onnx(G.torch_from_onnx(model_path), out)
    finally:
        G.rows, G.sum_into = saved


def _whole_session_model(path, threads: int):
    """The old path's model: one whole onnxruntime session on ``threads`` (its scatters race on
    more than one; timed, never compared bit for bit)."""
    import json

    import onnxruntime as ort

    from relags.graph.predict import GraphModel

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    sess = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
    return GraphModel(path, json.loads(path.with_suffix(".json").read_text()), sess, "fp32")


def bench_inference(model_path, m: int, threads: int, repeats: int) -> list[dict]:
    import shutil
    import tempfile
    from pathlib import Path

    from relags.graph.geometry import candidate_edges, edge_descriptor, node_descriptor
    from relags.graph.predict import SHIPPED_MODEL, GraphModel

    src = Path(model_path or SHIPPED_MODEL)
    with tempfile.TemporaryDirectory() as tmp:
        ref_path = Path(tmp) / "legacy.onnx"
        legacy_export(src, ref_path)
        shutil.copy(src.with_suffix(".json"), ref_path.with_suffix(".json"))
        models = {"reference": _whole_session_model(ref_path, threads),
                  "fp32": GraphModel.load(src, threads=threads, precision="fp32"),
                  "int8": GraphModel.load(src, threads=threads, precision="int8")}  # fmt: skip
    gm = models["int8"]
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
        row = {"layout": name, "objects": m, "edges": int(e.shape[1]), "threads": threads, "candidates_s": t_cand, "descriptors_s": t_desc}
        for key, model in models.items():
            row[f"gnn_{key}_s"] = median_time(lambda: model.predict(feats, ng, e, eg), repeats)
        a, b = models["reference"].predict(feats, ng, e, eg), models["int8"].predict(feats, ng, e, eg)
        row["cos_min"] = float((a * b).sum(1).min())
        rows.append(row)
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
        ref = r["gnn_reference_s"]
        print(f"{r['layout']:6s} {r['objects']} objects, {r['edges']:6d} edges, {r['threads']} threads: "
              f"GNN reference {ref:.3f} s, fp32 {r['gnn_fp32_s']:.3f} s ({ref / r['gnn_fp32_s']:.2f}x), "
              f"int8 {r['gnn_int8_s']:.3f} s ({ref / r['gnn_int8_s']:.2f}x, cos_min {r['cos_min']:.4f}); "
              f"candidates {r['candidates_s']:.3f} s, descriptors {r['descriptors_s']:.3f} s")
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")
    if a.train_root:
        out["training"] = bench_training(a.train_root, a.train_epochs, a.threads)
        t = out["training"]
        print(f"training: {t['train_scans']} train scans, {t['threads']} threads: {t['epoch_s_median']:.2f} s/epoch (median of {t['epochs']})")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
