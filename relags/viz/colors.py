"""Stable per-cluster colours: the same cluster id gets the same colour in every view and run.

The colour of id ``i`` depends on ``i`` (and an optional integer ``salt``) only, never on which
other ids are present, so level images of different views, runs and machines can be compared by
eye. Hue walks the circle by the golden ratio (consecutive ids are far apart in hue); saturation
and value come from a 64-bit integer hash (SplitMix64's finaliser) of the id, in ranges that keep
every cluster colour bright enough to stand apart from the dark background.
"""

from __future__ import annotations

import numpy as np

BACKGROUND = (0, 0, 0)
"""Colour of pixels (and Gaussians) without a cluster: black."""

_GOLDEN = 0.6180339887498949
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GAMMA = np.uint64(0x9E3779B97F4A7C15)


def _mix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser of (K,) uint64 (wrapping arithmetic)."""
    with np.errstate(over="ignore"):
        z = x + _GAMMA
        z = (z ^ (z >> np.uint64(30))) * _M1
        z = (z ^ (z >> np.uint64(27))) * _M2
        return z ^ (z >> np.uint64(31))


def _hsv_to_rgb(h: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(K,) hue, saturation, value in [0, 1) → (K, 3) float64 RGB in [0, 1]."""
    i = np.floor(h * 6.0).astype(np.int64) % 6
    f = h * 6.0 - np.floor(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    table = np.stack([np.stack(c, -1) for c in ((v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q))])
    return table[i, np.arange(h.size)]


def cluster_colors(ids: np.ndarray, salt: int = 0, background=BACKGROUND) -> np.ndarray:
    """Colours of cluster ids.

    Args:
        ids: (...) integer cluster ids; negative ids (no cluster) get ``background``.
        salt: changes the whole palette (e.g. one per level) while keeping it stable.
        background: RGB uint8 triple for negative ids.

    Returns:
        (..., 3) uint8 colours.

    >>> cluster_colors(np.array([3, 3, -1])).tolist()[2]
    [0, 0, 0]
    >>> bool((cluster_colors(np.array([7])) == cluster_colors(np.array([1, 7]))[1]).all())
    True
    """
    ids = np.asarray(ids)
    flat = ids.reshape(-1).astype(np.int64)
    valid = flat >= 0
    key = flat[valid].astype(np.uint64) ^ (np.uint64(salt & 0xFFFFFFFF) << np.uint64(32))
    h = _mix64(key)
    hue = (flat[valid].astype(np.float64) * _GOLDEN + (salt * 0.1234567)) % 1.0
    sat = 0.45 + 0.55 * ((h & np.uint64(0xFFFF)).astype(np.float64) / 65535.0)
    val = 0.60 + 0.40 * (((h >> np.uint64(16)) & np.uint64(0xFFFF)).astype(np.float64) / 65535.0)
    out = np.empty((flat.size, 3), np.uint8)
    out[~valid] = np.asarray(background, np.uint8)
    out[valid] = np.clip(np.round(_hsv_to_rgb(hue, sat, val) * 255.0), 0, 255).astype(np.uint8)
    return out.reshape(ids.shape + (3,))


def colorize(label_map: np.ndarray, salt: int = 0, background=BACKGROUND) -> np.ndarray:
    """An (H, W) int cluster map (−1 = none) as an (H, W, 3) uint8 image.

    Colours are computed once per distinct id, then gathered, so the cost is one ``np.unique``.
    """
    uniq, inv = np.unique(np.asarray(label_map), return_inverse=True)
    return cluster_colors(uniq, salt, background)[inv.reshape(np.shape(label_map))]
