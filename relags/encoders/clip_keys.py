"""open_clip text-tower state-dict keys -> transformers' ``CLIPTextModelWithProjection``.

open_clip (the layout of OpenAI's CLIP) stores, for width W and L layers:
``token_embedding.weight`` (V, W), ``positional_embedding`` (C, W),
``transformer.resblocks.{i}.{ln_1,ln_2}.{weight,bias}``, ``...attn.in_proj_weight`` (3W, W) and
``in_proj_bias`` (3W,) holding q, k, v stacked, ``...attn.out_proj.{weight,bias}``,
``...mlp.c_fc.{weight,bias}`` (4W, W), ``...mlp.c_proj.{weight,bias}``, ``ln_final.{weight,bias}``
and ``text_projection`` (W, D), applied as ``x @ text_projection`` (a Linear weight is its transpose).
``visual.*``, ``logit_scale`` and ``logit_bias`` belong to the image side and are not used.
"""

from __future__ import annotations

from pathlib import Path

IGNORED_PREFIXES = ("visual.", "logit_scale", "logit_bias")


def _layer_keys(i: int, w: int) -> dict[str, tuple[str, slice | None]]:
    """HF key -> (open_clip key, rows taken) of layer ``i``."""
    src, dst = f"transformer.resblocks.{i}.", f"text_model.encoder.layers.{i}."
    out = {}
    for j, name in enumerate(("q_proj", "k_proj", "v_proj")):
        rows = slice(j * w, (j + 1) * w)
        out[f"{dst}self_attn.{name}.weight"] = (f"{src}attn.in_proj_weight", rows)
        out[f"{dst}self_attn.{name}.bias"] = (f"{src}attn.in_proj_bias", rows)
    for hf, oc in (("self_attn.out_proj", "attn.out_proj"), ("layer_norm1", "ln_1"), ("layer_norm2", "ln_2"),
                   ("mlp.fc1", "mlp.c_fc"), ("mlp.fc2", "mlp.c_proj")):  # fmt: skip
        for p in ("weight", "bias"):
            out[f"{dst}{hf}.{p}"] = (f"{src}{oc}.{p}", None)
    return out


def key_map(layers: int, width: int) -> dict[str, tuple[str, slice | None]]:
    """Every HF parameter of the text tower -> (open_clip key, rows); ``text_projection`` is transposed."""
    out = {
        "text_model.embeddings.token_embedding.weight": ("token_embedding.weight", None),
        "text_model.embeddings.position_embedding.weight": ("positional_embedding", None),
        "text_model.final_layer_norm.weight": ("ln_final.weight", None),
        "text_model.final_layer_norm.bias": ("ln_final.bias", None),
        "text_projection.weight": ("text_projection", None),
    }
    for i in range(layers):
        out.update(_layer_keys(i, width))
    return out


def hf_config(cfg: dict):
    """``CLIPTextConfig`` of an open_clip model config."""
    from transformers import CLIPTextConfig

    t = cfg["text_cfg"]
    w = int(t.get("width", 512))
    return CLIPTextConfig(
        vocab_size=int(t.get("vocab_size", 49408)), hidden_size=w, intermediate_size=int(w * t.get("mlp_ratio", 4.0)),
        projection_dim=int(cfg["embed_dim"]), num_hidden_layers=int(t.get("layers", 12)),
        num_attention_heads=int(t.get("heads", 8)), max_position_embeddings=int(t.get("context_length", 77)),
        hidden_act="quick_gelu" if cfg.get("quick_gelu") else "gelu", layer_norm_eps=1e-5,
        bos_token_id=49406, eos_token_id=49407, pad_token_id=0, attention_dropout=0.0,
    )  # fmt: skip


def build_text_tower(cfg: dict, state: dict, path: Path, arch: str):
    """The eval-mode ``CLIPTextModelWithProjection`` filled from open_clip ``state``.

    Raises:
        InputError: one line naming ``path`` when a text key is missing, left over, or of another shape.
    """
    import torch
    from transformers import CLIPTextModelWithProjection

    from relags.errors import InputError

    hc = hf_config(cfg)
    model = CLIPTextModelWithProjection(hc).eval()
    want = model.state_dict()
    mapping = key_map(hc.num_hidden_layers, hc.hidden_size)
    missing = sorted({src for src, _ in mapping.values() if src not in state})
    used = {src for src, _ in mapping.values()}
    extra = sorted(k for k in state if k not in used and not k.startswith(IGNORED_PREFIXES))
    if missing or extra:
        what = f"missing keys {missing[:3]}, unexpected keys {extra[:3]}"
        raise InputError(path, f"not an OpenCLIP {arch} checkpoint: {what}")
    new = {}
    for hf_key, (src, rows) in mapping.items():
        t = state[src]
        t = t.T if hf_key == "text_projection.weight" else (t[rows] if rows is not None else t)
        if tuple(t.shape) != tuple(want[hf_key].shape):
            got = tuple(state[src].shape)
            need = list(want[hf_key].shape[::-1] if hf_key == "text_projection.weight" else want[hf_key].shape)
            need[0] *= 3 if rows is not None else 1  # q, k, v stacked in in_proj
            need = tuple(need)
            raise InputError(path, f"not an OpenCLIP {arch} checkpoint: {src} has shape {got}, {arch} needs {need}")
        new[hf_key] = t.to(torch.float32)
    left = sorted(k for k in want if k not in new and not k.endswith("position_ids"))
    if left:
        raise InputError(path, f"OpenCLIP {arch}: text-tower parameters not filled: {left[:3]}")
    model.load_state_dict(new, strict=False)
    return model
