"""The 3DSSG predicate vocabulary and its cached text embeddings.

The 27 predicates in 3DSSG's ``relationships.txt`` order (index 0 = ``none``), a published fact.
Their embeddings come from the encoder each time (it memoises strings in-process). There is no
cache on disk: a file written by one process or machine would make another's results depend on
who wrote it first, and encoding the 27 names takes well under a second.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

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


def predicate_embeddings(encoder, names: Sequence[str] = PREDICATES_3DSSG) -> np.ndarray:
    """(len(names), encoder.dim) float32 unit embeddings of the predicate texts.

    Args:
        encoder: a :class:`relags.encoders.TextEncoder`.
        names: the predicate texts (default: the 27 3DSSG predicates).
    """
    emb = np.asarray(encoder.encode([str(n) for n in names]), np.float32)
    if emb.shape != (len(names), encoder.dim):
        raise ValueError(f"encoder {encoder.name!r} returned {emb.shape} for {len(names)} predicates of dim {encoder.dim}")
    return emb
