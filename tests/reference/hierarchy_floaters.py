"""Slow, obviously-correct reference for :mod:`relags.hierarchy.floaters`: per Gaussian and per
view, sets and dicts."""

from __future__ import annotations

import numpy as np


def separate_floaters_loop(levels, opacities, labelled_idx, max_opacity):
    """Same result as ``separate_floaters(levels, floater_mask(opacities, labelled, max_opacity))``
    with ``labelled_idx[l][v]`` the Gaussians labelled at level l in view v."""
    n = len(opacities)
    seen = set()
    for per_view in labelled_idx:
        for idx in per_view:
            seen.update(int(i) for i in idx)
    floater = [float(opacities[i]) < max_opacity and i not in seen for i in range(n)]
    out = []
    for lab in levels:
        keys = sorted({(int(lab[i]), floater[i]) for i in range(n)})
        new = {k: j for j, k in enumerate(keys)}
        out.append(np.array([new[(int(lab[i]), floater[i])] for i in range(n)], np.int64))
    return out
