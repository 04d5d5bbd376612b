"""SAM models from the ``segment-anything`` package, built and loaded from a local checkpoint.

The package's top-level ``__init__`` imports its automatic mask generator and predictor, which
import torchvision (``batched_nms``, a PIL resize); the model classes (``segment_anything.modeling``)
and mask utilities (``segment_anything.utils.amg``) need only torch and numpy. Where torchvision
cannot be imported (here: PyPI's torchvision fails beside the CPU build of torch 2.13), those
submodules are imported without running the package's ``__init__``. The generator itself is
:mod:`relags.preprocess.amg` (LangSplat's four-level variant, which the package lacks).

Architectures are the package's registry (``build_sam_vit_h/l/b``): ViT with patch 16, window 14,
prompt dim 256, 3 multimask outputs; vit_h 1280-d × 32 blocks, 16 heads, global attention at
7/15/23/31; vit_l 1024 × 24, 16 heads, 5/11/17/23; vit_b 768 × 12, 12 heads, 2/5/8/11. The input
size is 1024 px; tests build the same architecture at a smaller size with random weights.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from functools import partial
from pathlib import Path

from relags.errors import InputError

VARIANTS = {
    "vit_h": (1280, 32, 16, (7, 15, 23, 31), "sam_vit_h_4b8939.pth"),
    "vit_l": (1024, 24, 16, (5, 11, 17, 23), "sam_vit_l_0b3195.pth"),
    "vit_b": (768, 12, 12, (2, 5, 8, 11), "sam_vit_b_01ec64.pth"),
}


def sam_modules():
    """(``segment_anything.modeling``, ``segment_anything.utils.amg``), without torchvision if need be."""
    try:
        import segment_anything  # noqa: F401
    except ModuleNotFoundError as e:
        if e.name == "segment_anything":
            msg = "the segment-anything package is not installed (pip install --no-deps segment-anything==1.0)"
            raise InputError(None, msg) from None
        _bare_package()
    except (ImportError, RuntimeError, OSError):  # a torchvision that cannot load its operators
        _bare_package()
    return importlib.import_module("segment_anything.modeling"), importlib.import_module("segment_anything.utils.amg")


def _bare_package() -> None:
    for name in [n for n in sys.modules if n == "segment_anything" or n.startswith("segment_anything.")]:
        del sys.modules[name]
    spec = importlib.util.find_spec("segment_anything")
    sys.modules["segment_anything"] = importlib.util.module_from_spec(spec)  # its __init__ is not run


def build_sam(variant: str = "vit_h", image_size: int = 1024):
    """The SAM ``variant`` architecture at ``image_size`` px input, randomly initialised (eval mode)."""
    import torch

    if variant not in VARIANTS:
        raise InputError(None, f"unknown SAM model {variant!r} (known: {', '.join(VARIANTS)})")
    if image_size % 16:
        raise InputError(None, f"SAM input size {image_size} is not a multiple of the patch size 16")
    M, _ = sam_modules()
    dim, depth, heads, glob, _ = VARIANTS[variant]
    emb = image_size // 16
    sam = M.Sam(
        image_encoder=M.ImageEncoderViT(
            depth=depth, embed_dim=dim, img_size=image_size, mlp_ratio=4, norm_layer=partial(torch.nn.LayerNorm, eps=1e-6),
            num_heads=heads, patch_size=16, qkv_bias=True, use_rel_pos=True, global_attn_indexes=glob, window_size=14,
            out_chans=256,
        ),
        prompt_encoder=M.PromptEncoder(embed_dim=256, image_embedding_size=(emb, emb), input_image_size=(image_size, image_size), mask_in_chans=16),
        mask_decoder=M.MaskDecoder(
            num_multimask_outputs=3, transformer=M.TwoWayTransformer(depth=2, embedding_dim=256, mlp_dim=2048, num_heads=8),
            transformer_dim=256, iou_head_depth=3, iou_head_hidden_dim=256,
        ),
        pixel_mean=[123.675, 116.28, 103.53],
        pixel_std=[58.395, 57.12, 57.375],
    )  # fmt: skip
    return sam.eval()


def require_checkpoint(variant: str, checkpoint: str) -> None:
    """Raise one line naming the file to put on the machine unless ``checkpoint`` is a file."""
    path = Path(checkpoint) if checkpoint else None
    if path is None or not path.is_file():
        name = VARIANTS.get(variant, (None,) * 5)[4] or f"sam_{variant}.pth"
        msg = f"no SAM {variant} checkpoint: put {name} on this machine and set preprocess.sam_checkpoint to its path"
        raise InputError(path, msg)


def load_sam(variant: str = "vit_h", checkpoint: str = "", device: str = "cpu", random_weights: bool = False,
             image_size: int = 1024, seed: int = 0):  # fmt: skip
    """SAM ``variant`` with weights from a local checkpoint (``preprocess.sam_checkpoint``).

    Args:
        random_weights: testing only: seeded random weights (masks meaningless), no checkpoint.
        image_size: input size; other than 1024 only with random weights.

    Raises:
        InputError: the checkpoint is not set, missing, or does not fit ``variant``.
    """
    import torch

    if not random_weights:
        require_checkpoint(variant, checkpoint)
    torch.manual_seed(seed)
    sam = build_sam(variant, image_size)
    if not random_weights:
        try:
            state = torch.load(str(checkpoint), map_location="cpu", weights_only=True)
            sam.load_state_dict(state)
        except (RuntimeError, KeyError, OSError, ValueError, EOFError) as e:
            raise InputError(checkpoint, f"not a SAM {variant} checkpoint: {str(e).splitlines()[0][:200]}") from None
    return sam.to(device).eval()
