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


GT_RGB = (40, 200, 80)
"""Outline colour of a ground-truth mask."""


def outline(mask: Bool[np.ndarray, "H W"], width: int = 2) -> Bool[np.ndarray, "H W"]:
    """(H, W) bool: the pixels of ``mask`` within ``width`` pixels of its border (4-neighbours;
    the image border counts as outside).

    >>> m = np.zeros((5, 5), bool); m[1:4, 1:4] = True
    >>> int(outline(m, 1).sum())
    8
    """
    inner = np.asarray(mask, bool)
    for _ in range(width):
        p = np.pad(inner, 1, constant_values=False)
        inner = inner & p[:-2, 1:-1] & p[2:, 1:-1] & p[1:-1, :-2] & p[1:-1, 2:]
    return np.asarray(mask, bool) & ~inner


def outlined(rgb: np.ndarray, masks: Sequence[np.ndarray], colors: Sequence[Sequence[int]], alpha: float = 0.3) -> np.ndarray:
    """``rgb`` with each mask lightly tinted (``alpha``) and outlined in solid colour, so the
    picture under the selection stays visible."""
    out = rgb
    for m, c in zip(masks, colors):
        out = tint(out, m, c, alpha)
    out = out.copy()
    for m, c in zip(masks, colors):
        out[outline(m)] = np.asarray(c, np.uint8)
    return out


def panels_figure(images: Sequence[np.ndarray], captions: Sequence[str], title: str, lines: Sequence[str],
                  width_in: float = 4.8, max_lines: int = 6) -> Figure:  # fmt: skip
    """Images side by side (each captioned), the title above and text lines underneath."""
    h, w = images[0].shape[:2]
    n = len(images)
    lines = list(lines[:max_lines]) + ([f"... {len(lines) - max_lines} more"] if len(lines) > max_lines else [])
    img_h = width_in / n * h / w
    top, cap, text_h = (0.42 if title else 0.05), 0.22, 0.16 * len(lines) + 0.1
    fig = Figure(figsize=(width_in, top + img_h + cap + text_h))
    H = fig.get_figheight()
    for i, (img, c) in enumerate(zip(images, captions)):
        ax = fig.add_axes((i / n + 0.005, (text_h + cap) / H, 1 / n - 0.01, img_h / H))
        ax.imshow(img, interpolation="nearest")
        ax.set_axis_off()
        fig.text((i + 0.5) / n, (text_h + cap - 0.04) / H, c, ha="center", va="top", fontsize=7.5, gid=f"caption:{i}")
    if title:
        fig.text(0.5, 1 - 0.06 / H, title, ha="center", va="top", fontsize=9, wrap=True)
    for i, line in enumerate(lines):
        fig.text(0.02, (text_h - 0.1 - 0.16 * (i + 0.4)) / H, line, fontsize=7, family="monospace", gid=f"match:{i}")
    return fig
