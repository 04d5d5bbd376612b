"""The relation graph transformer (ALGORITHMS.md §5): functional core and a thin ``nn.Module``.

Inputs per graph: node language features f (M, D), node descriptors (M, 19), directed edges
(2, E) = (src i, dst j) and edge descriptors (E, 19). Output: (E, Dr) L2-normalised relation
embeddings, compared by cosine with predicate text embeddings.

Layers (reference sizes; H = 512 hidden, 8 heads × 64):
- node encoder: language D→D→D, geometry 19→64→64, fuse [·‖·] → 512 → 512 (ReLU, dropout 0.1);
- edge encoder from the RAW node language [f_i‖f_j] → 512 → 512 and edge geometry 19→64→64,
  fused Linear(576→512) + sigmoid, L2-normalised;
- one edge-aware transformer layer: logit(j←i) = (Q x_j · K x_i + P e_ij · K x_i)/8 per head,
  softmax over j's incoming edges (a node without incoming edges gets a zero message),
  message = Σ α · V x_i, output projection O; nodes x ← LN(x + O m), x ← LN(x + FFN 512→1024→512);
  edges e ← normalise(LN(e + σ(W_g e) ⊙ MLP[x_i‖x_j‖e])) with the updated nodes, then
  e ← normalise(LN(e + σ(W_g2 e) ⊙ FFN(e))) (edge FFN 512→``edge_ffn``→512);
- output: Linear(512 → Dr), L2-normalised.

Concatenations [a_i‖b_j] followed by a Linear are computed as W_a a (per node, then gathered) +
W_b b (identical maths, E/M times fewer multiplications). Descriptors are standardised with
training-set statistics stored as buffers (so they travel inside the ONNX file).

Export-friendly ops (same maths, the speed of the ONNX graph on the CPU): row gathers are
``index_select`` (ONNX ``Gather``, not ``GatherND``); sums over a node's incoming edges are
``index_add`` (ONNX ``ScatterND`` with ``reduction="add"``, a row-wise add; ``scatter_add`` with an
expanded index becomes an element-wise ``ScatterElements`` that took ~0.35 s of the 2.1 s of a
39k-edge graph); the group max of the softmax stays ``scatter_reduce(amax)`` (E × heads values
only). All are exported correctly by the dynamo exporter at opset 18, repeated indices included
(the legacy exporter gets ``index_add`` with repeats wrong).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

from relags.graph.geometry import EDGE_DIM, NODE_DIM


@dataclass(frozen=True)
class GNNConfig:
    """Network sizes.

    Attributes:
        node_dim: D, node language feature dimension.
        rel_dim: Dr, output (predicate encoder) dimension.
        hidden: node/edge stream width (8 heads × 64).
        geo_hidden: geometry MLP width.
        heads: attention heads.
        ffn: node FFN hidden width.
        edge_ffn: edge FFN hidden width.
        dropout: dropout probability (training only).
    """

    node_dim: int = 384
    rel_dim: int = 384
    hidden: int = 512
    geo_hidden: int = 64
    heads: int = 8
    ffn: int = 1024
    edge_ffn: int = 512
    dropout: float = 0.1

    def to_dict(self) -> dict:
        return asdict(self)


# ----------------------------------------------------------------------------------------------
# functional core


def unit(x: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """Rows divided by their L2 norm (zero rows stay zero)."""
    return x / torch.clamp(torch.linalg.vector_norm(x, dim=-1, keepdim=True), min=eps)


def mlp2(x: torch.Tensor, l1: nn.Linear, l2: nn.Linear, p: float, training: bool) -> torch.Tensor:
    """l2(dropout(relu(l1(x))))."""
    return l2(F.dropout(F.relu(l1(x)), p, training))


def split_linear_pair(a: torch.Tensor, b: torch.Tensor, lin: nn.Linear, src: torch.Tensor, dst: torch.Tensor):
    """``lin([a[src] ‖ b[dst]])`` computed as W_a a (gathered at src) + W_b b (gathered at dst) + bias.

    Args:
        a: (M, A) per-node rows for the source part; b: (M, B) for the target part.
        lin: Linear(A + B → C).
        src, dst: (E,) int64.

    Returns:
        (E, C).
    """
    na = a.shape[1]
    wa, wb = lin.weight[:, :na], lin.weight[:, na:]
    return rows(F.linear(a, wa), src) + rows(F.linear(b, wb), dst) + lin.bias


def rows(x: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``x[index]`` for an (E,) int64 index, as ``index_select`` (one ONNX Gather)."""
    return torch.index_select(x, 0, index)


def sum_into(values: torch.Tensor, index: torch.Tensor, num_nodes: int) -> torch.Tensor:
    """(num_nodes, C) sums of the (E, C) ``values`` rows per ``index`` (E,) value (``index_add``)."""
    return torch.zeros((num_nodes, values.shape[1]), dtype=values.dtype).index_add(0, index, values)


