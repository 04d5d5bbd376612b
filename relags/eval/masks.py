"""LERF-OVS 2D open-vocabulary segmentation: mask IoU, labelme polygons, THGS averaging (ALGORITHMS.md §7).

Protocol (LangSplat's LERF-OVS labels, THGS's averaging):
- GT per evaluation frame: a labelme-style JSON, ``objects[{category, bbox, segmentation}]``;
  all polygons of one category are unioned into that query's mask (:func:`category_mask`).
- Prediction: the rendered query indicator (Gaussians of the query result = 1, others 0,
  alpha-blended) thresholded at > 0.5.
- IoU per (frame, query), mean over the frame's queries, then over frames, then over scenes
  (:func:`lerf_average`). Object-level and part-level queries are averaged separately the same
  way (the paper's categorisation is manual and unpublished; ours is in ``datasets/lerf.yaml``).
"""

from __future__ import annotations

import math
from typing import Iterable, Mapping, Sequence

import numpy as np


def mask_iou(pred: np.ndarray, gt: np.ndarray) -> float:
    """IoU of two boolean masks.

    Args:
        pred: (H, W) bool predicted mask.
        gt: (H, W) bool GT mask.

    Returns:
        |pred ∧ gt| / |pred ∨ gt|; NaN when both are empty (undefined; skipped by the means).

    >>> mask_iou(np.array([[1, 1, 0]], bool), np.array([[0, 1, 1]], bool))
    0.3333333333333333
    """
    p = np.asarray(pred, bool)
    g = np.asarray(gt, bool)
    if p.shape != g.shape:
        raise ValueError(f"expected masks of one shape, got {p.shape} and {g.shape}")
    union = int(np.count_nonzero(p | g))
    if union == 0:
        return math.nan
    return float(np.count_nonzero(p & g) / union)


def polygon_mask(polygons: Iterable[Sequence[Sequence[float]]], height: int, width: int) -> np.ndarray:
    """Union of filled polygons (pixel coordinates x right, y down) as an (H, W) bool mask.

    Rasterised with Pillow's ``ImageDraw.polygon`` (outline pixels included). Polygons with
    fewer than 3 points are skipped.
    """
    from PIL import Image, ImageDraw

    img = Image.new("L", (int(width), int(height)), 0)
    draw = ImageDraw.Draw(img)
    for poly in polygons:
        pts = [(float(x), float(y)) for x, y in poly]
        if len(pts) >= 3:
            draw.polygon(pts, fill=1, outline=1)
    return np.asarray(img, dtype=np.uint8).astype(bool)


def category_mask(objects: Sequence[Mapping], category: str, height: int, width: int) -> np.ndarray:
    """GT mask of one query: the union of the polygons of every object of ``category``."""
    polys = [o["segmentation"] for o in objects if o.get("category") == category]
    return polygon_mask(polys, height, width)


def _nanmean(v: Iterable[float]) -> float:
    a = np.asarray(list(v), np.float64)
    return math.nan if a.size == 0 or np.all(np.isnan(a)) else float(np.nanmean(a))


def lerf_average(per_scene: Mapping[str, Mapping[str, Mapping[str, float]]], queries: set[str] | None = None) -> dict:
    """THGS averaging: IoU per query → mean per frame → mean over frames → mean over scenes.

    Args:
        per_scene: ``{scene: {frame: {query: iou}}}``.
        queries: when given, only these query names count (e.g. the part-level ones); frames
            left without any counted query are skipped.

    Returns:
        ``{"scenes": {scene: miou}, "mean": mean over scenes}`` (NaN where nothing counted).
    """
    scenes = {}
    for scene, frames in per_scene.items():
        frame_means = []
        for q_iou in frames.values():
            vals = [v for q, v in q_iou.items() if queries is None or q in queries]
            if vals:
                frame_means.append(_nanmean(vals))
        scenes[scene] = _nanmean(frame_means)
    return {"scenes": scenes, "mean": _nanmean(scenes.values())}
