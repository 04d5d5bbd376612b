"""Which encoders a scene's language features take, and the load-time check that they fit.

A query or class name is only comparable with a cluster feature when both come from one embedding
space, so the text encoder must give vectors of the features' dimension (LangSplat's ``_f.npy`` are
512-d OpenCLIP ViT-B-16; the offline default MiniLM gives 384). The check runs in the ``load``
stage, before pruning renders a single view, and costs no model load where the spec or its
config tells the dimension (:func:`relags.encoders.encoder_dim`).

``encoder.text = auto`` (the default) is resolved per scene, before any cache key is computed
(:func:`resolve_auto`): the encoder recorded in the features folder's ``relags_features.json``
(``relags preprocess`` writes it, :mod:`relags.preprocess.record`), else ``minilm``.
``encoder.predicate = auto``: the predicate encoder spec the graph model records
(``relags train-gnn`` writes it into ``model.json``), else ``minilm``. The resolved specs are what
the run saves (``config.yaml``, the manifest), so queries on its outputs use the same encoders.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from relags.errors import InputError

FEATURES_HINT = (
    "set encoder.text to the features' encoder (LangSplat: open_clip:ViT-B-16:/path/open_clip_pytorch_model.bin)"
)
AUTO = "auto"
GNN_HINT = (
    "train one for them (relags train-gnn --encoder {enc} --dataset synthetic --root DIR --out gnn.onnx, "
    "docs/preprocess.md) and pass --set graph.model=gnn.onnx, or use --set graph.source=llm"
)


def resolve_auto(cfg, language: str | Path | None):
    """``cfg`` with ``encoder.text`` / ``encoder.predicate`` = ``auto`` replaced by concrete specs
    (module docstring). Never raises: a malformed record or model file resolves to ``minilm``
    here and is refused, naming the file, by :func:`check_encoders_fit` in the load stage."""
    from relags.preprocess.record import read_record

    enc = cfg.encoder
    if AUTO not in (enc.text, enc.predicate):
        return cfg
    text = enc.text
    if text == AUTO:
        rec = read_record(language, strict=False)
        text = (rec or {}).get("encoder") or "minilm"
    pred = enc.predicate
    if pred == AUTO:
        found = _model_meta(cfg.graph.model) if cfg.graph.source == "gnn" else None
        meta = found[1] if found and isinstance(found[1], dict) else {}
        spec = meta.get("predicate_encoder_spec")
        pred = spec if isinstance(spec, str) and spec else "minilm"
    return dataclasses.replace(cfg, encoder=dataclasses.replace(enc, text=text, predicate=pred))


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


def _check_record(rec: dict | None, dim: int, cfg, where: Path | None) -> None:
    """Refuse a features record that contradicts the ``_f.npy`` rows, or names an encoder that the
    run takes but this machine lacks (caught here, before pruning, not at the graph stage)."""
    from relags.preprocess.record import RECORD

    if rec is None or where is None:
        return
    path = Path(where) / RECORD
    if rec.get("dim") is not None and int(rec["dim"]) != dim:
        why = f"records {rec['dim']}-d features ({rec.get('encoder')}) but the _f.npy rows are {dim}-d"
        raise InputError(path, f"{why}: the folder changed after relags preprocess; rerun it or remove this record")
    spec = rec.get("encoder")
    if spec and spec == cfg.encoder.text and spec.startswith("open_clip:"):
        from relags.encoders.openclip import parse_spec

        ckpt = parse_spec(spec)[1]
        if not ckpt.is_file():
            why = f"the features' encoder {spec!r} is not on this machine ({ckpt} not found)"
            raise InputError(path, f"{why}: put the checkpoint back there or set encoder.text=open_clip:ARCH:/its/new/path")


def _text_hint(rec: dict | None, cfg) -> str:
    from relags.preprocess.record import RECORD

    if rec is None:
        return FEATURES_HINT
    if not rec.get("encoder"):
        return f"{RECORD} says they were made by random-weight models (tests): no text encoder matches them"
    return f"{RECORD} says they were made by {rec['encoder']!r}: set encoder.text=auto or to that spec"


def check_encoders_fit(dim: int, cfg, where: Path | None, graph: bool = True) -> None:
    """Raise one :class:`InputError` line unless ``cfg``'s text encoder (and, for ``graph.source
    = 'gnn'``, the graph model and the predicate encoder) fit ``dim``-d language features.

    Args:
        dim: D of the scene's language features.
        cfg: the :class:`relags.config.RunConfig` (``auto`` specs resolved, :func:`resolve_auto`).
        where: the features folder, named in the message; its ``relags_features.json``, when
            there is one, is checked against the features and the config.
        graph: whether the run goes on to the graph stage (else the graph model is not checked:
            a run up to ``lift`` needs none).
    """
    from relags.encoders import encoder_dim
    from relags.preprocess.record import read_record

    rec = read_record(where)
    _check_record(rec, dim, cfg, where)
    text_dim = encoder_dim(cfg.encoder.text)
    if text_dim != dim:
        what = f"language features are {dim}-d but encoder.text {cfg.encoder.text!r} gives {text_dim}-d"
        raise InputError(where, f"{what}: {_text_hint(rec, cfg)}")
    found = _model_meta(cfg.graph.model) if graph and cfg.graph.source == "gnn" else None
    if found is None or not isinstance(found[1], dict):
        return
    path, meta = found
    node_dim, rel_dim = meta.get("node_feature_dim"), meta.get("rel_dim")
    if node_dim is not None and int(node_dim) != dim:
        made = f" (it was trained on {meta['node_feature_encoder']!r} ones)" if meta.get("node_feature_encoder") else ""
        what = f"graph model expects {node_dim}-d node features, the language features are {dim}-d{made}"
        spec = cfg.encoder.text if cfg.encoder.text.startswith("open_clip:") else "open_clip:ARCH:/path/weights.bin"
        raise InputError(path, f"{what}: {GNN_HINT.format(enc=spec)}")
    pred_dim = encoder_dim(cfg.encoder.predicate)
    if rel_dim is not None and int(rel_dim) != pred_dim:
        enc = cfg.encoder.predicate
        msg = f"graph model gives {rel_dim}-d relation embeddings, encoder.predicate {enc!r} gives {pred_dim}-d"
        if meta.get("predicate_encoder"):
            msg += f": set encoder.predicate to the spec of its predicate encoder {meta['predicate_encoder']!r}"
        raise InputError(path, msg)