def scatter_softmax(logits: torch.Tensor, index: torch.Tensor, num_nodes: int) -> torch.Tensor:
    """Softmax of (E, H) ``logits`` over the edges sharing the same ``index`` (E,) value.

    Max-subtracted per group (scatter amax) for stability; groups are independent per head.
    """
    h = logits.shape[1]
    idx = index.unsqueeze(1).expand(-1, h)
    base = torch.full((num_nodes, h), -1e30, dtype=logits.dtype)
    gmax = base.scatter_reduce(0, idx, logits, reduce="amax", include_self=True)
    ex = torch.exp(logits - rows(gmax, index))
    return ex / rows(sum_into(ex, index, num_nodes), index)


def edge_attention(q, k, v, pe, src, dst, num_nodes: int, heads: int) -> torch.Tensor:
    """Edge-modulated multi-head attention messages.

    logit(j←i) = (q_j · k_i + pe_ij · k_i)/sqrt(d_head) per head; α = softmax over j's incoming
    edges; m_j = Σ_i α · v_i. Nodes with no incoming edge get m = 0.

    Args:
        q, k, v: (M, H·d) node projections; pe: (E, H·d) edge projection; src, dst: (E,) int64.

    Returns:
        (M, H·d) messages.
    """
    e = src.shape[0]
    width = q.shape[1]
    dh = width // heads
    qk = (rows(q, dst) + pe) * rows(k, src)
    logits = qk.reshape(e, heads, dh).sum(-1) / math.sqrt(dh)
    alpha = scatter_softmax(logits, dst, num_nodes)
    msg = (alpha.unsqueeze(-1) * rows(v, src).reshape(e, heads, dh)).reshape(e, width)
    return sum_into(msg, dst, num_nodes)


def gated_residual(e: torch.Tensor, update: torch.Tensor, gate: nn.Linear, norm: nn.LayerNorm) -> torch.Tensor:
    """normalise(LN(e + σ(W_g e) ⊙ update))."""
    return unit(norm(e + torch.sigmoid(gate(e)) * update))


# ----------------------------------------------------------------------------------------------
# module


class RelationGNN(nn.Module):
    """Thin module holding the parameters; ``forward`` composes the functional core."""

    def __init__(self, cfg: GNNConfig = GNNConfig()):
        super().__init__()
        self.cfg = cfg
        d, hd, g = cfg.node_dim, cfg.hidden, cfg.geo_hidden
        self.register_buffer("node_geo_mean", torch.zeros(NODE_DIM))
        self.register_buffer("node_geo_std", torch.ones(NODE_DIM))
        self.register_buffer("edge_geo_mean", torch.zeros(EDGE_DIM))
        self.register_buffer("edge_geo_std", torch.ones(EDGE_DIM))
        # node encoder
        self.n_lang1, self.n_lang2 = nn.Linear(d, d), nn.Linear(d, d)
        self.n_geo1, self.n_geo2 = nn.Linear(NODE_DIM, g), nn.Linear(g, g)
        self.n_fuse1, self.n_fuse2 = nn.Linear(d + g, hd), nn.Linear(hd, hd)
        # edge encoder
        self.e_lang1, self.e_lang2 = nn.Linear(2 * d, hd), nn.Linear(hd, hd)
        self.e_geo1, self.e_geo2 = nn.Linear(EDGE_DIM, g), nn.Linear(g, g)
        self.e_fuse = nn.Linear(hd + g, hd)
        # transformer layer
        self.q, self.k, self.v = nn.Linear(hd, hd), nn.Linear(hd, hd), nn.Linear(hd, hd)
        self.p, self.o = nn.Linear(hd, hd), nn.Linear(hd, hd)
        self.n_norm1, self.n_norm2 = nn.LayerNorm(hd), nn.LayerNorm(hd)
        self.n_ffn1, self.n_ffn2 = nn.Linear(hd, cfg.ffn), nn.Linear(cfg.ffn, hd)
        self.e_mlp1, self.e_mlp2 = nn.Linear(3 * hd, hd), nn.Linear(hd, hd)
        self.e_gate1, self.e_norm1 = nn.Linear(hd, hd), nn.LayerNorm(hd)
        self.e_ffn1, self.e_ffn2 = nn.Linear(hd, cfg.edge_ffn), nn.Linear(cfg.edge_ffn, hd)
        self.e_gate2, self.e_norm2 = nn.Linear(hd, hd), nn.LayerNorm(hd)
        self.out = nn.Linear(hd, cfg.rel_dim)

    def set_normalisation(self, node_mean, node_std, edge_mean, edge_std) -> None:
        """Store descriptor standardisation statistics (std floored at 1e-6)."""
        for name, val in (("node_geo_mean", node_mean), ("edge_geo_mean", edge_mean)):
            getattr(self, name).copy_(torch.as_tensor(val, dtype=torch.float32))
        for name, val in (("node_geo_std", node_std), ("edge_geo_std", edge_std)):
            getattr(self, name).copy_(torch.clamp(torch.as_tensor(val, dtype=torch.float32), min=1e-6))

    def forward(self, node_feat: torch.Tensor, node_geom: torch.Tensor, edge_index: torch.Tensor, edge_geom: torch.Tensor):
        """(M, D), (M, 19), (2, E) int64, (E, 19) → (E, Dr) unit relation embeddings."""
        p, tr = self.cfg.dropout, self.training
        src, dst = edge_index[0], edge_index[1]
        m = node_feat.shape[0]
        ng = torch.clamp((node_geom - self.node_geo_mean) / self.node_geo_std, -10.0, 10.0)
        eg = torch.clamp((edge_geom - self.edge_geo_mean) / self.edge_geo_std, -10.0, 10.0)
        # node encoder
        fl = mlp2(node_feat, self.n_lang1, self.n_lang2, p, tr)
        fg = mlp2(ng, self.n_geo1, self.n_geo2, p, tr)
        x = mlp2(torch.cat([fl, fg], dim=1), self.n_fuse1, self.n_fuse2, p, tr)
        # edge encoder from the raw language features
        el = self.e_lang2(F.dropout(F.relu(split_linear_pair(node_feat, node_feat, self.e_lang1, src, dst)), p, tr))
        ge = mlp2(eg, self.e_geo1, self.e_geo2, p, tr)
        e = unit(torch.sigmoid(self.e_fuse(torch.cat([el, ge], dim=1))))
        # edge-aware attention
        msg = edge_attention(self.q(x), self.k(x), self.v(x), self.p(e), src, dst, m, self.cfg.heads)
        x = self.n_norm1(x + F.dropout(self.o(msg), p, tr))
        x = self.n_norm2(x + F.dropout(mlp2(x, self.n_ffn1, self.n_ffn2, p, tr), p, tr))
        # edge update with the updated nodes
        wx = self.e_mlp1.weight
        hd = x.shape[1]
        pre = rows(F.linear(x, wx[:, :hd]), src) + rows(F.linear(x, wx[:, hd : 2 * hd]), dst) + F.linear(e, wx[:, 2 * hd :]) + self.e_mlp1.bias
        upd = self.e_mlp2(F.dropout(F.relu(pre), p, tr))
        e = gated_residual(e, F.dropout(upd, p, tr), self.e_gate1, self.e_norm1)
        e = gated_residual(e, F.dropout(mlp2(e, self.e_ffn1, self.e_ffn2, p, tr), p, tr), self.e_gate2, self.e_norm2)
        return unit(self.out(e))


