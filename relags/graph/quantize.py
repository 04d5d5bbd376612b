"""Int8 copy of a relation model for CPU inference (our speed-up; not in the paper).

Nearly all the GNN's arithmetic is the per-edge 512-wide Linear layers (about 10 of 512 × 512 per
edge: 39k edges of a 200-object room are ~100 GMAC). onnxruntime's dynamic quantisation stores
each Linear weight as int8 (one scale per output channel) and quantises the activations per call,
so those products run on int8 dot-product instructions: ~3× faster matrix products on an
AVX-512 VNNI CPU. ``reduce_range`` uses 7-bit weights: the u8 × s8 products of CPUs without VNNI
then cannot saturate their 16-bit accumulators, so every x86 machine computes the same kind of
result (onnxruntime's quantisation docs). On the held-out synthetic scans the int8 copy keeps the
fp32 model's predicate recall (docs/status.md, issue 17: R@3 0.852 fp32 vs 0.852 int8).

The file lives beside the fp32 one as ``<stem>.int8.onnx``; :func:`quantize_model` is
deterministic (same input bytes, same output bytes).
"""

from __future__ import annotations

import logging
import os
import tempfile
from pathlib import Path

PRECISIONS = ("int8", "fp32")


def int8_path(path: str | Path) -> Path:
    """``model.onnx`` -> ``model.int8.onnx`` (same folder)."""
    p = Path(path)
    return p.with_name(p.stem + ".int8.onnx")


def quantize_model(src: str | Path, dst: str | Path) -> Path:
    """Write the int8 copy of the ONNX model ``src`` to ``dst`` (atomically).

    Constant folding first (onnxruntime's pre-processing), so that weights sliced by the exported
    graph (the split [a_i ‖ b_j] Linears) are plain initialisers and get quantised too; then
    dynamic quantisation of every MatMul/Gemm: int8 weights, per output channel, 7-bit range.
    """
    from onnxruntime.quantization import QuantType, quantize_dynamic
    from onnxruntime.quantization.shape_inference import quant_pre_process

    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    quiet = logging.getLogger().level
    logging.getLogger().setLevel(logging.ERROR)  # "please run pre-processing" etc. go to the root logger
    try:
        with tempfile.TemporaryDirectory(dir=dst.parent) as tmp:
            pre, out = Path(tmp) / "pre.onnx", Path(tmp) / "int8.onnx"
            quant_pre_process(str(src), str(pre), skip_symbolic_shape=True)
            quantize_dynamic(str(pre), str(out), weight_type=QuantType.QInt8, per_channel=True, reduce_range=True)
            os.chmod(out, 0o644)
            os.replace(out, dst)
    finally:
        logging.getLogger().setLevel(quiet)
    return dst
