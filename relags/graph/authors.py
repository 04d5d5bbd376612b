"""The authors' released relation network, written from its published layer sizes (ALGORITHMS.md §5).

``graph_transformer_512_80.pth`` holds ``{"model_state": state_dict}`` of a ``SceneGraphEdgeNet``
with one edge-aware attention block (the authors' ``predict_3d_scene_graph.py`` builds it with
``L=1`` and its defaults: 768-d node features, 512 hidden, 8 heads, FFNs of 1024; the YAML files
in their ``configs/`` are not read by it). This module re-implements that network (our code, from
the layer sizes and the maths; :data:`CHECKPOINT_KEYS` lists their parameter names) so that
``relags import-gnn`` can load their checkpoint and export it to ONNX for onnxruntime.

Differences from :class:`relags.graph.model.RelationGNN` (both are the paper's network; these are
the reference's details): the language and geometry MLPs of the node encoder end with a ReLU; Q, K,
V and the edge projection have no bias and there is no output projection; attention messages are
divided by (Σα + 1e-6); inside the attention layer the edge stream becomes
e' = normalise(LN(e + σ(W_g e) ⊙ MLP[x_i‖x_j‖e])), and the block then mixes it into the ORIGINAL
edge feature, e_mid = LN(e + σ(W_1 e) ⊙ e'), e_out = normalise(LN(e_mid + σ(W_2 e_mid) ⊙ FFN(e_mid)));
the output is that 512-d edge stream (no final Linear).

With one block, the attention itself never reaches the output: its messages update only the node
stream (LN(x + m), LN(· + FFN)), and the edge update reads the block's INPUT nodes. So the edge
embeddings of the released model do not depend on Q, K, V, ``proj_e`` or the node FFN and norms;
those weights are checked and loaded (strictly) but not computed, and the ONNX graph has no
attention in it. Descriptors are not standardised: the
network takes the reference's raw descriptors, whose "half extents" are Open3D's FULL extents and
whose centres are relative to the mean of the scene's Gaussians
(:func:`relags.graph.importer.reference_boxes`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

from relags.graph.geometry import EDGE_DIM, NODE_DIM
from relags.graph.model import unit

LAYER = "graph_transformer_layers.0."
_LINEARS = {
    "node_encoder.txt_proj.0": "n_lang1", "node_encoder.txt_proj.3": "n_lang2",
    "node_encoder.geo_mlp.0": "n_geo1", "node_encoder.geo_mlp.3": "n_geo2",
    "node_encoder.fuse.0": "n_fuse1", "node_encoder.fuse.3": "n_fuse2",
    "edge_encoder.txt_proj.0": "e_lang1", "edge_encoder.txt_proj.3": "e_lang2",
    "edge_encoder.geo_proj.0": "e_geo1", "edge_encoder.geo_proj.3": "e_geo2",
    "edge_encoder.fuse.0": "e_fuse",
    LAYER + "attn.edge_mlp.0": "a_mlp1", LAYER + "attn.edge_mlp.2": "a_mlp2", LAYER + "attn.edge_gate": "a_gate",
    LAYER + "ffn_node.ff.0": "n_ffn1", LAYER + "ffn_node.ff.3": "n_ffn2",
    LAYER + "ffn_edge.ff.0": "e_ffn1", LAYER + "ffn_edge.ff.3": "e_ffn2",
    LAYER + "edge_gate1": "e_gate1", LAYER + "edge_gate2": "e_gate2",
}  # fmt: skip
"""Their Linear layers (module path) -> ours; each has ``.weight`` and ``.bias``."""
_NO_BIAS = {LAYER + "attn.Q": "q", LAYER + "attn.K": "k", LAYER + "attn.V": "v", LAYER + "attn.proj_e": "p"}
_NORMS = {LAYER + "attn.edge_ln": "a_norm", LAYER + "norm1_node": "n_norm1", LAYER + "norm2_node": "n_norm2",
          LAYER + "norm1_edge": "e_norm1", LAYER + "norm2_edge": "e_norm2"}  # fmt: skip


@dataclass(frozen=True)
class AuthorsNetConfig:
    """Sizes of the released network (their defaults). ``heads`` cannot be read from the weights."""

    node_dim: int = 768
    hidden: int = 512
    geo_hidden: int = 64
    heads: int = 8
    ffn_node: int = 1024
    ffn_edge: int = 1024

    def to_dict(self) -> dict:
        return {"architecture": "SceneGraphEdgeNet", "layers": 1, **asdict(self)}


def _linear_shapes(c: AuthorsNetConfig) -> dict[str, tuple[int, int]]:
    d, h, g = c.node_dim, c.hidden, c.geo_hidden
    return {
        "n_lang1": (d, d), "n_lang2": (d, d), "n_geo1": (g, NODE_DIM), "n_geo2": (g, g),
        "n_fuse1": (h, d + g), "n_fuse2": (h, h), "e_lang1": (h, 2 * d), "e_lang2": (h, h),
        "e_geo1": (g, EDGE_DIM), "e_geo2": (g, g), "e_fuse": (h, h + g), "a_mlp1": (h, 3 * h), "a_mlp2": (h, h),
        "a_gate": (h, h), "n_ffn1": (c.ffn_node, h), "n_ffn2": (h, c.ffn_node), "e_ffn1": (c.ffn_edge, h),
        "e_ffn2": (h, c.ffn_edge), "e_gate1": (h, h), "e_gate2": (h, h),
        "q": (h, h), "k": (h, h), "v": (h, h), "p": (h, h),
    }  # fmt: skip


def checkpoint_keys(cfg: AuthorsNetConfig = AuthorsNetConfig()) -> dict[str, tuple[int, ...]]:
    """Every key of the released ``model_state`` and its shape (Linear weights are (out, in))."""
    shapes = _linear_shapes(cfg)
    out: dict[str, tuple[int, ...]] = {}
    for theirs, ours in _LINEARS.items():
        out[theirs + ".weight"], out[theirs + ".bias"] = shapes[ours], (shapes[ours][0],)
    for theirs, ours in _NO_BIAS.items():
        out[theirs + ".weight"] = shapes[ours]
    for theirs in _NORMS:
        out[theirs + ".weight"] = out[theirs + ".bias"] = (cfg.hidden,)
    return out


CHECKPOINT_KEYS = checkpoint_keys()


def config_from_state(state: dict, heads: int = 8) -> AuthorsNetConfig:
    """Sizes read from the weights' shapes (missing keys fall back to the defaults; :func:`to_ours` checks)."""

    def rows(key: str, col: bool = False, default: int = 0) -> int:
        t = state.get(key)
        return int(t.shape[1 if col else 0]) if t is not None and getattr(t, "ndim", 0) == 2 else default

    d = AuthorsNetConfig()
    return AuthorsNetConfig(
        node_dim=rows("node_encoder.txt_proj.0.weight", True, d.node_dim),
        hidden=rows("node_encoder.fuse.3.weight", False, d.hidden),
        geo_hidden=rows("node_encoder.geo_mlp.0.weight", False, d.geo_hidden),
        heads=heads,
        ffn_node=rows(LAYER + "ffn_node.ff.0.weight", False, d.ffn_node),
        ffn_edge=rows(LAYER + "ffn_edge.ff.0.weight", False, d.ffn_edge),
    )


