"""Which image encoder made a ``language_features`` folder: the ``relags_features.json`` record.

LangSplat's layout says nothing about the encoder behind ``_f.npy`` (FORMATS.md: OpenCLIP ViT-B-16
by convention), yet queries and class names are only comparable with the features when they are
embedded by the text tower of that very checkpoint. ``relags preprocess`` therefore writes one
small JSON file beside the per-image files, which LangSplat's own loaders never read (they open
``<stem>_s.npy`` / ``<stem>_f.npy`` by name), so the layout stays LangSplat's::

    {"format": "relags-features/1", "made_by": "relags preprocess",
     "encoder": "open_clip:ViT-B-16:/models/open_clip_pytorch_model.bin",   # a text-encoder spec
     "dim": 512, "levels": ["default", "s", "m", "l"],
     "image_encoder": {"model": "ViT-B-16", "checkpoint": "/models/...", "checkpoint_bytes": 598641023},
     "sam": {"model": "vit_h", "checkpoint": "/models/sam_vit_h_4b8939.pth"}}

``encoder`` is null for random-weight models (tests): no text tower matches them. The record holds
no times, so the folder's content hash (a cache key input) only changes with what made it.
``encoder.text = auto`` (the default) resolves to ``encoder`` (:mod:`relags.encoder_fit`).
"""

from __future__ import annotations

import json
from pathlib import Path

from relags.config import PreprocessConfig
from relags.errors import InputError

RECORD = "relags_features.json"
FORMAT = "relags-features/1"


def record_for(cfg: PreprocessConfig) -> dict:
    """The record of features made with ``cfg`` (absolute checkpoint paths; no times)."""
    from relags.preprocess.layout import LEVELS

    clip = str(Path(cfg.clip_checkpoint).resolve()) if cfg.clip_checkpoint and not cfg.random_weights else None
    sam = str(Path(cfg.sam_checkpoint).resolve()) if cfg.sam_checkpoint and not cfg.random_weights else None
    rec = {
        "format": FORMAT,
        "made_by": "relags preprocess",
        "encoder": f"open_clip:{cfg.clip_model}:{clip}" if clip else None,
        "dim": _embed_dim(cfg.clip_model),
        "levels": list(LEVELS),
        "image_encoder": {"model": cfg.clip_model, "checkpoint": clip, "checkpoint_bytes": _size(clip)},
        "sam": {"model": cfg.sam_model, "checkpoint": sam},
    }
    if cfg.random_weights:
        rec["note"] = "random-weight SAM and CLIP (preprocess.random_weights, tests only): no text encoder matches these features"
    return rec


def _embed_dim(arch: str) -> int | None:
    """D of an OpenCLIP architecture from open_clip's shipped config (None when unknown)."""
    from relags.encoders.openclip import package_dir

    try:
        return int(json.loads((package_dir() / "model_configs" / f"{arch}.json").read_text())["embed_dim"])
    except (InputError, OSError, ValueError, KeyError, TypeError):
        return None


def _size(path: str | None) -> int | None:
    return Path(path).stat().st_size if path and Path(path).is_file() else None


def write_record(out: str | Path, cfg: PreprocessConfig) -> Path:
    """Write ``out/relags_features.json`` for features made with ``cfg`` (atomically); its path."""
    from relags.atomic import atomic_write

    path = Path(out) / RECORD
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, "w") as f:
        f.write(json.dumps(record_for(cfg), indent=1, sort_keys=True) + "\n")
    return path


def drop_stale_record(out: str | Path, cfg: PreprocessConfig) -> None:
    """Remove a record that does not describe ``cfg`` before new features are written: a run killed
    half-way then leaves no record rather than a wrong one (the finished run writes it)."""
    path = Path(out) / RECORD
    if path.is_file() and read_record(out, strict=False) != record_for(cfg):
        path.unlink()


def read_record(folder: str | Path | None, strict: bool = True) -> dict | None:
    """The record of a features folder; None when it has none.

    Args:
        folder: a ``language_features`` folder (None: no features).
        strict: raise on a malformed record (else treat it as absent).

    Raises:
        InputError: (strict) the record is not JSON, not of this format, or its ``encoder`` / ``dim``
            have the wrong types; the message names the file.
    """
    if folder is None:
        return None
    path = Path(folder) / RECORD
    if not path.is_file():
        return None
    try:
        rec = json.loads(path.read_text())
        ok = isinstance(rec, dict) and rec.get("format") == FORMAT
        ok = ok and (rec.get("encoder") is None or isinstance(rec["encoder"], str)) and isinstance(rec.get("dim"), (int, type(None)))
    except (OSError, ValueError):
        rec, ok = None, False
    if ok:
        return rec
    if strict:
        raise InputError(path, f"malformed features record (expected {FORMAT} JSON with 'encoder' and 'dim')")
    return None


def recorded_encoder(folder: str | Path) -> str:
    """The text-encoder spec that matches a features folder (``relags train-gnn --features``).

    Raises:
        InputError: the folder has no record, or its features came from random-weight models.
    """
    rec = read_record(folder)
    if rec is None:
        raise InputError(Path(folder) / RECORD, "no features record: make the features with relags preprocess, or pass --encoder")
    if not rec.get("encoder"):
        raise InputError(Path(folder) / RECORD, "the features were made by random-weight models: no text encoder matches them")
    return str(rec["encoder"])
