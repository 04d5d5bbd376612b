"""OpenCLIP text towers from a local weights file (``open_clip:ARCH:/path/to/weights``).

LangSplat's ``_f.npy`` are OpenCLIP ViT-B-16 (laion2b_s34b_b88k) image embeddings (FORMATS.md), so
queries and class names must be embedded by the text tower of that same model:
``open_clip:ViT-B-16:/path/to/open_clip_pytorch_model.bin`` (the file of the Hugging Face repo
``laion/CLIP-ViT-B-16-laion2B-s34B-b88K``; ``.safetensors`` works too). Nothing is downloaded.

What comes from the ``open_clip_torch`` package: the architecture's config
(``model_configs/ARCH.json``) and its tokenizer (``tokenizer.py`` with the CLIP BPE vocabulary that
ships beside it). Both are read from the installed package's folder WITHOUT importing ``open_clip``:
its top-level import needs torchvision, and no torchvision wheel matches the CPU build of torch
2.13 here (the registry's 0.28.0 is a CUDA build that fails with "operator torchvision::nms does
not exist"). The tokenizer module itself imports only ftfy, regex, numpy and torch.

The text tower runs as transformers' ``CLIPTextModelWithProjection`` (the same maths: pre-LN
causal transformer, exact GELU unless the config says QuickGELU, final LayerNorm, the end-of-text
token's state, projection) with open_clip's state-dict keys mapped onto it; every text key must be
used and every parameter filled, the image tower's keys are ignored.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
import logging
from pathlib import Path

import numpy as np

from relags.encoders import MemoEncoder
from relags.errors import InputError

logger = logging.getLogger(__name__)

PREFIX = "open_clip:"
_TEXT_CFG_KEYS = {"context_length", "vocab_size", "width", "heads", "layers", "mlp_ratio"}
"""text_cfg fields of the plain CLIP text transformer; other fields (an HF text tower, layer scale,
another pooling...) name architectures this loader does not build."""


def parse_spec(spec: str) -> tuple[str, Path]:
    """``"open_clip:ARCH:PATH"`` -> (ARCH, PATH).

    >>> parse_spec("open_clip:ViT-B-16:/m/open_clip_pytorch_model.bin")
    ('ViT-B-16', PosixPath('/m/open_clip_pytorch_model.bin'))
    """
    rest = spec[len(PREFIX) :] if spec.startswith(PREFIX) else spec
    arch, sep, path = rest.partition(":")
    if not sep or not arch or not path:
        raise InputError(None, f"encoder {spec!r}: expected 'open_clip:ARCH:/path/to/open_clip_pytorch_model.bin'")
    return arch, Path(path)


def package_dir() -> Path:
    """The installed ``open_clip`` package folder (found, not imported)."""
    spec = importlib.util.find_spec("open_clip")
    if spec is None or not spec.submodule_search_locations:
        raise InputError(None, "OpenCLIP encoders need the open_clip_torch package (make setup installs it)")
    return Path(list(spec.submodule_search_locations)[0])


def arch_config(arch: str) -> dict:
    """open_clip's shipped config of ``arch`` (``embed_dim``, ``text_cfg``, ``quick_gelu``...)."""
    path = package_dir() / "model_configs" / f"{arch}.json"
    if not path.is_file():
        raise InputError(None, f"unknown OpenCLIP architecture {arch!r} (no {path.name} in open_clip's model_configs)")
    cfg = json.loads(path.read_text())
    extra = set(cfg.get("text_cfg", {})) - _TEXT_CFG_KEYS | ({"custom_text"} if cfg.get("custom_text") else set())
    if extra or "text_cfg" not in cfg:
        why = f"OpenCLIP architecture {arch!r} has a text tower this loader does not build ({sorted(extra)})"
        raise InputError(None, why)
    return cfg


def arch_dim(arch: str) -> int:
    """Embedding dimension of an OpenCLIP architecture, from its config (no model built)."""
    return int(arch_config(arch)["embed_dim"])


@functools.lru_cache(maxsize=1)
def _tokenizer_module():
    path = package_dir() / "tokenizer.py"
    spec = importlib.util.spec_from_file_location("relags_open_clip_tokenizer", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def tokenizer(context_length: int = 77):
    """open_clip's ``SimpleTokenizer`` (CLIP BPE; lower-cases, pads with 0, truncates keeping end-of-text)."""
    return _tokenizer_module().SimpleTokenizer(context_length=context_length)


def file_digest(path: Path, n: int = 12) -> str:
    """First ``n`` hex digits of the file's sha256: the encoder name carries it, so that two weight
    files of one architecture never share a name (names key the embedding caches)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()[:n]


class OpenCLIPEncoder(MemoEncoder):
    """An OpenCLIP text tower. ``encode`` runs every distinct string alone (a batch of one) on one
    torch thread, so a vector never depends on what else was encoded with it or on the process."""

    clip_like = True
    """Queries use LERF's canonical-negative relevancy with this encoder (ALGORITHMS.md §6)."""

    def __init__(self, model, tokenize, name: str, dim: int):
        self._model = model
        self._tokenizer = tokenize
        self.name = name
        self.dim = int(dim)
        super().__init__()

    def _one(self, text: str) -> np.ndarray:
        import torch

        with torch.no_grad():
            vec = self._model(input_ids=self._tokenizer([text])).text_embeds.float().numpy()[0]  # [D]
        return (vec / max(float(np.linalg.norm(vec)), 1e-12)).astype(np.float32)


def _read_state(path: Path, arch: str) -> dict:
    import torch

    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            state = load_file(str(path), device="cpu")
        else:
            state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch / safetensors raise many types: one line
        why = f"{type(e).__name__}: {str(e)[:200]}"
        raise InputError(path, f"cannot read an OpenCLIP {arch} checkpoint ({why})") from None
    if isinstance(state, dict) and isinstance(state.get("state_dict"), dict):
        state = state["state_dict"]
    if not isinstance(state, dict):
        raise InputError(path, f"not an OpenCLIP {arch} checkpoint (holds a {type(state).__name__}, not a state dict)")
    return {k.removeprefix("module."): v for k, v in state.items()}


def load_openclip(spec: str) -> OpenCLIPEncoder:
    """Build the text tower of ``ARCH`` and fill it from the local file (every text key used, every
    parameter filled); one :class:`InputError` line naming the file on any failure."""
    from relags.encoders import one_torch_thread
    from relags.encoders.clip_keys import build_text_tower

    arch, path = parse_spec(spec)
    if not path.is_file():
        raise InputError(path, f"OpenCLIP weights not found (encoder {spec!r}): give the local weights file")
    cfg = arch_config(arch)
    with one_torch_thread():
        model = build_text_tower(cfg, _read_state(path, arch), path, arch)
    tok = tokenizer(int(cfg["text_cfg"].get("context_length", 77)))
    logger.info("loaded the OpenCLIP %s text tower from %s (%d-d)", arch, path, cfg["embed_dim"])
    return OpenCLIPEncoder(model, tok, f"open_clip:{arch}@{file_digest(path)}", int(cfg["embed_dim"]))