def to_ours(state: dict, cfg: AuthorsNetConfig) -> tuple[dict[str, torch.Tensor], list[str], list[str], list[str]]:
    """Their state dict -> our parameter names; also (missing keys, extra keys, keys of the wrong shape)."""
    want = checkpoint_keys(cfg)
    missing = sorted(k for k in want if k not in state)
    extra = sorted(k for k in state if k not in want)
    bad = sorted(k for k in want if k in state and tuple(state[k].shape) != want[k])
    names = {**_LINEARS, **_NO_BIAS, **_NORMS}
    out = {}
    for k in want:
        if k in state:
            mod, leaf = k.rsplit(".", 1)
            out[f"{names[mod]}.{leaf}"] = torch.as_tensor(state[k], dtype=torch.float32)
    return out, missing, extra, bad


class AuthorsEdgeNet(nn.Module):
    """The released network, one block; ``forward`` has :class:`RelationGNN`'s signature."""

    def __init__(self, cfg: AuthorsNetConfig = AuthorsNetConfig()):
        super().__init__()
        self.cfg = cfg
        for name, (o, i) in _linear_shapes(cfg).items():
            setattr(self, name, nn.Linear(i, o, bias=name not in _NO_BIAS.values()))
        for name in _NORMS.values():
            setattr(self, name, nn.LayerNorm(cfg.hidden))

    def _encode(self, f, ng, eg, src, dst):
        t = F.relu(self.n_lang2(F.relu(self.n_lang1(f))))
        g = F.relu(self.n_geo2(F.relu(self.n_geo1(ng))))
        x = self.n_fuse2(F.relu(self.n_fuse1(torch.cat([t, g], dim=1))))
        pair = torch.cat([f[src], f[dst]], dim=1)  # [E, 2D] the RAW node features
        te = self.e_lang2(F.relu(self.e_lang1(pair)))
        ge = self.e_geo2(F.relu(self.e_geo1(eg)))
        return x, unit(torch.sigmoid(self.e_fuse(torch.cat([te, ge], dim=1))))

    def _edge_update(self, x, e, src, dst):
        """The attention layer's edge update normalise(LN(e + σ(W_g e) ⊙ MLP[x_i‖x_j‖e])); x: the INPUT nodes."""
        upd = self.a_mlp2(F.relu(self.a_mlp1(torch.cat([x[src], x[dst], e], dim=1))))
        return unit(self.a_norm(e + torch.sigmoid(self.a_gate(e)) * upd))

    def forward(
        self, node_feat: torch.Tensor, node_geom: torch.Tensor, edge_index: torch.Tensor, edge_geom: torch.Tensor
    ) -> torch.Tensor:
        """(M, D), (M, 19), (2, E) int64, (E, 19) raw reference descriptors → (E, 512) unit edge embeddings."""
        src, dst = edge_index[0], edge_index[1]
        x, e = self._encode(node_feat, node_geom, edge_geom, src, dst)
        e_att = self._edge_update(x, e, src, dst)
        e_mid = self.e_norm1(e + torch.sigmoid(self.e_gate1(e)) * e_att)
        return unit(self.e_norm2(e_mid + torch.sigmoid(self.e_gate2(e_mid)) * self.e_ffn2(F.relu(self.e_ffn1(e_mid)))))

