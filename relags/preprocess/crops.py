"""LangSplat's CLIP input per mask: the masked box crop, padded to a square, resized to 224 px.

Per mask (LangSplat ``get_seg_img``, ``pad_img``, ``cv2.resize``): pixels outside the mask are set
to black; the crop is SAM's box ``image[y:y+h, x:x+w]`` with ``w = x_max − x_min`` and
``h = y_max − y_min`` (SAM's XYWH box from inclusive corners, so the last row and column of the
mask fall outside); the crop is centred on a black square of side max(h, w) (offset
``(side − short) // 2``) and resized bilinearly, half-pixel centres, no antialiasing (OpenCV's
INTER_LINEAR; its fixed-point rounding is not reproduced, values are rounded to uint8 once).
An empty crop (a mask one pixel thin in both directions) becomes one black pixel, where LangSplat's
``cv2.resize`` would raise.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Bool, UInt8


def sam_box(mask: Bool[np.ndarray, "H W"]) -> tuple[int, int, int, int]:
    """SAM's XYWH box of a mask: (x_min, y_min, x_max − x_min, y_max − y_min); zeros when empty."""
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    if not len(rows):
        return 0, 0, 0, 0
    return int(cols[0]), int(rows[0]), int(cols[-1] - cols[0]), int(rows[-1] - rows[0])


def square_crop(image: UInt8[np.ndarray, "H W 3"], mask: Bool[np.ndarray, "H W"]) -> np.ndarray:
    """(S, S, 3) uint8: the masked box crop centred on a black square (LangSplat's ``pad_img``)."""
    x, y, w, h = sam_box(mask)
    crop = np.where(mask[y : y + h, x : x + w, None], image[y : y + h, x : x + w], 0).astype(np.uint8)
    side = max(w, h, 1)
    out = np.zeros((side, side, 3), np.uint8)
    if h > w:
        out[:h, (h - w) // 2 : (h - w) // 2 + w] = crop
    else:
        out[(w - h) // 2 : (w - h) // 2 + h, :w] = crop
    return out


def resize_linear(img: UInt8[np.ndarray, "H W 3"], size: int | tuple[int, int]) -> np.ndarray:
    """Bilinear resize to (H', W') = ``size`` (an int: square), half-pixel centres, no antialiasing; uint8."""
    import torch
    import torch.nn.functional as F

    hw = (size, size) if isinstance(size, int) else tuple(size)
    t = torch.from_numpy(np.array(img)).permute(2, 0, 1)[None].float()  # [1, 3, H, W]; a writable copy
    r = F.interpolate(t, size=hw, mode="bilinear", align_corners=False, antialias=False)
    return r[0].permute(1, 2, 0).round().clamp(0, 255).to(torch.uint8).numpy()


def mask_crops(image: UInt8[np.ndarray, "H W 3"], masks: Bool[np.ndarray, "K H W"], size: int = 224) -> np.ndarray:
    """(K, size, size, 3) uint8 CLIP inputs of one level's masks."""
    out = np.zeros((len(masks), size, size, 3), np.uint8)
    for i, m in enumerate(masks):
        out[i] = resize_linear(square_crop(image, m), size)
    return out