def export_onnx(model: RelationGNN, path, example_nodes: int = 7, example_edges: int = 19) -> None:
    """Export with the dynamo exporter, opset 18, dynamic node and edge counts.

    Inputs: ``node_feat`` (M, D) float32, ``node_geom`` (M, 19) float32, ``edge_index`` (2, E)
    int64, ``edge_geom`` (E, 19) float32. Output: ``edge_embedding`` (E, Dr) float32.
    """
    import os
    import tempfile
    from pathlib import Path

    path = Path(path)
    model = model.eval()
    g = torch.Generator().manual_seed(0)
    m, e = example_nodes, example_edges
    args = (
        torch.randn(m, model.cfg.node_dim, generator=g),
        torch.randn(m, NODE_DIM, generator=g),
        torch.randint(0, m, (2, e), generator=g),
        torch.randn(e, EDGE_DIM, generator=g),
    )
    M = torch.export.Dim("M", min=2)
    E = torch.export.Dim("E", min=2)
    shapes = {"node_feat": {0: M}, "node_geom": {0: M}, "edge_index": {1: E}, "edge_geom": {0: E}}
    import warnings

    import logging

    reg_log = logging.getLogger("torch.onnx._internal.exporter._registration")  # "torchvision is not installed"
    old_level = reg_log.level
    reg_log.setLevel(logging.ERROR)
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prog = torch.onnx.export(
            model, args, dynamo=True, opset_version=18, dynamic_shapes=shapes,
            input_names=["node_feat", "node_geom", "edge_index", "edge_geom"], output_names=["edge_embedding"],
            external_data=False, verbose=False,
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".onnx.tmp")
    os.close(fd)
    reg_log.setLevel(old_level)
    prog.save(tmp, external_data=False)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def torch_from_onnx(path, network: dict | None = None) -> RelationGNN:
    """Rebuild the torch module from an exported ONNX file's initializers (names = state_dict keys).

    Args:
        path: the ``.onnx`` file.
        network: the ``GNNConfig`` fields (default: ``network`` in the ``.json`` beside it).
    """
    import json
    from pathlib import Path

    import onnx
    from onnx import numpy_helper

    path = Path(path)
    if network is None:
        network = json.loads(path.with_suffix(".json").read_text())["network"]
    model = RelationGNN(GNNConfig(**network))
    inits = {i.name: numpy_helper.to_array(i) for i in onnx.load(str(path)).graph.initializer}
    state = model.state_dict()
    missing = [k for k in state if k not in inits]
    if missing:
        raise KeyError(f"{path}: ONNX initializers lack {missing[:3]}")
    model.load_state_dict({k: torch.from_numpy(inits[k].copy()).reshape(state[k].shape) for k in state})
    return model.eval()
