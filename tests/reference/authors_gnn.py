"""A float64 NumPy forward pass of the authors' released network, read straight off THEIR state-dict
keys (no module, no key mapping)."""

from __future__ import annotations

import numpy as np

L = "graph_transformer_layers.0."


def _lin(s, key, x):
    w = s[key + ".weight"]
    b = s.get(key + ".bias")
    return x @ w.T + (0.0 if b is None else b)


def _relu(x):
    return np.maximum(x, 0.0)


def _ln(s, key, x):
    mu = x.mean(-1, keepdims=True)
    var = ((x - mu) ** 2).mean(-1, keepdims=True)
    return (x - mu) / np.sqrt(var + 1e-5) * s[key + ".weight"] + s[key + ".bias"]


def _unit(x):
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def forward(state: dict, node_feat, node_geom, edge_index, edge_geom) -> np.ndarray:
    """(E, 512) unit edge embeddings; ``state`` maps the checkpoint's keys to arrays."""
    s = {k: np.asarray(v, np.float64) for k, v in state.items()}
    f, ng, eg = (np.asarray(a, np.float64) for a in (node_feat, node_geom, edge_geom))
    src, dst = np.asarray(edge_index[0]), np.asarray(edge_index[1])
    # node encoder: txt_proj and geo_mlp end in ReLU; fuse([txt, geo])
    t = _relu(_lin(s, "node_encoder.txt_proj.3", _relu(_lin(s, "node_encoder.txt_proj.0", f))))
    g = _relu(_lin(s, "node_encoder.geo_mlp.3", _relu(_lin(s, "node_encoder.geo_mlp.0", ng))))
    x = _lin(s, "node_encoder.fuse.3", _relu(_lin(s, "node_encoder.fuse.0", np.concatenate([t, g], 1))))
    # edge encoder from the raw node features of source and target
    te = _lin(s, "edge_encoder.txt_proj.3", _relu(_lin(s, "edge_encoder.txt_proj.0", np.concatenate([f[src], f[dst]], 1))))
    ge = _lin(s, "edge_encoder.geo_proj.3", _relu(_lin(s, "edge_encoder.geo_proj.0", eg)))
    e = _unit(_sigmoid(_lin(s, "edge_encoder.fuse.0", np.concatenate([te, ge], 1))))
    # with one block the attention messages update only the node stream, which the output never reads
    # edge update inside the attention layer, then the block's two gated residuals
    upd = _lin(s, L + "attn.edge_mlp.2", _relu(_lin(s, L + "attn.edge_mlp.0", np.concatenate([x[src], x[dst], e], 1))))
    e_att = _unit(_ln(s, L + "attn.edge_ln", e + _sigmoid(_lin(s, L + "attn.edge_gate", e)) * upd))
    e_mid = _ln(s, L + "norm1_edge", e + _sigmoid(_lin(s, L + "edge_gate1", e)) * e_att)
    ffn = _lin(s, L + "ffn_edge.ff.3", _relu(_lin(s, L + "ffn_edge.ff.0", e_mid)))
    return _unit(_ln(s, L + "norm2_edge", e_mid + _sigmoid(_lin(s, L + "edge_gate2", e_mid)) * ffn))
