"""Slow, obviously-correct reference for resampling LangSplat mask maps to a camera's size:
nearest neighbour on pixel centres, one pixel at a time."""

from __future__ import annotations

import math

import numpy as np


def nearest_resample_loops(seg: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(C, H, W) maps at ``size`` = (H', W'): output pixel (i, j) takes the source pixel whose
    area holds the output pixel's centre, ``(floor((i + 0.5) H / H'), floor((j + 0.5) W / W'))``."""
    c, hs, ws = seg.shape
    h, w = size
    out = np.empty((c, h, w), seg.dtype)
    for i in range(h):
        si = min(math.floor((i + 0.5) * hs / h), hs - 1)
        for j in range(w):
            sj = min(math.floor((j + 0.5) * ws / w), ws - 1)
            out[:, i, j] = seg[:, si, sj]
    return out
