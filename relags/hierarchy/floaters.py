"""Floaters leave the clusters of what they float near (ours, docs/hierarchy.md).

Pruning keeps a Gaussian that some view sees at all (ω > τ_contrib = 5e-4), so the low-opacity
splats a 3DGS optimisation leaves in free air stay in the scene. The hierarchy's KNN graph links
each to its nearest Gaussians, and cut pursuit, whose features are position, colour and normal,
puts a clump of them into the superpoint of the surface it ends at: 96 floaters of opacity ≤ 0.05,
a median 1.7 m from the monitor, shared a superpoint with 9 of the monitor's splats (seed 4848),
and a query for "monitor" returned them. No view gives them a mask label: under
``hierarchy.trace='dominant'`` a Gaussian takes one only where it is the one seen.

A Gaussian below ``hierarchy.floater_opacity`` (default 0.1, the opacity under which the ScanNet
protocol ignores a Gaussian, ALGORITHMS.md §7) that holds a mask label in no view at any level has
no evidence of belonging to anything. At every level, a cluster's such Gaussians leave it for a
companion cluster of their own. Companions nest as the clusters do (the companion of a cluster
lies in the companion of its parent), hold no label, so lifting gives them no feature and no query
returns them. A cluster made only of them stays as it is.

``tests/reference/hierarchy_floaters.py`` is the loop reference.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from jaxtyping import Bool, Int


def floater_mask(opacities: np.ndarray, labelled: Bool[np.ndarray, "N"], max_opacity: float) -> np.ndarray:
    """(N,) bool: below ``max_opacity`` and labelled in no view at any level (``labelled``)."""
    return (np.asarray(opacities) < max_opacity) & ~np.asarray(labelled, bool)


def separate_floaters(levels: Sequence[Int[np.ndarray, "N"]], floater: Bool[np.ndarray, "N"]) -> list[np.ndarray]:
    """Per level, every cluster's floaters as a companion cluster numbered right after it.

    Args:
        levels: L arrays (N,) of contiguous cluster ids 0..M_l−1, each level nesting in the next.
        floater: (N,) bool, from :func:`floater_mask`.

    Returns:
        L arrays (N,) int32 of contiguous ids, ordered by (original id, floater); still nesting.
    """
    floater = np.asarray(floater, bool)
    out = []
    for lab in levels:
        lab = np.asarray(lab, np.int64)
        _, new = np.unique(lab * 2 + floater, return_inverse=True)
        out.append(new.reshape(lab.shape).astype(np.int32))
    return out
