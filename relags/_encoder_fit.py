"""Load-time check that the configured encoders and graph model fit a scene's language features.

A query or class name is only comparable with a cluster feature when both come from one embedding
space, so the text encoder must give vectors of the features' dimension (LangSplat's ``_f.npy`` are
512-d OpenCLIP ViT-B-16; the offline default MiniLM gives 384). The check runs in the ``load``
stage, before pruning renders a single view, and costs no model load where the spec or its
config tells the dimension (:func:`relags.encoders.encoder_dim`).
"""

from __future__ import annotations

import json
from pathlib import Path

from relags.errors import InputError

FEATURES_HINT = (
    "set encoder.text to the features' encoder (LangSplat: open_clip:ViT-B-16:/path/open_clip_pytorch_model.bin)"
)


def feature_dim(views) -> int | None:
    """D of the first view with a mask (only the ``.npy`` headers are read); None when none has one."""
    shapes = getattr(views, "shapes", None)
    for i in range(len(views)):
        fs = shapes(i)[1] if shapes else views[i].features.shape
        if len(fs) == 2 and fs[0] > 0:
            return int(fs[1])
    return None


def _model_meta(model: str) -> tuple[Path, dict] | None:
    from relags.graph.predict import SHIPPED_MODEL

    path = Path(model).with_suffix(".json") if model else SHIPPED_MODEL.with_suffix(".json")
    try:
        return path, json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # missing or malformed: the graph stage reports it with its own message


def check_encoders_fit(dim: int, cfg, where: Path | None) -> None:
    """Raise one :class:`InputError` line unless ``cfg``'s text encoder (and, for ``graph.source
    = 'gnn'``, the graph model and the predicate encoder) fit ``dim``-d language features.

    Args:
        dim: D of the scene's language features.
        cfg: the :class:`relags.config.RunConfig`.
        where: the features folder, named in the message.
    """
    from relags.encoders import encoder_dim

    text_dim = encoder_dim(cfg.encoder.text)
    if text_dim != dim:
        what = f"language features are {dim}-d but encoder.text {cfg.encoder.text!r} gives {text_dim}-d"
        raise InputError(where, f"{what}: {FEATURES_HINT}")
    found = _model_meta(cfg.graph.model) if cfg.graph.source == "gnn" else None
    if found is None:
        return
    path, meta = found
    node_dim, rel_dim = meta.get("node_feature_dim"), meta.get("rel_dim")
    if node_dim is not None and int(node_dim) != dim:
        raise InputError(path, f"graph model expects {node_dim}-d node features, the language features are {dim}-d")
    pred_dim = encoder_dim(cfg.encoder.predicate)
    if rel_dim is not None and int(rel_dim) != pred_dim:
        enc = cfg.encoder.predicate
        msg = f"graph model gives {rel_dim}-d relation embeddings, encoder.predicate {enc!r} gives {pred_dim}-d"
        raise InputError(path, msg)
