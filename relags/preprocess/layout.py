"""LangSplat's ``language_features`` layout, written from per-level masks and their feature rows.

Facts (FORMATS.md, LangSplat ``preprocess.py``):

- ``<stem>_s.npy``: float32 (4, H, W), levels default, s, m, l. Each level's masks are painted in
  their list order, a later mask overwriting an earlier one; −1 where no mask is; level j's
  indices are offset by the mask counts of levels 0..j−1, so they index ``_f`` globally.
- ``<stem>_f.npy``: float32 (N, D), the four levels' rows concatenated; LangSplat's rows are
  unit CLIP embeddings rounded to fp16 (:func:`relags.preprocess.clip.encode_crops` does that),
  this writer stores the rows it is given.
- ``stem = image_name.split('.')[0]``: everything after the first dot is dropped.
- Size: the image is resized before SAM to ``(int(W / s), int(H / s))`` with ``s = H / 1080`` when
  H > 1080 (else 1), or ``s = W / resolution`` when a width is asked for.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from jaxtyping import Bool, Float

from relags.io.language import write_language_features
from relags.scene import ViewLanguage

LEVELS = ("default", "s", "m", "l")
MAX_HEIGHT = 1080


def image_stem(name: str) -> str:
    """LangSplat's feature stem of an image file name: the name up to its first dot.

    >>> image_stem("frame-000000.color.jpg"), image_stem("DSC07956.JPG"), image_stem("a/b.png")
    ('frame-000000', 'DSC07956', 'b')
    """
    return Path(name).name.split(".")[0]


def capped_size(height: int, width: int, resolution: int = -1) -> tuple[int, int]:
    """(H, W) LangSplat preprocesses an image of ``height`` × ``width`` at.

    ``resolution`` −1: images taller than 1080 px are scaled to 1080 px high, others kept;
    otherwise the width is scaled to ``resolution``. The float arithmetic is LangSplat's, so a
    height can come out one pixel short of 1080 (``int`` truncates).

    >>> capped_size(700, 1000), capped_size(2160, 3840), capped_size(1440, 1920, resolution=960)
    ((700, 1000), (1080, 1920), (720, 960))
    """
    if resolution == -1:
        scale = float(height / MAX_HEIGHT) if height > MAX_HEIGHT else 1.0
    else:
        scale = float(width / resolution)
    return int(height / scale), int(width / scale)


def paint(masks: Bool[np.ndarray, "K H W"], shape: tuple[int, int]) -> np.ndarray:
    """(H, W) int32 map of one level: mask i painted as i in list order (later ones on top), −1 elsewhere."""
    seg = np.full(shape, -1, np.int32)
    for i, m in enumerate(masks):
        seg[m] = i
    return seg


def assemble_view(
    masks: Sequence[Bool[np.ndarray, "K H W"]],
    rows: Sequence[Float[np.ndarray, "K D"]],
    name: str,
    shape: tuple[int, int] | None = None,
) -> ViewLanguage:
    """One view in the LangSplat layout from its four levels' masks and feature rows.

    Args:
        masks: per level (default, s, m, l) a (K_l, H, W) boolean stack, in painting order.
        rows: per level the (K_l, D) feature rows, in the same order as its masks.
        name: the view's feature stem (:func:`image_stem`).
        shape: (H, W); needed only when every level is empty.

    Returns:
        A :class:`ViewLanguage` with GLOBAL indices (−1 = no mask) and the concatenated rows.
    """
    if len(masks) != len(LEVELS) or len(rows) != len(LEVELS):
        raise ValueError(f"expected {len(LEVELS)} levels of masks and rows, got {len(masks)} and {len(rows)}")
    shapes = {tuple(m.shape[1:]) for m in masks if len(m)}
    hw = shapes.pop() if len(shapes) == 1 else shape
    if shapes or hw is None:
        raise ValueError(f"levels disagree on the image size or none is given: {[np.shape(m) for m in masks]}")
    dims = {np.shape(r)[1] for r in rows if len(r)}
    if len(dims) > 1:
        raise ValueError(f"feature rows of different widths: {sorted(dims)}")
    dim = dims.pop() if dims else 0
    seg, offset = [], 0
    for lev, (m, r) in enumerate(zip(masks, rows)):
        if len(m) != len(r):
            raise ValueError(f"level {LEVELS[lev]}: {len(m)} masks but {len(r)} feature rows")
        local = paint(np.asarray(m, bool), hw)
        seg.append(np.where(local >= 0, local + offset, -1).astype(np.int32))
        offset += len(m)
    feats = [np.asarray(r, np.float32).reshape(len(r), dim) for r in rows]
    return ViewLanguage(seg=np.stack(seg), features=np.concatenate(feats, 0), name=name)


def write_view(folder: str | Path, view: ViewLanguage) -> tuple[Path, Path]:
    """Write ``<stem>_s.npy`` (float32 maps) and ``<stem>_f.npy`` (float32 rows) together, atomically."""
    write_language_features(folder, view)
    folder = Path(folder)
    return folder / f"{view.name}_s.npy", folder / f"{view.name}_f.npy"
