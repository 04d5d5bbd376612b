"""Query overlays: the pixels a query's Gaussians dominate, tinted over the RGB render.

A pixel is marked when its dominant Gaussian (largest blending weight) is in the query result;
for triplet queries the subjects are tinted in one colour and the objects in another. The matched
clusters' names and scores are listed beside the image.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from jaxtyping import Bool, Int
from matplotlib.figure import Figure

from relags.viz.levels import ViewRender

SUBJECT_RGB = (255, 64, 32)
"""Tint of the selected (triplets: subject) pixels."""
OBJECT_RGB = (32, 160, 255)
"""Tint of a triplet's object pixels."""


@dataclass(frozen=True, eq=False)
class QueryOverlay:
    """A query drawn over one view.

    Attributes:
        image: (H, W, 3) uint8 RGB with the marked pixels tinted.
        mask: (H, W) bool pixels whose dominant Gaussian is selected (triplets: a subject).
        object_mask: (H, W) bool pixels of a triplet's objects (all False otherwise).
        lines: one text line per matched cluster: level, id, name, score.
    """

    image: np.ndarray
    mask: np.ndarray
    object_mask: np.ndarray
    lines: tuple[str, ...]


def gaussian_mask(dominant: Int[np.ndarray, "H W"], gaussians: Int[np.ndarray, "K"]) -> Bool[np.ndarray, "H W"]:
    """(H, W) bool: pixels whose dominant Gaussian (−1 = none) is one of ``gaussians`` (K,)."""
    d = np.asarray(dominant)
    g = np.asarray(gaussians, np.int64)
    n = max(int(d.max()) if d.size else -1, int(g.max()) if g.size else -1) + 2
    sel = np.zeros(n, bool)  # sel[-1] (index n−1) stays False: no dominant Gaussian
    sel[g] = True
    return sel[d]


def cluster_members(labels: Int[np.ndarray, "L N"], matches) -> Int[np.ndarray, "K"]:
    """(K,) indices of the Gaussians in the matched clusters (``Match.level`` is 1-based) of (L, N) ``labels``."""
    sel = np.zeros(labels.shape[1], bool)
    for m in matches:
        sel |= labels[m.level - 1] == m.cluster
    return np.flatnonzero(sel)


def tint(rgb: np.ndarray, mask: np.ndarray, color: Sequence[int], alpha: float = 0.6) -> np.ndarray:
    """``rgb`` with the ``mask`` pixels blended towards ``color`` by ``alpha``; others unchanged."""
    out = rgb.copy()
    mixed = (1.0 - alpha) * rgb[mask].astype(np.float64) + alpha * np.asarray(color, np.float64)
    out[mask] = np.clip(np.round(mixed), 0, 255).astype(np.uint8)
    return out


def match_lines(result, names: Mapping[tuple[int, int], str] | None = None) -> tuple[str, ...]:
    """Text lines for a ``QueryResult``: ``L<level> #<id> <name> <score>`` per match (triplets:
    ``subject -> object (relation)``)."""
    names = names or {}

    def one(m) -> str:
        nm = names.get((m.level, m.cluster), "")
        return f"L{m.level} #{m.cluster}{' ' + nm if nm else ''} {m.score:.3f}"

    if result.objects:
        return tuple(
            f"{one(s)} -> {one(o)} (rel {r:.3f})" for s, o, r in zip(result.matches, result.objects, result.relations)
        )
    return tuple(one(m) for m in result.matches)


def query_overlay(
    view: ViewRender,
    result,
    labels: np.ndarray | None = None,
    names: Mapping[tuple[int, int], str] | None = None,
    alpha: float = 0.6,
) -> QueryOverlay:
    """Overlay a query result on a rendered view.

    Args:
        view: the rendered view (colour and dominant ids).
        result: a :class:`relags.query.QueryResult`: ``gaussians`` (K,) input indices, ``matches``,
            and for triplets ``objects`` and ``relations``.
        labels: (L, N) cluster labels; needed only to mark a triplet's objects.
        names: optional (level, cluster) → display name for the text lines.
        alpha: tint strength.
    """
    mask = gaussian_mask(view.dominant, result.gaussians)
    obj = np.zeros_like(mask)
    if result.objects:
        if labels is None:
            raise ValueError("a triplet overlay needs the (L, N) labels to find the objects' Gaussians")
        obj = gaussian_mask(view.dominant, cluster_members(np.asarray(labels), result.objects)) & ~mask
    img = tint(tint(view.rgb, mask, SUBJECT_RGB, alpha), obj, OBJECT_RGB, alpha)
    return QueryOverlay(img, mask, obj, match_lines(result, names))


def overlay_figure(ov: QueryOverlay, title: str = "", width_in: float = 4.0, max_lines: int = 8) -> Figure:
    """The overlay image with the query as title and the matched clusters listed underneath."""
    h, w = ov.image.shape[:2]
    lines = list(ov.lines[:max_lines])
    if len(ov.lines) > max_lines:
        lines.append(f"... {len(ov.lines) - max_lines} more")
    if not lines:
        lines = ["no match"]
    text_h = 0.18 * len(lines) + 0.2
    fig = Figure(figsize=(width_in, width_in * h / w + text_h + 0.3))
    img_frac = (width_in * h / w) / (width_in * h / w + text_h + 0.3)
    ax = fig.add_axes((0.0, 1.0 - img_frac - 0.3 / fig.get_figheight(), 1.0, img_frac))
    ax.imshow(ov.image, interpolation="nearest")
    ax.set_axis_off()
    if title:
        fig.suptitle(title, fontsize=9, y=0.995)
    for i, line in enumerate(lines):
        fig.text(0.02, (text_h - 0.1 - 0.18 * (i + 0.5)) / fig.get_figheight(), line, fontsize=7, family="monospace",
                 gid=f"match:{i}")  # fmt: skip
    return fig
