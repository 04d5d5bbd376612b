"""jina-embeddings-v3 from a local folder, with its task adapter and Matryoshka truncation.

Spec: ``jina:/path/to/jina-embeddings-v3[:TASK[:DIM]]``; TASK defaults to ``text-matching`` and
DIM to 512, the paper's predicate encoder (ALGORITHMS.md §5). The folder is the model as
sentence-transformers saves it (``modules.json``, ``config.json``, weights, ``custom_st.py``); it
is loaded with ``trust_remote_code=True`` and ``local_files_only=True`` (nothing is downloaded).
Jina's ``config.json`` points its model code at the hub repo ``jinaai/xlm-roberta-flash-implementation``:
that code must already be in the local Hugging Face cache, or ``auto_map`` must name files copied
into the folder (docs/encoders.md). ``encode`` passes ``task=TASK`` (sentence-transformers routes it
to the modules that declare a ``task`` keyword: Jina's LoRA adapter selection), the task's prompt
when the model defines one, and ``truncate_dim=DIM``; the truncated vector is renormalised.
"""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path

import numpy as np

from relags.encoders import MemoEncoder
from relags.errors import InputError

logger = logging.getLogger(__name__)

PREFIX = "jina:"
TASKS = ("retrieval.query", "retrieval.passage", "separation", "classification", "text-matching")
"""The task adapters of jina-embeddings-v3."""
DEFAULT_TASK, DEFAULT_DIM = "text-matching", 512


def parse_spec(spec: str) -> tuple[Path, str, int]:
    """``"jina:PATH[:TASK[:DIM]]"`` -> (PATH, TASK, DIM).

    >>> parse_spec("jina:/m/jina-embeddings-v3")
    (PosixPath('/m/jina-embeddings-v3'), 'text-matching', 512)
    >>> parse_spec("jina:/m/jina-embeddings-v3:retrieval.query:256")
    (PosixPath('/m/jina-embeddings-v3'), 'retrieval.query', 256)
    """
    rest = spec[len(PREFIX) :] if spec.startswith(PREFIX) else spec
    parts = rest.split(":")
    dim, task = DEFAULT_DIM, DEFAULT_TASK
    if len(parts) >= 2 and parts[-1].isdigit():
        dim = int(parts.pop())
    if len(parts) >= 2 and parts[-1] in TASKS:
        task = parts.pop()
    path = ":".join(parts)
    if not path or dim <= 0:
        want = f"expected 'jina:/path/to/folder[:TASK[:DIM]]', TASK one of {', '.join(TASKS)}"
        raise InputError(None, f"encoder {spec!r}: {want}")
    return Path(path), task, dim


def folder_digest(folder: Path, n: int = 12) -> str:
    """sha256 over the folder's weight files (names and bytes), first ``n`` hex digits."""
    h = hashlib.sha256()
    files = sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix in (".safetensors", ".bin", ".pt", ".pth"))
    for p in files:
        h.update(str(p.relative_to(folder)).encode() + b"\0")
        with open(p, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 22), b""):
                h.update(block)
    return h.hexdigest()[:n]


class JinaEncoder(MemoEncoder):
    """A jina-embeddings-v3 model with a fixed task and output dimension. Every distinct string is
    encoded alone (a batch of one) on one torch thread, so its vector never depends on what else
    was encoded with it, in what order, or on the process's thread count."""

    clip_like = False

    def __init__(self, model, task: str, dim: int, name: str):
        self._model = model
        self.task = task
        self.dim = int(dim)
        self.name = name
        self._prompt = task if task in (getattr(model, "prompts", None) or {}) else None
        super().__init__()

    def _one(self, text: str) -> np.ndarray:
        vec = self._model.encode(
            [text], batch_size=1, task=self.task, prompt_name=self._prompt, truncate_dim=self.dim,
            convert_to_numpy=True, show_progress_bar=False,
        )[0]  # fmt: skip
        vec = np.asarray(vec, np.float32)
        if vec.shape != (self.dim,):
            raise InputError(None, f"encoder {self.name!r} gave a {vec.shape} vector, expected ({self.dim},)")
        return vec / max(float(np.linalg.norm(vec)), 1e-12)


def load_jina(spec: str) -> JinaEncoder:
    """Load the folder offline; one :class:`InputError` line on any failure."""
    folder, task, dim = parse_spec(spec)
    if not (folder / "modules.json").is_file():
        raise InputError(folder, f"not a sentence-transformers model folder (no modules.json) for encoder {spec!r}")
    from sentence_transformers import SentenceTransformer

    from relags.encoders import one_torch_thread

    try:
        with one_torch_thread():
            model = SentenceTransformer(str(folder), device="cpu", trust_remote_code=True, local_files_only=True)
    except Exception as e:  # transformers / sentence-transformers / remote code raise many types
        msg = str(e).replace("\n", " ")[:300]
        raise InputError(folder, f"cannot load the Jina model offline ({type(e).__name__}: {msg})") from None
    dim_of = getattr(model, "get_embedding_dimension", None) or model.get_sentence_embedding_dimension
    full = dim_of()
    if full is not None and dim > int(full):
        raise InputError(folder, f"truncation to {dim} dimensions asked, the model gives {full}")
    name = f"jina-embeddings-v3:{task}:{dim}@{folder_digest(folder)}"
    logger.info("loaded %s from %s", name, folder)
    return JinaEncoder(model, task, dim, name)
