"""A random OpenCLIP checkpoint with the real key names and shapes, and a plain float64 text tower.

The keys are written out here from the architecture (OpenAI CLIP's layout, which open_clip keeps),
independently of ``relags.encoders.clip_keys``. The forward pass is the textbook one: token +
position embeddings; per layer x += out_proj(causal multi-head attention(LN1 x)), x += c_proj(GELU(
c_fc(LN2 x))); LN_final; the end-of-text token's state (its id, 49407, is the largest) @ projection.
"""

from __future__ import annotations

import math

import numpy as np
import torch


def open_clip_text_shapes(width=512, layers=12, vocab=49408, context=77, embed=512) -> dict[str, tuple]:
    """Text-tower keys of an open_clip ``CLIP`` state dict and their shapes."""
    out = {"positional_embedding": (context, width), "text_projection": (width, embed), "logit_scale": (),
           "token_embedding.weight": (vocab, width), "ln_final.weight": (width,), "ln_final.bias": (width,)}  # fmt: skip
    for i in range(layers):
        p = f"transformer.resblocks.{i}."
        out.update({
            p + "ln_1.weight": (width,), p + "ln_1.bias": (width,),
            p + "attn.in_proj_weight": (3 * width, width), p + "attn.in_proj_bias": (3 * width,),
            p + "attn.out_proj.weight": (width, width), p + "attn.out_proj.bias": (width,),
            p + "ln_2.weight": (width,), p + "ln_2.bias": (width,),
            p + "mlp.c_fc.weight": (4 * width, width), p + "mlp.c_fc.bias": (4 * width,),
            p + "mlp.c_proj.weight": (width, 4 * width), p + "mlp.c_proj.bias": (width,),
        })  # fmt: skip
    return out


VISUAL_SAMPLE = {"visual.class_embedding": (768,), "visual.conv1.weight": (768, 3, 16, 16),
                 "visual.ln_post.weight": (768,), "visual.proj": (768, 512)}  # fmt: skip
"""A few of ViT-B-16's image-tower keys: a real checkpoint has them, the text encoder ignores them."""


def random_state(shapes: dict[str, tuple], seed: int = 0) -> dict[str, torch.Tensor]:
    """Random float32 tensors; LayerNorm weights near 1, everything else N(0, 0.02²)."""
    g = torch.Generator().manual_seed(seed)
    out = {}
    for k, s in shapes.items():
        t = torch.randn(s, generator=g) * 0.02
        out[k] = t + 1.0 if (k.endswith("ln_1.weight") or k.endswith("ln_2.weight") or k == "ln_final.weight") else t
    return out


def _ln(x, w, b):
    mu = x.mean(-1, keepdims=True)
    var = ((x - mu) ** 2).mean(-1, keepdims=True)
    return (x - mu) / np.sqrt(var + 1e-5) * w + b


def _gelu(x):
    from scipy.special import erf

    return 0.5 * x * (1.0 + erf(x / math.sqrt(2.0)))


def text_embedding(state: dict, tokens: list[int], heads: int) -> np.ndarray:
    """(D,) unit float64 embedding of one token sequence (padded with 0 to the context length)."""
    s = {k: v.double().numpy() for k, v in state.items()}
    c = s["positional_embedding"].shape[0]
    ids = np.zeros(c, np.int64)
    ids[: len(tokens)] = tokens
    x = s["token_embedding.weight"][ids] + s["positional_embedding"]  # [C, W]
    w = x.shape[1]
    dh = w // heads
    mask = np.triu(np.full((c, c), -np.inf), 1)
    layers = len({k.split(".")[2] for k in s if k.startswith("transformer.resblocks.")})
    for i in range(layers):
        p = f"transformer.resblocks.{i}."
        h = _ln(x, s[p + "ln_1.weight"], s[p + "ln_1.bias"])
        qkv = h @ s[p + "attn.in_proj_weight"].T + s[p + "attn.in_proj_bias"]
        q, k, v = qkv[:, :w], qkv[:, w : 2 * w], qkv[:, 2 * w :]
        att = np.zeros((c, w))
        for hd in range(heads):
            sl = slice(hd * dh, (hd + 1) * dh)
            logits = q[:, sl] @ k[:, sl].T / math.sqrt(dh) + mask
            a = np.exp(logits - logits.max(1, keepdims=True))
            att[:, sl] = (a / a.sum(1, keepdims=True)) @ v[:, sl]
        x = x + att @ s[p + "attn.out_proj.weight"].T + s[p + "attn.out_proj.bias"]
        h = _ln(x, s[p + "ln_2.weight"], s[p + "ln_2.bias"])
        x = x + _gelu(h @ s[p + "mlp.c_fc.weight"].T + s[p + "mlp.c_fc.bias"]) @ s[p + "mlp.c_proj.weight"].T + s[p + "mlp.c_proj.bias"]
    x = _ln(x, s["ln_final.weight"], s["ln_final.bias"])
    out = x[int(np.argmax(ids))] @ s["text_projection"]
    return out / np.linalg.norm(out)
