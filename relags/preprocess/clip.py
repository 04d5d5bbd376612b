"""Mask features: the OpenCLIP ViT-B-16 image tower on each mask's square crop (LangSplat).

LangSplat encodes each mask's crop (:mod:`relags.preprocess.crops`) with OpenCLIP ViT-B-16
(laion2b_s34b_b88k) in fp16 on the GPU: pixels / 255, normalised with CLIP's mean and std, the
image embedding L2-normalised and stored at fp16 precision (``.half()``, then float32 in
``_f.npy``). Here the model runs in fp16 on CUDA and in fp32 on the CPU (fp16 matmuls on a CPU are
slow and not what any reference ran); the unit rows are rounded to fp16 either way.

Weights come from a local open_clip checkpoint (e.g. ``open_clip_pytorch_model.bin`` of
laion2b_s34b_b88k); nothing is downloaded.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from jaxtyping import UInt8

from relags.errors import InputError

log = logging.getLogger(__name__)

CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


@dataclass(frozen=True, eq=False)
class ClipImageEncoder:
    """An OpenCLIP image tower ready to encode uint8 crops.

    Attributes:
        model: the open_clip ``CLIP`` model (eval mode, on ``device``).
        image_size: the tower's input size (224 for ViT-B-16).
        device: torch device string.
        dim: embedding dimension D (512).
    """

    model: object
    image_size: int
    device: str
    dim: int


def require_checkpoint(name: str, checkpoint: str) -> None:
    """Raise one line naming the file to put on the machine unless ``checkpoint`` is a file."""
    path = Path(checkpoint) if checkpoint else None
    if path is None or not path.is_file():
        raise InputError(
            path, f"no OpenCLIP {name} checkpoint: put its open_clip_pytorch_model.bin (laion2b_s34b_b88k) "
            "on this machine and set preprocess.clip_checkpoint to its path",
        )


def load_clip(name: str = "ViT-B-16", checkpoint: str = "", device: str = "cpu", random_weights: bool = False,
              image_size: int = 224, seed: int = 0) -> ClipImageEncoder:  # fmt: skip
    """Build OpenCLIP ``name`` and load its weights from a local checkpoint file.

    Args:
        name: open_clip model name.
        checkpoint: local checkpoint path (``preprocess.clip_checkpoint``).
        device: 'cpu' or 'cuda[:i]'.
        random_weights: testing only: seeded random weights, no checkpoint (features meaningless).
        image_size: the tower's input size; other than 224 only with random weights (tests).
        seed: torch seed of the random weights.

    Raises:
        InputError: no checkpoint given or the file is missing or does not fit the model.
    """
    import torch

    from relags.preprocess._open_clip import import_open_clip

    if not random_weights:
        require_checkpoint(name, checkpoint)
    oc = import_open_clip()
    torch.manual_seed(seed)
    extra = {} if image_size == 224 else {"force_image_size": image_size}
    model = oc.create_model(name, pretrained=None, **extra)
    if not random_weights:
        try:
            oc.load_checkpoint(model, str(checkpoint))
        except (RuntimeError, KeyError, OSError, ValueError) as e:
            raise InputError(checkpoint, f"not an open_clip {name} checkpoint: {str(e).splitlines()[0][:200]}") from None
    model = model.eval().to(device)
    if str(device).startswith("cuda"):
        model = model.half()
    return ClipImageEncoder(model, image_size, str(device), int(model.visual.output_dim))


def encode_crops(enc: ClipImageEncoder, crops: UInt8[np.ndarray, "K S S 3"], batch: int = 64) -> np.ndarray:
    """(K, D) float32 unit embeddings at fp16 precision of uint8 crops (resized to the tower's size)."""
    import torch
    import torch.nn.functional as F

    out = np.zeros((len(crops), enc.dim), np.float32)
    mean = torch.tensor(CLIP_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(CLIP_STD).view(1, 3, 1, 1)
    dtype = next(enc.model.parameters()).dtype
    for i in range(0, len(crops), batch):
        x = torch.from_numpy(np.ascontiguousarray(crops[i : i + batch])).permute(0, 3, 1, 2).float() / 255.0
        if x.shape[-1] != enc.image_size:  # LangSplat's Resize((224, 224)) is a no-op on its 224 px crops
            x = F.interpolate(x, size=(enc.image_size, enc.image_size), mode="bilinear", align_corners=False, antialias=True)
        x = ((x - mean) / std).to(enc.device, dtype)
        with torch.no_grad():
            e = enc.model.encode_image(x).float()
        e = e / e.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        out[i : i + len(x)] = e.half().float().cpu().numpy()
    return out
