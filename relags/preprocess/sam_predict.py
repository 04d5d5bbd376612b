"""SAM's image encoding and point prompting (the package's ``SamPredictor`` steps, without torchvision).

Resize so the long side is the model's input size (``int(x · scale + 0.5)``, PIL bilinear, as the
package's ``ResizeLongestSide`` does through torchvision's PIL path), normalise and pad
(``Sam.preprocess``), encode; points are scaled by the same factors, each prompted alone with a
positive label, 3 multimask outputs, logits upsampled to the crop (``Sam.postprocess_masks``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Encoded:
    features: object  # [1, 256, h/16, w/16] image embedding
    input_size: tuple[int, int]
    original_size: tuple[int, int]


def preprocess_shape(h: int, w: int, long_side: int) -> tuple[int, int]:
    """(H', W') with the long side scaled to ``long_side`` (rounded half up).

    >>> preprocess_shape(700, 1000, 1024)
    (717, 1024)
    """
    scale = long_side * 1.0 / max(h, w)
    return int(h * scale + 0.5), int(w * scale + 0.5)


def encode_image(sam, image: np.ndarray) -> Encoded:
    """Run the image encoder on an (H, W, 3) uint8 RGB image."""
    import torch
    from PIL import Image

    h, w = image.shape[:2]
    nh, nw = preprocess_shape(h, w, sam.image_encoder.img_size)
    resized = np.array(Image.fromarray(np.ascontiguousarray(image)).resize((nw, nh), Image.BILINEAR))
    x = torch.as_tensor(resized, device=sam.device).permute(2, 0, 1).contiguous()[None]
    feats = sam.image_encoder(sam.preprocess(x))
    return Encoded(feats, (nh, nw), (h, w))


def decode_points(sam, enc: Encoded, points: np.ndarray):
    """Mask logits (B, 3, H, W) and predicted IoUs (B, 3) for (B, 2) xy points in image pixels."""
    import torch

    (h, w), (nh, nw) = enc.original_size, enc.input_size
    coords = np.array(points, dtype=float)
    coords[:, 0] *= nw / w
    coords[:, 1] *= nh / h
    pts = torch.as_tensor(coords, device=sam.device)[:, None, :]
    labels = torch.ones(pts.shape[0], 1, dtype=torch.int, device=sam.device)
    sparse, dense = sam.prompt_encoder(points=(pts, labels), boxes=None, masks=None)
    low, iou = sam.mask_decoder(
        image_embeddings=enc.features, image_pe=sam.prompt_encoder.get_dense_pe(),
        sparse_prompt_embeddings=sparse, dense_prompt_embeddings=dense, multimask_output=True,
    )  # fmt: skip
    return sam.postprocess_masks(low, enc.input_size, enc.original_size), iou
