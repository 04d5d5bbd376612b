"""The 3DSSG predicate vocabulary and its cached text embeddings.

The 27 predicates in 3DSSG's ``relationships.txt`` order (index 0 = ``none``), a published fact.
Their embeddings are computed once per encoder and cached in-process and on disk as a small
``.npy`` under ``$RELAGS_CACHE`` (default ``~/.cache/relags``), keyed by the encoder name and a hash
of the vocabulary.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
from pathlib import Path
from typing import Sequence

import numpy as np

logger = logging.getLogger(__name__)

PREDICATES_3DSSG: tuple[str, ...] = (
    "none", "supported by", "left", "right", "front", "behind", "close by", "inside", "bigger than",
    "smaller than", "higher than", "lower than", "same symmetry as", "same as", "attached to",
    "standing on", "lying on", "hanging on", "connected to", "leaning against", "part of",
    "belonging to", "build in", "standing in", "cover", "lying in", "hanging in",
)

GEOMETRIC_PREDICATES: tuple[str, ...] = (
    "supported by", "close by", "inside", "bigger than", "smaller than", "higher than", "lower than",
    "attached to", "standing on", "lying on", "hanging on", "part of",
)
"""Predicates decided by the two objects' geometry alone (support, contact, containment, size,
height, proximity); they do not depend on a viewer."""
VIEW_DEPENDENT_PREDICATES: tuple[str, ...] = ("left", "right", "front", "behind")
"""Predicates relative to a reference viewpoint (3DSSG's and the synthetic set's); a network that
sees only world-frame geometry cannot infer them when the viewpoint varies between scenes."""

_MEMO: dict[tuple[str, str], np.ndarray] = {}


def cache_dir() -> Path:
    """``$RELAGS_CACHE`` or ``~/.cache/relags``."""
    return Path(os.environ.get("RELAGS_CACHE") or Path.home() / ".cache" / "relags")


_CACHE_VERSION = 2
"""Part of the cache key. 2: encoders encode on one torch thread; files written before that hold
the writer's thread-count-dependent bits and are ignored."""


def _key(encoder_name: str, names: Sequence[str]) -> tuple[str, str]:
    digest = hashlib.sha256("\n".join((f"v{_CACHE_VERSION}", *names)).encode()).hexdigest()[:12]
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", encoder_name), digest


def predicate_embeddings(encoder, names: Sequence[str] = PREDICATES_3DSSG) -> np.ndarray:
    """(len(names), encoder.dim) float32 unit embeddings of the predicate texts, cached.

    Args:
        encoder: a :class:`relags.encoders.TextEncoder`.
        names: the predicate texts (default: the 27 3DSSG predicates).
    """
    names = tuple(str(n) for n in names)
    key = _key(encoder.name, names)
    if key in _MEMO:
        return _MEMO[key]
    path = cache_dir() / f"predicates-{key[0]}-{key[1]}.npy"
    emb = None
    if path.is_file():
        try:
            loaded = np.load(path, allow_pickle=False)  # a cache file is never unpickled
            if loaded.shape == (len(names), encoder.dim):
                emb = loaded.astype(np.float32)
        except (OSError, ValueError):
            logger.warning("ignoring unreadable predicate cache %s", path)
    if emb is None:
        emb = np.asarray(encoder.encode(list(names)), np.float32)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            from relags.io._atomic import atomic_write

            with atomic_write(path) as fh:  # ``.<name>.*.tmp`` + fsync + rename: never a half array
                np.save(fh, emb, allow_pickle=False)
        except OSError:
            logger.warning("cannot write predicate cache %s", path)
    _MEMO[key] = emb
    return emb
